"""The real recordings under ``real_dir`` load (or are refused precisely), with the counts
their quirks imply, and their formats are detected."""

import numpy as np
import pytest

from xrlab import io

pytestmark = pytest.mark.real

Q = "quest_head_trajectory/data/experiments"
TUM_PAIRS = [f"{Q}/linked_tum_paper_manual/traj1_cut/traj1_{k}_cut.txt"
             for k in ("tool1_gt", "tool2_gt", "quest2_to_tool1", "quest_pro_to_tool1")] + \
            [f"{Q}/linked_tum_paper_manual/traj2_results_cut/traj2_{k}_cut.txt"
             for k in ("tool1_gt", "tool2_gt", "quest2_to_tool1", "quest_pro_to_tool1")]
EUROC_TUM = ["euroc_vio/groundtruth/MH_01_easy.txt", "euroc_vio/groundtruth/V2_01_easy.txt",
             "euroc_vio/results/euroc_mono_stereo/laptop/vio_mono/laptop_vio_mono_MH_01/stamped_traj_estimate.txt",
             "euroc_vio/results/euroc_mono_stereo/laptop/vio_stereo/laptop_vio_stereo_V2_01/stamped_traj_estimate.txt",
             "euroc_vio/results/euroc_vislam_mono/laptop/vislam_rp/laptop_vislam_rp_MH_04/stamped_groundtruth.txt",
             "euroc_vio/results/euroc_vislam_mono/laptop/vislam_rp/laptop_vislam_rp_MH_04/stamped_traj_estimate0.txt",
             "euroc_vio/results/euroc_vislam_mono/laptop/vislam_ba/laptop_vislam_ba_V1_02/stamped_ba_estimate1.txt"]

DETECT = {
    f"{Q}/quest2/center_eye_data/calib.txt": "unity-ticks",
    f"{Q}/quest_pro/center_eye_data/calib.txt": "unity-ticks",
    f"{Q}/quest2/hand_eye_calib_input_data/calib_tool.csv": "csv",
    f"{Q}/quest2/hand_eye_calib_input_data/calib_unity.csv": "csv",
    f"{Q}/quest2/tcp_bags/calib.bag": "bag",
    f"{Q}/quest_pro/tcp_bags/calib.bag": "bag",
    "euroc_mh01_imu/mav0/imu0/data.csv": "euroc-imu",
    "euroc_mh01_imu/mav0/leica0/data.csv": "euroc-leica",
    **{p: "tum" for p in TUM_PAIRS + EUROC_TUM},
}


def _n_lines(path):
    raw = path.read_bytes()
    return raw.count(b"\n") + (0 if raw.endswith(b"\n") or not raw else 1)


@pytest.mark.parametrize("rel", sorted(DETECT))
def test_detect_real(real_dir, rel):
    name, reason = io.detect_format(real_dir / rel)
    assert name == DETECT[rel], reason
    assert "->" in reason


@pytest.mark.parametrize("rel", TUM_PAIRS + EUROC_TUM)
def test_tum_real(real_dir, rel):
    p = real_dir / rel
    tr, rep = io.read_with_report(p)
    rep.check()
    assert rep.lines_total == _n_lines(p)
    assert rep.refused_total == 0 and rep.data_lines_kept == rep.lines_total - rep.header
    assert tr.meta["format"] == "tum" and len(tr) > 100


@pytest.mark.parametrize("dev,n_rows", [("quest2", 16869), ("quest_pro", 16514)])
def test_quest_raw_ticks(real_dir, dev, n_rows):
    p = real_dir / Q / dev / "center_eye_data" / "calib.txt"
    tr, rep = io.read_unity_ticks(p)
    rep.check()
    assert rep.lines_total == _n_lines(p) == n_rows + 1
    assert rep.refused == {"truncated_last_line": 1} and rep.examples["truncated_last_line"] == [n_rows + 1]
    assert len(tr) == n_rows and tr.frame == "unity"
    assert tr.meta["time_column"] == "ticks_b"
    bag, _ = io.read(real_dir / Q / dev / "tcp_bags" / "calib.bag"), None
    # the chosen clock is the robot's UTC clock: the runs overlap within a minute
    assert abs(tr.timestamps[0] - bag.timestamps[0]) < 60 and abs(tr.timestamps[-1] - bag.timestamps[-1]) < 60
    if dev == "quest_pro":
        assert rep.repaired["ticks_disagree"] == n_rows
        assert tr.meta["ticks_a_minus_b_s"] == pytest.approx(3600.0, abs=1e-3)
    else:
        assert "ticks_disagree" not in rep.repaired


def test_quest_raw_matches_handeye_input(real_dir):
    """calib_unity.csv is the raw log re-timed from 0 s: same poses, same spacing to the
    millisecond (its times come from the log's millisecond date fields, not from the ticks)."""
    raw, _ = io.read_unity_ticks(real_dir / Q / "quest2/center_eye_data/calib.txt")
    csv, rep = io.read_named_csv(real_dir / Q / "quest2/hand_eye_calib_input_data/calib_unity.csv")
    assert rep.header == 1 and len(csv) == len(raw)
    np.testing.assert_allclose(csv.positions, raw.positions, atol=1e-6)
    np.testing.assert_allclose(np.diff(csv.timestamps), np.diff(raw.timestamps), atol=1.01e-3)


def test_quest_tool_csv_and_bag(real_dir):
    tool, rep = io.read_with_report(real_dir / Q / "quest2/hand_eye_calib_input_data/calib_tool.csv")
    assert rep.lines_total == 7654 and rep.data_lines_kept == 7653 and rep.header == 1
    bag, brep = io.read_with_report(real_dir / Q / "quest2/tcp_bags/calib.bag")
    assert brep.lines_total == brep.data_lines_kept == 7653
    assert bag.meta["topic"] == "/my_ur5e/endeffpos"
    np.testing.assert_allclose(tool.positions, bag.positions, atol=1e-12)
    pro, prep = io.read_with_report(real_dir / Q / "quest_pro/tcp_bags/calib.bag")
    assert prep.data_lines_kept == 7405


def test_euroc_mangled_imu(real_dir):
    p = real_dir / "euroc_mh01_imu/mav0/imu0/data.csv"
    imu, rep = io.read_imu(p)
    rep.check()
    assert rep.lines_total == 36828
    assert rep.header == 1 and rep.blank == 2
    assert rep.refused == {"junk_after_data": 5}
    assert rep.repaired["scientific_ns"] == rep.data_lines_kept == len(imu) == 36820
    assert imu.rate == pytest.approx(200.0, rel=1e-3)
    # 15 significant digits: stamps are multiples of 10 us
    ns = np.round((imu.timestamps - 1403636000) * 1e5)
    np.testing.assert_allclose((imu.timestamps - 1403636000) * 1e5, ns, atol=1e-2)
    assert np.median(np.linalg.norm(imu.accel, axis=1)) == pytest.approx(9.81, abs=0.3)  # m/s², at rest ~g
    assert np.abs(imu.gyro).max() < 10  # rad/s


def test_euroc_leica(real_dir):
    tr, rep = io.read_with_report(real_dir / "euroc_mh01_imu/mav0/leica0/data.csv")
    assert rep.lines_total == 3100 and rep.data_lines_kept == 3099 and rep.header == 1
    assert tr.meta["position_only"] is True
    assert 18 < 1 / np.median(np.diff(tr.timestamps)) < 22  # about 20 Hz


def test_euroc_gt_overlaps_imu(real_dir):
    gt = io.read(real_dir / "euroc_vio/groundtruth/MH_01_easy.txt")
    imu, _ = io.read_imu(real_dir / "euroc_mh01_imu/mav0/imu0/data.csv")
    assert imu.timestamps[0] < gt.timestamps[0] and gt.timestamps[-1] < imu.timestamps[-1]
