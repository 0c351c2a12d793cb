"""The README's Speed table is its benchmarks' output: every figure a benchmark writes to
``benchmarks/results/*.md`` must be that output at the README's digits
(``benchmarks/readme_numbers.py``, run here on the committed result files; no benchmark runs).
Also the few README figures that restate others (the intro's speed-up range, the evo-equality
tolerance)."""

import importlib.util
import re

import pytest

from xrlab.config import checkout_root
from xrlab.testing.readme import assert_printed, numbers, readme_text, row_with


def _script():
    path = checkout_root() / "benchmarks" / "readme_numbers.py"
    spec = importlib.util.spec_from_file_location("readme_numbers", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_speed_table_is_the_benchmarks_output():
    mod = _script()
    rows = mod.compare()
    assert len(rows) == len(mod.CLAIMS) >= 56
    bad = [f"{key} / {col}: {problem}" for key, col, _, _, problem in rows if problem]
    assert not bad, "\n".join(bad)


def test_a_wrong_readme_figure_is_caught():
    """The comparison fails on a README that prints another figure (here 671x -> 672x)."""
    mod = _script()
    text = readme_text()
    assert "**671×**" in text
    rows = mod.compare(text.replace("**671×**", "**672×**"))
    bad = [(key, col) for key, col, _, _, problem in rows if problem]
    assert bad == [("RPE Δ = 0.1 m", "ratio")]


def test_intro_speed_range_is_the_tables():
    text = " ".join(readme_text().split())
    m = re.search(r"and run (\d+)–(\d+)× faster \(table below\)", text)
    assert m, "README's intro sentence on the speed-up changed: update this test"
    ratios = []
    for key in ("RPE Δ = 0.1 m", "SE(3) Umeyama", "nearest-time association", "APE translation", "RPE 1 frame",
                "RPE 10° all pairs"):
        ratios += [float(t) for t in numbers(row_with("Speed (measured here, 2 shared cores)", key)["ratio"])]
    # the intro's range is the table's (as printed there: 21.1x -> 21)
    assert_printed(min(ratios), m.group(1), "slowest speed-up in the intro")
    assert_printed(max(ratios), m.group(2), "fastest speed-up in the intro")


def test_default_dataset_row_describes_the_default_dataset():
    from xrlab.sim.specs import all_specs
    from xrlab.sim.testbed import DEFAULT_DURATION_S

    first = row_with("Speed (measured here, 2 shared cores)", "default dataset generation")
    m = re.search(r"\((\d+) recordings, (\d+) s each, sampled frames\)", next(iter(first.values())))
    assert m, f"README row changed shape: {first}"
    assert_printed(len(all_specs()), m.group(1), "recordings in the default dataset", exact=True)
    assert_printed(DEFAULT_DURATION_S, m.group(2), "default trial length (s)", exact=True)


def test_printed_digit_helpers():
    from xrlab.testing.readme import printed_tolerance

    assert numbers("(2.38, 86.63, 274.13) mm, +264.9 ms, 16,869 pairs, n = 1800, −3.0 ms") == [
        "2.38", "86.63", "274.13", "+264.9", "16,869", "1800", "−3.0"]
    assert (printed_tolerance("86.63"), printed_tolerance("16,869"), printed_tolerance("−3.0")) == (0.005, 0.5, 0.05)
    assert_printed(86.62637, "86.63", "x")
    assert_printed(-2.9852, "−3.0", "x")
    for bad, token in ((86.6249, "86.63"), (16868.0, "16,869"), (-2.94, "−3.0")):
        with pytest.raises(AssertionError, match="README prints x"):
            assert_printed(bad, token, "x", exact=token == "16,869")
