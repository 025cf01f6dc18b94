"""The paper's controller as pure laws: arrays in, arrays out; no bus, no clock, no I/O.

- :mod:`.params` gains and limits as arrays, from the validated ``control`` config;
- :mod:`.attitude` attitude PID on SO(3) (eq. 3);
- :mod:`.position` displaced position PID (eq. 4) and its end-effector-PD comparison variant;
- :mod:`.integral` bounded integration, conditional anti-windup, the dead zone along ``z_I``;
- :mod:`.arm` joint-space arm law on the servo side (eq. 2);
- :mod:`.allocator` wrench -> propeller speeds (exact inverse, prioritised QP when saturated);
- :mod:`.arm_terms` ``g2``, ``M22``, rigid tip offset at the measured ``q_arm``, cached;
- :mod:`.controller` one 500 Hz cycle: attitude + position + allocation + anti-windup;
- :mod:`.elastic` the 1-DoF elastic-joint analysis behind the displaced PD.
"""

from .allocator import AllocationOut, Allocator
from .arm import ArmJointLaw
from .attitude import AttitudeLaw, AttitudeState
from .controller import ControlOut, VehicleController, VehicleRef
from .params import ControlParams, control_params
from .position import PositionLaw, PositionState

__all__ = [
    "AllocationOut",
    "Allocator",
    "ArmJointLaw",
    "AttitudeLaw",
    "AttitudeState",
    "ControlOut",
    "ControlParams",
    "PositionLaw",
    "PositionState",
    "VehicleController",
    "VehicleRef",
    "control_params",
]
