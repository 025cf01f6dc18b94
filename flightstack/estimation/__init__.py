"""State estimation (pure): a 1 kHz error-state UKF fusing the IMU with late MoCap poses, the
end-effector estimate with the arm's elastic deflection, and the IMU-free estimate.

Two implementations (``estimation.kernel``): the numpy modules, the tested reference, and the
compiled kernels (:mod:`.kernels`, bound by :mod:`.compiled`) equal to them to rounding, which
the daemon runs. The modules, one job each, and the decimated covariance: docs/estimation.md.
"""

from .end_effector import EeEstimate, EndEffectorEstimator
from .health import Flag, is_healthy, level
from .vehicle import Counters, VehicleEstimator

__all__ = [
    "Counters",
    "EeEstimate",
    "EndEffectorEstimator",
    "Flag",
    "VehicleEstimator",
    "is_healthy",
    "level",
]
