"""The case study's R² intervals, both AVP -> target mappings and the per-motion order
(xrlab.analysis.casestudy.r2_interval, run_case_study, per_motion_means)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from xrlab.analysis import casestudy, paper
from xrlab.analysis.paper import AUTHORS_AVP_TO_XR2U_M


def _ar1(n, phi, rng):
    e = rng.standard_normal(n)
    out = np.empty(n)
    out[0] = e[0]
    for i in range(1, n):
        out[i] = phi * out[i - 1] + e[i]
    return out


def test_r2_interval_brackets_the_estimate_and_is_the_square_of_rs():
    rng = np.random.default_rng(3)
    x = _ar1(600, 0.7, rng)
    y = x + 0.8 * _ar1(600, 0.7, rng)
    groups = np.repeat(["a", "b", "c"], 200)
    r2, lo, hi = casestudy.r2_interval(x, y, groups=groups, n_boot=300)
    assert 0.0 <= lo < r2 < hi <= 1.0
    assert np.isclose(r2, np.corrcoef(x, y)[0, 1] ** 2)


def test_r2_interval_containing_zero_starts_at_zero():
    rng = np.random.default_rng(4)
    x, y = rng.standard_normal(40), rng.standard_normal(40)
    _r2, lo, hi = casestudy.r2_interval(x, y, block_bootstrap=False)
    assert lo == 0.0 and 0.0 < hi < 1.0


def test_r2_interval_of_four_independent_points_is_wide_but_defined():
    r2, lo, hi = casestudy.r2_interval([1.0, 2.0, 3.0, 4.5], [1.1, 1.9, 3.2, 4.4], block_bootstrap=False)
    assert np.isfinite(lo) and np.isfinite(hi) and lo <= r2 <= hi


def test_per_motion_means_in_the_papers_order():
    rows = []
    for motion in ("Patrol", "Inspect", "Rotate", "Shift"):
        for source, v in (("mocap", 0.02), ("avp", 0.01)):
            rows.append({"recording": motion, "motion": motion, "metric": "APE", "source": source, "t": 0.0,
                         "value_m": v})
    m = casestudy.per_motion_means(pd.DataFrame(rows))
    assert list(m["motion"]) == list(paper.MOTIONS)
    assert np.allclose(m["avp_minus_mocap_pct"], -50.0)


def test_run_case_study_reports_both_mappings_and_no_single_granularity(tiny_dataset):
    res = casestudy.run_case_study(tiny_dataset, n_boot=200)
    assert "closest_granularity" not in res
    assert set(res["tables"]) == set(casestudy.MAPPINGS)
    t = res["all_tables"]
    assert set(t["mapping"]) == set(casestudy.MAPPINGS)
    assert set(t["granularity"]) == {"timestamp", "window", "trajectory"}
    ok = t.dropna(subset=["r2_ci_low", "r2_ci_high"])
    assert len(ok) >= 8
    assert ((ok["r2_ci_low"] <= ok["r2_regression"] + 1e-12) & (ok["r2_regression"] <= ok["r2_ci_high"] + 1e-12)).all()
    assert np.allclose(np.asarray(res["rigs"]["authors"]["T_avp_target"])[:3, 3], AUTHORS_AVP_TO_XR2U_M)
    assert np.allclose(np.asarray(res["rigs"]["authors"]["T_avp_target"])[:3, :3], np.eye(3))
    # the returned table is the requested mapping's (method="mocap" by default)
    assert set(res["table"]["mapping"]) == {"mocap"}


def test_agreement_table_r2_identity_takes_the_mocap_errors_as_the_truth():
    """The identity R² is of the AVP-based errors as predictions of the mocap-based ones:
    1 - SSE / SS_tot(mocap). Here the AVP-based errors have half the spread, so the swapped reading
    (SS_tot of the AVP-based errors) differs by far more than the tolerance."""
    rng = np.random.default_rng(7)
    rows = []
    for k, motion in enumerate(paper.MOTIONS):
        t = np.arange(0.0, 20.0, 0.02)
        mocap = 0.02 + 0.01 * k + 0.01 * np.abs(np.sin(t * (1 + k))) + 0.002 * rng.standard_normal(len(t))
        avp = 0.5 * mocap + 0.004
        for source, v in (("mocap", mocap), ("avp", avp)):
            rows.append(pd.DataFrame({"recording": f"AVPGT_{motion}", "motion": motion, "metric": "APE",
                                      "source": source, "t": t, "value_m": v}))
    errors = pd.concat(rows, ignore_index=True)
    errors = pd.concat([errors, errors.assign(metric="RPE")], ignore_index=True)
    table, paired = casestudy.agreement_table(errors, n_boot=50)
    for _, r in table.iterrows():
        p = paired[(r["metric"], r["granularity"])]
        mocap, avp = p["mocap_m"].to_numpy(), p["avp_m"].to_numpy()
        want = 1 - ((mocap - avp) ** 2).sum() / ((mocap - mocap.mean()) ** 2).sum()
        swapped = 1 - ((mocap - avp) ** 2).sum() / ((avp - avp.mean()) ** 2).sum()
        assert r["r2_identity"] == pytest.approx(want, rel=1e-9, abs=1e-12), (r["metric"], r["granularity"])
        assert abs(want - swapped) > 0.1
