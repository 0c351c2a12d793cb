"""No interval from fewer than two values: ``stats.bootstrap_ci`` and whatever shows its intervals
(``study.overall_table``, ``stats.average_authors_way``, ``xrlab study``) give a missing interval
with its reason, never a zero-width ``[x, x]``."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from xrlab.analysis import stats, study
from xrlab.analysis.stats import average_authors_way, bootstrap_ci
from xrlab.cli import main
from xrlab.errors import StatsError


def test_one_value_has_an_estimate_and_no_interval():
    res = bootstrap_ci([2.5])
    assert res.estimate == pytest.approx(2.5, rel=1e-12) and res.n == 1 and res.n_boot == 0
    assert np.isnan(res.ci_low) and np.isnan(res.ci_high)
    assert res.no_interval == "1 value: an interval needs at least two"
    # one finite value among NaNs is one value
    res = bootstrap_ci([np.nan, 4.0, np.inf])
    assert np.isnan(res.ci_low) and res.n == 1 and res.n_omitted == 2 and res.no_interval.startswith("1 value")
    with pytest.raises(StatsError, match="no finite values"):
        bootstrap_ci([np.nan])


def test_equal_values_have_no_interval_even_when_their_mean_is_not_exact():
    for v in (0.1, 1 / 3, 1e8 + 0.1):  # means of copies that float64 does not give back exactly
        res = bootstrap_ci(np.full(7, v))
        assert np.isnan(res.ci_low) and res.no_interval == "all 7 values equal: resampling them gives no spread"


def test_two_values_give_their_range():
    """At n = 2 the percentile interval is the range of the two values (a resample of one value
    twice has probability 1/4 > 2.5 %): covered 0.50 of the time, the docstring's table says so."""
    res = bootstrap_ci([1.0, 3.0], n_boot=2000)
    assert (res.ci_low, res.ci_high) == (pytest.approx(1.0, abs=1e-12), pytest.approx(3.0, abs=1e-12))
    assert res.no_interval == ""


def test_an_interval_is_never_zero_width():
    rng = np.random.default_rng(1)
    for i in range(300):
        n = int(rng.integers(1, 6))
        v = rng.choice([0.1, 0.2, 0.7], size=n) if i % 2 else rng.normal(size=n)  # many ties
        res = bootstrap_ci(v, n_boot=200, seed=i)
        if res.no_interval:
            assert np.isnan(res.ci_low) and np.isnan(res.ci_high)
        else:
            assert res.ci_high - res.ci_low > 1e-12 * max(1.0, abs(res.estimate)), (v, res)


def test_the_stream_of_draws_does_not_depend_on_whether_an_interval_results():
    """overall_table passes one Generator through every device: a device without an interval
    takes as many draws as one with, so the next device's interval is the same either way."""
    a, b = np.random.default_rng(5), np.random.default_rng(5)
    bootstrap_ci([1.0, 2.0, 4.0], n_boot=300, seed=a)
    bootstrap_ci([2.0, 2.0, 2.0], n_boot=300, seed=b)  # no interval
    after_a = bootstrap_ci([1.0, 5.0, 2.0, 8.0], n_boot=300, seed=a)
    after_b = bootstrap_ci([1.0, 5.0, 2.0, 8.0], n_boot=300, seed=b)
    assert (after_a.ci_low, after_a.ci_high) == pytest.approx((after_b.ci_low, after_b.ci_high), abs=1e-12)


def _scores(values):
    """A minimal scores frame for the sound way: ``values`` maps device -> per-scenario RPE means (m)."""
    rows = []
    for dev, vs in values.items():
        for k, v in enumerate(vs):
            rows.append({"recording": f"S1_Rotation_Featurerich_{50 + k}", "kind": "scenario", "group": "S1",
                         "motion": "Rotate", "environment": "Feature-rich", "pace_bpm": 50 + k,
                         "scenario": f"R-FR-{50 + k}", "scenario_id": "R-FR", "device": dev, "way": "sound",
                         "metric": "RPE", "statistic": "mean", "value_m": v})
    df = pd.DataFrame(rows)
    df["value_cm"] = 100 * df["value_m"]
    return df


def test_overall_table_has_no_interval_over_one_scenario_and_says_why():
    scores = _scores({"AVP": [0.010, 0.012, 0.011, 0.013], "MQ3": [0.020], "HL2": [0.03, np.nan, 0.031]})
    t = study.overall_table(scores, way="sound", ci=True, n_boot=500).set_index("device")
    assert t.loc["AVP", "no_interval"] == "" and t.loc["AVP", "ci_low_cm"] < t.loc["AVP", "ci_high_cm"]
    assert np.isnan(t.loc["MQ3", "ci_low_cm"]) and np.isnan(t.loc["MQ3", "ci_high_cm"])
    assert t.loc["MQ3", "no_interval"] == "over scenarios: 1 value: an interval needs at least two"
    assert t.loc["MQ3", "value_cm"] == pytest.approx(2.0, rel=1e-12) and t.loc["MQ3", "n_scenarios"] == 1
    assert np.isnan(t.loc["HL2", "ci_low_cm"]) and t.loc["HL2", "no_interval"] == "1 of 3 scenario values missing"


def test_average_authors_way_says_why_a_row_has_no_interval():
    table = pd.DataFrame({"device": ["A"] * 3 + ["B"] * 3, "scenario": ["s1", "s2", "s3"] * 2,
                          "feature": "Brightness", "r": [0.1, 0.3, 0.2, 0.4, np.nan, np.nan]})
    table.attrs["by"] = ["device", "scenario"]
    out = average_authors_way(table, n_boot=300).set_index("device")
    assert out.loc["A", "nanmean_no_interval"] == "" and out.loc["A", "nanmean_ci_low"] < out.loc["A", "nanmean_ci_high"]
    assert np.isnan(out.loc["B", "nanmean_ci_low"]) and out.loc["B", "nanmean_no_interval"].startswith("1 value")


def _strict_json(text):
    def refuse(name):
        raise ValueError(f"{name} is not JSON")
    return json.loads(text, parse_constant=refuse)


def test_study_cli_prints_no_interval_as_null_and_dash_with_the_reason(tmp_path, monkeypatch, capsys):
    scores = _scores({"AVP": [0.010, 0.012, 0.011, 0.013], "MQ3": [0.020]})
    scores = pd.concat([scores, scores.assign(statistic="rmse")], ignore_index=True)
    log = pd.DataFrame({"recording": ["r"], "device": ["AVP"], "way": ["sound"], "problem": [""], "scored": [True]})
    monkeypatch.setattr(study, "load_or_score", lambda root, **kw: study.StudyResult(scores, pd.DataFrame(), log))
    assert main(["study", str(tmp_path), "--json", "--ways", "sound", "--jobs", "serial"]) == 0
    doc = _strict_json(capsys.readouterr().out)  # NaN would not be JSON
    assert doc["sound"]["MQ3"]["rpe_mean_ci95_m"] is None
    assert doc["sound"]["MQ3"]["rpe_mean_ci95_missing"] == "over scenarios: 1 value: an interval needs at least two"
    lo, hi = doc["sound"]["AVP"]["rpe_mean_ci95_m"]
    assert lo < hi and "rpe_mean_ci95_missing" not in doc["sound"]["AVP"]
    assert main(["study", str(tmp_path), "--ways", "sound", "--jobs", "serial"]) == 0
    out = capsys.readouterr().out
    mq3 = next(line for line in out.splitlines() if line.strip().startswith("MQ3"))
    assert "—" in mq3 and "[2.00, 2.00]" not in out
    assert "MQ3 RPE: over scenarios: 1 value: an interval needs at least two" in out


def test_constant_series_have_no_correlation_and_no_r2():
    """A constant series whose mean float64 does not give back exactly (0.1 repeated) is constant:
    its deviations from the computed mean are rounding noise (r was 0.0, R² -7.7e33, lag-1 0.67)."""
    y = np.arange(10.0)
    for v in (0.1, 0.7, 2.675, 1e8 + 0.1):
        x = np.full(10, v)
        assert np.isnan(stats.pearson_r(x, y)) and np.isnan(stats.correlate(x, y).r)
        assert np.isnan(stats.r2_identity(x, y)) and np.isnan(stats.lag1_autocorrelation(x))
    # a series that varies by far more than the tolerance is not constant
    assert stats.pearson_r(1e8 + np.arange(10.0) * 1e-3, y) == pytest.approx(1.0, abs=1e-6)


def test_a_constant_series_needs_no_blocks():
    """Its autocovariances are rounding noise (np.full(300, 0.7) gave a block length of 33)."""
    assert stats.block_length(np.full(300, 0.7)) == 1
    assert bootstrap_ci(np.full(300, 0.7), block_len="auto").block_len == 1
