"""The README's overall table ("The paper's overall table, and this run"), held to its digits.

The paper's columns must be :func:`xrlab.analysis.paper.overall_cm` (fast). The "this run" columns
are notebook 04's ``study.overall_table(load_or_score(root), way="authors", statistic="mean")``
on the default dataset, seed 0: generated here once (and again only when the simulator
changes, :func:`xrlab.sim.generate.marked_current`) into ``build/readme-default`` and scored
through :func:`xrlab.analysis.study.load_or_score`'s cache, so only the first session pays for it
(measured beside other jobs on this 2-core machine, load average 5: 100 s to generate, 25 s to
score the authors' way and 45 s the sound way; about half that idle).
It is generated without image frames and without the case-study recordings: the trajectories
do not depend on the frames, every recording has its own seed, and the overall table reads the
scenario recordings only (and the calibration runs, which are generated).

Every cell must round to what the README prints (0.005 cm, 0.05 % of AVP), as must the
"Pearson r ... over the 96 cells" of the per-scenario agreement (notebook 04's
``04_per_scenario_agreement``, 0.005) and the sound way's figures quoted below the table.
"""

import re
import shutil

import pytest

from xrlab.analysis import paper, study
from xrlab.config import checkout_root
from xrlab.testing.readme import assert_printed, numbers, readme_text, table_rows

SECTION = "The paper's overall table, and this run"


def _rows():
    rows = {r["device"]: r for r in table_rows(SECTION)}
    assert list(rows) == list(paper.DEVICES), f"README's overall table lists {list(rows)}"
    return rows


def _pct(cell):
    paper_pct, run_pct = numbers(cell)
    return paper_pct, run_pct


def test_readme_paper_columns_are_the_papers():
    pap = paper.overall_cm().set_index(["device", "metric"])
    for dev, r in _rows().items():
        for m in ("RPE", "APE"):
            assert_printed(pap.loc[(dev, m), "value_cm"], numbers(r[f"{m} paper (cm)"])[0], f"paper {dev} {m} (cm)")
            assert_printed(pap.loc[(dev, m), "pct_of_avp"], _pct(r[f"{m} % of AVP paper / run"])[0],
                           f"paper {dev} {m} % of AVP")


def test_readme_settings_are_the_authors_way():
    text = " ".join(readme_text().split())
    m = re.search(r"evo `point_distance` RPE over ([\d.]+) m with all pairs, association within ([\d.]+) s, one "
                  r"SE\(3\) fit per trajectory, piecewise Sim\(3\) for ORB3", text)
    assert m, "README's description of the authors' settings changed: update this test"
    a = study.AUTHORS  # their piecewise Sim(3) with its rules, lever arms from their grid
    assert (a.rpe_relation, a.association, a.orb_alignment, a.extrinsic) == (
        "point_distance", "nearest", "authors_regions", "grid")
    assert "lever arms from their grid" in text
    assert_printed(a.rpe_delta_m, m.group(1), "RPE delta (m)")
    assert_printed(a.max_diff_s, m.group(2), "association tolerance (s)")
    s = study.SOUND  # "full 6-DoF extrinsic, interpolated truth, relative-pose RPE, SE(3) for all"
    assert (s.extrinsic, s.association, s.rpe_relation, s.orb_alignment) == ("full", "interpolate", "trans", "se3")


@pytest.fixture(scope="module")
def default_scores():
    from xrlab.sim import generate_dataset
    from xrlab.sim.generate import mark_complete, marked_current

    root = checkout_root() / "build" / "readme-default"
    if marked_current(root) is not True:
        shutil.rmtree(root, ignore_errors=True)  # calibration.json and the score cache go with it
        generate_dataset(root, seed=0, frames="none", include_case_study=False, progress=False)
        mark_complete(root)
    # notebook 04's call (both ways: one cache entry)
    return study.load_or_score(root, progress=False).scores


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_readme_this_run_columns(default_scores):
    run = study.overall_table(default_scores, way="authors", statistic="mean").set_index(["device", "metric"])
    for dev, r in _rows().items():
        for m in ("RPE", "APE"):
            assert run.loc[(dev, m), "n_scenarios"] == 16
            assert_printed(run.loc[(dev, m), "value_cm"], numbers(r[f"{m} this run (cm)"])[0], f"this run {dev} {m} (cm)")
            assert_printed(run.loc[(dev, m), "pct_of_avp"], _pct(r[f"{m} % of AVP paper / run"])[1],
                           f"this run {dev} {m} % of AVP")


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_readme_per_scenario_agreement(default_scores):
    text = " ".join(readme_text().split())
    m = re.search(r"Pearson r ([\d.]+) APE / ([\d.]+) RPE over the (\d+) cells", text)
    assert m, "README's sentence on the per-scenario agreement changed: update this test"
    sc = study.scenario_table(default_scores, way="authors", statistic="mean")
    cells = paper.compare_with_paper(sc[["device", "metric", "scenario", "value_cm"]],
                                     paper.per_scenario_table()[["device", "metric", "scenario", "value_cm"]],
                                     on=["device", "metric", "scenario"]).dropna(subset=["paper_cm", "run_cm"])
    for metric, token in (("APE", m.group(1)), ("RPE", m.group(2))):
        g = cells[cells["metric"] == metric]
        assert_printed(len(g), m.group(3), f"{metric} cells", exact=True)
        assert_printed(g["paper_cm"].corr(g["run_cm"]), token, f"per-scenario Pearson r ({metric})")


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_readme_sound_way_sentence(default_scores):
    text = " ".join(readme_text().split())
    m = re.search(r"gives a larger RPE \(AVP ([\d.]+) cm\) and an ORB3 APE of ([\d.]+) cm instead of ([\d.]+)", text)
    assert m, "README's sentence on the sound way changed: update this test"
    sound = study.overall_table(default_scores, way="sound", statistic="mean").set_index(["device", "metric"])
    authors = study.overall_table(default_scores, way="authors", statistic="mean").set_index(["device", "metric"])
    assert_printed(sound.loc[("AVP", "RPE"), "value_cm"], m.group(1), "sound-way AVP RPE (cm)")
    assert_printed(sound.loc[("ORB3", "APE"), "value_cm"], m.group(2), "sound-way ORB3 APE (cm)")
    assert_printed(authors.loc[("ORB3", "APE"), "value_cm"], m.group(3), "authors' ORB3 APE (cm)")
    assert sound.loc[("AVP", "RPE"), "value_cm"] > authors.loc[("AVP", "RPE"), "value_cm"]  # "a larger RPE"
