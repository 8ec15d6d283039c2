"""Analysis of runs and recordings, and the reproduction of the paper's sections 3–4.

The reproduction modules (critical, phase, sweeps, calibration, report) evaluate the model
through :mod:`lce_car_ros.analysis.pool` (batch engine, local process pool or dask, with an
on-disk cache) and report in the paper's units.
"""
