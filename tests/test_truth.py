"""xrlab's estimates held to the simulator's truth (:mod:`xrlab.analysis.truth`), and scoring with
the truth (``study.score_dataset(..., truth=...)``, :func:`xrlab.analysis.extrinsics.truth_extrinsics`).

On the conftest's ``small_dataset`` (seed 3: one S1 rotate recording of 10 s with AVP, MQ3, XR2U
and ORB3, and the five 30 s calibration runs), and on synthetic pairs whose clock offset is known.
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pandas as pd
import pytest

from xrlab import io
from xrlab.analysis import study, truth
from xrlab.analysis.extrinsics import DeviceExtrinsics, truth_extrinsics
from xrlab.analysis.paper import AUTHORS_LEVER_ARMS_M
from xrlab.core.conventions import CLOCK
from xrlab.core.rotations import pose_matrix
from xrlab.core.trajectory import Trajectory
from xrlab.errors import SyncError, XrlabError


@pytest.fixture(scope="module")
def offsets(small_dataset, tmp_path_factory):
    work = tmp_path_factory.mktemp("truth_work")
    return truth.offsets_against_truth(small_dataset, executor="serial", progress=False, work=work), work


def _truth(rec):
    return json.loads(rec.truth.read_text())


def test_every_device_of_every_recording_is_compared_with_its_truth(small_dataset, offsets):
    rows, _ = offsets
    recs = [r for r in io.discover(small_dataset) if r.kind in ("scenario", "calibration")]
    want = set()
    for rec in recs:
        doc = _truth(rec)
        for dev in (sorted(rec.device_files) if rec.kind == "scenario" else [rec.device]):
            est = {"ORB3": truth.NOT_ESTIMATED}.get(dev, "sound")
            want.add((rec.name, dev, est))
            got = rows[(rows.recording == rec.name) & (rows.device == dev) & (rows.estimator == est)]
            true = doc["realsense"]["orb_time_offset_s"] if dev == "ORB3" else doc["devices"][dev]["time_offset_s"]
            assert got["true_offset_ms"].iloc[0] == pytest.approx(1e3 * true, abs=1e-9)
        if rec.kind == "calibration":
            want.add((rec.name, rec.device, "calibration"))
    assert set(zip(rows.recording, rows.device, rows.estimator)) == want
    assert rows.attrs["not_compared"] == []


def test_the_data_driven_offsets_are_within_2_ms_and_their_intervals_hold_the_truth(offsets):
    rows, _ = offsets
    made = rows[rows.estimator != truth.NOT_ESTIMATED]
    assert (made.refused == "").all(), made.refused.tolist()
    # the truth is far from 0 for some devices (the HL2-free S1 rig: AVP ~ +10 ms), so a sign error fails
    assert made.true_offset_ms.abs().max() > 5.0
    assert made.error_ms.abs().max() < truth.OFFSET_TOLERANCE_MS, made[["recording", "device", "error_ms"]]
    np.testing.assert_allclose(made.error_ms, made.offset_ms - made.true_offset_ms, atol=1e-9)
    inside = (made.ci_low_ms <= made.true_offset_ms) & (made.true_offset_ms <= made.ci_high_ms)
    assert (made.covered.astype(bool) == inside).all()
    sound = made[made.estimator == "sound"]
    np.testing.assert_allclose(sound.ci_high_ms - sound.offset_ms, 1.959963984540054 * sound.uncertainty_ms,
                               rtol=1e-9)
    assert (made.uncertainty_ms > 0).all()


def test_the_offset_compared_is_the_one_the_sound_way_scores_with(small_dataset, offsets):
    rows, work = offsets
    res = study.score_dataset(small_dataset, ways=("sound",), executor="serial", progress=False, work=work)
    log = res.log[(res.log.device != "ORB3")].set_index(["recording", "device"])
    got = rows[rows.estimator == "sound"].set_index(["recording", "device"])
    for key, r in log.iterrows():
        assert r["offset_from"] == "estimate"
        assert got.loc[key, "offset_ms"] == pytest.approx(1e3 * r["offset_s"], abs=1e-9)


def test_orb3_is_listed_as_not_estimated_with_the_end_alignment_error(offsets):
    rows, _ = offsets
    orb = rows[rows.device == "ORB3"]
    assert len(orb) == 1 and (orb.estimator == truth.NOT_ESTIMATED).all()
    assert orb.offset_ms.iloc[0] == 0.0 and orb.error_ms.iloc[0] == pytest.approx(-orb.true_offset_ms.iloc[0])
    assert pd.isna(orb.covered.iloc[0])


def test_the_calibration_offset_is_its_own_with_its_interval(small_dataset, offsets):
    from xrlab.analysis.extrinsics import ensure_calibration

    rows, work = offsets
    ext, _ = ensure_calibration(small_dataset, work=work, progress=False)
    cal = rows[rows.estimator == "calibration"].set_index("device")
    assert len(cal) == 5
    for dev, r in cal.iterrows():
        info = ext[dev].info
        assert r.offset_ms == pytest.approx(1e3 * info["recording_time_offset_s"], abs=1e-9)
        lo, hi = info["recording_time_offset_interval_95_s"]
        assert (r.ci_low_ms, r.ci_high_ms) == (pytest.approx(1e3 * lo), pytest.approx(1e3 * hi))
        assert abs(r.error_ms) < truth.OFFSET_TOLERANCE_MS


def test_offset_summary_counts_and_names_refusals(small_dataset, tmp_path, monkeypatch):
    calls = []

    def refuse(ref, est, *, n_boot=0):
        calls.append(1)
        raise SyncError("too little rotation to correlate (test)")

    monkeypatch.setattr(study, "sound_offset", refuse)
    rows = truth.offsets_against_truth(small_dataset, kinds=("scenario",), executor="serial", progress=False,
                                       work=tmp_path)
    assert calls and set(rows.loc[rows.device != "ORB3", "refused"]) == {"too little rotation to correlate (test)"}
    assert rows.loc[rows.device != "ORB3", "offset_ms"].isna().all()
    s = truth.offset_summary(rows).set_index(["device", "estimator"])
    assert s.loc[("MQ3", "sound"), "n"] == 0 and s.loc[("MQ3", "sound"), "n_refused"] == 1
    assert "S1_Rotation_Featurerich_50: too little rotation" in s.loc[("MQ3", "sound"), "refused"]


def test_an_estimate_off_the_truth_is_flagged(small_dataset, tmp_path, monkeypatch):
    """An estimator 5 ms off with a 0.1 ms sigma: outside the tolerance and its interval misses the truth."""
    from xrlab.core.offset import TimeOffset

    def off_by_5ms(ref, est, *, n_boot=0):
        doc = json.loads(next(r for r in io.discover(small_dataset) if r.kind == "scenario").truth.read_text())
        dev = next(d for d, v in doc["devices"].items() if v["name"] in est.name) if est.name else None
        return TimeOffset(doc["devices"][dev]["time_offset_s"] + 0.005, 1e-4, "test", 1.0, 100)

    monkeypatch.setattr(study, "sound_offset", off_by_5ms)
    rows = truth.offsets_against_truth(small_dataset, kinds=("scenario",), executor="serial", progress=False,
                                       work=tmp_path)
    made = rows[rows.estimator == "sound"]
    assert len(made) == 3
    np.testing.assert_allclose(made.error_ms, 5.0, atol=1e-6)
    assert not made.covered.astype(bool).any() and not made.within_tolerance.astype(bool).any()
    s = truth.offset_summary(rows).set_index(["device", "estimator"])
    assert s.loc[("AVP", "sound"), "coverage_95"] == 0.0 and s.loc[("AVP", "sound"), "share_within_tolerance"] == 0.0


def test_offset_summary_statistics():
    rows = pd.DataFrame({"device": ["AVP"] * 4, "estimator": ["sound"] * 4, "recording": list("abcd"),
                         "error_ms": [0.5, -1.0, 3.0, np.nan], "uncertainty_ms": [1.0, 1.0, 1.0, np.nan],
                         "covered": [True, True, False, pd.NA], "refused": ["", "", "", "weak peak"]})
    s = truth.offset_summary(rows).iloc[0]
    assert (s.n, s.n_refused) == (3, 1)
    assert s.max_abs_error_ms == pytest.approx(3.0)
    assert s.p95_abs_error_ms == pytest.approx(np.percentile([0.5, 1.0, 3.0], 95))
    assert s.share_within_tolerance == pytest.approx(2 / 3)
    assert s.coverage_95 == pytest.approx(2 / 3)
    assert s.refused == "d: weak peak"


def test_offsets_against_truth_refuses_a_dataset_without_truth(small_dataset, tmp_path):
    root = tmp_path / "copy"
    shutil.copytree(small_dataset, root)
    for p in root.rglob("truth.json"):
        p.unlink()
    with pytest.raises(XrlabError, match="no scenario/calibration recording with a truth.json"):
        truth.offsets_against_truth(root, progress=False, work=tmp_path / "w")


# --------------------------------------------------------------------------- the calibration
def test_calibration_against_truth_states_its_region_and_offset(small_dataset, offsets):
    _, work = offsets
    t = truth.calibration_against_truth(small_dataset, progress=False, work=work).set_index("device")
    assert sorted(t.index) == ["AVP", "HL2", "ML2", "MQ3", "XR2U"]
    for dev, r in t.iterrows():
        rec = next(x for x in io.discover(small_dataset) if x.kind == "calibration" and x.device == dev)
        T = np.asarray(_truth(rec)["devices"][dev]["T_marker_device_rh_axes"])
        assert 0 < r.lever_arm_error_mm < 50 and len(r.lever_arm_std_mm) == 3
        assert r.lever_arm_in_region_95 == (r.mahalanobis2 <= r.region_threshold)
        assert r.rotation_error_deg < 1.0 and abs(r.offset_error_ms) < 2.0
        assert isinstance(r.offset_covered_95, bool)
        assert np.isfinite(T).all()


# --------------------------------------------------------------------------- the truth's extrinsics
def test_truth_extrinsics_are_the_truth_files(small_dataset):
    rec = next(r for r in io.discover(small_dataset) if r.kind == "scenario")
    doc = _truth(rec)
    ext = truth_extrinsics(rec.truth)
    assert set(ext) == set(doc["devices"]) | {"ORB3"}
    for dev, d in doc["devices"].items():
        T = np.asarray(d["T_marker_device_rh_axes"])
        np.testing.assert_allclose(ext[dev].extrinsic, T, atol=0)
        np.testing.assert_allclose(ext[dev].lever_arm_translation_only_m, T[:3, 3], atol=0)
        np.testing.assert_allclose(ext[dev].lever_arm_grid_m, T[:3, 3], atol=0)
        assert ext[dev].time_offset_s == d["time_offset_s"]
    # ORB3 relative to gt_ORB.csv: the AVP markers times [I | the published ORB3 lever arm]
    T_MB = np.asarray(doc["realsense"]["T_marker_body"])
    np.testing.assert_allclose(pose_matrix(t=AUTHORS_LEVER_ARMS_M["ORB3"]) @ ext["ORB3"].extrinsic, T_MB, atol=1e-12)
    assert ext["ORB3"].time_offset_s == doc["realsense"]["orb_time_offset_s"]
    # the device-centred ground truth lands on the device's centre: the files' own convention
    assert doc["conventions"]["time_offset"] == CLOCK["time_offset"]


def test_truth_without_realsense_takes_orb3_from_the_estimate(tmp_path):
    doc = {"devices": {"MQ3": {"T_marker_device_rh_axes": np.eye(4).tolist(), "time_offset_s": 0.004}}}
    p = tmp_path / "truth.json"
    p.write_text(json.dumps(doc))
    assert set(truth_extrinsics(p)) == {"MQ3"}
    R = np.eye(4)
    R[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    est = {"ORB3": DeviceExtrinsics("ORB3", R, np.zeros(3), 0.0, {"method": "hand-eye"})}
    got = truth_extrinsics(p, estimated=est)["ORB3"]
    np.testing.assert_allclose(got.extrinsic, R)
    assert got.info["method"].startswith("estimated (truth.json has no RealSense rotation)")


# --------------------------------------------------------------------------- scoring with the truth
def _moving(n=1500, rate=50.0):
    t = np.arange(n) / rate
    p = np.column_stack([np.sin(0.7 * t), np.cos(0.5 * t), 0.2 * np.sin(1.3 * t)])
    from scipy.spatial.transform import Rotation

    q = Rotation.from_rotvec(np.column_stack([0.3 * np.sin(0.9 * t), 0.2 * np.cos(0.4 * t), 0.5 * t])).as_quat()
    return Trajectory(t + 1000.0, p, q, frame="vicon")


@pytest.mark.parametrize("dev", ["MQ3", "ORB3"])
def test_the_true_offset_is_applied_in_every_way(dev):
    """With the truth the authors' ways match with the true offset: a device log whose stamps are
    30 ms behind scores (near) zero APE in every way; matched on the recorded clocks it does not
    (the authors' ways), and only the sound way estimates it for a headset (never for ORB3)."""
    ref = _moving()
    d = 0.03  # t_reference = t_device + d
    est = Trajectory(ref.timestamps - d, ref.positions, ref.orientations, frame="arkit")
    right = {dev: DeviceExtrinsics(dev, np.eye(4), np.zeros(3), d, {}, lever_arm_grid_m=np.zeros(3))}
    none = {dev: DeviceExtrinsics(dev, np.eye(4), np.zeros(3), 0.0, {}, lever_arm_grid_m=np.zeros(3))}
    ways = [study.AUTHORS, study.AUTHORS_FIXED, study.SOUND]

    def ape(ext, truth_):
        rows, _, log = study.score_devices({dev: (ref, est)}, ext, ways=ways, keep_errors=(), recording="r",
                                           truth=truth_)
        assert all(e["scored"] for e in log), log
        return {w: v for (_d, w, m, s, v) in rows if m == "APE" and s == "mean"}, log

    with_truth, log = ape(right, True)
    # (the authors' ORB3 regions copy boundary poses over their neighbours: tens of micrometres)
    assert max(with_truth.values()) < 1e-4, with_truth
    assert {e["offset_from"] for e in log} == {"truth"} and {e["offset_s"] for e in log} == {d}
    without, _ = ape(none, False)
    assert without["authors"] > 0.005 and without["authors_fixed"] > 0.005  # ~ speed x 30 ms
    if dev == "MQ3":  # the sound way estimates the 30 ms itself; ORB3's offset is never estimated
        assert without["sound"] < 1e-4
    else:
        assert without["sound"] > 0.005


def test_score_dataset_with_the_truth(small_dataset, tmp_path):
    res = study.load_or_score(small_dataset, executor="serial", progress=False, work=tmp_path, truth=True)
    assert res.log.attrs["cache"]["status"] == "miss"
    rec = next(r for r in io.discover(small_dataset) if r.kind == "scenario")
    doc = _truth(rec)
    for e in res.log.itertuples():
        true = (doc["realsense"]["orb_time_offset_s"] if e.device == "ORB3"
                else doc["devices"][e.device]["time_offset_s"])
        assert e.scored and e.offset_from == "truth" and e.offset_s == pytest.approx(true, abs=1e-15)
    assert res.log.attrs["calibration"]["source"] == study.TRUTH_PARTS[True]
    assert "truth.json (realsense T_marker_body" in res.log.attrs["calibration"]["orb3"]
    # keyed in the cache: the same call hits, the estimated scores are another entry
    again = study.load_or_score(small_dataset, executor="serial", progress=False, work=tmp_path, truth=True)
    assert again.log.attrs["cache"]["status"] == "hit"
    est = study.load_or_score(small_dataset, executor="serial", progress=False, work=tmp_path)
    assert est.log.attrs["cache"]["status"] == "miss"
    assert study.load_or_score(small_dataset, executor="serial", progress=False, work=tmp_path,
                               truth=True).log.attrs["cache"]["status"] == "hit"  # its own entry, not replaced
    assert set(est.log.offset_from) <= {"estimate", "none"}
    a = est.scores.set_index(["device", "way", "metric", "statistic"])["value_m"]
    b = res.scores.set_index(["device", "way", "metric", "statistic"])["value_m"]
    assert not np.allclose(a.loc[:, "authors"], b.loc[:, "authors"], rtol=1e-6)


def test_the_two_parts_of_the_truth(small_dataset, tmp_path):
    kw = dict(executor="serial", progress=False, work=tmp_path)
    ext = study.score_dataset(small_dataset, ways=("authors", "sound"), truth="extrinsics", **kw).log
    off = study.score_dataset(small_dataset, ways=("authors", "sound"), truth="offsets", **kw).log
    # extrinsics only: the clocks as without the truth (the sound way estimates, the authors' use 0)
    assert set(ext[(ext.way == "sound") & (ext.device != "ORB3")].offset_from) == {"estimate"}
    assert set(ext[ext.way == "authors"].offset_s) == {0.0}
    # offsets only: the true offsets everywhere, none estimated
    assert set(off.offset_from) == {"truth"}
    both = study.score_dataset(small_dataset, ways=("authors", "sound"), truth=True, **kw).log
    np.testing.assert_allclose(off.offset_s, both.offset_s, atol=0)


def test_overall_against_truth_and_its_text():
    rows = []
    for way in ("authors", "sound"):
        for dev, v in (("AVP", 0.01), ("MQ3", 0.02)):
            for metric in ("RPE", "APE"):
                rows.append({"recording": "S1_Rotation_Featurerich_50", "kind": "scenario", "group": "S1",
                             "motion": "Rotate", "environment": "Feature-rich", "pace_bpm": 50,
                             "scenario": "R-FR-50", "scenario_id": "R-FR", "device": dev, "way": way,
                             "metric": metric, "statistic": "mean", "value_m": v, "value_cm": 100 * v})
    t = pd.DataFrame(rows)
    est = t.assign(value_cm=np.where(t.device == "MQ3", t.value_cm * 1.05, t.value_cm))
    part = t.assign(value_cm=np.where(t.device == "MQ3", t.value_cm * 1.01, t.value_cm))
    table = truth.overall_against_truth(est, t, true_offsets=part, true_extrinsics=t, ways=("authors", "sound"))
    assert list(table.way.unique()) == ["authors", "sound"]
    mq3 = table[table.device == "MQ3"]
    np.testing.assert_allclose(mq3.change_pct, 5.0, rtol=1e-9)
    np.testing.assert_allclose(mq3.calibration_pct, 1.0, rtol=1e-9)
    np.testing.assert_allclose(table.clock_pct, 0.0, atol=1e-12)
    np.testing.assert_allclose(table[table.device == "AVP"].change_pct, 0.0, atol=1e-12)
    text = truth.describe_overall_against_truth(table)
    assert "**authors**" in text and "**sound**" in text
    assert "+0.0 % to +5.0 %" in text and "2 of 4 device × metric values move by more than 1 %" in text
    assert "the calibration matter more here" in text
