"""Closed loop on the measured probe tilt in contact: a correction of joint 2's nominal
reference (pure: no I/O; Python floats, within the arm task's 100 us budget).

The tilt ``e = atan2(a . (z_E x n), z_E . n)`` about the arm's joint axis ``a``, from the
measured probe axis ``z_E`` to the inward normal ``n`` at the measured tip, is integrated in
contact, ``c' = clamp(k_I e, +-rate_max)``, ``|c| <= limit``, and the arm law flies
``q^n + (0, c)`` with ``dq^n + (0, c')``. ``c`` is held without a fresh measurement and while
the plan moves the joints, only unwinds at a joint limit, and returns to zero at ``rate_max``
out of contact (no step at detach). Why, the stability argument, the figures:
docs/perpendicularity.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

_EPS = 1e-12


@dataclass(frozen=True)
class TiltParams:
    ki_per_s: float  # k_I (1/s); 0: off
    rate_max_rad_s: float  # |c'| bound, integrating and returning to zero
    limit_rad: float  # |c| bound
    still_rad_s: float = math.inf  # integrate only while the nominal joint rates are below


TILT_OFF = TiltParams(0.0, 1.0, 0.0)  # no correction (the plan's compensation open loop)


def tilt_error_rad(z_E, n, a) -> float:
    """Signed angle (rad) about the unit axis ``a`` from ``z_E`` to ``n`` (float 3-sequences
    in one frame), of their projections on the plane normal to ``a``: the part of the tilt a
    rotation about ``a`` removes. Zero when either projection vanishes."""
    z0, z1, z2 = z_E
    n0, n1, n2 = n
    a0, a1, a2 = a
    c0, c1, c2 = z1 * n2 - z2 * n1, z2 * n0 - z0 * n2, z0 * n1 - z1 * n0
    s = a0 * c0 + a1 * c1 + a2 * c2  # |z_p||n_p| sin(e)
    za, na = a0 * z0 + a1 * z1 + a2 * z2, a0 * n0 + a1 * n1 + a2 * n2
    c = z0 * n0 + z1 * n1 + z2 * n2 - za * na  # z_p . n_p = |z_p||n_p| cos(e)
    if abs(s) < _EPS and abs(c) < _EPS:
        return 0.0
    return math.atan2(s, c)


def pipe_inward_normal(center, axis, p) -> tuple[float, float, float] | None:
    """The inward normal (unit, toward the axis) of a pipe whose axis passes through
    ``center`` along the unit ``axis``, at the surface point nearest ``p``; None when ``p`` is
    on the axis (float 3-sequences in W)."""
    d0, d1, d2 = p[0] - center[0], p[1] - center[1], p[2] - center[2]
    s = d0 * axis[0] + d1 * axis[1] + d2 * axis[2]
    r0, r1, r2 = d0 - s * axis[0], d1 - s * axis[1], d2 - s * axis[2]
    n = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
    if n < 1e-6:
        return None
    return (-r0 / n, -r1 / n, -r2 / n)


class ProbeTiltCorrection:
    """The correction ``c`` of joint 2 (see the module); ``step`` once per arm cycle."""

    def __init__(self, params: TiltParams):
        self.p = params
        self.c_rad = 0.0  # the correction of joint 2 (rad, link side)
        self.rate_rad_s = 0.0  # its rate this cycle (the arm law's feed-forward)
        self.e_rad = 0.0  # last measured tilt about the joint axis (nan: none)

    @property
    def enabled(self) -> bool:
        return self.p.ki_per_s > 0.0

    def reset(self) -> None:
        self.c_rad = self.rate_rad_s = self.e_rad = 0.0

    def step(
        self,
        dt_s: float,
        in_contact: bool,
        e_rad: float | None,
        blocked: int = 0,
        joint_rate_rad_s: float = 0.0,
    ) -> float:
        """Advance ``c`` by one cycle of ``dt_s`` and return it.

        ``in_contact``: the reference is in contact; ``e_rad``: the measured tilt about the
        joint axis (:func:`tilt_error_rad`), None when there is no fresh measurement;
        ``blocked``: +1 (-1) when joint 2's corrected reference is held at its upper (lower)
        limit, so ``c`` may not grow that way; ``joint_rate_rad_s``: the largest nominal
        joint rate (|dq^n|), above ``still_rad_s`` ``c`` is held."""
        p = self.p
        if in_contact and self.enabled:
            if e_rad is None or not math.isfinite(e_rad):
                rate = 0.0  # hold: nothing to close the loop on
                self.e_rad = math.nan
            elif joint_rate_rad_s > p.still_rad_s:
                rate = 0.0  # hold: the plan moves the joints (see the module)
                self.e_rad = e_rad
            else:
                self.e_rad = e_rad
                rate = min(max(p.ki_per_s * e_rad, -p.rate_max_rad_s), p.rate_max_rad_s)
        else:
            self.e_rad = math.nan if e_rad is None else e_rad
            # out of contact (or off): back to zero at the rate limit, exactly
            if dt_s > 0.0:
                rate = min(max(-self.c_rad / dt_s, -p.rate_max_rad_s), p.rate_max_rad_s)
            else:
                rate = 0.0
        if (blocked > 0 and rate > 0.0) or (blocked < 0 and rate < 0.0):
            rate = 0.0
        c = self.c_rad + rate * dt_s
        c = min(max(c, -p.limit_rad), p.limit_rad)
        self.rate_rad_s = (c - self.c_rad) / dt_s if dt_s > 0.0 else 0.0
        self.c_rad = c
        return c
