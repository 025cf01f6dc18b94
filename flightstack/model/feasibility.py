"""Is a wrench feasible, and by how much (pure numpy)?

The allocation matrix is square and invertible, so a body wrench has exactly one input
``u = A^-1 @ wrench`` (``u = w^2``, (rev/s)^2), and it is feasible if and only if every
``u_i`` lies in ``[w_min^2, w_max^2]``. The **input margin** is the smallest distance of a
``u_i`` to its nearer limit, as a fraction of the range ``w_max^2 - w_min^2``: 0.5 is the
middle of the box for every rotor, 0 is on a limit, negative is infeasible. It is a minimum of
affine functions of the wrench, hence concave in it: planners can maximise it reliably.
"""

from __future__ import annotations

import numpy as np

from .dynamics import static_wrench
from .robot_model import RobotModel


def rotor_u(model: RobotModel, wrench: np.ndarray) -> np.ndarray:
    """Squared propeller speeds ``u = A^-1 wrench`` ((rev/s)^2) without saturation;
    (..., 6) -> (..., 6)."""
    return np.asarray(wrench, dtype=float) @ model.A_inv.T


def rotor_margins_of_u(model: RobotModel, u: np.ndarray) -> np.ndarray:
    """Per-rotor margin of squared speeds ``u``, as a fraction of the ``u`` range."""
    lo, hi = model.u_min_hz2, model.u_max_hz2
    return np.minimum(u - lo, hi - u) / (hi - lo)


def margin_of_u(model: RobotModel, u: np.ndarray) -> np.ndarray:
    """Smallest rotor margin of squared speeds ``u``; (..., 6) -> (...)."""
    return rotor_margins_of_u(model, u).min(axis=-1)


def rotor_margins(model: RobotModel, wrench: np.ndarray) -> np.ndarray:
    """Per-rotor margin (6,) of ``[f_R; tau_R]``, as a fraction of the ``u`` range.

    Broadcasts over leading dimensions ((..., 6) -> (..., 6)), e.g. a whole trajectory.
    """
    return rotor_margins_of_u(model, rotor_u(model, wrench))


def input_margin(model: RobotModel, wrench: np.ndarray) -> np.ndarray | float:
    """Smallest rotor margin of ``[f_R; tau_R]`` (>= 0 feasible); (..., 6) -> (...)."""
    m = rotor_margins(model, wrench).min(axis=-1)
    return float(m) if np.ndim(m) == 0 else m


def is_wrench_feasible(model: RobotModel, wrench: np.ndarray, margin: float = 0.0) -> bool:
    """True if the wrench is inside the input box with at least ``margin`` to spare."""
    return bool(np.all(input_margin(model, wrench) >= margin))


def static_margin(
    model: RobotModel,
    R_W_R: np.ndarray,
    q_arm: np.ndarray,
    f_ext_W: np.ndarray | None = None,
) -> float:
    """Input margin of holding still at attitude R_W_R, arm at q_arm, tip pushed by f_ext_W."""
    return float(input_margin(model, static_wrench(model, R_W_R, q_arm, f_ext_W)))
