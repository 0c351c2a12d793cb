"""xrlab.sim.fit: simulated recordings scored through xrlab.analysis.study, the paper comparison,
and one iteration of the profile fit."""

import json

import numpy as np
import pandas as pd
import pytest

from xrlab.analysis import paper, study
from xrlab.analysis.extrinsics import authors_extrinsics
from xrlab.sim import fit
from xrlab.sim.profiles import PROFILE_PATH, load_profiles
from xrlab.sim.specs import select_specs
from xrlab.sim.testbed import simulate_recording


@pytest.fixture(scope="module")
def rec():
    spec = next(s for s in select_specs() if s.name == "S2_Inspect_Featurerich_50")
    return simulate_recording(spec, seed=2, duration_s=15.0, sensors=True, frames="none")


def _mean(result, device, metric):
    s = result.scores
    return float(s[(s.device == device) & (s.metric == metric) & (s.statistic == "mean")].value_m.item())


def test_a_perfect_unity_log_scores_zero(rec):
    """The device's true centre, written left-handed, scores ~0: lever arm, handedness, alignment."""
    loaded = fit.loaded_recording(rec)
    marker = loaded.pairs["HL2"][0]
    truth, _ = study.prepare_pair(loaded.pairs["HL2"], "HL2", authors_extrinsics(), study.AUTHORS)
    log = truth.replace(frame="arkit").in_frame("unity")  # mirrored as the Unity app would write it
    assert study.right_handed(log).frame == "arkit"
    good = study.score_loaded([study.LoadedRecording("x", "scenario", "S2", "inspect", "featurerich", 50,
                                                     {"HL2": (marker, study.right_handed(log))})], authors_extrinsics())
    assert _mean(good, "HL2", "APE") < 1e-9 and _mean(good, "HL2", "RPE") < 1e-9
    # an unconverted (mirrored) log cannot be aligned exactly (for a nearly planar walk a
    # rotation mimics most of the mirror; the step bobbing and head tilts remain)
    bad = study.score_loaded([study.LoadedRecording("x", "scenario", "S2", "inspect", "featurerich", 50,
                                                    {"HL2": (marker, log.replace(frame="arkit"))})], authors_extrinsics())
    assert _mean(bad, "HL2", "APE") > 0.005


def test_lever_arm_matters(rec):
    """The authors' ground truth is the marker plus the lever arm: the marker itself is ~14 cm off
    for the AVP."""
    pair = fit.loaded_recording(rec).pairs["AVP"]
    ref, _ = study.prepare_pair(pair, "AVP", authors_extrinsics(), study.AUTHORS)
    d = np.linalg.norm(ref.positions - pair[0].positions, axis=1)
    np.testing.assert_allclose(d, np.linalg.norm([0.060, 0.070, -0.132]), rtol=1e-9)
    res = fit.score_simulated([rec])
    assert 0.001 < _mean(res, "AVP", "RPE") < 0.02 and 0.005 < _mean(res, "AVP", "APE") < 0.15


def test_in_memory_scores_are_the_study_frame(rec):
    """score_simulated gives score_dataset's tidy frame: same columns, every device, ORB3's
    piecewise alignment logged."""
    res = fit.score_simulated([rec])
    assert list(res.scores.columns) == ["recording", "kind", "group", "motion", "environment", "pace_bpm",
                                        "scenario", "scenario_id", "device", "way", "metric", "statistic",
                                        "value_m", "value_cm"]
    assert set(res.scores.device) == {"AVP", "HL2", "ML2", "ORB3"}
    assert (res.scores.scenario == "I-FR-50").all() and (res.scores.way == "authors").all()
    orb = res.log.set_index("device").loc["ORB3"]
    assert orb["scored"] and orb["n_segments"] >= 1
    assert 0.001 < _mean(res, "ORB3", "RPE") < 0.05
    assert res.scores.attrs["not_scored"] == []


def test_comparison_tables_come_from_study(rec, capsys):
    spec75 = next(s for s in select_specs() if s.name == "S2_Inspect_Featurerich_75")
    scores = fit.score_simulated([rec, simulate_recording(spec75, seed=2, duration_s=10.0, sensors=False)]).scores
    t = fit.print_comparison(scores)
    assert "Qualitative findings" in capsys.readouterr().out
    got = t["overall"].dropna(subset=["run_cm"]).set_index(["device", "metric"])
    published = paper.overall_cm().set_index(["device", "metric"]).value_cm
    assert np.allclose(got.paper_cm, published.reindex(got.index))
    assert np.allclose(got.ratio, got.run_cm / got.paper_cm)
    run = study.overall_table(scores).set_index(["device", "metric"]).value_cm
    assert np.allclose(got.run_cm, run.reindex(got.index))
    assert len(t["quoted"]) == len(paper.QUOTED_CHANGES)


def test_s1_avp_is_not_used():
    """The authors' rule (one implementation: study.scenario_table): AVP and ORB3 come from S2."""
    rows = [dict(recording=f"{g}_Rotation_Featurerich_50", kind="scenario", group=g, motion="Rotate",
                 environment="Feature-rich", pace_bpm=50, scenario="R-FR-50", scenario_id="R-FR", device="AVP",
                 way="authors", metric=m, statistic="mean", value_m=v, value_cm=100 * v)
            for g, v in (("S2", 0.01), ("S1", 1.0)) for m in ("RPE", "APE")]
    st = study.scenario_table(pd.DataFrame(rows))
    assert st.value_cm.tolist() == [1.0, 1.0]


def test_qualitative_checks_pass_on_the_papers_own_numbers():
    q = study.qualitative_checks(paper.per_scenario_table())
    assert q.ok.all(), q.to_string()
    assert len(q) == 7


@pytest.mark.timeout(120)
def test_one_fit_iteration_on_one_scenario(tmp_path):
    """``python -m xrlab.sim.fit``: one iteration on one scenario (both groups, 10 s) writes the
    profiles with the scaled jitter/drift and the measurement, never the shipped file."""
    out = tmp_path / "profiles.json"
    shipped = PROFILE_PATH.read_bytes()
    assert fit.fit_command(["--iterations", "1", "--seeds", "0", "--duration", "10", "--scenario",
                     "Rotation_Featurerich_50", "--out", str(out), "--quiet"]) == 0
    assert PROFILE_PATH.read_bytes() == shipped
    new, old = json.loads(out.read_text()), load_profiles()
    measured = new["_fit"]["result_cm_rpe_ape"]
    assert set(measured) == set(fit.FIT_DEVICES)
    target = paper.overall_cm().set_index(["device", "metric"]).value_cm
    for d, (rpe_cm, ape_cm) in measured.items():
        assert new[d]["jitter"] == pytest.approx(old[d]["jitter"] * target[(d, "RPE")] / rpe_cm, rel=0.02)
        assert new[d]["drift"] == pytest.approx(old[d]["drift"] * target[(d, "APE")] / ape_cm, rel=0.02)
    assert new["_fit"]["iterations"] == 1 and new["_fit"]["recordings"] == ["S1_Rotation_Featurerich_50",
                                                                            "S2_Rotation_Featurerich_50"]


def test_fit_refuses_the_shipped_profiles_without_overwrite_and_unknown_scenarios(tmp_path, capsys):
    shipped = PROFILE_PATH.read_bytes()
    with pytest.raises(SystemExit):
        fit.fit_command(["--iterations", "0", "--out", str(PROFILE_PATH)])
    assert "pass --overwrite" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        fit.fit_command(["--iterations", "0", "--scenario", "Walk_Featurerich_50", "--out", str(tmp_path / "p.json")])
    assert "unknown name" in capsys.readouterr().err
    assert PROFILE_PATH.read_bytes() == shipped and not (tmp_path / "p.json").exists()


@pytest.mark.timeout(300)
def test_print_comparison_scores_a_dataset_folder(tiny_dataset, capsys, tmp_path, monkeypatch):
    """``xrlab simulate --compare``: a written dataset is scored by study.score_dataset (the
    authors' way, the dataset's own calibration) and every device gets a run value."""
    monkeypatch.setenv("XRLAB_CACHE", str(tmp_path))
    t = fit.print_comparison(tiny_dataset)
    assert "Overall (cm)" in capsys.readouterr().out
    assert set(t["scores"].way) == {"authors"} and set(t["scores"].group) == {"S1", "S2"}
    assert t["overall"].dropna(subset=["run_cm"]).device.nunique() == 6
