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

_VERDICT_IN_LINE = re.compile(r"→ \*\*(agrees|direction only|disagrees|not testable here)\*\*")


def _rows_of_every_kind():
    led = _ledger()
    led.value("5", "a number that agrees", 1.0, 1.1, built="overall")
    led.value("5.2", "a change in the right direction", 22.0, 58.0, baseline=0.0, built="speed")
    led.same("5.1", "a ranking that fails", "HL2", "XR2U", built="none")
    led.untestable("3.2", "something the dataset lacks", "100 Hz", "no stream")
    led.share("5.3", "a count", 28, 48, 10, 48, built="environment")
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
    assert not re.search(r"\b(agree|agrees|disagrees|direction only)\b", rest.replace("numbers agree within", ""))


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
    assert f"### Disagrees ({len(bad)})" in head
    for r in bad:
        assert r.claim in head
    for r in led.rows:
        if r.verdict != "disagrees":
            assert f"§{r.section} {r.claim}" not in head
