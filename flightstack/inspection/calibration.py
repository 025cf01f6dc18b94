"""Calibration of the eddy-current signal: null, lift-off and weld directions, scale.

From a recording of the probe brought from the air into contact (gap-labelled samples):
the null and the air point, the scale (the air-to-contact span is ``air_span_cal``), the
lift-off direction near contact, the weld direction (from a reference weld, or the
instrument's angle), and the checks of noise and lift-off linearity. Every failure is a
:class:`CalibrationError` subclass saying what was found and what to do. Pure: arrays in, a
:class:`Calibration` out; no files, no clock. The method step by step: docs/inspection.md.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np

from .features import Thresholds, basis_matrix, features

_BINS = 6  # bins of the linearity check over the range that matters
_MIN_PER_BIN = 3


class CalibrationError(ValueError):
    """A calibration recording that cannot give a trustworthy calibration."""


class NoContactError(CalibrationError):
    """The recording never reaches contact (or its 'contact' is not a steady signal)."""


class NoAirError(CalibrationError):
    """The recording has no samples far enough from the surface."""


class TooNoisyError(CalibrationError):
    """The signal's noise is too large for the weld threshold."""


class TooFewSamplesError(CalibrationError):
    """Too few samples where the method needs them (typically: an approach too fast)."""


class NonlinearLiftoffError(CalibrationError):
    """Lift-off is too curved over the range that matters for a linear basis."""


class NoWeldReferenceError(CalibrationError):
    """No reference weld in the recording and no weld angle given."""


@dataclass(frozen=True)
class InstrumentSettings:
    """What the calibration is valid for: it must be redone when one of these changes."""

    instrument: str  # model and serial
    probe: str  # probe model and serial
    frequency_hz: float  # excitation frequency
    gain_db: float
    rate_hz: float  # sample rate


@dataclass(frozen=True, eq=False)
class CalibrationRecording:
    t_s: np.ndarray  # (N,) sample times
    w: np.ndarray  # (N,) complex samples, instrument units (V)
    gap_m: np.ndarray  # (N,) estimated probe-to-surface gap, < 0 pressed in; NaN unknown
    name: str = ""


@dataclass(frozen=True)
class CalibrationLimits:
    """Parameters of the procedure (from the ``inspection.calibration`` config section)."""

    contact_gap_max_m: float
    air_gap_min_m: float
    air_span_cal: float
    liftoff_range_factor: float
    max_noise_fraction: float
    max_nonlinearity_fraction: float
    min_samples: int
    min_range_samples: int
    weld_detect_sigma: float
    min_weld_samples: int
    min_weld_angle_rad: float


def limits_from(cfg) -> CalibrationLimits:
    """From a config section with the same field names (duck-typed)."""
    return CalibrationLimits(
        **{f: getattr(cfg, f) for f in CalibrationLimits.__dataclass_fields__}  # type: ignore[arg-type]
    )


@dataclass(frozen=True)
class CalibrationQuality:
    noise_cal: float  # white-noise std per component, calibrated units
    nonlinearity_cal: float  # largest binned |w_w| of lift-off over the checked range
    checked_range_cal: float  # lift-off range (0, this] checked for linearity
    span_v: float  # |w_air - w_0|, instrument units
    contact_spread_cal: float  # robust std of w_l over the contact samples
    n_contact: int
    n_air: int
    n_range: int  # approach samples in the checked range
    n_weld: int  # reference-weld samples (0: weld direction from the setting)
    weld_peak_cal: float  # 99th percentile of w_w on the reference weld (NaN if none)


@dataclass(frozen=True, eq=False)
class Calibration:
    """The basis of the complex plane, its scale, and what it was made from."""

    null_v: complex  # signal in contact on base metal
    liftoff_dir: complex  # unit: lift-off grows along it
    weld_dir: complex  # unit: the weld response grows along it
    scale_v_per_cal: float  # instrument units per calibrated unit
    weld_from: str  # "reference" (a weld in the recording) or "setting" (a given angle)
    instrument: InstrumentSettings
    date: str  # ISO 8601, given by the caller
    source: str  # name of the recording
    quality: CalibrationQuality
    matrix: np.ndarray = field(init=False)  # (2, 2) offsets to (w_l, w_w), see .features

    def __post_init__(self) -> None:
        for name in ("liftoff_dir", "weld_dir"):
            d = complex(getattr(self, name))
            if not abs(abs(d) - 1.0) < 1e-6:
                raise ValueError(f"{name} must be a unit complex number, got |{d}| = {abs(d)}")
        if not self.scale_v_per_cal > 0.0:
            raise ValueError("scale_v_per_cal must be positive")
        M = basis_matrix(self.liftoff_dir, self.weld_dir, self.scale_v_per_cal)
        M.flags.writeable = False
        object.__setattr__(self, "matrix", M)

    @property
    def liftoff_angle_rad(self) -> float:
        return math.atan2(self.liftoff_dir.imag, self.liftoff_dir.real)

    @property
    def weld_angle_rad(self) -> float:
        """Angle of the weld direction from the lift-off direction, in (-pi, pi]."""
        return math.atan2(
            (self.weld_dir / self.liftoff_dir).imag, (self.weld_dir / self.liftoff_dir).real
        )

    def validate_for(self, thr: Thresholds, limits: CalibrationLimits) -> None:
        """Raise if the thresholds in use ask more than this calibration was checked for."""
        q = self.quality
        if q.checked_range_cal < limits.liftoff_range_factor * thr.liftoff_max_cal - 1e-9:
            raise NonlinearLiftoffError(
                f"calibration checked lift-off linearity up to {q.checked_range_cal:g} cal, but "
                f"the contact threshold {thr.liftoff_max_cal:g} needs "
                f"{limits.liftoff_range_factor * thr.liftoff_max_cal:g}: recalibrate"
            )
        _check_noise(q.noise_cal, thr, limits)
        _check_linearity(q.nonlinearity_cal, q.checked_range_cal, thr, limits)


def _check_noise(noise_cal: float, thr: Thresholds, limits: CalibrationLimits) -> None:
    limit = limits.max_noise_fraction * thr.weld_min_cal
    if not noise_cal <= limit:
        raise TooNoisyError(
            f"signal noise {noise_cal:.2f} cal (std per component, calibrated units) exceeds "
            f"{limit:.3g} = {limits.max_noise_fraction:g} x the weld threshold "
            f"{thr.weld_min_cal:g}: check the probe cable and the instrument gain, keep the "
            "probe still and pressed during the contact part"
        )


def _check_linearity(dev: float, rng: float, thr: Thresholds, limits: CalibrationLimits) -> None:
    limit = limits.max_nonlinearity_fraction * thr.weld_min_cal
    if not dev <= limit:
        raise NonlinearLiftoffError(
            f"lift-off leaves the fitted line by up to {dev:.3g} cal across it over w_l in "
            f"(0, {rng:g}] (limit {limit:.3g}): a linear basis would read lift-off as weld; "
            "lower the excitation frequency or use a smaller lift-off range"
        )


def principal_direction(z: np.ndarray) -> complex:
    """Unit direction of largest second moment of complex offsets about 0 (not centred)."""
    x, y = z.real, z.imag
    S = np.array([[np.dot(x, x), np.dot(x, y)], [np.dot(x, y), np.dot(y, y)]])
    _, vec = np.linalg.eigh(S)
    return complex(vec[0, 1], vec[1, 1])


def _robust_std(a: np.ndarray) -> float:
    return float(1.4826 * np.median(np.abs(a - np.median(a))))


def _diff_noise(z: np.ndarray, idx: np.ndarray) -> float:
    """White-noise std per component from differences of consecutive samples (robust to
    slow changes such as a weld crossing or drift)."""
    consecutive = np.diff(idx) == 1
    d = np.diff(z)[consecutive]
    if d.size < 10:
        return float("nan")
    return math.sqrt(0.5 * (_robust_std(d.real) ** 2 + _robust_std(d.imag) ** 2) / 2.0)


def _inputs(rec: CalibrationRecording) -> tuple[np.ndarray, np.ndarray]:
    w = np.asarray(rec.w, dtype=complex)
    gap = np.asarray(rec.gap_m, dtype=float)
    if w.ndim != 1 or gap.shape != w.shape or np.shape(rec.t_s) != w.shape:
        raise CalibrationError(
            f"recording '{rec.name}': t_s, w and gap_m must be 1-D and of one length, got "
            f"{np.shape(rec.t_s)}, {w.shape}, {gap.shape}"
        )
    if not np.all(np.isfinite(w)):
        raise CalibrationError(
            f"recording '{rec.name}': {np.sum(~np.isfinite(w))} non-finite samples"
        )
    return w, gap


def _weld_direction(
    z: np.ndarray,
    contact: np.ndarray,
    d_l: complex,
    noise_v: float,
    lim: CalibrationLimits,
    weld_angle_rad: float | None,
    name: str,
) -> tuple[complex, str, np.ndarray]:
    """Weld direction, where it came from, and the reference-weld samples used (a mask)."""
    across = (z * np.conj(d_l)).imag  # offset from the lift-off line
    cand = contact & (np.abs(across) > lim.weld_detect_sigma * noise_v)
    n = int(cand.sum())
    if n >= lim.min_weld_samples:
        d_w = principal_direction(z[cand])
        if np.mean((z[cand] * np.conj(d_w)).real) < 0.0:
            d_w = -d_w
        angle = abs(math.remainder(math.atan2((d_w / d_l).imag, (d_w / d_l).real), math.pi))
        if angle < lim.min_weld_angle_rad:
            raise CalibrationError(
                f"recording '{name}': the weld response is {math.degrees(angle):.1f} deg from "
                f"lift-off (needs {math.degrees(lim.min_weld_angle_rad):.0f}): the two cannot "
                "be told apart at this frequency"
            )
        return d_w, "reference", cand
    none = np.zeros_like(cand)
    if weld_angle_rad is not None:
        return d_l * complex(math.cos(weld_angle_rad), math.sin(weld_angle_rad)), "setting", none
    raise NoWeldReferenceError(
        f"recording '{name}': no reference weld crossed in contact ({n} samples off the "
        f"lift-off line, need {lim.min_weld_samples}) and no weld angle given: slide over a "
        "reference weld while pressed, or pass the weld angle of a previous calibration"
    )


def _linearity(w_l: np.ndarray, w_w: np.ndarray, rng: float) -> tuple[float, int]:
    """Largest binned median |w_w| of lift-off samples over (0, rng], and bins populated."""
    edges = np.linspace(0.0, rng, _BINS + 1)
    worst, used = 0.0, 0
    for lo, hi in itertools.pairwise(edges):
        sel = (w_l > lo) & (w_l <= hi)
        if sel.sum() >= _MIN_PER_BIN:
            worst = max(worst, abs(float(np.median(w_w[sel]))))
            used += 1
    return worst, used


def _labels(gap: np.ndarray, lim: CalibrationLimits, name: str):
    """Contact and air masks from the gap estimate; errors if either is missing."""
    contact = gap <= lim.contact_gap_max_m
    air = gap >= lim.air_gap_min_m
    if contact.sum() < lim.min_samples:
        closest = float(np.nanmin(gap)) * 1e3 if np.any(np.isfinite(gap)) else float("nan")
        raise NoContactError(
            f"recording '{name}' never reaches contact: {int(contact.sum())} samples with the "
            f"probe pressed in by {-lim.contact_gap_max_m * 1e3:g} mm or more (need "
            f"{lim.min_samples}); the closest estimated gap is {closest:.1f} mm"
        )
    if air.sum() < lim.min_samples:
        raise NoAirError(
            f"recording '{name}': {int(air.sum())} samples at {lim.air_gap_min_m * 1e3:g} mm or "
            f"more from the surface (need {lim.min_samples}): start the approach farther out"
        )
    return contact, air


def _median(z: np.ndarray) -> complex:
    return complex(np.median(z.real), np.median(z.imag))


def _liftoff_direction(
    z: np.ndarray,
    approach: np.ndarray,
    chord: complex,
    k: float,
    noise_cal: float,
    rng: float,
    lim: CalibrationLimits,
    name: str,
) -> complex:
    """Principal direction of the approach samples in the range that matters."""
    w_l0 = (z * np.conj(chord)).real / k  # lift-off along the chord: a first estimate
    sel = approach & (w_l0 > 3.0 * noise_cal) & (w_l0 <= rng)
    if sel.sum() < lim.min_range_samples:
        raise TooFewSamplesError(
            f"recording '{name}': {int(sel.sum())} approach samples with lift-off in "
            f"(0, {rng:g}] cal (need {lim.min_range_samples}): approach the last millimetres "
            "more slowly"
        )
    d_l = principal_direction(z[sel])
    return -d_l if (d_l * np.conj(chord)).real < 0.0 else d_l


def calibrate(
    rec: CalibrationRecording,
    settings: InstrumentSettings,
    thr: Thresholds,
    lim: CalibrationLimits,
    date: str,
    weld_angle_rad: float | None = None,
) -> Calibration:
    """A calibration from a recording; raises a :class:`CalibrationError` subclass."""
    w, gap = _inputs(rec)
    name = rec.name
    contact, air = _labels(gap, lim, name)
    null, w_air = _median(w[contact]), _median(w[air])
    z = w - null
    noise_v = _diff_noise(z[contact], np.flatnonzero(contact))
    span = abs(w_air - null)
    if not (math.isfinite(noise_v) and span > 20.0 * noise_v):
        raise NoContactError(
            f"recording '{name}': the signal barely changes between air and contact (span "
            f"{span:.3g}, noise {noise_v:.3g} instrument units): the probe does not see the "
            "surface (disconnected?) or the gap estimate is wrong"
        )
    k = span / lim.air_span_cal
    noise_cal = noise_v / k
    _check_noise(noise_cal, thr, lim)
    chord = (w_air - null) / span
    spread = _robust_std((z[contact] * np.conj(chord)).real / k)
    if spread > 0.1 * thr.liftoff_max_cal:
        raise NoContactError(
            f"recording '{name}': the signal is not steady where the gap estimate says "
            f"contact (lift-off spread {spread:.3g} cal): the probe is not really touching, "
            "or the estimate is off"
        )
    rng = lim.liftoff_range_factor * thr.liftoff_max_cal
    approach = ~contact
    d_l = _liftoff_direction(z, approach, chord, k, noise_cal, rng, lim, name)
    d_w, weld_from, on_weld = _weld_direction(z, contact, d_l, noise_v, lim, weld_angle_rad, name)

    def result(nonlinearity: float, n_range: int, peak: float) -> Calibration:
        q = CalibrationQuality(
            noise_cal,
            nonlinearity,
            rng,
            span,
            spread,
            int(contact.sum()),
            int(air.sum()),
            n_range,
            int(on_weld.sum()),
            peak,
        )
        return Calibration(null, d_l, d_w, k, weld_from, settings, date, name, q)

    w_l, w_w = features(result(0.0, 0, math.nan), w)
    in_range = approach & (w_l > 0.0) & (w_l <= rng)
    nonlinearity, bins = _linearity(w_l[in_range], w_w[in_range], rng)
    if bins < _BINS // 2:
        raise TooFewSamplesError(
            f"recording '{name}': lift-off samples fill {bins} of {_BINS} bins over (0, {rng:g}]"
            " cal: the approach skips the range that matters, approach more slowly"
        )
    _check_linearity(nonlinearity, rng, thr, lim)
    peak = float(np.percentile(w_w[on_weld], 99)) if on_weld.any() else math.nan
    return result(nonlinearity, int(in_range.sum()), peak)
