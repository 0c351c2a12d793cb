"""The README's table "Calibration and clocks, held to the truth" is the output of
``benchmarks/bench_calib_truth.py`` (its committed result file), figure by figure."""

from pathlib import Path

from xrlab.config import checkout_root
from xrlab.testing.readme import assert_printed, numbers, table_rows, tables

SECTION = "Calibration and clocks, held to the truth"
RESULTS = Path(checkout_root()) / "benchmarks" / "results" / "bench_calib_truth.md"
#: README row label -> the benchmark's method name
ROWS = {"generalised least squares": "generalised least squares", "ordinary least squares": "ordinary least squares",
        "translation-only model": "translation only", "the authors' 11³ grid": "authors' grid", "the floor": "floor"}


def _summary():
    (summary,) = [t for t in tables(RESULTS.read_text()) if t and "lever_rms_mm" in t[0]]
    return {r["method"]: r for r in summary}


def test_readme_table_is_the_benchmark_output():
    bench = _summary()
    rows = table_rows(SECTION)
    assert len(rows) == len(ROWS)
    for row in rows:
        (key,) = [k for k in ROWS if row["estimator"].startswith(k)]
        b = bench[ROWS[key]]
        rms, mx = numbers(row["lever-arm error, RMS (max)"])
        assert_printed(float(b["lever_rms_mm"]), rms, f"{key} RMS (mm)")
        assert_printed(float(b["lever_max_mm"]), mx, f"{key} max (mm)")
        assert row["within 2 mm"] == b["within_2mm"], key
        if b["region_95_holds_truth"] != "-":
            assert row["95 % region holds the truth"] == b["region_95_holds_truth"], key
        if b["offset_within_2ms"] != "-":
            assert row["within 2 ms"] == b["offset_within_2ms"], key
            (off,) = numbers(row["clock offset, largest error"])
            assert_printed(float(b["offset_max_abs_ms"]), off, f"{key} largest offset error (ms)")


def test_readme_floor_sentence_is_the_benchmark_output():
    text = " ".join(Path(checkout_root(), "README.md").read_text().split())
    bench = _summary()
    assert f"its expected error is {float(bench['floor']['floor_rms_sd_mm']):.2f} mm RMS" in text
    g, f = float(bench["generalised least squares"]["lever_rms_mm"]), float(bench["floor"]["lever_rms_mm"])
    assert g <= 1.15 * f and "comes within 15 % of the floor" in text
