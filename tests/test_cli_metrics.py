"""``xrlab ape`` / ``xrlab rpe`` through xrlab.cli.main and once as a subprocess, against evo."""

import copy
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from xrlab.cli import main

QUEST = "quest_head_trajectory/data/experiments/linked_tum_paper_manual/traj1_cut"
KEYS = ["n", "rmse", "mean", "median", "std", "min", "max", "sse"]
#: ``xrlab ape --json`` adds the share of the reference that was tracked (xrlab.core.coverage)
APE_KEYS = KEYS + ["completion"]


@pytest.fixture(scope="module")
def pair(real_dir):
    d = os.path.join(real_dir, QUEST)
    return os.path.join(d, "traj1_tool1_gt_cut.txt"), os.path.join(d, "traj1_quest2_to_tool1_cut.txt")


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def evo_stats(gt, est, kind, align=None, **kw):
    from evo.core import metrics, sync
    from evo.tools import file_interface

    a = file_interface.read_tum_trajectory_file(gt)
    b = file_interface.read_tum_trajectory_file(est)
    a, b = sync.associate_trajectories(a, b, max_diff=kw.pop("max_diff", 0.01))
    if align:
        b = copy.deepcopy(b)
        b.align(a, correct_scale=align == "sim3")
    m = metrics.APE(kw["rel"]) if kind == "ape" else metrics.RPE(
        kw["rel"], kw["delta"], kw["unit"], 0.1, kw.get("all_pairs", False))
    m.process_data((a, b))
    return m.get_all_statistics(), len(m.error)


def assert_same(js, evo, n):
    assert list(js) in (KEYS, APE_KEYS) and js["n"] == n
    for k, v in evo.items():
        assert js[k] == pytest.approx(v, rel=1e-9, abs=1e-15), k


@pytest.mark.evo
@pytest.mark.timeout(120)
def test_ape_json_equals_evo(capsys, pair):
    from evo.core.metrics import PoseRelation

    gt, est = pair
    code, out, err = run(capsys, "ape", gt, est, "--align", "se3", "--json")
    assert code == 0
    assert out.count("\n") == 1
    js = json.loads(out)
    assert_same(js, *evo_stats(gt, est, "ape", "se3", rel=PoseRelation.translation_part))
    assert "format tum" in err and "association:" in err   # the detected format is said on stderr
    code, out, _ = run(capsys, "ape", gt, est, "--align", "sim3", "--relation", "angle_deg", "--json")
    assert code == 0
    assert_same(json.loads(out), *evo_stats(gt, est, "ape", "sim3", rel=PoseRelation.rotation_angle_deg))


@pytest.mark.evo
@pytest.mark.timeout(120)
def test_rpe_json_equals_evo(capsys, pair):
    from evo.core.metrics import PoseRelation, Unit

    gt, est = pair
    code, out, _ = run(capsys, "rpe", gt, est, "--align", "se3", "--delta", "0.1", "--delta-unit", "m",
                       "--all-pairs", "--relation", "point_distance", "--json")
    assert code == 0
    assert_same(json.loads(out), *evo_stats(gt, est, "rpe", "se3", rel=PoseRelation.point_distance,
                                            delta=0.1, unit=Unit.meters, all_pairs=True))
    code, out, _ = run(capsys, "rpe", gt, est, "--delta", "1", "--delta-unit", "f", "--json")
    assert code == 0
    assert_same(json.loads(out), *evo_stats(gt, est, "rpe", rel=PoseRelation.translation_part,
                                            delta=1, unit=Unit.frames))


@pytest.mark.evo
@pytest.mark.timeout(120)
def test_subprocess_python_m_xrlab(pair):
    from evo.core.metrics import PoseRelation

    gt, est = pair
    p = subprocess.run([sys.executable, "-m", "xrlab", "ape", gt, est, "--align", "se3", "--json"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert_same(json.loads(p.stdout), *evo_stats(gt, est, "ape", "se3", rel=PoseRelation.translation_part))


def test_table_output_and_offset_sign(capsys, pair, tmp_path):
    gt, est = pair
    code, out, _ = run(capsys, "ape", gt, est, "--align", "se3")
    assert code == 0 and "APE w.r.t. trans (m)" in out and "rmse" in out
    base = run(capsys, "ape", gt, est, "--align", "se3", "--json")[1]
    # the same estimate on a clock 1000 s ahead: --offset -1000 (t_ref = t_est + offset) restores it
    rows = np.loadtxt(est)
    rows[:, 0] += 1000.0
    shifted = tmp_path / "est_shifted.txt"
    np.savetxt(shifted, rows, fmt="%.9f", delimiter=" ")
    code, out, _ = run(capsys, "ape", gt, str(shifted), "--align", "se3", "--offset", "-1000", "--json",
                       "--est-format", "tum")
    assert code == 0
    a, b = json.loads(base), json.loads(out)
    assert a["n"] == b["n"] and b["rmse"] == pytest.approx(a["rmse"], rel=1e-6)
    # without the offset nothing matches: a clear error and exit 2
    code, _, err = run(capsys, "ape", gt, str(shifted))
    assert code == 2 and "do not overlap" in err and "offset" in err


def write_kitti(path, n, seed):
    rng = np.random.default_rng(seed)
    rows = np.zeros((n, 12))
    rows[:, [0, 5, 10]] = 1.0
    rows[:, [3, 7, 11]] = np.cumsum(rng.normal(0, 0.1, (n, 3)), axis=0)
    np.savetxt(path, rows, fmt="%.9f")


def test_kitti_pairs_by_index(capsys, tmp_path):
    a, b, c = tmp_path / "a.txt", tmp_path / "b.txt", tmp_path / "c.txt"
    write_kitti(a, 50, 0)
    write_kitti(b, 50, 1)
    write_kitti(c, 40, 2)
    code, out, err = run(capsys, "rpe", str(a), str(b), "--ref-format", "kitti", "--est-format", "kitti",
                         "--json")
    assert code == 0 and json.loads(out)["n"] == 49 and "by frame" in err
    code, _, err = run(capsys, "ape", str(a), str(c), "--ref-format", "kitti", "--est-format", "kitti")
    assert code == 2 and "equal pose counts" in err


def test_bad_input_exits_2(capsys, pair, tmp_path):
    gt, est = pair
    code, _, err = run(capsys, "ape", str(tmp_path / "missing.txt"), est)
    assert code == 2 and "not found" in err
    junk = tmp_path / "junk.txt"
    junk.write_text("hello world\nthis is not a trajectory\n")
    code, _, err = run(capsys, "ape", gt, str(junk))
    assert code == 2 and "junk.txt" in err
    code, _, err = run(capsys, "rpe", gt, est, "--delta", "1.5", "--delta-unit", "f")
    assert code == 2 and "integer" in err
    code, _, err = run(capsys, "rpe", gt, est, "--delta", "1000", "--delta-unit", "m")
    assert code == 2 and "no pose pairs" in err
    assert main(["ape", gt, est, "--align", "bogus"]) == 2  # argparse's message, the status returned
    capsys.readouterr()
