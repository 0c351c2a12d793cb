"""The paper's numbers in xrlab.analysis.paper are internally consistent (and typed as documented)."""

import numpy as np
import pandas as pd
import pytest

from xrlab.analysis import paper, study
from xrlab.errors import XrlabError


def _overall_from_per_scenario():
    ps = paper.per_scenario_table()
    return ps.groupby(["device", "metric"], as_index=False)["value_cm"].mean()


def test_per_scenario_shape_and_keys():
    ps = paper.per_scenario_table()
    assert list(ps.columns) == ["device", "motion", "environment", "pace_bpm", "scenario_id", "scenario",
                                "metric", "value_cm"]
    assert len(ps) == 8 * 2 * 6 * 2
    assert not ps.duplicated(["device", "scenario", "metric"]).any()
    assert set(ps.device) == set(paper.DEVICES)
    assert set(ps.scenario_id) == {paper.scenario_id(m, e) for m in paper.MOTIONS for e in paper.ENVIRONMENTS}
    assert (ps.value_cm > 0).all()


def test_overall_is_the_mean_of_the_per_scenario_means():
    # the notebook's overall table is the unweighted mean of the 16 per-scenario means
    mean = _overall_from_per_scenario()
    nb = paper.overall_cm(variant="notebook")
    merged = nb.merge(mean, on=["device", "metric"], suffixes=("_table", "_mean"))
    assert len(merged) == 12
    np.testing.assert_allclose(merged.value_cm_table, merged.value_cm_mean, atol=0.006)
    # the paper's ORB3 row is the one that does not follow from the per-scenario table
    pap = paper.overall_cm().set_index(["device", "metric"]).value_cm
    assert pap["ORB3", "RPE"] == 1.57 and pap["ORB3", "APE"] == 6.71
    assert abs(mean.set_index(["device", "metric"]).value_cm["ORB3", "RPE"] - 1.57) > 0.03


def test_printed_percentages_follow_from_unrounded_means():
    pct = paper.percent_of_avp(_overall_from_per_scenario())
    nb = paper.overall_cm(variant="notebook")
    merged = nb.merge(pct, on=["device", "metric"], suffixes=("_printed", "_computed"))
    np.testing.assert_allclose(merged.pct_of_avp_printed, merged.pct_of_avp_computed, atol=0.6)


def test_overall_wide_layout_matches_the_paper_table():
    w = paper.overall_cm(wide=True).set_index("device")
    assert list(w.columns) == ["RPE_cm", "RPE_pct_of_avp", "APE_cm", "APE_pct_of_avp"]
    assert w.loc["HL2"].tolist() == [1.43, 278.1, 9.11, 251.5]
    assert w.loc["AVP", "RPE_pct_of_avp"] == pytest.approx(100.0, rel=1e-12)
    # rankings stated in reference-testbed sec. 6
    assert list(w.sort_values("RPE_cm").index) == ["AVP", "MQ3", "ML2", "XR2U", "HL2", "ORB3"]
    assert list(w.sort_values("APE_cm").index) == ["AVP", "MQ3", "ML2", "ORB3", "XR2U", "HL2"]


def test_quoted_changes_match_the_per_scenario_table_and_their_own_percentages():
    ps = paper.per_scenario_table().set_index(["device", "motion", "environment", "pace_bpm", "metric"]).value_cm
    q = paper.quoted_changes()
    n_scenario = 0
    for rec in paper.QUOTED_CHANGES:
        tol = 1.0 if rec.kind == "percent" else 0.3   # percent points / ratio; the paper rounds
        assert abs(rec.computed - rec.quoted) <= tol, rec
        if rec.motion is None:
            continue
        n_scenario += 1
        if rec.varied == "pace":
            keys = [(rec.device, rec.motion, rec.environment, p, rec.metric) for p in paper.PACES_BPM]
        elif rec.varied == "environment":
            keys = [(rec.device, rec.motion, e, rec.pace_bpm, rec.metric) for e in (rec.from_label, rec.to_label)]
        else:
            keys = [(d, rec.motion, rec.environment, rec.pace_bpm, rec.metric) for d in (rec.from_label, rec.to_label)]
        assert [ps[k] for k in keys] == [rec.from_cm, rec.to_cm], rec
    assert n_scenario == 8
    assert len(q) == len(paper.QUOTED_CHANGES)
    assert {"computed", "quoted", "scenario", "note"} <= set(q.columns)
    # the mislabelled HL2 rotate feature-rich value is an RPE, and the record says so
    mis = q[(q.device == "HL2") & (q.motion == "Rotate") & (q.environment == "Feature-rich")]
    assert mis.metric.item() == "RPE" and "APE" in mis.note.item()
    # the abstract's "up to 101 %"
    assert q.quoted.max() == 101.0


def test_quoted_counts_are_reproduced_by_effect_counts():
    ps = paper.per_scenario_table()
    got = pd.concat([study.effect_counts(ps, "pace"), study.effect_counts(ps, "environment")])
    want = paper.quoted_counts()
    merged = want.merge(got, on=["factor", "metric"], suffixes=("_quoted", "_counted"))
    assert len(merged) == 4
    assert (merged.n_higher_quoted == merged.n_higher_counted).all()
    assert (merged.n_cells_counted == 48).all()


def test_effect_counts_skips_missing_cells():
    ps = paper.per_scenario_table()
    ps = ps[~((ps.device == "AVP") & (ps.scenario == "R-FL-75"))]
    got = study.effect_counts(ps, "pace").set_index("metric")
    assert got.loc["RPE", "n_cells"] == 47
    with pytest.raises(XrlabError):
        study.effect_counts(ps, "speed")


def test_percent_of_avp_groups_and_errors():
    ps = paper.per_scenario_table()
    out = paper.percent_of_avp(ps)
    assert (out.loc[out.device == "AVP", "pct_of_avp"] == 100).all()
    row = out[(out.device == "HL2") & (out.scenario == "P-FR-75") & (out.metric == "RPE")]
    assert row.pct_of_avp.item() == pytest.approx(100 * 1.83 / 0.61)
    with pytest.raises(XrlabError, match="no AVP"):
        paper.percent_of_avp(ps[ps.device != "AVP"])
    with pytest.raises(XrlabError, match="several AVP"):
        paper.percent_of_avp(ps, by=["metric"])


def test_compare_with_paper_outer_joins():
    run = paper.overall_cm()[["device", "metric", "value_cm"]].copy()
    run["value_cm"] *= 2
    run = run[run.device != "ORB3"]
    cmp = paper.compare_with_paper(run)
    assert len(cmp) == 12
    assert cmp.dropna().ratio.eq(2).all()
    assert cmp[cmp.device == "ORB3"].run_cm.isna().all()


def test_device_names_round_trip():
    for d in paper.DEVICES:
        assert paper.canonical_device(d) == d
        assert paper.canonical_device(paper.AUTHOR_NAMES[d]) == d
        assert paper.canonical_device(paper.DEVICE_NAMES[d]) == d
    assert paper.canonical_device("AppleVisionPro1") == "AVP"
    assert paper.canonical_device("apple_vision_pro") == "AVP"
    with pytest.raises(XrlabError, match="unknown device"):
        paper.canonical_device("Pixel 7")


def test_scenario_names():
    assert paper.scenario_id("Petrol", "Featurerich") == "P-FR"
    assert paper.scenario_label("side", "FL", 75) == "S-FL-75"
    assert paper.parse_scenario("i-fr-50") == {"motion": "Inspect", "environment": "Feature-rich", "pace_bpm": 50}
    assert paper.parse_scenario("R-FL")["pace_bpm"] is None
    with pytest.raises(XrlabError):
        paper.parse_scenario("X-FL-50")
    with pytest.raises(XrlabError):
        paper.canonical_motion("jump")


def test_device_specs_and_settings():
    specs = paper.device_specs().set_index("device")
    # camera counts quoted in sec. 5.1
    assert specs.cameras.to_dict() == {"AVP": 6, "MQ3": 4, "HL2": 4, "ML2": 3, "XR2U": 2, "ORB3": 2}
    assert specs.loc["ORB3", "camera_fov_deg"] == (87.0, 58.0)
    assert specs.loc["XR2U", "weight_g"] == 83.0 and np.isnan(specs.loc["ORB3", "weight_g"])
    assert specs.loc["HL2", "year"] == 2019
    st = paper.experiment_settings()
    assert len(st) == 16 and not st.scenario.duplicated().any()
    bars = st.set_index("scenario").bar_duration_s
    assert bars["R-FL-50"] == pytest.approx(4.8) and bars["P-FR-75"] == pytest.approx(4.8)
    assert bars["I-FL-50"] == pytest.approx(7.2) and bars["S-FR-75"] == pytest.approx(3.2)
    assert "Petrol_Featurerich_75" in set(st.author_folder)


def test_tolerances_correlations_and_case_study():
    assert paper.AR_TOLERANCE_M == 0.0032 and paper.VR_TOLERANCE_M == 0.0156
    tol = paper.tolerances().set_index("application")
    assert tol.loc["AR", "drift_mm"] == pytest.approx(3.2)
    # sec. 7: all five XR devices' mean RPE is within the VR tolerance and above the AR one;
    # the ORB3 baseline (1.57 cm) is just outside the VR tolerance (1.56 cm)
    rpe_m = paper.overall_cm().query("metric == 'RPE'").set_index("device").value_cm / 100
    xr = rpe_m.drop("ORB3")
    assert (xr < paper.VR_TOLERANCE_M).all() and (xr > paper.AR_TOLERANCE_M).all()
    assert rpe_m["ORB3"] > paper.VR_TOLERANCE_M
    cs = paper.correlation_signs()
    assert len(cs) == 11 and set(cs.paper_sign) == {-1, 1}
    signs = cs.set_index("feature").paper_sign
    assert signs["ACCy"] == -1 and signs["ACCx"] == 1 and signs["NumberKeyPoints"] == -1
    assert (cs.avp_pooled_r.abs() < 0.15).all()
    assert paper.CASE_STUDY["r2"] == {"RPE": 0.830, "APE": 0.387}
