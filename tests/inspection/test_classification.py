"""Contact and weld decisions against the plant's ground truth, and the ``ec`` task.

Ground truth per sample: the plant's noise-free ``w_l``, ``w_w`` (its physics at the true gap,
tilt and distance to the weld) against the same thresholds: contact when the true lift-off
is below 15 (an air gap of ~1 mm, the task's requirement), weld when also the true weld
response is above 1.4. "Guarded" scores leave out the samples whose true value is within two
noise std of a threshold (about 1 % of the scan): no per-sample decision on an unfiltered
signal can get those right more often than the noise allows; the unguarded scores are
checked too, with the margin that noise leaves.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from ec_scans import make_session, run_ec_task, scenario

from flightstack.core.msgs import EcRaw
from flightstack.inspection import FeatureExtractor, classify, features, score


def _scores(s, thr):
    scan = s.scan
    contact, weld = classify(*features(s.cal, scan.w), thr)
    tc = scan.w_l_true < thr.liftoff_max_cal
    tw = tc & (scan.w_w_true > thr.weld_min_cal)
    g = 2.0 * s.cal.quality.noise_cal
    guard = (np.abs(scan.w_l_true - thr.liftoff_max_cal) > g) & ~(
        tc & (np.abs(scan.w_w_true - thr.weld_min_cal) < g)
    )
    out = {
        "contact": score(contact, tc),
        "weld": score(weld, tw),
        "contact_guarded": score(contact, tc, guard),
        "weld_guarded": score(weld, tw, guard),
    }
    for k, v in out.items():
        print(f"{k}: precision {v.precision:.4f} recall {v.recall:.4f} (scored {v.scored})")
    return out, float(np.mean(~guard))


def _check(out, excluded, weld_unguarded=0.95):
    assert excluded < 0.03
    for key in ("contact", "contact_guarded", "weld_guarded"):
        assert out[key].precision >= 0.98 and out[key].recall >= 0.98, key
    assert out["weld"].precision >= weld_unguarded and out["weld"].recall >= weld_unguarded


def test_contact_and_weld_match_ground_truth(session, thr):
    out, excluded = _scores(session, thr)
    _check(out, excluded)
    assert out["weld"].true_pos > 500  # four crossings, ~150 samples each


def test_the_weld_response_out_of_contact_is_not_a_weld(session, thr):
    """Lifted 2 mm over the weld (pass 2): w_w still reads ~2, above 1.4; not in contact."""
    scan = session.scan
    w_l, w_w = features(session.cal, scan.w)
    _, weld = classify(w_l, w_w, thr)
    lifted = (w_w > 1.8) & (w_l > 1.2 * thr.liftoff_max_cal)
    assert lifted.sum() >= 10 and not weld[lifted].any()


@pytest.mark.parametrize(
    ("transit_s", "ec"),
    [(60.0, {}), (5.0, {"noise": 0.3})],
    ids=["drift-150s-since-calibration", "noise-2x"],
)
def test_drift_and_noise_do_not_break_detection(lim, thr, transit_s, ec):
    """At the instrument's specification (the scenario: noise 0.15 u, drift 0.02 u/sqrt(s))
    over a flight of 150 s from the calibration, and with twice the noise."""
    s = make_session(lim, thr, seed=4, transit_s=transit_s, sc=scenario(**ec) if ec else None)
    out, excluded = _scores(s, thr)
    _check(out, excluded, weld_unguarded=0.93)


def test_the_per_sample_path_equals_the_vectorised_one(session, thr):
    rng = np.random.default_rng(1)
    w = session.cal.null_v + 30.0 * (rng.standard_normal(500) + 1j * rng.standard_normal(500))
    w_l, w_w = features(session.cal, w)
    contact, weld = classify(w_l, w_w, thr)
    fx = FeatureExtractor(session.cal, thr)
    for k in range(w.size):
        a = fx.sample(w[k].real, w[k].imag)
        assert a[0] == pytest.approx(w_l[k], abs=1e-12) and a[1] == pytest.approx(w_w[k], abs=1e-12)
        assert (a[2], a[3]) == (contact[k], weld[k])


def test_the_ec_task_publishes_every_sample(session, thr):
    scan = session.scan.window(session.t_scan, session.t_scan + 20.0)
    status = np.zeros(scan.t_s.size, int)
    status[100:110] = 0x02  # probe disconnected
    status[200:205] = 0x80  # overrun: samples lost before these, which are valid
    raw, feats, task = run_ec_task(scan, session.cal, thr, status=status)
    assert len(feats) == len(raw) == scan.t_s.size
    assert [f.t_sample_s for f in feats] == [m.t_sample_s for m in raw]
    assert all(f.t_pub_s >= m.t_pub_s for f, m in zip(feats, raw, strict=True))
    w_l, w_w = features(session.cal, scan.w)
    contact, weld = classify(w_l, w_w, thr)
    got = np.array([[f.w_l, f.w_w] for f in feats])
    ok = status != 0x02
    assert np.allclose(got[ok], np.stack([w_l, w_w], axis=1)[ok], atol=1e-9)
    assert np.all(np.isnan(got[~ok]))
    assert [f.contact for f in feats] == list(contact & ok)
    assert [f.weld for f in feats] == list(weld & ok)
    assert task.invalid == 10 and task.samples == len(raw)
    assert sum(f.weld for f in feats) > 100


def test_the_ec_task_declares_its_topics(session, thr):
    from flightstack.core.executive import TaskTiming
    from flightstack.tasks.ec_features import EcFeaturesTask

    t = EcFeaturesTask(TaskTiming(100.0, 500.0, 10), session.cal, thr, 64)
    assert (t.name, t.inputs, t.outputs) == ("ec", ("ec/raw",), ("ec/features", "events"))
    assert t.requests == ("params/set",)  # live thresholds from the ground station
    assert EcRaw.TOPIC in t.inputs and not math.isnan(t.thresholds.weld_min_cal)
