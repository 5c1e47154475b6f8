"""State estimation for the control loop: sensor models and Kalman filters (EKF, UKF).

The closed loop with an estimator is flown by :func:`tiltcli.sim.estimated.run_with_estimator`:
by default with the compiled filters of :mod:`tiltcli.estimation.compiled` (numba, the same
mathematics), or with filterpy's (:mod:`tiltcli.estimation.filters`, the reference).
filterpy is imported only when a filterpy filter is built (:func:`make_estimator`).
"""

from tiltcli.estimation.filters import Estimator, FilterOptions, ProcessNoise, make_estimator
from tiltcli.estimation.sensors import (
    CHANNELS,
    SensorSpec,
    SensorSuite,
    default_suite,
    ideal,
    perfect_suite,
)

__all__ = [
    "CHANNELS",
    "Estimator",
    "FilterOptions",
    "ProcessNoise",
    "SensorSpec",
    "SensorSuite",
    "default_suite",
    "ideal",
    "make_estimator",
    "perfect_suite",
]
