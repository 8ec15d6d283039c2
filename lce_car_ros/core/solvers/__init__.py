"""Solvers behind one contract (:mod:`.base`), found by name in a registry.

``rk4`` is the paper's fixed-step scheme; ``reference`` is event-accurate.
"""

from lce_car_ros.core.solvers import reference, rk4
from lce_car_ros.core.solvers.base import (
    EventKind,
    RunSettings,
    Solver,
    Trajectory,
    get_solver,
    methods,
)

__all__ = ["EventKind", "RunSettings", "Solver", "Trajectory", "get_solver", "methods", "reference", "rk4", "solve"]


def solve(parameters, settings=None, method="rk4"):  # type: ignore[no-untyped-def]
    """Solve with the named method; see :class:`Solver`."""
    return get_solver(method).solve(parameters, settings or RunSettings())
