"""Direct unit tests, on small inputs with known answers, of public analysis functions that the
whole-dataset tests reach only end to end: the case study's rig transform, AVP-derived truth
and agreement table (xrlab.analysis.casestudy), the correlation inputs (xrlab.analysis.correlation) and the
calibration file writer (xrlab.analysis.extrinsics)."""

import json
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation

from xrlab import io
from xrlab.analysis.casestudy import agreement_table, avp_derived_truth, rig_transform_from_mocap
from xrlab.analysis.correlation import FEATURES, merged_errors_and_features, sensor_features
from xrlab.errors import FormatError, XrlabError
from xrlab.analysis.extrinsics import CALIBRATION_FILE, DeviceExtrinsics, read_calibration, write_calibration
from xrlab.analysis.features import AUTHORS_IMU_COLUMNS
from xrlab.io import ORB_LOG_COLUMNS
from xrlab.core.rotations import pose_matrix
from xrlab.core.trajectory import Trajectory


def pose(rotvec, t):
    return pose_matrix(R=Rotation.from_rotvec(rotvec).as_matrix(), t=t)


def poses_traj(T, t, name):
    return Trajectory(t, T[:, :3, 3], Rotation.from_matrix(T[:, :3, :3]).as_quat(), name=name, frame="vicon")


def moving_poses(n, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 100.0
    rv = np.column_stack([0.6 * np.sin(0.7 * t + k) for k in range(3)]) + rng.normal(0, 0.01, (n, 3))
    T = np.stack([pose(r, [np.sin(0.3 * ti), np.cos(0.2 * ti), 1.5 + 0.1 * np.sin(ti)]) for r, ti in zip(rv, t)])
    return t, T


# ----------------------------------------------------------------------------- casestudy
X_AVP = pose([0.1, -1.4, 0.2], [0.060, 0.070, -0.132])   # T_marker,device of the AVP
X_TGT = pose([1.5, 0.3, -0.2], [0.020, -0.050, 0.090])   # and of the target
T_RIG = pose([0.05, 0.2, -0.1], [0.010, 0.094, -0.060])  # T_avp,target (the rig)


def rig_bodies(n=400, noise_m=0.0, seed=0):
    """Marker poses of the two bodies on a rigid rig: T_W,Mtgt = T_W,Mavp X_avp T_rig X_tgt^-1."""
    t, W_Mavp = moving_poses(n, seed)
    W_Mtgt = W_Mavp @ X_AVP @ T_RIG @ np.linalg.inv(X_TGT)
    if noise_m:
        W_Mtgt = W_Mtgt.copy()
        W_Mtgt[:, :3, 3] += np.random.default_rng(seed + 1).normal(0, noise_m, (n, 3))
    return poses_traj(W_Mavp, t + 1000.0, "AppleVisionPro"), poses_traj(W_Mtgt, t + 1000.0, "XR2U")


def test_rig_transform_from_mocap_recovers_the_rig_exactly():
    a, b = rig_bodies()
    T, spread = rig_transform_from_mocap(a, b, X_AVP, X_TGT)
    np.testing.assert_allclose(T, T_RIG, atol=1e-12)
    assert spread["n"] == 400
    assert max(spread["translation_std_m"]) < 1e-12 and spread["rotation_std_deg"] < 1e-6


def test_rig_transform_spread_reports_the_noise_and_the_order_of_extrinsics_matters():
    a, b = rig_bodies(noise_m=0.001)
    T, spread = rig_transform_from_mocap(a, b, X_AVP, X_TGT)
    # 1 mm of marker noise: the mean is within a few 0.1 mm (400 samples) and the spread says 1 mm
    # times the rotation of the target's extrinsic (a rotation: the norm of the std is kept)
    assert np.linalg.norm(T[:3, 3] - T_RIG[:3, 3]) < 3e-4
    assert np.linalg.norm(spread["translation_std_m"]) == pytest.approx(np.sqrt(3) * 0.001, rel=0.15)
    # swapping the extrinsics gives another transform: they are not interchangeable
    T_swapped, _ = rig_transform_from_mocap(a, b, X_TGT, X_AVP)
    assert np.abs(T_swapped - T_RIG).max() > 0.01


def test_rig_transform_pairs_by_time_within_max_diff():
    a, b = rig_bodies(n=200)
    b_late = b.shifted(0.004)  # 4 ms later: still paired at max_diff 5 ms, refused at 1 ms
    T, spread = rig_transform_from_mocap(a, b_late, X_AVP, X_TGT)
    assert spread["n"] == 200
    with pytest.raises(XrlabError, match="no matching timestamps"):
        rig_transform_from_mocap(a, b_late, X_AVP, X_TGT, max_diff=0.001)


def test_avp_derived_truth_is_the_avp_pose_times_the_rig():
    t, T_avp = moving_poses(50)
    avp = poses_traj(T_avp, t, "AVP").replace(frame="arkit")
    truth = avp_derived_truth(avp, T_RIG)
    want = T_avp @ T_RIG
    np.testing.assert_allclose(truth.positions, want[:, :3, 3], atol=1e-12)
    np.testing.assert_allclose(truth.rotation_matrices(), want[:, :3, :3], atol=1e-12)
    np.testing.assert_array_equal(truth.timestamps, avp.timestamps)
    assert truth.name == "AVP-derived" and truth.frame == "arkit"
    assert avp_derived_truth(avp, np.eye(4), name="x").name == "x"


def _errors(avp_of_mocap, n_rec=4, rate=100.0, duration=10.0, seed=0):
    """A case-study error table: per recording and metric, mocap-based errors and AVP-based
    ones ``avp_of_mocap(mocap)`` on the same target stamps."""
    rng = np.random.default_rng(seed)
    rows = []
    t = np.arange(int(duration * rate)) / rate
    for r in range(n_rec):
        for metric in ("APE", "RPE"):
            mocap = 0.02 + 0.01 * r + 0.005 * np.sin(t + r) + rng.uniform(0, 0.002, len(t))
            for source, v in (("mocap", mocap), ("avp", avp_of_mocap(mocap))):
                rows.append(pd.DataFrame({"recording": f"rec{r}", "motion": f"M{r}", "metric": metric,
                                          "source": source, "t": 500.0 + t, "value_m": v}))
    return pd.concat(rows, ignore_index=True)


def test_agreement_table_identical_sources_agree_perfectly():
    table, paired = agreement_table(_errors(lambda m: m))
    t = table.set_index(["metric", "granularity"])
    assert list(t.index) == [(m, g) for m in ("RPE", "APE") for g in ("timestamp", "window", "trajectory")]
    np.testing.assert_allclose(t["r2_regression"], 1.0)
    np.testing.assert_allclose(t["r2_identity"], 1.0)
    np.testing.assert_allclose(t["r"], 1.0)
    np.testing.assert_allclose(t[["bias_cm", "loa_low_cm", "loa_high_cm"]], 0.0, atol=1e-12)
    # 4 recordings: 1000 stamps, 10 one-second windows and 1 trajectory each
    assert t.loc[("APE", "timestamp"), "n"] == 4000 and t.loc[("APE", "window"), "n"] == 40
    assert t.loc[("APE", "trajectory"), "n"] == 4
    assert t.loc[("RPE", "window"), "paper_r2"] == pytest.approx(0.830)
    assert t.loc[("APE", "window"), "paper_r2"] == pytest.approx(0.387)
    p = paired[("RPE", "window")]
    assert {"recording", "mocap_m", "avp_m"} <= set(p.columns) and len(p) == 40


def test_agreement_table_bias_and_scale_lower_only_the_identity_r2():
    # AVP-based errors 1 cm higher and 10 % larger: perfectly correlated, but not on the identity
    table, _ = agreement_table(_errors(lambda m: 1.1 * m + 0.01))
    t = table.set_index(["metric", "granularity"])
    np.testing.assert_allclose(t["r2_regression"], 1.0)
    assert (t["r2_identity"] < 0.99).all()
    e = _errors(lambda m: 1.1 * m + 0.01)
    e = e[e.metric == "APE"]
    d = e[e.source == "avp"]["value_m"].to_numpy() - e[e.source == "mocap"]["value_m"].to_numpy()
    # bias = mean(avp - mocap), in cm (per timestamp the pairs are exactly the rows above)
    assert t.loc[("APE", "timestamp"), "bias_cm"] == pytest.approx(100 * d.mean(), rel=1e-9)
    assert t.loc[("APE", "timestamp"), "bias_cm"] > 1.0


def test_agreement_table_pairs_only_stamps_within_20ms():
    e = _errors(lambda m: m, n_rec=3, rate=10.0)  # 100 stamps 0.1 s apart per recording
    avp = e["source"] == "avp"
    e.loc[avp, "t"] += 0.015  # 15 ms late: every one still pairs
    table, paired = agreement_table(e, granularities=("timestamp",))
    assert (table["n"] == 300).all()
    e.loc[avp & (e["recording"] == "rec0"), "t"] += 0.015  # 30 ms late in one recording: dropped
    table, paired = agreement_table(e, granularities=("timestamp",))
    assert (table["n"] == 200).all()
    assert set(paired[("APE", "timestamp")]["recording"]) == {"rec1", "rec2"}


# ----------------------------------------------------------------------------- correlation
def orb_log_frame(n=60, t0=100.0, seed=0):
    rng = np.random.default_rng(seed)
    df = pd.DataFrame({c: rng.normal(size=n) for c in ORB_LOG_COLUMNS})
    df["TimeStamp"] = t0 + np.arange(n) / 30.0
    df["TrackMode"] = 2
    df[["QX", "QY", "QZ", "QW"]] = [0.0, 0.0, 0.0, 1.0]
    df["NumberKeyPoints"] = rng.integers(100, 1000, n).astype(float)
    return df


def test_sensor_features_takes_the_authors_columns_with_absolute_imu(tmp_path):
    df = orb_log_frame()
    p = io.write_orb_log(tmp_path / "ORB_log.csv", df)
    f = sensor_features(p)
    assert list(f.columns) == ["t", *FEATURES]
    np.testing.assert_allclose(f["t"], df["TimeStamp"])
    for c in FEATURES:
        want = df[c].abs() if c in AUTHORS_IMU_COLUMNS else df[c]
        np.testing.assert_allclose(f[c], want, err_msg=c)
    assert (df[list(AUTHORS_IMU_COLUMNS)] < 0).any().all()  # there was a sign to drop


def test_sensor_features_refuses_a_log_without_the_feature_columns(tmp_path):
    p = tmp_path / "ORB_log.csv"
    p.write_text("TimeStamp,PX\n1.0,0.0\n")
    with pytest.raises(XrlabError, match=str(p)):
        sensor_features(p)


def _dataset_with_orb_logs(root):
    for g, seed in (("S1", 1), ("S2", 2)):
        io.write_orb_log(root / f"{g}_Rotation_Featurerich_50" / "data0" / "xr" / "ORB_log.csv",
                         orb_log_frame(seed=seed))
    return root


def _result(rows):
    return SimpleNamespace(errors=pd.DataFrame(rows, columns=["way", "metric", "device", "recording", "scenario",
                                                              "group", "t", "value_m"]))


def test_merged_errors_use_the_sensor_group_of_each_device(tmp_path):
    root = _dataset_with_orb_logs(tmp_path)
    t = 100.0 + np.arange(0, 60) / 30.0 + 0.001  # one error stamp just after each frame
    rows = []
    for dev, group in (("MQ3", "S1"), ("AVP", "S1"), ("AVP", "S2")):
        for k, tk in enumerate(t):
            rows.append(("authors", "RPE", dev, f"{group}_Rotation_Featurerich_50", "R-FR-50", group, tk,
                         0.001 * k + (0.5 if group == "S1" else 0.0)))
    merged, report = merged_errors_and_features(_result(rows), root)
    # MQ3 correlates with S1's sensors; the AVP, recorded in both groups, only with S2's
    assert sorted(set(zip(merged["device"], merged["group"]))) == [("AVP", "S2"), ("MQ3", "S1")]
    s1 = sensor_features(root / "S1_Rotation_Featurerich_50/data0/xr/ORB_log.csv")
    mq3 = merged[merged["device"] == "MQ3"].reset_index(drop=True)
    # backward within 0.05 s: frame k takes the error of stamp k-1 (1 ms after frame k-1);
    # frame 0 has none and is trimmed by the NaN policy
    assert len(mq3) == 59 and report.set_index("device").loc["MQ3", "frames"] == 60
    np.testing.assert_allclose(mq3["RPE"], 0.5 + 0.001 * np.arange(59))
    np.testing.assert_allclose(mq3["Brightness"], s1["Brightness"][1:])
    assert list(merged.columns) == ["device", "scenario", "group", "recording", "t", "RPE", *FEATURES]


def test_merged_errors_refuse_missing_errors(tmp_path):
    root = _dataset_with_orb_logs(tmp_path)
    rows = [("sound", "RPE", "MQ3", "S1_Rotation_Featurerich_50", "R-FR-50", "S1", 100.0, 0.01)]
    with pytest.raises(XrlabError, match="keep_errors"):
        merged_errors_and_features(_result(rows), root, way="authors")
    with pytest.raises(XrlabError, match="no scenario"):  # errors, but no ORB log for them
        merged_errors_and_features(_result([r[:4] + ("L-FR-50",) + r[5:] for r in rows]), root, way="sound")


# ----------------------------------------------------------------------------- extrinsics
def test_write_calibration_round_trips_through_read_calibration(tmp_path):
    X = pose([0.1, 0.2, 1.5], [0.024, 0.074, -0.130])
    ext = {"MQ3": DeviceExtrinsics("MQ3", X, np.array([0.02, 0.07, -0.13]), 0.2649, {"method": "m", "rmse_m": 0.003}),
           "AVP": DeviceExtrinsics("AVP", np.eye(4), np.zeros(3), -0.001, {})}
    p = write_calibration(tmp_path, ext, "unit test")
    assert p == tmp_path / CALIBRATION_FILE
    doc = json.loads(p.read_text())
    assert doc["source"] == "unit test" and list(doc["devices"]) == ["AVP", "MQ3"]  # sorted
    assert "t_reference = t_device + time_offset_s" in doc["convention"]
    back, source = read_calibration(tmp_path)
    assert source == "unit test" and set(back) == {"MQ3", "AVP"}
    m = back["MQ3"]
    np.testing.assert_array_equal(m.extrinsic, X)
    np.testing.assert_array_equal(m.lever_arm_translation_only_m, [0.02, 0.07, -0.13])
    assert m.time_offset_s == 0.2649 and m.info == {"method": "m", "rmse_m": 0.003}
    np.testing.assert_array_equal(m.lever_arm_m, X[:3, 3])
    # an overwrite replaces the file (no stale devices)
    write_calibration(tmp_path, {"AVP": ext["AVP"]}, "again")
    assert set(read_calibration(tmp_path)[0]) == {"AVP"}


def test_read_calibration_refuses_a_broken_entry(tmp_path):
    (tmp_path / CALIBRATION_FILE).write_text(json.dumps({"devices": {"MQ3": {"extrinsic": [[1, 0], [0, 1]]}}}))
    with pytest.raises(FormatError, match="4x4"):
        read_calibration(tmp_path)
