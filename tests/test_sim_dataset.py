"""The generated dataset: layout, formats, readers, determinism (short trials)."""

import hashlib
import json

import numpy as np
import pytest

from xrlab import io
from xrlab.sim import generate_dataset
from xrlab.sim.generate import MANIFEST, generate_recording
from xrlab.sim.rig import FILE_NAMES
from xrlab.sim.specs import select_specs

SCEN = ["S1_Rotation_Featurerich_50", "S2_Petrol_Featureless_75"]


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    root = tmp_path_factory.mktemp("sim")
    generate_dataset(root, seed=3, duration_s=8.0, frames="sample", sample_every_s=3.0, scenarios=SCEN,
                     include_case_study=False, include_calibration=False, progress=False, executor="serial")
    for spec in select_specs(include_case_study=True, include_calibration=True, scenarios=[]):
        if spec.name in ("AVPGT_Inspect_Featurerich_50", "Calib_MetaQuest3"):
            generate_recording(spec, root, seed=3, duration_s=8.0)
    return root


def _digest(root):
    out = {}
    for p in sorted(root.rglob("*")):
        if p.is_file() and p.name != MANIFEST:
            out[str(p.relative_to(root))] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def test_discovery_finds_every_kind(small):
    recs = io.discover(small)
    kinds = {(r.kind, r.name) for r in recs}
    assert ("scenario", "S1_Rotation_Featurerich_50") in kinds
    assert ("scenario", "S2_Petrol_Featureless_75") in kinds
    assert ("case_study", "AVPGT_Inspect_Featurerich_50") in kinds
    assert ("calibration", "Calib_MetaQuest3") in kinds
    for r in recs:
        assert r.trial == "data0" and r.truth is not None and not r.skipped
    s2 = next(r for r in recs if r.name == "S2_Petrol_Featureless_75")
    assert set(s2.devices) == {"AVP", "HL2", "ML2", "ORB3"} and set(s2.gt_files) == {"AVP", "HL2", "ML2", "ORB3"}
    assert s2.imu and s2.cam0 and s2.cam1 and s2.orb_log


def test_every_file_reads_with_the_io_readers(small):
    for r in io.discover(small):
        truth = json.loads(r.truth.read_text())
        for dev, path in r.gt_files.items():
            t = io.read(path)
            assert t.meta["load_report"].refused_total == 0
            if dev != "ORB3":
                assert t.frame == "vicon" and path.name.startswith(FILE_NAMES[dev] + "_")
                assert 0.0095 < np.median(np.diff(t.timestamps)) < 0.0105  # 100 Hz
        for dev, path in r.device_files.items():
            t = io.read(path)
            assert t.meta["load_report"].refused_total == 0
            if dev == "AVP":
                assert t.frame == "arkit" and path.read_text().startswith("timestamp pos_x pos_y pos_z qua_1")
            elif dev != "ORB3":
                assert t.frame == "unity" and path.read_text().startswith("timestamp,pos_x,pos_y,pos_z,qua_1")
                assert truth["devices"][dev]["world_convention"] == "unity"
            # timestamps are mocap epoch seconds
            assert abs(t.timestamps[0] - truth["epoch_s"]) < 5
        if r.imu:
            imu, _ = io.read_imu(r.imu)
            assert imu.frame == "realsense" and 190 < imu.rate < 210
        if r.cam0:
            frames, _ = io.read_camera_list(r.cam0)
            n_png = len(list((r.path / "sensor" / "cam0").glob("*.png")))
            assert n_png == truth["realsense"]["frames_rendered"] > 0
            assert len(frames) == truth["realsense"]["n_frames"]
            assert len(frames.missing_files()) == len(frames) - n_png
            import cv2

            img = cv2.imread(str(next((r.path / "sensor" / "cam1").glob("*.png"))), cv2.IMREAD_UNCHANGED)
            assert img.shape == (480, 640) and img.dtype == np.uint8
        if r.orb_log:
            log, _ = io.read_orb_log(r.orb_log)
            cols = {"TimeStamp", "TrackMode", "PX", "QW", "Brightness", "Contrast", "Entropy", "Laplacian",
                    "MatchedInlier", "NumberKeyPoints", "ACCx", "AngVelz"}
            assert cols <= set(log.table.columns)
            assert len(log.trajectory) == int((log.table.TrackMode == 2).sum())
            orb_traj = io.read(r.device_files["ORB3"])
            np.testing.assert_allclose(orb_traj.timestamps, log.trajectory.timestamps)


def test_unity_logs_are_left_handed_and_convert_back(small):
    """A Unity log mirrored z -> -z is a rigid motion of the true device trajectory."""
    from xrlab.analysis import study
    from xrlab.analysis.extrinsics import authors_extrinsics
    from xrlab.core.associate import associate
    from xrlab.core.rotations import umeyama

    r = next(r for r in io.discover(small) if r.name == "S1_Rotation_Featurerich_50")
    for dev in ("MQ3", "AVP"):
        ref, est = study.prepare_pair(study.read_device(r, dev), dev, authors_extrinsics(), study.AUTHORS)
        a, b = associate(ref, est, max_diff=0.05)
        R, t, _ = umeyama(b.positions, a.positions)
        assert np.linalg.det(R) > 0.999
        resid = np.linalg.norm(b.positions @ R.T + t - a.positions, axis=1)
        assert resid.mean() < 0.03  # cm-level tracking error, not a mirror image


def test_truth_json_holds_the_injected_values(small):
    r = next(r for r in io.discover(small) if r.name == "S2_Petrol_Featureless_75")
    truth = json.loads(r.truth.read_text())
    for dev in ("AVP", "HL2", "ML2"):
        d = truth["devices"][dev]
        assert len(d["lever_arm_m"]) == 3 and np.asarray(d["T_marker_device"]).shape == (4, 4)
        assert -0.03 < d["sync_residual_mean_s"] < 0.01
    assert truth["devices"]["HL2"]["latency_s"] > 0.02  # HL2 lags (paper 5.1)
    rs = truth["realsense"]
    assert rs["frames_mode"] == "sample" and -0.15 < rs["orb_time_shift_s"] < 0.05
    assert truth["seed"] == 3 and truth["duration_s"] == 8.0


def test_generation_is_deterministic_across_workers(small, tmp_path):
    generate_dataset(tmp_path, seed=3, duration_s=8.0, frames="sample", sample_every_s=3.0, scenarios=SCEN,
                     include_case_study=False, include_calibration=False, progress=False, executor=2)
    a = {k: v for k, v in _digest(small).items() if k.split("/")[0] in SCEN}
    b = _digest(tmp_path)
    assert a == b and len(a) > 20


def test_another_seed_changes_the_data(small, tmp_path):
    spec = select_specs(scenarios=["S1_Rotation_Featurerich_50"], include_case_study=False,
                        include_calibration=False)[0]
    generate_recording(spec, tmp_path, seed=4, duration_s=8.0, frames="none")
    f = "S1_Rotation_Featurerich_50/data0/xr"
    assert sorted(p.read_bytes() for p in (tmp_path / f).iterdir()) != \
        sorted(p.read_bytes() for p in (small / f).iterdir())
    assert not (tmp_path / "S1_Rotation_Featurerich_50/data0/sensor/cam0").exists()  # frames="none"


def test_frames_mode_does_not_change_trajectories(small, tmp_path):
    spec = select_specs(scenarios=["S2_Petrol_Featureless_75"], include_case_study=False,
                        include_calibration=False)[0]
    generate_recording(spec, tmp_path, seed=3, duration_s=8.0, frames="none")
    for sub in ("xr/ORB_traj.csv", "gt/gt_ORB.csv", "sensor/imu/data.csv", "sensor/cam0.csv"):
        p = f"S2_Petrol_Featureless_75/data0/{sub}"
        assert (tmp_path / p).read_bytes() == (small / p).read_bytes(), sub


def test_case_study_has_both_devices_on_the_rig(small):
    r = next(r for r in io.discover(small) if r.kind == "case_study")
    truth = json.loads(r.truth.read_text())
    assert set(r.devices) == {"AVP", "XR2U"} and set(r.gt_files) == {"AVP", "XR2U"}
    T = np.asarray(truth["case_study"]["T_avpdevice_xr2udevice_internal"])
    assert np.linalg.norm(T[:3, 3]) == pytest.approx(np.linalg.norm([0.010, 0.094, -0.060]))
    assert truth["case_study"]["shared_weight"] > 0  # inspect: shared errors


def test_cli_simulate(tmp_path, capsys):
    from xrlab.cli import main

    rc = main(["simulate", "--out", str(tmp_path), "--duration", "4", "--frames", "none", "--quiet",
               "--scenario", "Side_Featurerich_75", "--group", "S1", "--no-case-study", "--no-calibration"])
    assert rc == 0
    assert (tmp_path / "S1_Side_Featurerich_75" / "data0" / "truth.json").is_file()
    assert json.loads((tmp_path / MANIFEST).read_text())["recordings"] == ["S1_Side_Featurerich_75"]
    assert main(["simulate", "--out", str(tmp_path), "--scenario", "Walk_Featurerich_50", "--quiet"]) == 2
    assert main(["simulate", "--out", str(tmp_path), "--duration", "-3", "--quiet"]) == 2
    assert "unknown name" in capsys.readouterr().err
