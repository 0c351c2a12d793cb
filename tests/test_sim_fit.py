"""The authors'-way scorer of xrlab.sim.fit and the paper comparison tables."""

import numpy as np
import pandas as pd
import pytest

from xrlab.analysis import paper
from xrlab.sim.fit import (
    authors_ground_truth,
    authors_right_handed,
    compare_with_paper,
    overall_from_scores,
    qualitative_checks,
    quoted_comparison,
    scenario_table,
    score_orb,
    score_pair,
    score_recording,
)
from xrlab.sim.specs import select_specs
from xrlab.sim.testbed import simulate_recording


@pytest.fixture(scope="module")
def rec():
    spec = next(s for s in select_specs() if s.name == "S2_Inspect_Featurerich_50")
    return simulate_recording(spec, seed=2, duration_s=15.0, sensors=True, frames="none")


def test_a_perfect_unity_log_scores_zero(rec):
    """The device's true centre, written left-handed, scores ~0: lever arm, handedness, alignment."""
    truth = authors_ground_truth(rec.gt["HL2"], "HL2")
    log = truth.replace(frame="arkit").in_frame("unity")  # mirrored as the Unity app would write it
    s = score_pair(rec.gt["HL2"], log, "HL2")
    assert s["ape_mean_m"] < 1e-9 and s["rpe_mean_m"] < 1e-9
    assert authors_right_handed(log).frame == "arkit"
    # an unconverted (mirrored) log cannot be aligned exactly (for a nearly planar walk a
    # rotation mimics most of the mirror; the step bobbing and head tilts remain)
    bad = score_pair(rec.gt["HL2"], log.replace(frame="arkit"), "HL2")
    assert bad["ape_mean_m"] > 0.005


def test_lever_arm_matters(rec):
    """The authors' ground truth is the marker plus the lever arm: the marker itself is ~14 cm off
    for the AVP, so scoring the device against the bare markers gives a larger APE."""
    ref = authors_ground_truth(rec.gt["AVP"], "AVP")
    d = np.linalg.norm(ref.positions - rec.gt["AVP"].positions, axis=1)
    np.testing.assert_allclose(d, np.linalg.norm([0.060, 0.070, -0.132]), rtol=1e-9)
    s = score_pair(rec.gt["AVP"], rec.xr["AVP"], "AVP")
    assert 0.001 < s["rpe_mean_m"] < 0.02 and 0.005 < s["ape_mean_m"] < 0.15


def test_orb_scoring_uses_piecewise_sim3(rec):
    r = score_orb(rec.gt["AVP"], rec.sensors.orb_traj, return_results=True)
    seg = r["segments"]
    assert set(seg["status"]) <= {"aligned", "failed", "lost"}
    assert r["n_segments"] == int((seg["status"] == "aligned").sum()) > 0  # n_segments counts the aligned ones
    assert 0.001 < r["rpe_mean_m"] < 0.05


def test_scores_tables_and_comparisons(rec):
    rows = score_recording(rec)
    assert {r["device"] for r in rows} == {"AVP", "HL2", "ML2", "ORB3"}
    scores = pd.DataFrame(rows)
    st = scenario_table(scores)
    assert set(st.metric) == {"RPE", "APE"} and (st.scenario == "I-FR-50").all()
    ov = overall_from_scores(scores)
    cmp = compare_with_paper(scores)
    assert {"device", "metric", "paper_cm", "sim_cm", "ratio", "within_15pct"} <= set(cmp.columns)
    got = cmp.dropna(subset=["sim_cm"]).set_index(["device", "metric"])
    assert len(got) == len(ov)
    # the paper's column is the paper's table, the ratio is run / paper
    published = paper.overall_table().set_index(["device", "metric"]).value_cm
    assert np.allclose(got.paper_cm, published.reindex(got.index))
    assert np.allclose(got.ratio, got.sim_cm / got.paper_cm)
    q = quoted_comparison(scores)
    assert len(q) == len([c for c in paper.QUOTED_CHANGES if c.motion is not None])
    assert {"paper_change", "sim_change"} <= set(q.columns)


def test_s1_avp_is_not_used():
    """The authors' rule: AVP and ORB3 numbers come from group S2 only."""
    rows = [dict(group=g, motion="rotate", environment="featurerich", pace_bpm=50, device="AVP",
                 rpe_mean_m=v, ape_mean_m=v) for g, v in (("S1", 1.0), ("S2", 0.01))]
    st = scenario_table(pd.DataFrame(rows))
    assert st.value_cm.tolist() == [1.0, 1.0]


def test_qualitative_checks_pass_on_the_papers_own_numbers():
    q = qualitative_checks(paper.per_scenario_table())
    assert q.ok.all(), q.to_string()
    assert len(q) == 7


@pytest.mark.timeout(120)
def test_case_study_avp_reference_is_better_for_rpe_than_ape():
    """Paper §6: with the AVP as ground truth the XR2U's RPE agrees better with the mocap's than
    its APE does (R^2 0.830 vs 0.387), because AVP and XR2U share errors in inspect and patrol."""
    from xrlab.sim.fit import case_study_errors, case_study_r2

    specs = [s for s in select_specs(scenarios=[], include_calibration=False)]
    assert len(specs) == 4
    errs = pd.concat([case_study_errors(simulate_recording(s, seed=0, sensors=False)) for s in specs])
    r2 = case_study_r2(errs).set_index("metric")
    assert r2.loc["RPE", "r2_pearson"] > r2.loc["APE", "r2_pearson"]
    assert r2.loc["RPE", "r2_pearson"] > 0.4
    assert set(errs.motion) == {"rotate", "shift", "inspect", "patrol"}
