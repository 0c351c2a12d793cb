"""Dataset discovery on a synthetic tree with the authors' spellings and the canonical ones."""

import pytest
from _io_testlib import random_imu, random_traj

from xrlab import FormatError
from xrlab import io
from xrlab.io.dataset import device_id, parse_recording_name


def _trial(root, name, gt=(), xr=(), sensor=False, orb=False, extra=()):
    d = root / name / "data0"
    tr = random_traj(n=10)
    for dev in gt:
        io.write_vicon_csv(d / "gt" / f"{dev}_2024_01_31_13_00_50.csv", tr)
    for dev in xr:
        if dev.startswith("AppleVisionPro"):
            io.write_arkit_csv(d / "xr" / f"{dev}_2024_01_31_13_00_50.csv", tr)
        else:
            io.write_unity_csv(d / "xr" / f"{dev}_2024_01_31_13_00_50.csv", tr)
    if orb:
        io.write_tum(d / "xr" / "ORB_traj.csv", tr)
        io.write_tum(d / "gt" / "gt_ORB.csv", tr)
        (d / "xr" / "ORB_log.csv").write_text("TimeStamp,TrackMode\n")
    if sensor:
        io.write_realsense_imu(d / "sensor" / "imu" / "data.csv", random_imu())
        names = io.write_camera_list(d / "sensor" / "cam0.csv", tr.timestamps, "cam0")
        io.write_camera_list(d / "sensor" / "cam1.csv", tr.timestamps, "cam1")
        (d / "sensor" / "cam0").mkdir()
        for n in names[:2]:
            (d / "sensor" / "cam0" / n).write_bytes(b"")
    for rel in extra:
        (d / rel).parent.mkdir(parents=True, exist_ok=True)
        (d / rel).write_text("x")
    return d


@pytest.fixture
def tree(tmp_path):
    root = tmp_path / "ds"
    _trial(root, "S1_Petrol_Featurerich_50", gt=["AppleVisionPro", "MetaQuest3", "XReal2Ultra"],
           xr=["AppleVisionPro", "MetaQuest3", "XReal2Ultra"], sensor=True, orb=True,
           extra=["MetaQuest3_error.csv", "merge_result.csv", "merge_result_filled.csv", "orb_combined.csv",
                  "MetaQuest3.png", "xr/MetaQuest3_2024_01_31_13_00_50_updated.csv", "truth.json"])
    _trial(root, "S2_Rotation_Featureless_75", gt=["AppleVisionPro1", "Hololens2", "MagicLeap2"],
           xr=["AppleVisionPro1", "HoloLens2", "MagicLeap2"])
    _trial(root, "S2_Side_FL_50", xr=["MagicLeap2"])
    _trial(root, "S1_Shift_FeatureRich_75", xr=["MetaQuest3"])  # canonical spelling
    _trial(root, "AVPGT_Inspect_FeatureRich_75", gt=["AppleVisionPro", "XReal2Ultra"],
           xr=["AppleVisionPro", "XReal2Ultra"])
    _trial(root, "Calib_MetaQuest3", gt=["MetaQuest3"], xr=["MetaQuest3"])
    (root / "notes").mkdir()
    (root / "S1_Walk_FR_50" / "data0").mkdir(parents=True)
    (root / "calibration.json").write_text("{}")
    return root


def test_discover(tree):
    recs = io.discover(tree)
    assert [r.kind for r in recs] == ["scenario"] * 4 + ["case_study", "calibration"]
    by = {r.name: r for r in recs}
    s1 = by["S1_Petrol_Featurerich_50"]
    assert (s1.group, s1.motion, s1.environment, s1.pace_bpm, s1.trial, s1.scenario_id) == \
        ("S1", "patrol", "featurerich", 50, "data0", "P-FR-50")
    assert s1.devices == ["AVP", "MQ3", "ORB3", "XR2U"] and sorted(s1.gt_files) == ["AVP", "MQ3", "ORB3", "XR2U"]
    assert s1.device_files["ORB3"].name == "ORB_traj.csv" and s1.gt_files["ORB3"].name == "gt_ORB.csv"
    assert s1.orb_log.name == "ORB_log.csv" and s1.imu.name == "data.csv"
    assert s1.cam0.name == "cam0.csv" and s1.cam1.name == "cam1.csv" and s1.cam0_dir.is_dir()
    assert s1.truth.name == "truth.json" and s1.calibration == tree / "calibration.json"
    assert sorted(p.name for p in s1.ignored) == sorted(
        ["MetaQuest3_error.csv", "merge_result.csv", "merge_result_filled.csv", "orb_combined.csv",
         "MetaQuest3.png", "MetaQuest3_2024_01_31_13_00_50_updated.csv"])
    s2 = by["S2_Rotation_Featureless_75"]
    assert s2.scenario_id == "R-FL-75" and s2.devices == ["AVP", "HL2", "ML2"] and s2.group == "S2"
    assert by["S2_Side_FL_50"].scenario_id == "S-FL-50"
    assert by["S1_Shift_FeatureRich_75"].motion == "shift"
    cs = by["AVPGT_Inspect_FeatureRich_75"]
    assert cs.group is None and cs.scenario_id == "I-FR-75" and cs.devices == ["AVP", "XR2U"]
    cal = by["Calib_MetaQuest3"]
    assert cal.device == "MQ3" and cal.motion is None and cal.devices == ["MQ3"]
    skipped = {p.name: why for p, why in recs.skipped}
    assert "notes" in skipped and "S1_Walk_FR_50" in skipped and "motion 'Walk'" in skipped["S1_Walk_FR_50"]
    assert recs.calibration == tree / "calibration.json"


def test_discovered_files_read_with_the_right_frames(tree):
    recs = io.discover(tree)
    s1 = recs[0]
    for dev, f in s1.device_files.items():
        tr = io.read(f, format=s1.device_format(dev))
        assert tr.frame == {"AVP": "arkit", "ORB3": "unknown"}.get(dev, "unity")
        assert io.detect_format(f)[0] == s1.device_format(dev)
    for dev, f in s1.gt_files.items():
        assert io.read(f).frame == "vicon"
    imu, rep = io.read_imu(s1.imu)
    assert imu.frame == "realsense"
    fl, _ = io.read_camera_list(s1.cam0)
    assert len(fl.missing_files()) == len(fl) - 2


def test_strict_and_errors(tree, tmp_path):
    with pytest.raises(FormatError, match="S1_Walk_FR_50.*motion 'Walk'"):
        io.discover(tree, strict=True)
    empty = tmp_path / "empty"
    (empty / "stuff").mkdir(parents=True)
    with pytest.raises(FormatError, match="no recording folders.*S1_Patrol_FeatureRich_50"):
        io.discover(empty)
    with pytest.raises(FormatError, match="expected 4"):
        parse_recording_name("S1_Patrol_50")
    with pytest.raises(FormatError, match="unknown device"):
        parse_recording_name("Calib_Vive")
    assert device_id("HoloLens2") == device_id("Hololens2") == "HL2"
    assert device_id("AppleVisionPro1") == "AVP" and device_id("gt_ORB") == "ORB3"


def test_datasets_subfolder_and_table(tree, tmp_path):
    outer = tmp_path / "authors"
    outer.mkdir()
    tree.rename(outer / "Datasets")
    recs = io.discover(outer)
    assert len(recs) == 6
    df = io.recordings_table(outer)
    assert len(df) == 6 and str(df["pace_bpm"].dtype) == "Int64"
    assert df.loc[0, "devices"] == "AVP,MQ3,ORB3,XR2U"
    tidy = io.recordings_table(recs, per_device=True)
    row = tidy[(tidy.scenario_id == "P-FR-50") & (tidy.device == "MQ3")].iloc[0]
    assert row.device_format == "unity" and row.gt_file.name.startswith("MetaQuest3_")
    assert set(tidy[tidy.kind == "scenario"].device) == {"AVP", "MQ3", "XR2U", "ORB3", "HL2", "ML2"}
    # one row per (recording, device): 11 in the five scenario/case-study folders, 1 calibration run
    assert tidy.groupby("scenario_id").size().to_dict() == {"P-FR-50": 4, "S-FR-75": 1, "R-FL-75": 3, "S-FL-50": 1,
                                                            "I-FR-75": 2}
    assert len(tidy) == 12 and tidy.scenario_id.isna().sum() == 1 and tidy.kind.value_counts().to_dict() == {
        "scenario": 9, "case_study": 2, "calibration": 1}


def test_two_logs_of_one_device_are_neither_used_and_named(tmp_path):
    """Two app sessions of the MQ3 in xr/ (and, elsewhere, two Vicon files in gt/): no guess."""
    root = tmp_path / "ds"
    d = _trial(root, "S1_Petrol_Featurerich_50", gt=["MetaQuest3", "XReal2Ultra"], xr=["MetaQuest3", "XReal2Ultra"])
    io.write_unity_csv(d / "xr" / "MetaQuest3_2024_01_31_14_10_00.csv", random_traj(n=10))
    e = _trial(root, "S1_Rotation_Featurerich_50", gt=["MetaQuest3"], xr=["MetaQuest3"])
    io.write_vicon_csv(e / "gt" / "MetaQuest3_2024_01_31_14_10_00.csv", random_traj(n=10))
    patrol, rotate = sorted(io.discover(root), key=lambda r: r.name)
    assert sorted(patrol.device_files) == ["XR2U"] and sorted(patrol.gt_files) == ["MQ3", "XR2U"]
    assert [f.name for f in patrol.duplicates["MQ3"]] == ["MetaQuest3_2024_01_31_13_00_50.csv",
                                                          "MetaQuest3_2024_01_31_14_10_00.csv"]
    why = patrol.duplicate_reason("MQ3")
    assert "2 device logs for MQ3 in xr/ (MetaQuest3_2024_01_31_13_00_50.csv, MetaQuest3_2024_01_31_14_10_00.csv)" in why
    assert "move the other(s) out of the recording" in why and str(patrol.path) in why
    assert patrol.duplicate_reason("XR2U") is None and patrol.skipped == []
    assert rotate.gt_files == {} and sorted(rotate.device_files) == ["MQ3"]
    assert "2 ground-truth files for MQ3 in gt/" in rotate.duplicate_reason("MQ3")
    assert io.recordings_table(root)["duplicates"].tolist() == ["MQ3", "MQ3"]
    with pytest.raises(FormatError, match="2 (device logs|ground-truth files) for MQ3"):
        io.discover(root, strict=True)


def test_three_copies_in_both_folders_are_all_named(tmp_path):
    d = _trial(tmp_path / "ds", "Calib_MetaQuest3", gt=["MetaQuest3"], xr=["MetaQuest3"])
    for folder, write in (("xr", io.write_unity_csv), ("gt", io.write_vicon_csv)):
        for stamp in ("14_00_00", "15_00_00"):
            write(d / folder / f"MetaQuest3_2024_01_31_{stamp}.csv", random_traj(n=10))
    (rec,) = io.discover(tmp_path / "ds")
    assert rec.device_files == rec.gt_files == {} and len(rec.duplicates["MQ3"]) == 6
    why = rec.duplicate_reason("MQ3")
    assert "3 device logs for MQ3 in xr/" in why and "3 ground-truth files for MQ3 in gt/" in why
