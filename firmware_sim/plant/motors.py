"""Propeller motors under the motor board's closed speed loop, and the battery feeding them.

Speeds are signed rev/s, the sign being the physical spin direction in the robot file's
convention (+ = counter-clockwise about axis_R seen from above), as the tk3 ``w`` command
carries it. A propeller turning in its design direction (sign = its ``spin``) pushes along
+axis_R with ``c_f w^2``; turning backwards it pushes along -axis_R (same coefficient, a
simplification). The drag reaction on the body is always ``-c_d w|w| axis_R``.

Per motor: OFF (coasting down), STARTING (sensorless start, ``MOTOR_START_TIME_S``), RUNNING
(first-order response to the command with the true time constant, the magnitude held in
``[speed_min_hz, speed_max_hz]``: a running ESC cannot go slower than its closed-loop minimum).
An emergency (plant stall fault, or the board's over-current decision) stops the motor and
latches the flag until that motor is stopped explicitly, as the board firmware does.
"""

from __future__ import annotations

import math

import numpy as np

from . import hardware as hw

STARTING = 0x10  # status bits as the tk3 board reports them
SPINNING = 0x20
EMERGENCY = 0x80

_OFF, _STARTING, _RUNNING = 0, 1, 2
NOISE_BLOCK = 256  # telemetry noise is drawn in blocks


class PropellerMotors:
    """Six speed-controlled propellers writing their thrusts into MuJoCo's controls."""

    def __init__(
        self, robot, pert, dt_s: float, ctrl: np.ndarray, rng: np.random.Generator, noise
    ) -> None:
        prop = robot.propeller
        self._dt = dt_s
        self._ctrl = ctrl  # view on data.ctrl[0:6]: thrust in N along each rotor site's z
        self._rng = rng
        self.spin = np.array([r.spin for r in robot.rotors], dtype=float)
        self._c_f = prop.thrust_coeff_n_per_hz2 * np.asarray(pert.thrust_coeff_scale)
        self._c_d_nominal = prop.drag_coeff_nm_per_hz2 * pert.drag_coeff_scale
        self._c_d = np.full(6, self._c_d_nominal)  # per motor: a thrust_loss fault scales it
        self._thrust_gain = self._c_f * self.spin  # thrust = gain * w|w|
        self._w_min, self._w_max = prop.speed_min_hz, prop.speed_max_hz
        tau = prop.time_constant_s * pert.motor_time_constant_scale
        self._alpha_run = 1.0 - math.exp(-dt_s / tau)
        self._alpha_off = 1.0 - math.exp(-dt_s / hw.MOTOR_SPINDOWN_TIME_CONSTANT_S)
        self.w_hz = np.zeros(6)  # true signed speeds
        self._cmd = np.zeros(6)
        self._limited = np.zeros(6)
        self._zero_sign = 1e-300 * self.spin
        self._n_running = 0
        self._goal = np.zeros(6)
        self._alpha = np.full(6, self._alpha_off)
        self._tmp = np.zeros(6)
        self._tmp2 = np.zeros(6)
        self._current = np.zeros(6)
        self._idle_a = np.zeros(6)
        self._mode = [_OFF] * 6
        self._start_left_s = [0.0] * 6
        self._n_starting = 0
        self.emergency = [False] * 6
        self._thrust_scale = np.ones(6)  # thrust_loss faults
        self._noise_scale = np.array([noise.speed_noise_hz] * 6 + [noise.current_noise_a] * 6)
        self._noise_row = NOISE_BLOCK
        self._noise_block = np.zeros((0, 12))

    # --- commands -------------------------------------------------------------------------
    def command(self, w_hz: np.ndarray) -> None:
        """Desired signed speeds (rev/s); running motors track them within their limits."""
        cmd, lim = self._cmd, self._limited
        cmd[:] = w_hz
        # Vectorized clamp of |cmd| into [w_min, w_max], keeping the sign; a zero command
        # takes the rotor's own spin direction (the tiny bias only decides the sign of 0).
        np.abs(cmd, out=lim)
        np.maximum(lim, self._w_min, out=lim)
        np.minimum(lim, self._w_max, out=lim)
        np.add(cmd, self._zero_sign, out=self._tmp)
        np.copysign(lim, self._tmp, out=lim)
        if self._n_running == 6:
            self._goal[:] = lim
            return
        for i in range(6):
            if self._mode[i] == _RUNNING:
                self._goal[i] = lim[i]

    def _clamp(self, i: int, w: float) -> float:
        sign = math.copysign(1.0, w) if w != 0.0 else self.spin[i]
        return sign * min(max(abs(w), self._w_min), self._w_max)

    def _set_mode(self, i: int, mode: int) -> None:
        """The only place a motor changes mode: keeps the per-mode counts of the fast paths."""
        old = self._mode[i]
        self._n_starting += (mode == _STARTING) - (old == _STARTING)
        self._n_running += (mode == _RUNNING) - (old == _RUNNING)
        self._mode[i] = mode
        self._alpha[i] = self._alpha_off if mode == _OFF else self._alpha_run
        self._idle_a[i] = 0.0 if mode == _OFF else hw.MOTOR_IDLE_CURRENT_A

    def start(self, i: int) -> None:
        """Start motor i (ignored while its emergency flag is latched or if it already runs)."""
        if self.emergency[i] or self._mode[i] != _OFF:
            return
        self._set_mode(i, _STARTING)
        self._start_left_s[i] = hw.MOTOR_START_TIME_S
        self._goal[i] = self.spin[i] * self._w_min

    def stop(self, i: int | None = None) -> None:
        """Stop one motor (or all): it coasts down; a latched emergency flag is cleared."""
        for k in range(6) if i is None else (i,):
            self._set_mode(k, _OFF)
            self._goal[k] = 0.0
            self.emergency[k] = False

    def emergency_stop(self, i: int | None = None) -> None:
        for k in range(6) if i is None else (i,):
            self._set_mode(k, _OFF)
            self._goal[k] = 0.0
            self.emergency[k] = True

    def set_thrust_scale(self, i: int, scale: float) -> None:
        """A propeller damaged or gone (``thrust_loss``): its thrust, and with it its drag (the
        reaction torque, MuJoCo's gear on the thrust, and the shaft load that draws the
        current), scaled by ``scale``; the motor itself spins on."""
        self._thrust_scale[i] = scale
        self._thrust_gain[i] = self._c_f[i] * self.spin[i] * scale
        self._c_d[i] = self._c_d_nominal * scale

    def set_speeds_now(self, w_hz: np.ndarray) -> None:
        """Test and bench hook: every motor running at ``w_hz`` at once (no start-up)."""
        for i in range(6):
            self._set_mode(i, _RUNNING)
        self.command(w_hz)
        self.w_hz[:] = self._goal

    # --- 1 kHz ------------------------------------------------------------------------------
    def step(self) -> None:
        if self._n_starting:
            self._advance_starts()
        tmp, w = self._tmp, self.w_hz
        np.subtract(self._goal, w, out=tmp)
        tmp *= self._alpha
        w += tmp
        np.abs(w, out=tmp)
        tmp *= w
        np.multiply(tmp, self._thrust_gain, out=self._ctrl)

    def _advance_starts(self) -> None:
        for i in range(6):
            if self._mode[i] == _STARTING:
                self._start_left_s[i] -= self._dt
                if self._start_left_s[i] <= 0.0:
                    self._set_mode(i, _RUNNING)
                    self._goal[i] = self._clamp(i, self._cmd[i])

    # --- telemetry (sampled when asked) -----------------------------------------------------
    def status_bits(self) -> tuple[int, ...]:
        return tuple(
            (EMERGENCY if self.emergency[i] else 0)
            | (STARTING if mode == _STARTING else SPINNING if mode == _RUNNING else 0)
            for i, mode in enumerate(self._mode)
        )

    def currents_a(self, battery_v: float) -> np.ndarray:
        """Electrical current per motor from the aerodynamic and acceleration power:
        ``2 pi |w| (c_d w^2 + J_prop 2 pi |dw/dt|) / (eta V) + idle`` (in place: telemetry may
        be polled at 1 kHz)."""
        w, c, t = self.w_hz, self._current, self._tmp2
        np.subtract(self._goal, w, out=c)
        c *= self._alpha  # dw/dt * dt of the first-order response
        np.abs(c, out=c)
        c *= hw.PROP_INERTIA_KG_M2 * 2.0 * math.pi / self._dt
        np.multiply(w, w, out=t)
        t *= self._c_d
        c += t  # shaft torque
        np.abs(w, out=t)
        t *= 2.0 * math.pi / (hw.ESC_EFFICIENCY * battery_v)
        c *= t
        c += self._idle_a
        return c.copy()

    def measured(self, battery_v: float) -> tuple[np.ndarray, np.ndarray]:
        """(speeds rev/s, currents A) with the board's measurement noise (a stopped motor
        reads exactly zero speed)."""
        if self._noise_row == NOISE_BLOCK:
            self._noise_block = self._rng.standard_normal((NOISE_BLOCK, 12)) * self._noise_scale
            self._noise_row = 0
        n = self._noise_block[self._noise_row]
        self._noise_row += 1
        w = self.w_hz + n[:6]
        if self._n_running < 6:  # a stopped motor reads exactly zero
            w[self.w_hz == 0.0] = 0.0
        current = self.currents_a(battery_v)
        current += n[6:]
        np.maximum(current, 0.0, out=current)
        return w, current


class Battery:
    """A 4S pack: open-circuit voltage falling linearly with the charge used, and a resistance."""

    def __init__(self, used_ah: float = 0.0) -> None:
        self.used_ah = used_ah
        self.voltage_v = hw.BATTERY_FULL_V
        self.update(0.0, 0.0)  # the open-circuit voltage of that charge

    def update(self, current_a: float, dt_s: float) -> None:
        self.used_ah += current_a * dt_s / 3600.0
        soc_drop = min(self.used_ah / hw.BATTERY_CAPACITY_AH, 1.0) * hw.BATTERY_EMPTY_DROP_V
        self.voltage_v = hw.BATTERY_FULL_V - soc_drop - hw.BATTERY_RESISTANCE_OHM * current_a
