"""Whole-dataset scoring, the dataset's calibration file and the AVP-as-ground-truth study, on a
small simulated dataset (``tiny_dataset`` fixture)."""

import json
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pandas as pd
import pytest

from xrlab.analysis import extrinsics, study
from xrlab.analysis.casestudy import run_case_study
from xrlab.cli import main

DEVICES = {"AVP", "MQ3", "HL2", "ML2", "XR2U", "ORB3"}


@pytest.fixture(scope="module")
def scored(tiny_dataset):
    return study.score_dataset(tiny_dataset, executor="serial", progress=False)


def test_calibration_file_is_xrlab_own_and_close_to_the_truth(tiny_dataset, scored):
    ext, source = extrinsics.ensure_calibration(tiny_dataset)  # derived, kept in the cache folder
    assert "xrlab.core.calib" in source
    assert not (tiny_dataset / extrinsics.CALIBRATION_FILE).exists()  # the dataset is only read
    assert {"AVP", "MQ3", "HL2", "ML2", "XR2U", "ORB3"} <= set(ext)
    for rec in sorted(tiny_dataset.glob("Calib_*/data0/truth.json")):
        truth = json.loads(rec.read_text())
        (dev_id, dev_truth), = truth["devices"].items()
        err = np.linalg.norm(ext[dev_id].lever_arm_m - np.asarray(dev_truth["lever_arm_m"]))
        # a calibration run carries the device's own tracking error (its residual RMS), which
        # bounds how well the lever arm can be recovered from it
        bound = max(0.005, 2.0 * ext[dev_id].info["residual_rmse_m"])
        assert err < bound, f"{dev_id} lever arm off by {err * 1000:.1f} mm (bound {bound * 1000:.1f} mm)"


def test_scores_are_tidy_and_labelled(scored):
    s = scored.scores
    assert set(s["way"]) == set(study.DEFAULT_WAYS) == {"authors", "authors_fixed", "sound"}
    assert set(s["device"]) == DEVICES
    assert set(s["metric"]) == {"APE", "RPE"}
    assert {"mean", "rmse", "median", "std", "max", "n"} <= set(s["statistic"])
    means = s[s["statistic"] == "mean"]
    assert (means["value_m"] > 0).all() and (means["value_m"] < 0.5).all()
    np.testing.assert_allclose(means["value_cm"], 100 * means["value_m"])
    # every device scored in every recording it appears in, both ways
    assert not scored.log["problem"].str.contains("no calibration").any()


def test_overall_table_authors_rules(scored):
    t = study.overall_table(scored.scores, way="authors")
    assert set(t["device"]) == DEVICES
    avp = t[t["device"] == "AVP"]
    np.testing.assert_allclose(avp["pct_of_avp"], 100.0)
    # AVP and ORB3 come from group S2 only, as in the authors' notebook
    sc = study.scenario_table(scored.scores, way="authors")
    s2 = scored.scores.query("way == 'authors' and statistic == 'mean' and group == 'S2' and device == 'AVP'")
    merged = sc[sc["device"] == "AVP"].merge(s2, on=["scenario", "metric"], suffixes=("", "_s2"))
    np.testing.assert_allclose(merged["value_cm"], merged["value_cm_s2"])
    # the overall value is the mean of the per-scenario means
    g = sc.groupby(["device", "metric"])["value_cm"].mean()
    np.testing.assert_allclose(t.set_index(["device", "metric"])["value_cm"].sort_index(), g.sort_index())


def test_sound_way_has_intervals_and_rmse(scored):
    t = study.overall_table(scored.scores, way="sound", ci=True, n_boot=200)
    assert (t["ci_low_cm"] <= t["value_cm"] + 1e-12).all() and (t["value_cm"] <= t["ci_high_cm"] + 1e-12).all()
    assert (t["ci_high_cm"] > t["ci_low_cm"]).all()  # a real interval, not a point
    # the sound way's RMSE table: per scenario the mean over both groups of each recording's
    # RMSE, then the mean over scenarios (computed here from the tidy rows)
    rmse = study.overall_table(scored.scores, way="sound", statistic="rmse").set_index(["device", "metric"])
    s = scored.scores.query("way == 'sound' and statistic == 'rmse' and kind == 'scenario'")
    assert set(s["group"]) == {"S1", "S2"}
    want = s.groupby(["device", "metric", "scenario"])["value_cm"].mean().groupby(["device", "metric"]).mean()
    np.testing.assert_allclose(rmse["value_cm"].sort_index(), want.sort_index(), rtol=1e-12)


def test_factor_changes_and_counts(scored):
    pace = study.factor_changes(scored.scores, "pace")
    rot = pace[(pace["motion"] == "Rotate") & (pace["environment"] == "Feature-rich")]
    assert len(rot) == 2 * len(DEVICES) and rot["change_pct"].notna().all()
    env = study.factor_changes(scored.scores, "environment")
    side = env[(env["motion"] == "Shift") & (env["pace_bpm"] == 50)]
    assert side["change_pct"].notna().all()
    counts = pd.concat([study.effect_counts(scored.scores, f) for f in ("pace", "environment")])
    assert set(counts["factor"]) == {"pace", "environment"}
    assert (counts["n_cells"] > 0).all()


def test_executors_give_identical_scores(tiny_dataset, scored):
    with ThreadPoolExecutor(2) as ex:
        other = study.score_dataset(tiny_dataset, executor=ex, progress=False)
    pd.testing.assert_frame_equal(scored.scores, other.scores)


@pytest.mark.timeout(240)
def test_dask_distributed_executor_gives_identical_scores(tiny_dataset, scored):
    import distributed  # pinned in requirements.txt: missing is an error, not a skip
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cl, \
            distributed.Client(cl) as client:
        other = study.score_dataset(tiny_dataset, executor=client.get_executor(), progress=False)
    pd.testing.assert_frame_equal(scored.scores, other.scores)


def test_case_study_rpe_agrees_better_than_ape(tiny_dataset):
    res = run_case_study(tiny_dataset)
    t = res["table"].set_index(["metric", "granularity"])
    # over 1-second windows the AVP-derived truth reproduces RPE better than APE (paper: R² 0.830
    # vs 0.387); per timestamp the two are close on short simulated runs (see notebook 09)
    assert t.loc[("RPE", "window"), "r2_regression"] > t.loc[("APE", "window"), "r2_regression"]
    # the rig is rigid: the per-recording mocap estimates of the AVP-to-target transform agree
    for sp in res["rig"]["per_recording"]:
        assert max(sp["translation_std_m"]) < 0.002 and sp["rotation_std_deg"] < 0.5


def test_study_cli_json(tiny_dataset, scored, capsys):
    assert main(["study", str(tiny_dataset), "--json", "--jobs", "serial"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert set(doc) == {"authors", "authors_fixed", "sound", "not_scored", "cleaned"}
    assert doc["not_scored"] == doc["cleaned"] == []
    assert set(doc["authors"]) == set(doc["authors_fixed"]) == set(doc["sound"]) == DEVICES
    # the JSON carries the tables' values, in metres, under the way names
    for way, stat in (("authors", "mean"), ("authors_fixed", "mean"), ("sound", "mean"), ("sound", "rmse")):
        t = study.overall_table(scored.scores, way=way, statistic=stat).set_index(["device", "metric"])
        for dev, e in doc[way].items():
            for metric in ("RPE", "APE"):
                want = t.loc[(dev, metric), "value_cm"] / 100.0
                assert e[f"{metric.lower()}_{stat}_m"] == pytest.approx(want, rel=1e-12), (way, dev, metric)


def test_authors_calibration_round_trip(tmp_path):
    extrinsics.write_authors_calibration(tmp_path)
    ext, source = extrinsics.read_calibration(tmp_path)
    np.testing.assert_allclose(ext["MQ3"].lever_arm_m, [0.024, 0.074, -0.130])
    np.testing.assert_allclose(ext["ORB3"].extrinsic, np.eye(4))  # gt_ORB.csv carries its lever arm
    assert "published" in source


def test_missing_calibration_file_is_a_clear_error(tmp_path):
    from xrlab.errors import FormatError

    with pytest.raises(FormatError, match="calibrate_dataset"):
        extrinsics.read_calibration(tmp_path)


def test_correlation_analysis_structure_and_signs(tiny_dataset, scored):
    from xrlab.analysis import correlation

    a = correlation.correlation_analysis(scored, tiny_dataset, n_boot=100)
    per = a["per_scenario"]
    assert set(per["device"]) == DEVICES
    # the authors' sensor rule: MQ3/XR2U from S1's RealSense, the others from S2's
    groups = a["merged"].groupby("device")["group"].unique()
    assert all(list(groups[d]) == [correlation.SENSOR_GROUP[d]] for d in groups.index)
    assert ((per["ci_low"] <= per["r"]) & (per["r"] <= per["ci_high"])).all()
    signs = correlation.sign_summary(a).set_index("feature")
    # paper fig:CorrelationAnalysis: angular velocity positive for most devices. (The keypoint
    # count is negative for 5 of 6 devices on the default 60 s dataset, but not reliably on these
    # 15 s runs; brightness, contrast, entropy and Laplacian do not reproduce the paper's sign.)
    assert signs.loc["AngVely", "devices_with_paper_sign"] > len(DEVICES) / 2
    assert signs.loc["AngVelz", "devices_with_paper_sign"] > len(DEVICES) / 2


def test_orb_piecewise_keeps_reference_poses_by_index_when_an_estimate_pose_is_matched_twice():
    """A gap in the estimate makes nearest association match one estimate pose to two reference
    poses; if that pose starts a frozen (lost) run, the aligned trajectory keeps one copy, and the
    reference must be cut by the aligned index, not by timestamp (which kept both copies)."""
    from scipy.spatial.transform import Rotation

    from xrlab.analysis.study import AUTHORS_FIXED, score_trajectory
    from xrlab.core.trajectory import Trajectory

    def motion(t):
        p = np.column_stack([np.sin(0.5 * t), np.cos(0.3 * t), 0.3 * np.sin(0.7 * t)])
        rv = np.column_stack([0.5 * np.sin(0.4 * t), 0.2 * np.cos(0.6 * t), 0.1 * np.sin(0.9 * t)])
        return p, Rotation.from_rotvec(rv).as_quat()

    tr = np.arange(0, 30, 1 / 40.0)
    te = np.arange(0, 30, 1 / 100.0) + 0.003
    te = te[(te < 12.0) | (te > 12.1)]  # a 0.1 s gap in the estimate
    p, q = motion(te)
    k = np.searchsorted(te, 12.0) - 1
    p[k:k + 60], q[k:k + 60] = p[k], q[k]  # frozen from the last pose before the gap
    a, r, info = score_trajectory(Trajectory(tr, *motion(tr), name="gt"), Trajectory(te, p, q, name="orb"),
                                  AUTHORS_FIXED, device="ORB3")
    assert info["n_segments"] >= 2 and len(a.errors) > 1000
    assert np.all(np.isfinite(a.errors)) and a.stats["max"] < 0.01  # the 3 ms association offset only
