"""The claims ledger (xrlab.report.claims): verdict rules, by-construction data, the generated closing
Markdown against its rows, and the collected ``claims.csv``."""

from __future__ import annotations

import re

import numpy as np
import pandas as pd
import pytest

from xrlab.report import claims
from xrlab.analysis import paper
from xrlab.errors import XrlabError

# ------------------------------------------------------------------------------------------
# verdict rules


@pytest.mark.parametrize("paper_v, run_v, baseline, expected", [
    (0.52, 0.52, None, "agrees"),
    (0.52, 0.65, None, "agrees"),            # +25 % exactly: inside
    (0.52, 0.66, None, "disagrees"),         # no direction for a plain value
    (22.0, 58.0, 0.0, "direction only"),     # a % change of the same sign, far off
    (64.0, 19.0, 0.0, "direction only"),
    (3.0, -1.0, 0.0, "disagrees"),           # sign reversed
    (2.8, 2.45, 1.0, "agrees"),
    (3.0, 0.9, 1.0, "disagrees"),            # ratio on the other side of 1
    (0.83, float("nan"), None, "not testable here"),
    (0.83, None, None, "not testable here"),
])
def test_verdict_value(paper_v, run_v, baseline, expected):
    assert claims.verdict_value(paper_v, run_v, baseline=baseline) == expected


def test_verdict_value_tolerance_is_a_parameter():
    assert claims.verdict_value(1.0, 1.2, tolerance=0.1) == "disagrees"
    assert claims.verdict_value(1.0, 1.2, tolerance=0.25) == "agrees"
    assert claims.verdict_value(1.0, 1.2, tolerance=0.1, baseline=0.0) == "direction only"
    with pytest.raises(XrlabError):
        claims.verdict_value(1.0, 1.0, tolerance=-0.1)


@pytest.mark.parametrize("paper_v, run_v, expected", [
    ("MQ3", "MQ3", "agrees"), ("HL2", "XR2U", "disagrees"), (True, True, "agrees"), (True, False, "disagrees"),
    ("negative", None, "not testable here"), (["AVP", "MQ3"], ["AVP", "MQ3"], "agrees"),
    (["AVP", "MQ3"], ["MQ3", "AVP"], "disagrees"), (32, 30, "disagrees"),
])
def test_verdict_same(paper_v, run_v, expected):
    assert claims.verdict_same(paper_v, run_v) == expected


@pytest.mark.parametrize("pk, pn, rk, rn, expected", [
    (40, 48, 41, 48, "agrees"),
    (40, 48, 26, 48, "direction only"),   # both a majority, shares 0.83 vs 0.54
    (40, 48, 10, 48, "disagrees"),
    (2, 6, 6, 6, "disagrees"),
    (40, 48, 0, 0, "not testable here"),
])
def test_verdict_share(pk, pn, rk, rn, expected):
    assert claims.verdict_share(pk, pn, rk, rn) == expected


@pytest.mark.parametrize("paper_v, run_v, low, high, baseline, expected", [
    (0.830, 0.667, 0.000, 0.992, None, "inconclusive"),   # the R²: 'agrees' by its value alone
    (0.830, 0.80, 0.70, 0.90, None, "agrees"),             # all of it within 0.6225-1.0375
    (0.830, 0.30, 0.20, 0.40, None, "disagrees"),          # all of it below the band
    (0.830, 1.30, 1.10, 1.50, None, "disagrees"),          # all of it above
    (0.52, 0.65, 0.60, 0.65, None, "agrees"),              # the band's edge (+25 %) is inside
    (0.52, 0.65, 0.60, 0.66, None, "inconclusive"),
    (22.0, 58.0, 40.0, 70.0, 0.0, "direction only"),       # outside the band, all of it on the paper's side of 0
    (22.0, 58.0, -5.0, 70.0, 0.0, "inconclusive"),         # reaches the other side of 0 as well
    (3.0, -2.0, -3.0, -1.0, 0.0, "disagrees"),             # all of it on the other side
    (22.0, 25.0, 10.0, 60.0, 0.0, "inconclusive"),         # inside the band and outside it, on the paper's side
    (0.830, 0.80, float("nan"), float("nan"), None, "agrees"),   # no interval: the value's verdict
    (0.830, 0.50, None, None, None, "disagrees"),
    (0.830, float("nan"), 0.1, 0.2, None, "not testable here"),
])
def test_verdict_interval(paper_v, run_v, low, high, baseline, expected):
    assert claims.verdict_interval(paper_v, run_v, low, high, baseline=baseline) == expected


def test_verdict_interval_refuses_a_reversed_interval_and_a_negative_tolerance():
    with pytest.raises(XrlabError, match="low end is above its high end"):
        claims.verdict_interval(1.0, 1.0, 1.2, 0.8)
    with pytest.raises(XrlabError, match="tolerance must be >= 0"):
        claims.verdict_interval(1.0, 1.0, 0.9, 1.1, tolerance=-0.1)


def test_verdict_interval_is_the_value_verdict_of_every_point_of_the_interval():
    """Against a brute force over a fine grid of the interval (random bands, intervals and baselines)."""
    rng = np.random.default_rng(12)
    for _ in range(300):
        paper_v = float(rng.choice([-1, 1]) * rng.uniform(0.1, 10))
        lo, hi = np.sort(rng.uniform(-2 * abs(paper_v), 3 * abs(paper_v), 2))
        baseline = None if rng.random() < 0.5 else float(rng.uniform(-abs(paper_v), abs(paper_v)))
        grid = np.linspace(lo, hi, 2001)
        want = {claims.verdict_value(paper_v, x, baseline=baseline) for x in grid}
        want = want.pop() if len(want) == 1 else "inconclusive"
        assert claims.verdict_interval(paper_v, (lo + hi) / 2, lo, hi, baseline=baseline) == want


def test_verdict_span():
    assert claims.verdict_span("agrees", "agrees", "agrees") == "agrees"
    assert claims.verdict_span("agrees", "disagrees") == "inconclusive"
    assert claims.verdict_span("disagrees", "not testable here") == "not testable here"
    with pytest.raises(XrlabError, match="no verdict"):
        claims.verdict_span()


def test_ledger_rows_with_an_interval_use_it():
    led = _ledger()
    row = led.value("6.3", "R² APE", 0.830, 0.667, digits=3, interval=(0.0, 0.992))
    assert row.verdict == "inconclusive" and row.run == "0.667 [0.000, 0.992]"
    row = led.value("5", "AVP mean RPE (cm)", 0.52, 0.53, interval=(np.nan, np.nan))
    assert row.verdict == "agrees" and row.run == "0.53 [no interval]"
    row = led.same("5", "AVP lowest", True, True, run_bounds=(True, False))
    assert row.verdict == "inconclusive"
    row = led.same("5", "AVP lowest", True, True, run_bounds=(True, True))
    assert row.verdict == "agrees"
    t = claims.counts(led.rows)
    assert t.loc["inconclusive", "total"] == 1 and "| inconclusive |" in led.markdown()  # the second "AVP lowest" replaced the first


def _overall_with_intervals(half_width):
    """The paper's overall table as this run's, with a 95 % interval of ± half_width (relative) per row."""
    run = paper.overall_cm()[["device", "metric", "value_cm", "pct_of_avp"]].copy()
    run["ci_low_cm"] = run["value_cm"] * (1 - half_width)
    run["ci_high_cm"] = run["value_cm"] * (1 + half_width)
    return run


def test_overall_rows_are_judged_by_their_intervals():
    narrow = claims.add_overall(_ledger(), _overall_with_intervals(0.05)).frame().set_index("claim")
    wide = claims.add_overall(_ledger(), _overall_with_intervals(0.40)).frame().set_index("claim")
    assert narrow.loc["AVP mean RPE (cm)", "verdict"] == "agrees"
    assert narrow.loc["AVP mean RPE (cm)", "run"] == "0.52 [0.49, 0.55]"
    assert wide.loc["AVP mean RPE (cm)", "verdict"] == "inconclusive"  # ±40 % reaches beyond ±25 %
    # the rankings at both ends of the intervals: MQ3 0.77 vs ML2 0.93 (RPE) stay apart at ±5 %, not at ±40 %
    assert narrow.loc["best headset after AVP (RPE)", "verdict"] == "agrees"
    assert wide.loc["best headset after AVP (RPE)", "verdict"] == "inconclusive"
    assert wide.loc["AVP has the lowest RPE of the six", "verdict"] == "inconclusive"
    # the ratios have no interval: their verdict is the value's
    assert wide.loc["MQ3 RPE % of AVP", "verdict"] == narrow.loc["MQ3 RPE % of AVP", "verdict"] == "agrees"
    without = claims.add_overall(_ledger(), _overall_with_intervals(0.40).drop(columns=["ci_low_cm", "ci_high_cm"]))
    assert set(without.frame()["verdict"]) <= {"agrees", "direction only", "disagrees"}


def test_tolerance_claims_at_both_ends_of_the_intervals():
    run = _overall_with_intervals(0.05)
    assert set(claims.add_tolerance_claims(_ledger(), run).frame().head(2)["verdict"]) == {"agrees"}
    # HL2's RPE 1.43 cm: an interval up to 1.43 x 1.2 = 1.72 cm reaches above the VR tolerance (1.56 cm)
    df = claims.add_tolerance_claims(_ledger(), _overall_with_intervals(0.20)).frame().set_index("claim")
    vr = df.loc["all five headsets' mean RPE within the VR tolerance (1.56 cm)"]
    assert vr["verdict"] == "inconclusive" and "top of its 95 % interval 1.72 cm" in vr["run"]


def test_case_study_r2_rows_and_their_comparison_use_the_intervals():
    table = pd.DataFrame({"mapping": "mocap", "granularity": "window", "metric": ["RPE", "APE"], "n": [200, 200],
                          "r2_regression": [0.667, 0.40], "r2_ci_low": [0.0, 0.30], "r2_ci_high": [0.992, 0.45]})
    per_motion = pd.DataFrame(columns=["motion", "metric", "mocap_cm", "avp_cm"])
    df = claims.add_case_study(_ledger(), table, per_motion).frame().set_index("claim")
    assert df.loc["R² RPE, mocap mapping, per window", "verdict"] == "inconclusive"
    assert df.loc["R² APE, mocap mapping, per window", "verdict"] == "agrees"  # 0.30-0.45 within 0.387 ± 25 %
    # R² RPE > R² APE: 0.667 > 0.40, but the intervals overlap
    assert df.loc["R² RPE > R² APE, mocap mapping, per window", "verdict"] == "inconclusive"
    table["r2_ci_low"] = [0.60, 0.30]
    df = claims.add_case_study(_ledger(), table, per_motion).frame().set_index("claim")
    assert df.loc["R² RPE > R² APE, mocap mapping, per window", "verdict"] == "agrees"


def test_correlation_sign_and_pooled_claims_use_the_intervals():
    feats = paper.correlation_signs()
    f0 = feats.iloc[0]
    devices = ["AVP", "MQ3", "HL2"]
    sign = float(f0["paper_sign"])
    averaged = pd.DataFrame({"device": devices, "feature": f0["feature"], "r_nanmean": [0.3 * sign] * 3,
                             "nanmean_ci_low": [0.1 * sign, 0.1 * sign, -0.2 * sign],
                             "nanmean_ci_high": [0.5 * sign, 0.5 * sign, 0.4 * sign]})
    averaged[["nanmean_ci_low", "nanmean_ci_high"]] = np.sort(averaged[["nanmean_ci_low", "nanmean_ci_high"]], axis=1)
    sign_table = pd.DataFrame([{"feature": f0["feature"], "label": f0["label"], "paper_sign": sign,
                                "devices_with_paper_sign": 3, "devices": 3}])
    pooled = pd.DataFrame({"device": "AVP", "feature": [f0["feature"]], "r": [0.10], "ci_low": [0.02],
                           "ci_high": [0.20]})
    df = claims.add_correlation_claims(_ledger(), sign_table, averaged, pooled).frame()
    row = df[df["claim"].str.startswith("r(RPE")].iloc[0]
    assert row["verdict"] == "agrees" and "2 with all of the 95 % interval on that side" in row["run"]
    top = df[df["claim"].str.startswith("AVP pooled")].iloc[0]
    assert top["verdict"] == "inconclusive"  # r = 0.10 < 0.15, its interval reaches 0.20
    averaged.loc[2, ["nanmean_ci_low", "nanmean_ci_high"]] = sorted([-0.2 * sign, -0.1 * sign])
    averaged.loc[1, ["nanmean_ci_low", "nanmean_ci_high"]] = sorted([-0.1 * sign, 0.4 * sign])
    row = claims.add_correlation_claims(_ledger(), sign_table, averaged, pooled).frame().iloc[0]
    assert row["verdict"] == "inconclusive"  # 1 sure, 1 against, 1 open: most devices or not


# ------------------------------------------------------------------------------------------
# by construction


def test_injections_follow_the_profiles():
    profiles = {"_fit": {"targets": "paper Table tab:OverallTrackingResult"},
                "_case_study": {"shared_weight": {"rotate": 0.0, "shift": 0.1, "inspect": 0.6, "patrol": 0.6}},
                "AVP": {"cameras": [{}] * 6, "latency_s": 0.0}, "HL2": {"cameras": [{}] * 4, "latency_s": 0.035}}
    inj = claims.simulator_injections(profiles=profiles, simulated=True)
    assert inj["overall"].level == "yes" and "tab:OverallTrackingResult" in inj["overall"].what
    assert inj["case_study"].level == "yes" and "inspect 0.6" in inj["case_study"].what
    assert "35 ms" in inj["hl2"].what
    assert inj["cameras"].level == "partly" and "AVP 6" in inj["cameras"].what
    assert set(i.level for i in inj.values()) <= set(claims.BY_CONSTRUCTION)


def test_nothing_is_by_construction_on_a_dataset_the_simulator_did_not_write(tmp_path):
    inj = claims.simulator_injections(tmp_path)
    assert not claims.is_simulated(tmp_path)
    assert {k: v.level for k, v in inj.items() if k != "link"} == {k: "no" for k in inj if k != "link"}


def _ledger(**kw):
    return claims.Ledger("04_overall_accuracy", injections=claims.simulator_injections(simulated=True), **kw)


def test_every_overall_table_row_is_by_construction():
    run = paper.overall_cm()[["device", "metric", "value_cm", "pct_of_avp"]]
    led = claims.add_overall(_ledger(), run)
    df = led.frame()
    assert len(df) >= 30
    assert set(df.loc[~df["where"].str.contains("paper's"), "by_construction"]) == {"yes"}
    # the paper's own table against its quotes: HL2's APE is 2.52x, not 2.8x
    own = df[df["claim"] == "HL2 APE ≈ 2.8× AVP, on the paper's own table"].iloc[0]
    assert own["run"] == "2.52×" and own["by_construction"] == "no"


def test_per_scenario_on_the_papers_own_table_counts_its_exceptions():
    led = claims.add_per_scenario(_ledger(), paper.per_scenario_table())
    df = led.frame().set_index("claim")
    own = df.loc["AVP below all other headsets in every scenario x metric cell, on the paper's own table"]
    assert own["run"].startswith("30 of 32") and own["verdict"] == "disagrees"
    own_orb = df.loc["AVP below all other devices, ORB3 included in every scenario x metric cell, on the paper's own "
                     "table"]
    assert own_orb["run"].startswith("27 of 32")


def test_a_row_added_again_replaces_the_first():
    led = _ledger()
    led.value("5", "x", 1.0, 2.0)
    led.value("5", "x", 1.0, 1.1)
    assert len(led.rows) == 1 and led.rows[0].verdict == "agrees"


def test_claim_refuses_unknown_verdicts_and_kinds():
    with pytest.raises(XrlabError):
        claims.Claim("5", "c", "1", "1", "fine", "no", "04")
    with pytest.raises(XrlabError):
        _ledger().add("5", "c", 1, 1, "agrees", built="magic")
    with pytest.raises(XrlabError):
        claims.Ledger("overall", injections={})


# ------------------------------------------------------------------------------------------
# the generated closing cell against its rows

_VERDICT_IN_LINE = re.compile(r"→ \*\*(agrees|direction only|inconclusive|disagrees|not testable here)\*\*")


def _rows_of_every_kind():
    led = _ledger()
    led.value("5", "a number that agrees", 1.0, 1.1, built="overall")
    led.value("5.2", "a change in the right direction", 22.0, 58.0, baseline=0.0, built="speed")
    led.same("5.1", "a ranking that fails", "HL2", "XR2U", built="none")
    led.untestable("3.2", "something the dataset lacks", "100 Hz", "no stream")
    led.share("5.3", "a count", 28, 48, 10, 48, built="environment")
    led.value("6.3", "a number whose interval reaches outside", 0.830, 0.667, digits=3, interval=(0.0, 0.992))
    return led


def test_summary_markdown_states_each_rows_verdict_and_no_other():
    led = _rows_of_every_kind()
    text = led.markdown()
    lines = [line for line in text.splitlines() if line.startswith("- §")]
    assert len(lines) == len(led.rows)
    for row, line in zip(led.rows, lines):
        found = _VERDICT_IN_LINE.findall(line)
        assert found == [row.verdict], (row, line)
        assert row.claim in line and row.paper in line and row.run in line
        if row.by_construction == "yes":
            assert "*by construction:" in line and row.injected in line
        elif row.by_construction == "partly":
            assert "*partly by construction:" in line
        else:
            assert "by construction" not in line
    # outside the per-claim lines no verdict word is asserted about any claim
    rest = "\n".join(line for line in text.splitlines() if not line.startswith("- §") and not line.startswith("|"))
    rest = rest.replace(claims.RULES_TEXT.format(pct="25"), "")
    assert not re.search(r"\b(agree|agrees|disagrees|direction only|inconclusive)\b", rest)


def test_summary_markdown_counts_match_the_rows():
    led = _rows_of_every_kind()
    t = claims.counts(led.rows)
    assert t.loc["total", "total"] == len(led.rows)
    for v in claims.VERDICTS:
        assert t.loc[v, "total"] == sum(r.verdict == v for r in led.rows)
    table = [line for line in led.markdown().splitlines() if line.startswith("| ")]
    by_verdict = {line.split("|")[1].strip(): line for line in table[1:]}
    for v in claims.VERDICTS:
        assert by_verdict[v].split("|")[-2].strip() == str(t.loc[v, "total"])


@pytest.mark.parametrize("verdict", claims.VERDICTS)
def test_summary_markdown_is_a_pure_function_of_the_rows(verdict):
    row = claims.Claim("6.3", "R² RPE per window", "0.830", "0.805 [0.712, 0.871]", verdict, "partly", "09", "shared")
    a = claims.summary_markdown([row])
    b = claims.summary_markdown(pd.DataFrame([row.__dict__]))
    assert a == b
    assert _VERDICT_IN_LINE.findall(a) == [verdict]


def test_summary_markdown_without_rows():
    assert "No claim" in claims.summary_markdown([])


# ------------------------------------------------------------------------------------------
# collection into claims.csv


def test_ledger_saved_collected_and_read_back(tmp_path):
    led = _rows_of_every_kind()
    led.save(out_dir=tmp_path)
    other = claims.Ledger("09_case", injections=claims.simulator_injections(simulated=False), tolerance=0.25)
    other.value("6.3", "R² APE", 0.387, 0.5, digits=3)
    other.save(out_dir=tmp_path)
    path, frame = claims.write_ledger(tmp_path)
    assert path.name == "claims.csv" and len(frame) == len(led.rows) + 1
    first = path.read_text().splitlines()[0]
    assert first.startswith("#") and "tolerance=0.25" in first
    df = pd.read_csv(path, comment="#")
    assert list(df.columns) == list(claims.COLUMNS)
    assert set(df["verdict"]) <= set(claims.VERDICTS)
    assert set(df["by_construction"]) <= set(claims.BY_CONSTRUCTION)
    back, tol = claims.read_ledger(path)
    assert tol == 0.25 and len(back) == len(df)
    # restricted to the notebooks of this run
    _, only = claims.write_ledger(tmp_path, notebooks=["09_case"])
    assert list(only["section"]) == ["6.3"]


def test_fmt_ci():
    assert claims.fmt_ci(0.805, 0.712, 0.871, digits=2) == "0.81 [0.71, 0.87]"
    assert claims.fmt_ci(0.99, np.nan, np.nan) == "0.99 [no interval]"


def test_summary_opens_with_the_ledger_counts_and_lists_every_disagreement(tmp_path):
    from xrlab import report

    led = _rows_of_every_kind()
    led.save(out_dir=tmp_path)
    claims.write_ledger(tmp_path)
    text = report.write_summary(tmp_path, []).read_text()
    head = text.split("## Notebooks")[0]
    assert "## The paper's claims against this run" in head
    assert claims.counts_markdown(led.rows) in head
    bad = [r for r in led.rows if r.verdict == "disagrees"]
    open_ = [r for r in led.rows if r.verdict == "inconclusive"]
    assert f"### Disagrees ({len(bad)})" in head and len(open_) == 1
    assert f"### Inconclusive (the interval reaches both inside and outside) ({len(open_)})" in head
    assert "| inconclusive | 0 | 0 | 1 | 1 |" in head  # the counts table has the verdict's row
    for r in bad + open_:
        assert r.claim in head
    for r in led.rows:
        if r.verdict not in ("disagrees", "inconclusive"):
            assert f"§{r.section} {r.claim}" not in head
