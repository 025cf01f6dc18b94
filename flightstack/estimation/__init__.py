"""State estimation (pure): a 1 kHz error-state UKF fusing the IMU with late MoCap poses, and
the end-effector estimate with the arm's elastic deflection.

The mean is predicted at every IMU sample; the covariance by the unscented transform at
every sample, or over every ``estimation.imu.covariance_every_n`` samples at once, linearly
in between (:meth:`.vehicle.VehicleEstimator._predict_in_interval`): the same estimates to a
few micrometres (tests/estimation/test_decimated.py).

Two implementations (``estimation.kernel``): the numpy modules below, the tested reference,
and compiled kernels (:mod:`.kernels`, bound by :mod:`.compiled`) equal to them to rounding
(tests/estimation/test_compiled.py), which the daemon runs.

Modules, one job each:

- :mod:`.layout` the nominal (16) and error (15) state layouts;
- :mod:`.sigma` filterpy's scaled sigma points, generated in place;
- (quaternions over all sigma points: :mod:`flightstack.model.quat_batch`);
- :mod:`.process` the IMU process model over all sigma points at once;
- :mod:`.ukf` prediction (unscented transform, mean reset, regressed transition);
- :mod:`.pose_update` the unscented pose update and its Mahalanobis gate;
- :mod:`.history` the ring of past steps; :mod:`.late_fusion` fusing at the capture time;
- :mod:`.noise_scale` adapting the MoCap noise to the innovations;
- :mod:`.vehicle` the estimator: guards, counters, initialisation and resets;
- :mod:`.end_effector` the tip estimate; :mod:`.health` the status bits;
- :mod:`.kernels` the compiled prediction, pose update and carry; :mod:`.compiled` their
  binding to an estimator's arrays.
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
