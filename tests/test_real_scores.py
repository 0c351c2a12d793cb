"""Notebook 11's table (real recordings scored the authors' way), held to the README's digits.

The notebook scores each pair with :func:`xrlab.analysis.study.score_trajectory` and
``study.WAYS["authors"]`` after :func:`xrlab.read`, then averages the per-pair mean RPE and
APE per system; this test does the same on the same files (the list below is the notebook's:
``test_notebook_scores_these_files`` keeps the two together) and compares with the README's
rows, to the last printed digit (0.005 cm for the Quest rows, 0.05 cm for EuRoC's APE): tighter
than the +-2 % a real change would need to be caught.
"""

import json
import re

import numpy as np
import pytest

import xrlab
from xrlab.analysis import study
from xrlab.config import checkout_root
from xrlab.testing.readme import assert_printed, numbers, row_with

pytestmark = pytest.mark.real

QUEST = "quest_head_trajectory/data/experiments/linked_tum_paper_manual"
EUROC = "euroc_vio"
#: what notebook 11 scores: file names under QUEST (per traj folder) and EUROC
QUEST_FILES = {"Quest 2": "{traj}_quest2_to_tool1_cut.txt", "Quest Pro": "{traj}_quest_pro_to_tool1_cut.txt",
               "UR5e (tool2 vs tool1)": "{traj}_tool2_gt_cut.txt"}
QUEST_GT = "{traj}_tool1_gt_cut.txt"
VIO = "results/euroc_mono_stereo/laptop/vio_{mode}/laptop_vio_{mode}_{seq}/stamped_traj_estimate.txt"
VIO_GT = {"MH_01": "groundtruth/MH_01_easy.txt", "V2_01": "groundtruth/V2_01_easy.txt"}
VISLAM = "results/euroc_vislam_mono/laptop/vislam_rp/laptop_vislam_rp_{seq}"


def _pairs(real):
    """(dataset, system, reference, estimate) for every pair notebook 11 scores."""
    out = []
    for folder in sorted((real / QUEST).glob("traj*")):
        traj = folder.name.split("_")[0]
        for system, name in QUEST_FILES.items():
            out.append(("Quest on UR5e", system, folder / QUEST_GT.format(traj=traj), folder / name.format(traj=traj)))
    for mode in ("mono", "stereo"):
        for seq, gt in VIO_GT.items():
            out.append(("EuRoC", f"VIO {mode}", real / EUROC / gt, real / EUROC / VIO.format(mode=mode, seq=seq)))
    for seq in ("MH_04", "V1_02"):
        folder = real / EUROC / VISLAM.format(seq=seq)
        for k in range(3):
            out.append(("EuRoC", "VI-SLAM mono", folder / "stamped_groundtruth.txt", folder / f"stamped_traj_estimate{k}.txt"))
    return out


@pytest.fixture(scope="module")
def table(real_dir):
    """(dataset, system) -> (mean RPE cm, mean APE cm, pairs): notebook 11's ``real_table``."""
    pairs = _pairs(real_dir)
    missing = [e for _, _, g, e in pairs if not (g.is_file() and e.is_file())]
    assert not missing, f"real recordings incomplete: {missing}"
    per = {}
    for dataset, system, g, e in pairs:
        a, p, info = study.score_trajectory(xrlab.read(g), xrlab.read(e), study.WAYS["authors"])
        assert info["n_matched"] > 1000
        per.setdefault((dataset, system), []).append((100 * p.stats["mean"], 100 * a.stats["mean"]))
    return {k: (*np.mean(v, axis=0), len(v)) for k, v in per.items()}


def test_quest_rows(table):
    text = row_with("On real recordings", "Quest 2 / Quest Pro")["result"]
    m = re.fullmatch(r"mean RPE (.+) / (.+) cm, mean APE (.+) / (.+) cm \(the robot's own repeatability: (.+) / (.+) cm\)",
                     text)
    assert m, f"README row changed shape: {text!r}"
    rpe2, rpep, ape2, apep, rep_rpe, rep_ape = (numbers(g)[0] for g in m.groups())
    q2, qp, robot = (table[("Quest on UR5e", s)] for s in QUEST_FILES)
    print(f"\nQuest 2 {q2}, Quest Pro {qp}, robot {robot}")
    assert q2[2] == qp[2] == robot[2] == 2  # traj1 and traj2
    assert_printed(q2[0], rpe2, "Quest 2 mean RPE (cm)")
    assert_printed(qp[0], rpep, "Quest Pro mean RPE (cm)")
    assert_printed(q2[1], ape2, "Quest 2 mean APE (cm)")
    assert_printed(qp[1], apep, "Quest Pro mean APE (cm)")
    assert_printed(robot[0], rep_rpe, "robot repeatability RPE (cm)")
    assert_printed(robot[1], rep_ape, "robot repeatability APE (cm)")
    # the headsets' errors stand above the rig's floor
    assert robot[0] < q2[0] < qp[0] and robot[1] < q2[1] < qp[1]


def test_euroc_rows(table):
    text = row_with("On real recordings", "EuRoC")["result"]
    m = re.fullmatch(r"mean RPE (.+)–(.+) cm, APE (.+)–(.+) cm", text)
    assert m, f"README row changed shape: {text!r}"
    rpe_lo, rpe_hi, ape_lo, ape_hi = (numbers(g)[0] for g in m.groups())
    rows = {k[1]: v for k, v in table.items() if k[0] == "EuRoC"}
    print(f"\nEuRoC {rows}")
    assert {s: v[2] for s, v in rows.items()} == {"VIO mono": 2, "VIO stereo": 2, "VI-SLAM mono": 6}
    rpe = [v[0] for v in rows.values()]
    ape = [v[1] for v in rows.values()]
    assert_printed(min(rpe), rpe_lo, "EuRoC lowest mean RPE (cm)")
    assert_printed(max(rpe), rpe_hi, "EuRoC highest mean RPE (cm)")
    assert_printed(min(ape), ape_lo, "EuRoC lowest mean APE (cm)")
    assert_printed(max(ape), ape_hi, "EuRoC highest mean APE (cm)")


def test_notebook_scores_these_files():
    """Notebook 11 names the files and the scoring this test uses (so that the two move together)."""
    nb = json.loads((checkout_root() / "notebooks" / "11_real_headsets.ipynb").read_text())
    src = "\n".join("".join(c["source"]) for c in nb["cells"] if c["cell_type"] == "code")
    for s in [QUEST, *(n.split("}", 1)[1] for n in (*QUEST_FILES.values(), QUEST_GT)), "MH_01_easy.txt",
              "V2_01_easy.txt", "stamped_traj_estimate.txt", "vislam_rp", "stamped_groundtruth.txt",
              '"MH_04", "V1_02"', "study.score_trajectory(ref, est, study.WAYS[way])", 'real_scores["way"] == "authors"',
              '["RPE_mean_cm", "APE_mean_cm"]].mean()']:
        for part in s.split("/"):
            assert part in src, f"notebook 11 no longer uses {part!r}: update tests/test_real_scores.py"
