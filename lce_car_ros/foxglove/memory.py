"""Giving the heap back after clients leave.

Each client of the live view has queues in the SDK (up to ``message_backlog_size`` = 1024
messages each way). When a client goes, the SDK frees them, but glibc's malloc keeps the freed
pages in its arenas (the SDK's threads each have one), so the process's RSS stayed at its peak:
after an attack by hundreds of clients, 121 MB became 249 MB and stayed there.

:class:`HeapTrimmer` asks glibc to return the free pages (``malloc_trim(0)``) once, a short
while (:data:`TRIM_DELAY_S`) after the last client left a channel, from the relay's own
thread (never from an SDK handler). Where the C library has no ``malloc_trim`` (not glibc)
it does nothing.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import time
from collections.abc import Callable
from typing import Any

TRIM_DELAY_S = 1.0  # wall s after a leave: the SDK has dropped the client's queues by then


def _malloc_trim() -> Callable[[int], int] | None:
    try:
        libc: Any = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        trim: Callable[[int], int] = libc.malloc_trim
    except (OSError, AttributeError):
        return None
    return trim


class HeapTrimmer:
    """:meth:`left` when a client unsubscribed or went; :meth:`poll` from a loop: trims once, when due."""

    def __init__(self, clock: Callable[[], float] = time.monotonic,
                 trim: Callable[[int], int] | None = None) -> None:
        self._clock = clock
        self._trim = trim if trim is not None else _malloc_trim()
        self._due: float | None = None
        self.trims = 0

    def left(self) -> None:
        self._due = self._clock() + TRIM_DELAY_S

    def poll(self) -> bool:
        """Trim if a leave is :data:`TRIM_DELAY_S` old; whether it trimmed."""
        if self._due is None or self._clock() < self._due:
            return False
        self._due = None
        if self._trim is None:
            return False
        self._trim(0)
        self.trims += 1
        return True
