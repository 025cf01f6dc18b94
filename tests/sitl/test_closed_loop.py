"""Closed-loop flight in lockstep SITL: the whole daemon (links, UKF, flight sequence, reference
player, controller, arm control) against the simulated robot through the real links, judged
on the plant's ground truth (``--truth-out``) and on the stack's own topics.

Every run flies the flight sequence from the ground (``flight.auto_takeoff``): motor start and
ramp through the tk3 link, take-off to the 1 m hover; the scenario's trajectory is then handed
to the flight task (``FlightTask.fly``), as a mission would. The scenarios live in functions
(``fly_*``) that return what was measured, so ``tools/plot_controller_comparison.py`` runs the
same comparison as the test. Figures are printed (``pytest -s``); docs/flight.md has them.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from pathlib import Path

import numpy as np
import pytest
import yaml

from flightstack.control.flight_sequence import Phase
from flightstack.core.msgs import Reference, TrajectoryHandoff, Wrench
from flightstack.model.feasibility import static_margin
from flightstack.model.so3 import exp_so3, quat_to_rot, rot_error, rot_from_rpy, rot_to_quat
from flightstack.reference import generators as gen
from flightstack.reference.handoff import HandoffWriter, stamped
from flightstack.reference.trajectory import Trajectory

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
DT_S = 1e-3
PLANT_MINUS_STACK_S = 1e-3  # the stack's tick k answers plant step k + 1 (README, lockstep)
ARM_FORWARD = np.array([1.5708, 0.0])  # arm stretched forward: the probe along x_R
HOVER_S = 3600.0  # "hover until the test says otherwise"


# ---- configurations -----------------------------------------------------------------------


def arm_forward_scenario(workdir: Path) -> Path:
    """The nominal scenario with the arm parked stretched forward (q = [pi/2, 0], the probe
    along x_R, ~8 cm above the ground): the push and the comparison take off with the arm
    as they use it, so the flight's tip offset is measured in that configuration."""
    data = yaml.safe_load((ROOT / "config/scenarios/nominal.yaml").read_text())
    data["initial"]["q_arm_rad"] = [float(q) for q in ARM_FORWARD]
    path = workdir / "arm_forward.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


# ---- driving the daemon -------------------------------------------------------------------


def auto_flight(hover_time_s: float):
    """Stack config edit: the automatic flight sequence, hovering ``hover_time_s``."""

    def configure(cfg):
        flight = replace(cfg.flight, auto_takeoff=True, hover_time_s=hover_time_s)
        return replace(cfg, flight=flight)

    return configure


def stiff_attitude(cfg):
    """Attitude gains of a ~20 rad/s roll/pitch loop (the shipped ones give ~6 rad/s).

    K_R^P = J w^2 with w = 20 rad/s and J = 0.17 kg m^2 (pitch, arm forward), K_R^D for zeta
    0.8, K_R^I = K_R^P x 1/s as shipped; yaw as shipped. Both controllers of the comparison
    fly these same gains: only the derivative of the position law differs.
    """
    att = replace(
        cfg.control.attitude,
        kp_nm_per_rad=(68.0, 68.0, cfg.control.attitude.kp_nm_per_rad[2]),
        kd_nm_s_per_rad=(5.4, 5.4, cfg.control.attitude.kd_nm_s_per_rad[2]),
        ki_nm_per_rad_s=(68.0, 68.0, cfg.control.attitude.ki_nm_per_rad_s[2]),
    )
    return replace(cfg, control=replace(cfg.control, attitude=att))


TEST_ISSUER = 3 << 24  # traj_id high byte of the hand-offs the tests send


class Flight:
    """A :class:`~conftest.Sitl` ticked by the test, recording ``ref``, ``wrench``, events."""

    def __init__(self, sitl):
        self.sitl = sitl
        self.tasks = {t.name: t for t in sitl.ex.tasks}
        self.flight = self.tasks["flight"]
        self.player = self.tasks["reference_player"]
        self.controller = self.tasks["controller"]
        self.model = self.player.model
        bus = sitl.bus
        self._q = {t: bus.queue(t, depth=400_000) for t in ("ref", "wrench", "events")}
        self._handoffs = HandoffWriter(TEST_ISSUER)  # the test hands trajectories as a mission
        self._pub_fly = bus.publisher("traj/fly", TrajectoryHandoff)
        self.refs: list[Reference] = []
        self.wrenches: list[Wrench] = []
        self.events: list[tuple[float, str, str]] = []
        self.k = 0

    @property
    def t_s(self) -> float:
        """The stack's time of the next tick."""
        return self.k * DT_S

    def tick(self) -> None:
        self.sitl.ex.tick()
        self.k += 1
        self.refs += self._q["ref"].drain()
        self.wrenches += self._q["wrench"].drain()
        self.events += [(e.t_pub_s, e.source, e.text) for e in self._q["events"].drain()]

    def run(self, seconds: float, every=None) -> None:
        for _ in range(round(seconds / DT_S)):
            if every is not None:
                every(self)
            self.tick()

    def until(self, what: str, done, timeout_s: float) -> float:
        """Tick until ``done()``; returns the time. Fails the test after ``timeout_s``."""
        t_end = self.t_s + timeout_s
        while not done():
            assert self.t_s < t_end, f"{what}: not reached in {timeout_s} s; events {self.events}"
            self.tick()
        return self.t_s

    def to_hover(self) -> float:
        """Fly the sequence up to the hover; the time the hover began."""
        return self.until("hover", lambda: self.flight.phase is Phase.HOVER, 30.0)

    def fly(self, traj: Trajectory, timeout_s: float) -> tuple[float, float]:
        """Hand ``traj`` to the flight task (``traj/fly``) and play it to its end: (start,
        end) times."""
        msg = self._handoffs.write(traj, self._handoffs.next_id())
        self._pub_fly.publish(stamped(msg, self.t_s))
        t0 = self.until("maneuver", lambda: self.flight.phase is Phase.MANEUVER, 1.0)
        t1 = self.until("end of the maneuver", lambda: self.flight.phase is Phase.HOVER, timeout_s)
        return t0, t1

    def close(self) -> Run:
        """Stop both processes; the run's ground truth and records."""
        self.sitl.close()
        return Run(load_truth(self.sitl.truth_path), refs_arrays(self.refs), self.wrenches,
                   self.events)  # fmt: skip


# ---- what a run recorded ------------------------------------------------------------------


def load_truth(path: Path) -> dict[str, np.ndarray]:
    """The truth CSV as arrays by field (``p_W_R`` (N, 3), ``gap_m`` (N,), ...), with ``t``
    on the stack's clock."""
    header = path.read_text().split("\n", 1)[0].split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    cols: dict[str, list[int]] = {}
    for j, h in enumerate(header):
        name = h.split("[")[0]
        base, _, comp = name.rpartition("_")
        key = base if comp in ("x", "y", "z", "w") or comp.isdigit() else name
        cols.setdefault(key, []).append(j)
    out = {k: data[:, js] if len(js) > 1 else data[:, js[0]] for k, js in cols.items()}
    out["t"] = out["t_s"] - PLANT_MINUS_STACK_S
    return out


def refs_arrays(refs: list[Reference]) -> dict[str, np.ndarray]:
    out = {"t": np.array([r.t_sample_s for r in refs])}
    for name in ("p_W_R", "q_W_R", "p_W_E", "q_arm", "in_contact"):
        out[name] = np.array([getattr(r, name) for r in refs])
    return out


@dataclass
class Run:
    truth: dict[str, np.ndarray]
    ref: dict[str, np.ndarray]
    wrenches: list[Wrench]
    events: list[tuple[float, str, str]]
    marks: dict[str, float] = field(default_factory=dict)

    def window(self, t0: float, t1: float) -> np.ndarray:
        t = self.truth["t"]
        return (t >= t0) & (t <= t1) & (t >= self.ref["t"][0]) & (t <= self.ref["t"][-1])

    def ref_at(self, name: str, t: np.ndarray) -> np.ndarray:
        r = self.ref
        x = r[name]
        return np.stack([np.interp(t, r["t"], x[:, j]) for j in range(x.shape[1])], axis=1)

    def errors(self, m: np.ndarray) -> dict[str, np.ndarray]:
        """Truth against the reference at the truth samples ``m``: vehicle position (m),
        end-effector position (m), attitude (deg)."""
        tr, t = self.truth, self.truth["t"][m]
        q_ref = self.ref_at("q_W_R", t)
        q_ref /= np.linalg.norm(q_ref, axis=1, keepdims=True)
        e_att = rot_error(quat_to_rot(q_ref), quat_to_rot(tr["q_W_R"][m]))
        return {
            "t": t,
            "vehicle": np.linalg.norm(tr["p_W_R"][m] - self.ref_at("p_W_R", t), axis=1),
            "ee": np.linalg.norm(tr["p_W_E"][m] - self.ref_at("p_W_E", t), axis=1),
            "attitude_deg": np.degrees(np.arcsin(np.minimum(np.linalg.norm(e_att, axis=1), 1))),
        }

    def saturated_s(self, t0: float, t1: float) -> float:
        """Time the allocation spent with a propeller at a limit in [t0, t1]."""
        n = sum(1 for w in self.wrenches if t0 <= w.t_pub_s <= t1 and w.saturated)
        return n / 500.0


def rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def hold_point(p: np.ndarray) -> gen.Waypoint:
    return gen.Waypoint(p.p_W_R.copy(), p.q_W_R.copy(), p.q_arm.copy())


# ---- scenarios ----------------------------------------------------------------------------


def fly_hover_and_land(make, hover_s: float = 7.0) -> Run:
    """The automatic sequence: take-off to 1 m, hover ``hover_s``, land, stop."""
    f = Flight(make(truth=True, configure=auto_flight(hover_s)))
    t_climb = f.until("take-off", lambda: f.flight.phase is Phase.TAKEOFF, 30.0)
    t_hover = f.to_hover()
    t_idle = f.until("motors stopped", lambda: f.flight.phase is Phase.IDLE, hover_s + 20.0)
    f.run(0.5)
    run = f.close()
    run.marks.update(
        climb=t_climb, hover=t_hover, idle=t_idle, ground_z=f.flight.seq.ground.p_W_R[2]
    )
    return run


def tilt_limit(model, R_of, qs) -> float:
    """Largest angle of the family ``R_of(angle)`` held still at every arm config of ``qs``."""
    lo, hi = 0.0, 0.8
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        ok = all(static_margin(model, R_of(mid), q) > 0.0 for q in qs)
        lo, hi = (mid, hi) if ok else (lo, mid)
    return lo


QUASI_STATIC = 0.3  # fraction of the generators' limits for the slow 6-DoF trajectory


def scaled_limits(lim: gen.MotionLimits, k: float) -> gen.MotionLimits:
    """Every speed, acceleration and jerk limit times ``k``."""
    return gen.MotionLimits(*[getattr(lim, f.name) * k for f in fields(lim)])


def six_dof_trajectory(f: Flight, lim: gen.MotionLimits, sign: float, frac: float = 0.9):
    """From the pose held: translate by ``sign`` [0.5, -0.3, 0.2] m and yaw by ``sign`` 20 deg;
    tilt (pitch and some roll) to ``frac`` of the static tilt limit while the arm unfolds from
    its parked [1.57, 1.0] to [1.2, 0.6]; hold; tilt and fold back; hold. The reference tip is
    the flight's elastic arm's. Returns (trajectory, tilt in rad)."""
    m = f.model
    A = hold_point(f.player.last)
    q1 = np.array([1.2, 0.6])
    yaw_A = np.arctan2(quat_to_rot(A.q_W_R)[1, 0], quat_to_rot(A.q_W_R)[0, 0])
    yaw = rot_from_rpy(np.array([0.0, 0.0, yaw_A + sign * np.radians(20.0)]))
    axis = np.array([0.4, 1.0, 0.0]) / np.linalg.norm([0.4, 1.0, 0.0])  # pitch + some roll
    R_of = lambda th: yaw @ exp_so3(th * axis)  # noqa: E731
    th = frac * tilt_limit(m, R_of, [A.q_arm + s * (q1 - A.q_arm) for s in np.linspace(0, 1, 11)])
    B = gen.Waypoint.of(A.p_W_R + sign * np.array([0.5, -0.3, 0.2]), rot_to_quat(yaw), A.q_arm)
    C = gen.Waypoint.of(B.p_W_R, rot_to_quat(R_of(th)), q1)
    traj = gen.concatenate(
        [
            gen.goto(m, A, B, lim, 100),
            gen.goto(m, B, C, lim, 100),
            gen.hover(m, C, 0.5, 100),
            gen.goto(m, C, B, lim, 100),
            gen.hover(m, B, 0.5, 100),
        ]
    )
    return f.flight.tip.apply(traj), th


def fly_six_dof(make) -> Run:
    """Two 6-DoF trajectories in one flight: at QUASI_STATIC of the generators' limits (marks
    ``slow``), then, from where it ended, back at the limits themselves (``fast``)."""
    f = Flight(make(truth=True, configure=auto_flight(HOVER_S)))
    f.to_hover()
    f.run(3.0)  # settle after the climb
    marks = {}
    for name, k, sign in (("slow", QUASI_STATIC, 1.0), ("fast", 1.0, -1.0)):
        traj, tilt = six_dof_trajectory(f, scaled_limits(f.player.limits, k), sign)
        marks[name] = (*f.fly(traj, traj.duration_s + 2.0), tilt)
        f.run(2.0)  # settle between the two
    run = f.close()
    run.marks.update(marks)
    return run


# The pipe of the nominal scenario (config/scenarios/nominal.yaml; the mission file
# config/missions/pipe_weld.yaml surveys the same): axis along y_W at x = 1.8 m, z = 1.2 m,
# diameter 0.4 m; the robot faces it. Contact point: the side of the pipe facing the robot, on
# its horizontal diameter; the surface normal into the pipe +x_W.
PIPE_CONTACT_W = np.array([1.6, 0.0, 1.2])
NORMAL_IN_W = np.array([1.0, 0.0, 0.0])
PUSH_DEPTH_M = 0.01
STANDOFF_M = 0.05
TOUCH_STANDOFF_M = 0.003
PUSH_HOLD_S = 6.0


def push_trajectory(f: Flight) -> Trajectory:
    """Approach to 5 cm off the surface; at 2 cm/s to 3 mm off it, stop; into contact at 1 cm/s
    with the tip 1 cm inside the surface; hold (in contact from the 3 mm stop on). The tip is
    the flight's elastic arm's (``FlightTask.tip``): the reference tip is exactly there."""
    m, lim, tip = f.model, f.player.limits, f.flight.tip
    A = hold_point(f.player.last)
    level = np.array([1.0, 0.0, 0.0, 0.0])

    def at(depth_m: float) -> gen.Waypoint:
        p_E = PIPE_CONTACT_W + depth_m * NORMAL_IN_W
        return gen.Waypoint(tip.vehicle_for_tip(p_E, np.eye(3), ARM_FORWARD), level, ARM_FORWARD)

    P, S, Q = at(-STANDOFF_M), at(-TOUCH_STANDOFF_M), at(PUSH_DEPTH_M)
    q_W_I = rot_to_quat(exp_so3(np.array([0.0, np.pi / 2, 0.0])))  # z_I = +x_W, into the pipe
    contact = gen.concatenate(
        [
            gen.hover(m, S, 0.5, 100),
            gen.goto(m, S, Q, replace(lim, v_max_m_s=np.full(3, 0.01)), 100),
            gen.hover(m, Q, PUSH_HOLD_S, 100),
        ]
    )
    n = contact.n
    contact = replace(contact, in_contact=np.ones(n, bool), q_W_I=np.tile(q_W_I, (n, 1)))
    slow = replace(lim, v_max_m_s=np.full(3, 0.02))
    traj = gen.concatenate(
        [gen.goto(m, A, P, lim, 100), gen.hover(m, P, 0.5, 100), gen.goto(m, P, S, slow, 100),
         contact]
    )  # fmt: skip
    return tip.apply(traj)


def fly_push(make, workdir: Path) -> Run:
    scenario = str(arm_forward_scenario(workdir))
    f = Flight(make(scenario=scenario, truth=True, configure=auto_flight(HOVER_S)))
    f.to_hover()
    f.run(0.5)
    traj = push_trajectory(f)
    t0, t1 = f.fly(traj, traj.duration_s + 2.0)
    run = f.close()
    run.marks.update(
        start=t0,
        end=t1,
        contact_ref=t0 + float(traj.t_s[np.argmax(traj.in_contact)]),
        kp_normal_n_per_m=float(f.controller.params.position.kp_n_per_m[0]),  # z_I = x_W
        position=f.controller.params.position,
        model=f.model,
    )
    return run


COMPARE_S = 10.0
SAVE_ERROR_M = 0.05  # the comparison's safety pilot: tip error above this ...
SAVE_ATTITUDE_DEG = 15.0  # ... or attitude error above this: back to the displaced PD


def fly_comparison(make, workdir: Path, derivative: str) -> Run:
    """Hover with the arm stretched forward (stiff attitude gains), settle 3 s with the
    displaced PD, then hold the tip at its point for 10 s with ``derivative`` ("vehicle": the
    displaced PD kept; "end_effector": the EE-PD variant from then on). A safety pilot
    switches back to the displaced PD if the tip error exceeds SAVE_ERROR_M or the attitude
    SAVE_ATTITUDE_DEG (the time is ``marks["saved"]``). The two runs are identical up to the
    switch (one seed, lockstep)."""

    def configure(cfg):
        return stiff_attitude(auto_flight(HOVER_S)(cfg))

    scenario = str(arm_forward_scenario(workdir))
    f = Flight(make(scenario=scenario, truth=True, configure=configure))
    f.to_hover()
    f.run(3.0)  # settle
    t_switch = f.t_s
    f.controller.select_derivative(derivative)
    saved = None
    sub_state = f.sitl.bus.latest("state")
    sub_ee = f.sitl.bus.latest("ee")

    def pilot(fl: Flight) -> None:
        nonlocal saved
        if saved is not None or derivative == "vehicle":
            return
        st, ee, ref = sub_state.get(), sub_ee.get(), fl.player.last
        e_tip = float(np.linalg.norm(ee.p_W_E - ref.p_W_E))
        e_att = np.degrees(np.linalg.norm(rot_error(quat_to_rot(ref.q_W_R), quat_to_rot(st.q_W_R))))
        if e_tip > SAVE_ERROR_M or e_att > SAVE_ATTITUDE_DEG:
            fl.controller.select_derivative("vehicle")
            saved = fl.t_s

    f.run(COMPARE_S, every=pilot)
    run = f.close()
    run.marks.update(switch=t_switch, end=t_switch + COMPARE_S)
    if saved is not None:
        run.marks["saved"] = saved
    return run


def comparison_figures(run: Run) -> dict[str, float]:
    """Tip error RMS over the 1 s before the switch (the common start), its largest 0.2 s RMS
    within the 10 s after it (until the save, if any), the growth ratio."""
    t_sw = run.marks["switch"]
    before = run.errors(run.window(t_sw - 1.0, t_sw))["ee"]
    t_end = run.marks.get("saved", run.marks["end"])
    e = run.errors(run.window(t_sw, t_end))["ee"]
    n = 20  # 0.2 s of truth at 100 Hz
    peak = max(rms(e[i : i + n]) for i in range(max(1, len(e) - n + 1)))
    return {"before_m": rms(before), "peak_m": peak, "growth": peak / rms(before)}


# ---- tests --------------------------------------------------------------------------------


def test_take_off_to_a_1_m_hover_then_land_and_stop(sitl_factory):
    run = fly_hover_and_land(sitl_factory)
    t_h = run.marks["hover"]
    settled = run.errors(run.window(t_h + 3.0, t_h + 7.0))  # 3 s to settle, 4 s measured
    # the climb, once its first 1.5 s have un-pressed the legs (the ground hold is 5 cm down)
    climb = run.errors(run.window(run.marks["climb"] + 1.5, t_h))
    tr = run.truth
    end = tr["t"] >= run.marks["idle"] + 0.2
    height = tr["p_W_R"][run.window(t_h + 3.0, t_h + 7.0), 2] - run.marks["ground_z"]
    phases = [text for _, src, text in run.events if src == "flight"]
    print(
        f"\nhover (t = {t_h:.2f} s): vehicle RMS {1e3 * rms(settled['vehicle']):.2f} mm max "
        f"{1e3 * settled['vehicle'].max():.2f} mm, tip RMS {1e3 * rms(settled['ee']):.2f} mm, "
        f"attitude RMS {rms(settled['attitude_deg']):.3f} deg max "
        f"{settled['attitude_deg'].max():.3f} deg, height {np.mean(height):.4f} m above the "
        f"ground pose; climb: vehicle max {1e3 * climb['vehicle'].max():.1f} mm, attitude max "
        f"{climb['attitude_deg'].max():.2f} deg; landed and stopped at {run.marks['idle']:.2f} s"
    )
    assert phases == [
        "idle -> motor_start",
        "motor_start -> takeoff",
        "takeoff -> hover",
        "hover -> landing",
        "landing -> motor_stop",
        "motor_stop -> idle",
    ]
    assert rms(settled["vehicle"]) <= 0.01 and rms(settled["attitude_deg"]) <= 1.0
    assert rms(settled["ee"]) <= 0.01
    assert abs(np.mean(height) - 1.0) <= 0.01
    # on the ground again, legs down, propellers no longer driven (spinning down below the
    # ESCs' idle speed)
    assert np.all(tr["feet_on_ground"][end] >= 3)
    assert np.all(np.abs(tr["w_hz"][end]) < 15.0)


@pytest.fixture(scope="module")
def six_dof_run(module_sitl_factory):
    return fly_six_dof(module_sitl_factory)


def six_dof_figures(run: Run, name: str) -> dict:
    t0, t1, tilt = run.marks[name]
    e = run.errors(run.window(t0, t1))
    x = {
        "tilt_deg": float(np.degrees(tilt)),
        "duration_s": t1 - t0,
        "tip_rms_m": rms(e["ee"]),
        "tip_max_m": float(e["ee"].max()),
        "vehicle_rms_m": rms(e["vehicle"]),
        "attitude_rms_deg": rms(e["attitude_deg"]),
        "attitude_max_deg": float(e["attitude_deg"].max()),
        "saturated_s": run.saturated_s(t0, t1),
    }
    print(
        f"\n6-DoF {name}: tilt {x['tilt_deg']:.1f} deg (0.9 of the static limit), "
        f"{x['duration_s']:.1f} s: tip RMS {1e3 * x['tip_rms_m']:.2f} mm max "
        f"{1e3 * x['tip_max_m']:.2f} mm; vehicle RMS {1e3 * x['vehicle_rms_m']:.2f} mm; attitude "
        f"RMS {x['attitude_rms_deg']:.3f} deg max {x['attitude_max_deg']:.3f} deg; "
        f"saturated {x['saturated_s']:.2f} s"
    )
    return x


def test_six_dof_trajectory_near_the_tilt_limit_while_the_arm_moves(six_dof_run):
    """At 0.3 of the generators' limits: the paper's slow motion, whose controller leaves out
    the arm's dynamics (its reaction on the vehicle, the elastic transients)."""
    x = six_dof_figures(six_dof_run, "slow")
    assert x["tilt_deg"] > 9.0 and x["saturated_s"] == 0.0
    assert x["tip_rms_m"] <= 0.01


@pytest.mark.xfail(
    strict=True,
    reason="at the generators' own limits (arm 1 rad/s^2, 4 rad/s^3) the arm's reaction and "
    "elastic transients, not in the paper's laws, and the soft position loop (0.08 N per cm) "
    "leave ~1.7 cm RMS at the tip (docs/flight.md, 'Known problems')",
)
def test_six_dof_trajectory_at_the_generator_limits(six_dof_run):
    assert six_dof_figures(six_dof_run, "fast")["tip_rms_m"] <= 0.01


@pytest.fixture(scope="module")
def push_run(module_sitl_factory, tmp_path_factory):
    return fly_push(module_sitl_factory, tmp_path_factory.mktemp("push"))


def push_figures(run: Run) -> dict:
    tr = run.truth
    touch = run.window(run.marks["contact_ref"], run.marks["end"]) & (tr["gap_m"] <= 0.0)
    assert touch.any(), "the probe never touched the pipe"
    t_c = float(tr["t"][touch][0])
    kept = run.window(t_c, run.marks["end"])
    e = run.errors(kept)
    return {
        "t_touch": t_c,
        "kept": kept,
        "gap_max_m": float(tr["gap_m"][kept].max()),
        "compression_min_m": float(tr["spring_compression_m"][kept].min()),
        "compression_mean_m": float(tr["spring_compression_m"][kept].mean()),
        "force_mean_n": float(tr["contact_force_n"][kept].mean()),
        "attitude_peak_deg": float(e["attitude_deg"].max()),
        "attitude_after_5s_deg": float(e["attitude_deg"][e["t"] >= t_c + 5.0].max()),
        "tip_rms_m": rms(e["ee"]),
    }


def test_static_push_keeps_contact_and_the_attitude_error_falls_below_1_deg(push_run):
    x = push_figures(push_run)
    print(
        f"\npush: touch at {x['t_touch']:.2f} s, {push_run.marks['end'] - x['t_touch']:.1f} s "
        f"held: gap max {1e3 * x['gap_max_m']:.2f} mm, spring compression min "
        f"{1e3 * x['compression_min_m']:.2f} mm mean {1e3 * x['compression_mean_m']:.2f} mm, "
        f"contact force mean {x['force_mean_n']:.3f} N; attitude error peak "
        f"{x['attitude_peak_deg']:.3f} deg, after 5 s max {x['attitude_after_5s_deg']:.3f} deg; "
        f"tip RMS {1e3 * x['tip_rms_m']:.2f} mm"
    )
    assert x["gap_max_m"] <= 1e-3  # contact kept from the first touch on
    assert x["attitude_after_5s_deg"] < 1.0
    # the steady push: without the disturbance observer the displaced PID's K_P^P along the
    # normal on the 1 cm depth error (the dead zone stops the normal integral), below the
    # holder's preload; with it cancelling the normal reaction (share 1), the holder is
    # regulated at the planned depth: the spring's force there
    p, m = push_run.marks["position"], push_run.marks["model"]
    if p.observer_rad_s > 0.0 and p.observer_fraction == 1.0:
        expected = m.spring_preload_n + m.spring_stiffness_n_per_m * PUSH_DEPTH_M
    else:
        expected = push_run.marks["kp_normal_n_per_m"] * PUSH_DEPTH_M
    assert x["force_mean_n"] == pytest.approx(expected, rel=0.3)


def test_static_push_compresses_the_holder_spring(push_run):
    """Once the push has ramped in (1 s) and settled (1 s more), the disturbance observer
    holds the holder at the planned depth: the spring is compressed all the time, by about
    the depth. (The paper's law alone pushes K_P^P x 1 cm, below the holder's 0.5 N preload,
    and the dead zone stops the normal integral: the spring never compressed.)"""
    p = push_run.marks["position"]
    if not (p.observer_rad_s > 0.0 and p.observer_fraction == 1.0):
        pytest.skip("the configured law does not regulate the holder (observer off)")
    tr = push_run.truth
    t_c = push_figures(push_run)["t_touch"]
    settled = push_run.window(t_c + 2.0, push_run.marks["end"])
    compression = tr["spring_compression_m"][settled]
    print(
        f"\ncompression after 2 s: min {1e3 * compression.min():.2f} mm, "
        f"mean {1e3 * compression.mean():.2f} mm (depth {1e3 * PUSH_DEPTH_M:.0f} mm)"
    )
    assert compression.min() > 0.5 * PUSH_DEPTH_M
    assert compression.mean() == pytest.approx(PUSH_DEPTH_M, rel=0.3)


def test_end_effector_pd_diverges_where_the_displaced_pd_holds(sitl_factory, tmp_path):
    runs = {d: fly_comparison(sitl_factory, tmp_path, d) for d in ("vehicle", "end_effector")}
    fig = {d: comparison_figures(r) for d, r in runs.items()}
    ee = runs["end_effector"]
    saved = ee.marks.get("saved")
    for d, x in fig.items():
        note = f", saved at +{saved - ee.marks['switch']:.2f} s" if d != "vehicle" and saved else ""
        print(
            f"\n{d}: tip RMS before {1e3 * x['before_m']:.2f} mm, peak 0.2 s RMS "
            f"{1e3 * x['peak_m']:.2f} mm, growth x{x['growth']:.1f}{note}"
        )
    assert fig["vehicle"]["growth"] < 2.0 and fig["vehicle"]["peak_m"] < 0.01
    assert "saved" in ee.marks or fig["end_effector"]["growth"] >= 5.0
