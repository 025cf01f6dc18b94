"""The nominal robot model: pure numpy, no I/O, no clock (see ARCHITECTURE.md, "Layers").

The one place the robot's math lives: control, planning, estimation and reference build on it
and it imports none of them (tests/model/test_package_graph.py). Build a :class:`RobotModel`
once from the validated robot config, then call the free functions of the modules with it
(Pinocchio style). The reference functions:

- :mod:`.so3` rotations (quaternions ``[w, x, y, z]`` Hamilton, stated there);
- :mod:`.allocation` wrench <-> propeller speeds, with prioritised saturation;
- :mod:`.arm` kinematics, Jacobians, ``J_AM``;
- :mod:`.dynamics` gravity compensation ``g1``, ``g2``, inertia blocks ``M11``, ``M22``, the
  static wrench and the 6x6 spatial inertia;
- :mod:`.elastic` the elastic joints and holder: tip compliance, gravity sag, servo-side
  joints, the planar link chain's mass matrix and gravity torques;
- :mod:`.feasibility` input margins of wrenches and static poses.

Their fast paths, each tested against the reference (``tests/model``):

- :mod:`.quat_floats` one rotation or 3-vector in plain floats; :mod:`.quat_batch` stacks of
  quaternions into preallocated arrays (the UKF's sigma points);
- :mod:`.arm_terms` every arm-dependent term of the 500 Hz laws in one pass, cached;
- :mod:`.arm_floats` the arm's kinematics in plain floats (the 1 kHz tip estimate);
- :mod:`.planar` the kinematics and statics of ~10^5 planar-arm configurations at once.

The compiled kernels (``control/kernels``, ``estimation/kernels.py``, ``planning/*_kernel.py``)
inline the same arithmetic for numba; their tests check them against these functions.
"""

from .robot_model import GRAVITY_M_S2, RobotModel, allocation_matrix, build_model

__all__ = ["GRAVITY_M_S2", "RobotModel", "allocation_matrix", "build_model"]
