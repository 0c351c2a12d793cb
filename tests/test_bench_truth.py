"""The two truth benchmarks' reports and ``--check`` rule, on the small simulated dataset (nothing is
generated across seeds here; the benchmarks themselves run from ``make bench``)."""

from __future__ import annotations

import importlib.util

import pandas as pd
import pytest

from xrlab.analysis import truth
from xrlab.config import checkout_root


def _bench(name):
    path = checkout_root() / "benchmarks" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def rows(small_dataset, tmp_path_factory):
    out = truth.offsets_against_truth(small_dataset, executor="serial", progress=False,
                                      work=tmp_path_factory.mktemp("bench_truth_work"))
    return out.assign(seed=3)


def test_offsets_report_lists_every_device_and_passes_the_check(rows):
    bench = _bench("bench_offsets_truth")
    text, bad = bench.report(rows, [(3, 1.0, 1.0, True)], [3], 10.0)
    assert len(bad) == 0
    for dev in ("AVP", "MQ3", "XR2U", "HL2", "ML2"):
        assert f"| sound | {dev} |" in text
        assert f"| calibration | {dev} |" in text
    assert "ORB3 (not estimated" in text and "0 beyond 2 ms or refused" in text


def test_offsets_check_fails_on_an_error_beyond_2_ms_or_a_refusal(rows):
    bench = _bench("bench_offsets_truth")
    worse = rows.copy()
    i = worse.index[(worse.device == "MQ3") & (worse.estimator == "sound")][0]
    worse.loc[i, "error_ms"] = 2.5
    j = worse.index[(worse.device == "AVP") & (worse.estimator == "calibration")][0]
    worse.loc[j, "refused"] = "ambiguous time offset (test)"
    text, bad = bench.report(worse, [(3, 1.0, 1.0, True)], [3], 10.0)
    assert sorted(bad.device) == ["AVP", "MQ3"]
    assert "refused: ambiguous time offset (test)" in text and "error +2.50 ms" in text
    # ORB3's end-alignment error (tens of ms) is never part of the check
    assert (rows[rows.device == "ORB3"].error_ms.abs() > 2).any()


def test_truth_scores_table_has_one_row_per_way_and_device():
    bench = _bench("bench_truth_scores")
    table = pd.DataFrame([{"way": w, "device": d, "metric": m, "estimated_cm": 1.02, "truth_cm": 1.0,
                           "change_pct": 2.0, "calibration_pct": -0.04, "clock_pct": 2.0}
                          for w in ("authors", "sound") for d in ("AVP", "MQ3") for m in ("RPE", "APE")])
    md = bench.table_markdown(table)
    lines = md.splitlines()
    assert len(lines) == 2 + 4
    assert lines[2] == ("| authors | AVP | 1.02 | 1.00 | +2.0 % | +0.0 % | +2.0 % | 1.02 | 1.00 | +2.0 % | +0.0 % "
                        "| +2.0 % |")
    assert bench.table_markdown(table, parts=False).splitlines()[2] == (
        "| authors | AVP | 1.02 | 1.00 | +2.0 % | 1.02 | 1.00 | +2.0 % |")
