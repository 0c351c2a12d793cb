"""``xrlab drift`` through xrlab.cli.main: the JSON layout, the labels, the options' validation."""

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import xrlab
from xrlab.cli import main
from xrlab.core.drift import segment_drift, subtrajectory_drift
from xrlab.core.associate import associate_by_index
from _close import assert_nested_close

KEYS = ["n", "t_err_pct", "r_err_deg_per_m", "lengths"]


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def kitti_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("drift_cli")
    rng = np.random.default_rng(0)
    n = 600
    t = np.arange(n) * 0.1
    yaw = np.cumsum(rng.normal(0, 0.03, n))
    p = np.cumsum(np.column_stack([0.5 * np.cos(yaw), 0.5 * np.sin(yaw), 0 * t]) * 0.1, 0)
    R = Rotation.from_euler("z", yaw[:, None]).as_matrix()
    pe = p + np.cumsum(rng.normal(0, 0.002, (n, 3)), 0)
    Re = Rotation.from_rotvec(np.cumsum(rng.normal(0, 0.001, (n, 3)), 0)).as_matrix() @ R
    files = []
    for name, P, RR in (("gt", p, R), ("est", pe, Re)):
        f = d / f"{name}.txt"
        np.savetxt(f, np.concatenate([RR, P[:, :, None]], axis=2).reshape(n, 12), fmt="%.12e")
        files.append(f)
    return files


def test_json_layout_and_labels_as_given(capsys, kitti_files):
    gt, est = kitti_files
    code, out, err = run(capsys, "drift", gt, est, "--lengths", "0.50,1,2.0", "--step-frames", "5", "--json")
    assert code == 0
    d = json.loads(out)
    assert list(d) == KEYS and list(d["lengths"]) == ["0.50", "1", "2.0"]
    assert all(list(v) == ["n", "t_err_pct", "r_err_deg_per_m"] for v in d["lengths"].values())
    ref, e = associate_by_index(xrlab.read(gt, "kitti"), xrlab.read(est, "kitti"))
    want = segment_drift(ref, e, lengths=[0.5, 1, 2], step_frames=5).summary(["0.50", "1", "2.0"])
    assert_nested_close(d, want)
    assert "by frame" in err and "segments:" in err


def test_defaults_kitti_words_float32_and_text(capsys, kitti_files):
    gt, est = kitti_files
    code, out, _ = run(capsys, "drift", gt, est, "--json")
    assert code == 0 and list(json.loads(out)["lengths"]) == ["0.5", "1", "2", "3", "5"]
    code, out, err = run(capsys, "drift", gt, est, "--lengths", "kitti", "--json")
    assert code == 2 and out == "" and "no segment" in err          # a 30 m walk has no 100 m segment
    code, out, _ = run(capsys, "drift", gt, est, "--lengths", "5,10", "--float32", "--json")
    ref, e = associate_by_index(xrlab.read(gt, "kitti"), xrlab.read(est, "kitti"))
    assert_nested_close(json.loads(out), segment_drift(ref, e, lengths=[5, 10], dtype="float32").summary(["5", "10"]))
    code, out, _ = run(capsys, "drift", gt, est, "--lengths", "1,2")
    assert code == 0 and "t_err" in out and "deg/m" in out


def test_rpg_method(capsys, kitti_files):
    gt, est = kitti_files
    code, out, _ = run(capsys, "drift", gt, est, "--method", "rpg", "--gravity-axis", "z", "--json")
    assert code == 0
    ref, e = associate_by_index(xrlab.read(gt, "kitti"), xrlab.read(est, "kitti"))
    res = subtrajectory_drift(ref, e, gravity_axis="z")
    assert_nested_close(json.loads(out), res.stats)


@pytest.mark.parametrize("argv,msg", [
    (["--lengths", "0,1"], "positive"),
    (["--lengths", "1,inf"], "not a number"),
    (["--lengths", "1,abc"], "not a number"),
    (["--lengths", "1,1.0"], "twice"),
    (["--lengths", ""], "not a number"),
    (["--step-frames", "0"], "positive integer"),
    (["--step-frames", "2.5"], "positive integer"),
    (["--step-frames", "x"], "positive integer"),
    (["--method", "rpg", "--step-frames", "3"], "kitti only"),
    (["--method", "rpg", "--float32"], "kitti only"),
])
def test_bad_options_exit_2_with_one_message(capsys, kitti_files, argv, msg):
    gt, est = kitti_files
    code, out, err = run(capsys, "drift", gt, est, *argv)
    assert code == 2 and out == ""
    lines = [ln for ln in err.splitlines() if ln.startswith("xrlab drift: error:")]
    assert len(lines) == 1 and msg in lines[0]
    assert "Traceback" not in err


def test_missing_file(capsys, kitti_files, tmp_path):
    code, out, err = run(capsys, "drift", tmp_path / "nope.txt", kitti_files[1])
    assert code == 2 and "not found" in err


def test_room_word_with_rpg_means_room_lengths(capsys, kitti_files):
    gt, est = kitti_files
    code, out, _ = run(capsys, "drift", gt, est, "--method", "rpg", "--gravity-axis", "z", "--lengths", "room", "--json")
    assert code == 0 and list(json.loads(out)["lengths"]) == ["0.5", "1", "2", "3", "5"]
