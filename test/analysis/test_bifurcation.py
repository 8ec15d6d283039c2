"""The bifurcation diagram's zoom on close bifurcations."""

from __future__ import annotations

from lce_car_ros.analysis.bifurcation import _cluster


def test_bifurcations_closer_than_3_percent_of_the_axis_get_a_zoom() -> None:
    # T0's flip 0.437467, lost 0.437304, touch 0.436766 on a 0–1.5 axis: one zoom around all three
    window = _cluster([0.437467, 0.437304, 0.436766], 1.5)
    assert window is not None
    lo, hi = window
    assert lo < 0.436766 and hi > 0.437467 and hi - lo < 0.01
    assert _cluster([0.2, 1.2], 1.5) is None  # far apart: told apart on the full axis
    assert _cluster([0.4], 1.5) is None  # one marker: nothing to tell apart
