"""Reading the few CDR fields the recorder and the analysis need, straight from the bytes.

CDR (XCDR1) as ROS 2 serializes: a 4-byte encapsulation header (``00 01``: little endian),
then the fields, each aligned to its size relative to the end of that header.
"""

from __future__ import annotations

import struct

import numpy as np
import numpy.typing as npt

_STAMP_LE = struct.Struct("<iI")
_STAMP_BE = struct.Struct(">iI")
_ARRAY_HEAD = struct.Struct("<III")


def leading_stamp_ns(data: bytes) -> int | None:
    """The leading ``builtin_interfaces/Time`` (of a Header, Clock or ParameterEvent) in ns."""
    if len(data) < 12:
        return None
    sec, nsec = (_STAMP_LE if data[1] == 1 else _STAMP_BE).unpack_from(data, 4)
    if sec < 0 or nsec >= 1_000_000_000:
        return None
    return int(sec) * 1_000_000_000 + int(nsec)


def float64_array(data: bytes) -> npt.NDArray[np.float64] | None:
    """``data`` of a little-endian ``std_msgs/Float64MultiArray`` with an empty layout, else None.

    Layout: dim count (uint32) = 0, data_offset (uint32), element count (uint32), padding to
    8, then the float64 values (offset 20 from the start of the bytes).
    """
    if len(data) < 16 or data[1] != 1:
        return None
    dims, _offset, count = _ARRAY_HEAD.unpack_from(data, 4)
    if dims != 0 or 20 + 8 * count > len(data):
        return None
    out: npt.NDArray[np.float64] = np.frombuffer(data, dtype="<f8", count=count, offset=20)
    return out
