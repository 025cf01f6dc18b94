"""Eddy-current signals along known probe paths on the plant's pipe, from the plant's own physics.

A path is a list of waypoints in pipe coordinates (axial position, angle, and ``e``: the
signed distance of the end-effector point E from the surface along the normal; ``e < 0`` is
the probe pressed in, the holder's spring taking the difference), plus lift-off bumps and a
tilt that wanders up to ``tilt_max_deg``. For every EC sample time the true probe geometry
(tip sphere centre, probe axis) goes through the plant's ``PipeGeometry.probe_state`` and
``EddyCurrent`` (``firmware_sim.plant``): the test signals are exactly what the simulator's
instrument emits. The end-effector estimate is E (the tip with the spring at preload, as the
stack's estimate and the MoCap body define it) at 1 kHz, with optional Gauss-Markov position
noise. Ground truth per sample: gap, tilt, distance to the weld, and the noise-free ``w_l``,
``w_w`` of the model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from firmware_sim.config import load_scenario
from firmware_sim.plant.ec import EddyCurrent, ec_components
from firmware_sim.plant.pipe import PipeGeometry
from flightstack.inspection import (
    CalibrationRecording,
    InstrumentSettings,
    PipeSurvey,
    WeldPlane,
    calibrate,
)

ROOT = Path(__file__).resolve().parents[2]
NOMINAL = ROOT / "config" / "scenarios" / "nominal.yaml"
INSPECTION_YAML = ROOT / "config" / "stack.yaml"
TIP_RADIUS_M = 0.002  # config/robot/othex.yaml probe.tip_radius_m
EE_RATE_HZ = 1000.0
PRESS_M = 0.006  # E pressed this far into the surface while in contact
DATE = "2025-03-14T09:30:00+00:00"
SETTINGS = InstrumentSettings("sim UPec-like, s/n 0", "sim pen probe, s/n 0", 1.0e5, 20.0, 200.0)


def scenario(**ec_overrides):
    return load_scenario(NOMINAL, {"ec": ec_overrides} if ec_overrides else None)


@dataclass(frozen=True)
class Bump:
    """A lift-off: the gap rises to ``gap_m`` and back, over ``duration_s`` from ``t0_s``."""

    t0_s: float
    gap_m: float
    duration_s: float = 1.2


@dataclass
class Path_:
    """Waypoints ``(duration_s, axial_m, angle_deg, e_m)``: reached after ``duration_s``."""

    start: tuple[float, float, float]  # axial_m, angle_deg, e_m at t = 0
    legs: list[tuple[float, float, float, float]]
    bumps: list[Bump] = field(default_factory=list)
    tilt_max_deg: float = 8.0
    tilt_from_s: float = 0.0  # no tilt before (calibrations are done with the probe square)

    def knots(self):
        t, s, a, e = [0.0], [self.start[0]], [self.start[1]], [self.start[2]]
        for d, s1, a1, e1 in self.legs:
            t.append(t[-1] + d)
            s.append(s1)
            a.append(a1)
            e.append(e1)
        return np.array(t), np.array(s), np.radians(a), np.array(e)

    @property
    def duration_s(self) -> float:
        return float(sum(leg[0] for leg in self.legs))

    def at(self, t: np.ndarray):
        """Planned (axial, angle, e, tilt, tilt_direction) at times ``t``."""
        tk, sk, ak, ek = self.knots()
        s, a, e = np.interp(t, tk, sk), np.interp(t, tk, ak), np.interp(t, tk, ek)
        for b in self.bumps:
            x = np.clip((t - b.t0_s) / b.duration_s, 0.0, 1.0)
            e = e + (PRESS_M + b.gap_m) * 0.5 * (1.0 - np.cos(2.0 * np.pi * x))
        tilt = np.radians(self.tilt_max_deg) * np.sin(2.0 * np.pi * t / 9.0) ** 2
        tilt = np.where(t >= self.tilt_from_s, tilt, 0.0)
        psi = 2.0 * np.pi * t / 13.0
        return s, a, e, tilt, psi


def raster_path() -> Path_:
    """The paper's kind of scan: four axial passes over the weld, lift-offs, tilt.

    About 63 s: approach from 3 cm, four 22 cm passes at 2 cm/s at 65, 80, 95 and 110 deg
    (the side of the pipe facing the robot is 90 deg, 9 o'clock), 15 deg steps at the ends,
    departure. Lift-offs: 5 mm on base metal, 2 mm right over the weld (the weld response is
    still above its threshold there: only the contact test rejects it), 0.8 mm (still
    "contact" by the 15 threshold), 10 mm.
    """
    p = PRESS_M
    a, b = -0.07, 0.15
    legs = [
        (6.0, a, 65.0, -p),  # approach: 36 mm at 6 mm/s
        (11.0, b, 65.0, -p),
        (2.6, b, 80.0, -p),
        (11.0, a, 80.0, -p),
        (2.6, a, 95.0, -p),
        (11.0, b, 95.0, -p),
        (2.6, b, 110.0, -p),
        (11.0, a, 110.0, -p),
        (4.0, a, 110.0, 0.03),  # departure
    ]
    bumps = [
        Bump(8.0, 0.005),  # pass 1, base metal
        Bump(24.46, 0.002, 1.0),  # pass 2, centred on the weld crossing (t = 24.96 s)
        Bump(33.5, 0.0008),  # pass 3, grazing: stays under the contact threshold
        Bump(48.0, 0.010),  # pass 4, base metal
    ]
    return Path_((a, 65.0, 0.03), legs, bumps)


def calibration_path(
    over_weld: bool = True, closest_m: float = -PRESS_M, approach_s=11.5, depart_s=4.0
):
    """Approach from 4 cm onto base metal 14 cm from the weld, press, (slide over it), leave."""
    legs = [(approach_s, -0.10, 90.0, closest_m), (2.0, -0.10, 90.0, closest_m)]
    if over_weld:
        legs.append((10.0, 0.10, 90.0, closest_m))
    legs.append((depart_s, legs[-1][1], 90.0, 0.04))
    return Path_((-0.10, 90.0, 0.04), legs, tilt_max_deg=0.0)


@dataclass
class Recording:
    """EC samples along a path with their ground truth and the end-effector estimate."""

    t_s: np.ndarray
    w: np.ndarray
    gap_m: np.ndarray  # true gap of the tip sphere
    tilt_rad: np.ndarray
    weld_d_m: np.ndarray
    w_l_true: np.ndarray
    w_w_true: np.ndarray
    e_m: np.ndarray  # planned signed distance of E from the surface (the "gap estimate")
    p_W_contact: np.ndarray  # (N, 3) true surface point under the probe
    t_ee: np.ndarray
    p_W_E: np.ndarray  # (M, 3) end-effector estimate (noise included)
    q_W_E: np.ndarray  # (M, 4)
    p_W_E_ref: np.ndarray  # (M, 3) nominal (no tilt, no noise)
    q_W_E_ref: np.ndarray
    survey: PipeSurvey
    weld: WeldPlane
    ec_cfg: object

    def calibration_recording(self, name="cal", gap_noise_m=0.0005, seed=5):
        rng = np.random.default_rng(seed)
        gap = self.e_m + gap_noise_m * rng.standard_normal(self.e_m.size)
        return CalibrationRecording(self.t_s, self.w, gap, name)

    def window(self, t0: float, t1: float) -> Recording:
        k = (self.t_s >= t0) & (self.t_s < t1)
        j = (self.t_ee >= t0 - 0.01) & (self.t_ee < t1 + 0.01)
        out = Recording(**self.__dict__)
        for name in ("t_s", "w", "gap_m", "tilt_rad", "weld_d_m", "w_l_true", "w_w_true", "e_m"):
            setattr(out, name, getattr(self, name)[k])
        out.p_W_contact = self.p_W_contact[k]
        for name in ("t_ee", "p_W_E", "q_W_E", "p_W_E_ref", "q_W_E_ref"):
            setattr(out, name, getattr(self, name)[j])
        return out


def _quat_from_z(z: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Quaternions [w, x, y, z] of frames whose z axis is ``z`` (x towards ``ref``)."""
    x = ref - np.sum(ref * z, axis=1, keepdims=True) * z
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    y = np.cross(z, x)
    R = np.stack([x, y, z], axis=2)
    w = 0.5 * np.sqrt(np.maximum(1.0 + R[:, 0, 0] + R[:, 1, 1] + R[:, 2, 2], 1e-12))
    return np.stack(
        [
            w,
            (R[:, 2, 1] - R[:, 1, 2]) / (4 * w),
            (R[:, 0, 2] - R[:, 2, 0]) / (4 * w),
            (R[:, 1, 0] - R[:, 0, 1]) / (4 * w),
        ],
        axis=1,
    )


def _geometry(geom: PipeGeometry, path: Path_, t: np.ndarray, tilted: bool = True):
    """Tip sphere centre, probe axis, E and the surface point, in W, at times ``t``."""
    s, a, e, tilt, psi = path.at(t)
    if not tilted:
        tilt = np.zeros_like(tilt)
    r = geom.radius_m
    n = np.stack([np.zeros_like(a), np.sin(a), np.cos(a)], axis=1)
    axial = np.tile([1.0, 0.0, 0.0], (t.size, 1))
    circ = np.stack([np.zeros_like(a), np.cos(a), -np.sin(a)], axis=1)
    tangent = np.cos(psi)[:, None] * axial + np.sin(psi)[:, None] * circ
    z = -(np.cos(tilt)[:, None] * n + np.sin(tilt)[:, None] * tangent)
    surface = np.stack([s, r * np.sin(a), r * np.cos(a)], axis=1)
    gap = np.maximum(e, 0.0)
    centre = surface + (TIP_RADIUS_M + gap)[:, None] * n
    tip = centre + TIP_RADIUS_M * z
    E = tip + np.maximum(-e, 0.0)[:, None] * z  # spring at preload: E goes on into the pipe
    R, c = geom.R_W_P, geom.c_W
    to_W = lambda v: v @ R.T  # noqa: E731
    return to_W(centre) + c, to_W(z), to_W(E) + c, to_W(surface) + c, e


def _gauss_markov(rng, n: int, std: float, tau_s: float, dt_s: float) -> np.ndarray:
    if std == 0.0:
        return np.zeros((n, 3))
    phi = math.exp(-dt_s / tau_s)
    drive = std * math.sqrt(1.0 - phi * phi) * rng.standard_normal((n, 3))
    out = np.empty((n, 3))
    out[0] = std * rng.standard_normal(3)
    for k in range(1, n):
        out[k] = phi * out[k - 1] + drive[k]
    return out


def simulate(
    path: Path_,
    seed: int = 1,
    ee_noise_m: float = 0.0,
    ee_noise_tau_s: float = 0.2,
    ec_phase_s: float = 0.0023,
    sc=None,
    transform=None,
) -> Recording:
    """Run the plant's EC physics along ``path``. ``transform(w) -> w`` changes the
    instrument (gain, phase, offset) after the physics."""
    sc = sc if sc is not None else scenario()
    geom = PipeGeometry(sc.pipe, sc.weld)
    cfg = sc.ec
    rng = np.random.default_rng(seed)
    ec = EddyCurrent(cfg, 1e-3, np.random.default_rng(seed + 1000), sc.weld.width_m)
    t = np.arange(ec_phase_s, path.duration_s, 1.0 / cfg.rate_hz)
    centre, z, _, surface, e = _geometry(geom, path, t)
    gap, tilt, weld_d = np.empty(t.size), np.empty(t.size), np.empty(t.size)
    for k in range(t.size):
        g, ti, d = geom.probe_state(tuple(centre[k]), tuple(z[k]), TIP_RADIUS_M)
        gap[k], tilt[k], weld_d[k] = g, ti, d
        ec.capture(float(t[k]), g, ti, d)
    w = np.array([smp.w for smp in ec.pop(math.inf)])
    if transform is not None:
        w = transform(w)
    truth = np.array(
        [
            ec_components(cfg, g, ti, d, sc.weld.width_m)
            for g, ti, d in zip(gap, tilt, weld_d, strict=True)
        ]
    )
    t_ee = np.arange(0.0, path.duration_s, 1.0 / EE_RATE_HZ)
    _, z_ee, E, _, _ = _geometry(geom, path, t_ee)
    _, z_ref, E_ref, _, _ = _geometry(geom, path, t_ee, tilted=False)
    up = np.tile(geom.R_W_P[:, 0], (t_ee.size, 1))
    noise = _gauss_markov(rng, t_ee.size, ee_noise_m, ee_noise_tau_s, 1.0 / EE_RATE_HZ)
    return Recording(
        t_s=t,
        w=w,
        gap_m=gap,
        tilt_rad=tilt,
        weld_d_m=weld_d,
        w_l_true=truth[:, 0],
        w_w_true=truth[:, 1],
        e_m=e,
        p_W_contact=surface,
        t_ee=t_ee,
        p_W_E=E + noise,
        q_W_E=_quat_from_z(z_ee, up),
        p_W_E_ref=E_ref,
        q_W_E_ref=_quat_from_z(z_ref, up),
        survey=PipeSurvey.from_angles(
            sc.pipe.center_W_m,
            sc.pipe.axis_yaw_rad,
            sc.pipe.axis_pitch_rad,
            sc.pipe.diameter_m,
            sc.pipe.length_m,
        ),
        weld=WeldPlane(geom.weld_c_W, geom.weld_n_W),
        ec_cfg=cfg,
    )


def session_path(scan: Path_ | None = None, transit_s: float = 5.0) -> tuple[Path_, float]:
    """Calibration (over the weld), a transit in the air, then a scan: one instrument, one
    drift. Returns the path and the time the scan starts."""
    cal = calibration_path()
    scan = scan if scan is not None else raster_path()
    t_scan = cal.duration_s + transit_s
    legs = list(cal.legs)
    legs.append((transit_s, scan.start[0], scan.start[1], scan.start[2]))
    legs += scan.legs
    bumps = [Bump(b.t0_s + t_scan, b.gap_m, b.duration_s) for b in scan.bumps]
    return Path_(cal.start, legs, bumps, scan.tilt_max_deg, t_scan), t_scan


# ---- the ec task on a bus, and recordings for `flightstack analyze` --------------------------


def run_ec_task(rec: Recording, cal, thr, task_hz: float = 100.0, status=None):
    """Publish every sample on ``ec/raw`` (stamped with its sample time, available 10 ms
    later), run the ``ec`` task at ``task_hz``; returns (raw messages, features messages)."""
    from flightstack.core.bus import InMemoryBus
    from flightstack.core.executive import TaskBus, TaskTiming
    from flightstack.core.msgs import EcRaw
    from flightstack.tasks.ec_features import EcFeaturesTask

    bus = InMemoryBus()
    task = EcFeaturesTask(TaskTiming(task_hz, 500.0, 10), cal, thr, 64)
    pub = bus.publisher("ec/raw", EcRaw)
    out = bus.queue("ec/features", depth=10**6)
    task.setup(TaskBus(bus, task))
    raw = []
    latency = 0.01
    t_avail = rec.t_s + latency
    k = 0
    t_end = float(rec.t_s[-1]) + latency + 2.0 / task_hz
    for t_tick in np.arange(0.0, t_end, 1.0 / task_hz):
        while k < rec.t_s.size and t_avail[k] <= t_tick:
            m = EcRaw(
                float(t_avail[k]),
                float(rec.t_s[k]),
                seq=k,
                w_re=float(rec.w[k].real),
                w_im=float(rec.w[k].imag),
                status=0 if status is None else int(status[k]),
            )
            pub.publish(m)
            raw.append(m)
            k += 1
        task.step(float(t_tick))
    return raw, out.drain(), task


def recording_topics(rec: Recording, raw, feats) -> dict:
    from othex_ground.analyze import columns

    n = rec.t_ee.size
    ee = {
        "t_pub_s": rec.t_ee,
        "t_sample_s": rec.t_ee,
        "p_W_E": rec.p_W_E,
        "q_W_E": rec.q_W_E,
        "v_W_E": np.zeros((n, 3)),
        "deflection": np.zeros((n, 3)),
        "mocap_age_s": np.zeros(n),
    }
    ref = {
        "t_pub_s": rec.t_ee,
        "t_sample_s": rec.t_ee,
        "p_W_E": rec.p_W_E_ref,
        "q_W_E": rec.q_W_E_ref,
    }
    truth = {
        "t_sample_s": rec.t_s,
        "gap_m": rec.gap_m,
        "tilt_rad": rec.tilt_rad,
        "weld_distance_m": rec.weld_d_m,
    }
    return {
        "ec/raw": columns(raw),
        "ec/features": columns(feats),
        "ee": ee,
        "ref": ref,
        "truth": truth,
    }


def recording_meta(rec: Recording, cal) -> dict:
    import yaml

    from flightstack.config.inspection import calibration_to_mapping
    from flightstack.config.mission import load_mission, survey_record
    from flightstack.inspection import Thresholds

    section = yaml.safe_load(INSPECTION_YAML.read_text())["inspection"]
    mission = ROOT / "config" / "missions" / "pipe_weld.yaml"  # the nominal scenario's pipe
    return {
        "inspection": section,
        "survey": survey_record(load_mission(mission), "config/missions/pipe_weld.yaml"),
        "calibration": calibration_to_mapping(cal, Thresholds()),
        "truth": {
            "weld_plane": {
                "point_W_m": rec.weld.point_W_m.tolist(),
                "normal_W": rec.weld.normal_W.tolist(),
            }
        },
    }


def write_sim_calibration(path: Path, seed: int = 3) -> None:
    """(Re)make the shipped ``config/ec_calibration_sim.yaml``: the simulated instrument
    calibrated on the nominal scenario's pipe as an operator would (approach, press, slide
    over the weld)::

        .venv/bin/python -c "import sys; sys.path.insert(0, 'tests/inspection'); \\
            import ec_scans; ec_scans.write_sim_calibration(ec_scans.ROOT / \\
            'config/ec_calibration_sim.yaml')"
    """
    import datetime as dt

    from flightstack.config.inspection import load_inspection, save_calibration
    from flightstack.inspection import InstrumentSettings, calibrate, limits_from, thresholds_from

    cfg = load_inspection(INSPECTION_YAML)
    thr = thresholds_from(cfg.thresholds)
    rec = simulate(calibration_path(), seed=seed).calibration_recording("sim nominal, seed 3")
    settings = InstrumentSettings(
        "firmware_sim EC instrument (config/scenarios/nominal.yaml ec)",
        "simulated pen probe, tip radius 2 mm",
        1.0e5,
        0.0,
        float(scenario().ec.rate_hz),
    )
    now = dt.datetime.now(dt.UTC).replace(microsecond=0).isoformat()
    cal = calibrate(rec, settings, thr, limits_from(cfg.calibration), now)
    save_calibration(path, cal, thr)


class Session:
    """Calibration, then a raster scan, on one simulated instrument (one drift)."""

    def __init__(self, rec: Recording, t_scan: float, lim, thr):
        self.rec = rec
        self.t_scan = t_scan
        self.cal_part = rec.window(0.0, t_scan)
        self.scan = rec.window(t_scan, np.inf)
        self.cal = calibrate(self.cal_part.calibration_recording(), SETTINGS, thr, lim, DATE)


def make_session(lim, thr, seed=3, transit_s=5.0, **kw) -> Session:
    path, t_scan = session_path(transit_s=transit_s)
    return Session(simulate(path, seed=seed, **kw), t_scan, lim, thr)
