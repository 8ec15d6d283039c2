"""The hysteresis values of `lce-car reproduce`: a fine step around the continuation's end."""

from __future__ import annotations

import itertools

import numpy as np

from lce_car_ros.cli.reproduce import HYSTERESIS_APPROACH, HYSTERESIS_FINE, HYSTERESIS_SPAN, hysteresis_values


def test_hysteresis_is_stepped_finely_around_the_critical_value() -> None:
    coarse = hysteresis_values(None)
    assert coarse == [round(float(v), 6) for v in np.linspace(0.8, 0.3, 11)]
    v = hysteresis_values(0.43730419594870473)
    assert v == sorted(v, reverse=True) and len(set(v)) == len(v)
    assert set(coarse) <= set(v)
    near = [x for x in v if x not in coarse and abs(x - 0.4373042) <= HYSTERESIS_SPAN + HYSTERESIS_FINE]
    assert len(near) == 2 * round(HYSTERESIS_SPAN / HYSTERESIS_FINE) + 1
    assert np.allclose(-np.diff(near), HYSTERESIS_FINE, rtol=1e-6)
    assert near[0] - HYSTERESIS_FINE < 0.4373042 + HYSTERESIS_SPAN
    assert near[-1] + HYSTERESIS_FINE > 0.4373042 - HYSTERESIS_SPAN
    # the end the continuation states is bracketed by neighbouring values one fine step apart
    assert any(a > 0.4373042 >= b and a - b <= HYSTERESIS_FINE + 1e-12 for a, b in itertools.pairwise(v))
    # from the last coarse value above it, the end is approached in steps of at most 0.01
    above = [x for x in v if 0.4373042 + HYSTERESIS_SPAN < x <= 0.45]
    assert above[0] == 0.45 and len(above) == 1 + len(HYSTERESIS_APPROACH)
    assert max(-np.diff([*above, near[0]])) <= 0.01
