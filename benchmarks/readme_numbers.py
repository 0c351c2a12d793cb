"""Compare the README's Speed table with the benchmarks' result files, digit by digit.

    python benchmarks/readme_numbers.py       # exit 1 when a README figure is not its benchmark's output

Every figure of the table that a benchmark prints is listed in :data:`CLAIMS` with where it
comes from (``benchmarks/results/<bench>.md``, a row, a column); the README figure must be that
output rounded to the README's digits (:func:`xrlab.testing.readme.assert_printed`). So after
a benchmark is run again and its result file committed, this script (and
``tests/test_readme_numbers.py``, which runs it on the committed files) says which README
figures to copy from it. Figures no benchmark writes to a file (the simulator's generation time
and memory, ``make reproduce``'s time) are marked "measured once" in the README with their
command; the accuracies of the calibration and sync rows are also held by
``tests/test_readme_calib_claims.py`` and ``tests/test_readme_sync_claims.py``.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

from xrlab.testing.readme import assert_printed, numbers, row_with, table_rows, tables

RESULTS = Path(__file__).resolve().parent / "results"
SECTION = "Speed (measured here, 2 shared cores)"


def _row(texts, file, row):
    """The one row of a result file whose first cell is ``row`` (else: contains it)."""
    rows = [r for t in tables(texts[file]) for r in t]
    found = [r for r in rows if next(iter(r.values())) == row] or [r for r in rows if row in next(iter(r.values()))]
    if len(found) != 1:
        raise AssertionError(f"results/{file}: {len(found)} rows whose first cell is or contains {row!r}")
    return found[0]


def _cell(file, row, column):
    """The first number of one result file's row and column."""
    def get(texts):
        return float(numbers(_row(texts, file, row)[column])[0].replace(",", ""))
    return get


def _column(file, header, column, how):
    """min / max / count of a column over the rows of the result file's table whose header has ``header``."""
    def get(texts):
        found = [t for t in tables(texts[file]) if t and header in t[0]]
        if len(found) != 1:
            raise AssertionError(f"results/{file}: {len(found)} tables with a column {header!r}")
        vals = [float(numbers(r[column])[0]) for r in found[0] if numbers(r[column])]
        return {"min": min, "max": max, "count": len}[how](vals)
    return get


def _sorted(file, row, columns, which):
    """The lower (``which=0``) or higher of the first numbers of ``columns`` in one row."""
    def get(texts):
        return sorted(_cell(file, row, c)(texts) for c in columns)[which]
    return get


def _max_abs(file, row, column):
    def get(texts):
        return float(re.search(r"max abs ([\d.]+)", _row(texts, file, row)[column]).group(1))
    return get


def _regex(file, pattern, group=1):
    """A number a result file states in its text (e.g. its data sizes)."""
    def get(texts):
        m = re.search(pattern, texts[file])
        if not m:
            raise AssertionError(f"results/{file}: no match for {pattern!r}")
        return float(m.group(group))
    return get


EVO = "bench_vs_evo.md"
CAL = "bench_calib.md"
SYNC = "bench_sync.md"
FEAT = "bench_features.md"
STATS = "bench_stats.md"
SCALE = "bench_scaling.md"
PAPER_RPE = "RPE 0.1 m all pairs, point distance (paper)"
SYM = "5 ms each way, +-3 ms, 10 % loss"
ASYM = "2 ms up / 8 ms down"
AUTHORS = ("authors' AVP (last half)", "authors' Unity (all)")

#: (README row: text in its first cell, README column, which number of the cell (0-based), source)
CLAIMS = [
    ("RPE Δ = 0.1 m", "what", 1, _regex(EVO, r"estimate (\d+) poses")),
    ("nearest-time association", "what", 0, _regex(EVO, r"reference (\d+) poses")),
    ("nearest-time association", "what", 1, _regex(EVO, r"estimate (\d+) poses")),
    ("RPE 10° all pairs", "what", 1, _regex(EVO, r"RPE 10 deg all pairs, first (\d+) poses")),
    ("correlation with a 95 % interval", "what", 1, _regex(STATS, r"n = (\d+), n_boot = (\d+)\)", 1)),
    ("correlation with a 95 % interval", "what", 2, _regex(STATS, r"n = (\d+), n_boot = (\d+)\)", 2)),
    ("RPE Δ = 0.1 m", "xrlab", 0, _cell(EVO, PAPER_RPE, "xrlab time [s]")),
    ("RPE Δ = 0.1 m", "baseline", 2, _cell(EVO, PAPER_RPE, "evo time [s]")),
    ("RPE Δ = 0.1 m", "ratio", 0, _cell(EVO, PAPER_RPE, "speed-up")),
    ("SE(3) Umeyama", "xrlab", 0, _cell(EVO, "SE(3) alignment (Umeyama + apply)", "xrlab time [s]")),
    ("SE(3) Umeyama", "xrlab", 1, _cell(EVO, "xrlab with its mirror check", "xrlab time [s]")),
    ("SE(3) Umeyama", "baseline", 0, _cell(EVO, "SE(3) alignment (Umeyama + apply)", "evo time [s]")),
    ("SE(3) Umeyama", "ratio", 0, _cell(EVO, "SE(3) alignment (Umeyama + apply)", "speed-up")),
    ("SE(3) Umeyama", "ratio", 1, _cell(EVO, "xrlab with its mirror check", "speed-up")),
    ("nearest-time association", "xrlab", 0, _cell(EVO, "association (nearest", "xrlab time [s]")),
    ("nearest-time association", "baseline", 0, _cell(EVO, "association (nearest", "evo time [s]")),
    ("nearest-time association", "ratio", 0, _cell(EVO, "association (nearest", "speed-up")),
    ("APE translation", "xrlab", 0, _cell(EVO, "APE translation", "xrlab time [s]")),
    ("APE translation", "baseline", 0, _cell(EVO, "APE translation", "evo time [s]")),
    ("APE translation", "ratio", 0, _cell(EVO, "APE translation", "speed-up")),
    ("RPE 1 frame", "xrlab", 0, _cell(EVO, "RPE 1 frame", "xrlab time [s]")),
    ("RPE 1 frame", "baseline", 0, _cell(EVO, "RPE 1 frame", "evo time [s]")),
    ("RPE 1 frame", "ratio", 0, _cell(EVO, "RPE 1 frame", "speed-up")),
    ("RPE 10° all pairs", "xrlab", 0, _cell(EVO, "first 2000 poses", "xrlab time [s]")),
    ("RPE 10° all pairs", "baseline", 0, _cell(EVO, "first 2000 poses", "evo time [s]")),
    ("RPE 10° all pairs", "ratio", 0, _cell(EVO, "first 2000 poses", "speed-up")),
    ("peak memory", "xrlab", 0, _column(EVO, "xrlab peak [MB]", "xrlab peak [MB]", "min")),
    ("peak memory", "xrlab", 1, _column(EVO, "xrlab peak [MB]", "xrlab peak [MB]", "max")),
    ("peak memory", "baseline", 0, _column(EVO, "evo peak [MB]", "evo peak [MB]", "min")),
    ("peak memory", "baseline", 1, _column(EVO, "evo peak [MB]", "evo peak [MB]", "max")),
    ("whole path", "what", 1, _cell(SCALE, "4,000,000", "N poses per trajectory")),
    ("whole path", "xrlab", 0, _cell(SCALE, "4,000,000", "total [s]")),
    ("whole path", "xrlab", 1, _cell(SCALE, "4,000,000", "peak [bytes per pose]")),
    ("whole path", "baseline", 0, _regex(SCALE, r"the budget of (\d+)")),
    ("whole path", "ratio", 2, _regex(SCALE, r"CPU time with the fixed mmap threshold x[\d.]+, ratio ([\d.]+)")),
    ("lever-arm calibration", "xrlab", 0, _cell(CAL, "translation-only (authors' model)", "CPU (s)")),
    ("lever-arm calibration", "xrlab", 1, _cell(CAL, "translation-only (authors' model)", "APE RMSE at solution (mm)")),
    ("lever-arm calibration", "baseline", 0, _cell(CAL, "authors' grid search", "CPU (s)")),
    ("lever-arm calibration", "baseline", 1, _cell(CAL, "authors' grid search", "APE RMSE at solution (mm)")),
    ("lever-arm calibration", "ratio", 0, _cell(CAL, "translation-only (authors' model)", "speed-up vs grid (CPU)")),
    ("full 6-DoF calibration", "xrlab", 0, _cell(CAL, "full model (rotation), offset given", "CPU (s)")),
    ("full 6-DoF calibration", "xrlab", 1, _cell(CAL, "full model (rotation), offset given",
                                                 "lever-arm error (mm, max abs axis)")),
    ("full 6-DoF calibration", "xrlab", 2, _cell(CAL, "full model (rotation), offset given", "rotation error (deg)")),
    ("full 6-DoF calibration", "ratio", 0, _cell(CAL, "full model (rotation), offset given", "speed-up vs grid (CPU)")),
    ("round-trip-corrected UDP exchange", "xrlab", 3, _max_abs(SYNC, SYM, "NTP-style lowest-delay median")),
    ("round-trip-corrected UDP exchange", "baseline", 2, _sorted(SYNC, SYM, AUTHORS, 1)),
    ("round-trip-corrected UDP exchange", "baseline", 3, _sorted(SYNC, SYM, AUTHORS, 0)),
    ("2 ms up / 8 ms down", "xrlab", 1, _cell(SYNC, ASYM, "NTP-style lowest-delay median")),
    ("2 ms up / 8 ms down", "baseline", 2, _sorted(SYNC, ASYM, AUTHORS, 1)),
    ("2 ms up / 8 ms down", "baseline", 3, _sorted(SYNC, ASYM, AUTHORS, 0)),
    ("image features", "xrlab", 0, _cell(FEAT, "intensity: xrlab image_features(orb=False)", "frames/s per core")),
    ("image features", "ratio", 0, _cell(FEAT, "intensity: xrlab image_features(orb=False)", "time / bare")),
    ("ORB keypoint count", "xrlab", 0, _cell(FEAT, "ORB count: xrlab orb_keypoint_count loop", "frames/s per core")),
    ("ORB keypoint count", "ratio", 0, _cell(FEAT, "ORB count: xrlab orb_keypoint_count loop", "time / bare")),
    ("correlation with a 95 % interval", "xrlab", 0, _cell(STATS, "pearson", "bootstrap-t ms")),
    ("correlation with a 95 % interval", "xrlab", 1, _column(STATS, "bootstrap-t", "bootstrap-t", "min")),
    ("correlation with a 95 % interval", "xrlab", 2, _column(STATS, "bootstrap-t", "bootstrap-t", "max")),
    ("correlation with a 95 % interval", "xrlab", 3, _column(STATS, "bootstrap-t", "bootstrap-t", "count")),
    ("correlation with a 95 % interval", "baseline", 0, _cell(STATS, "pearson", "percentile ms")),
    ("correlation with a 95 % interval", "baseline", 1, _column(STATS, "bootstrap-t", "percentile", "min")),
    ("correlation with a 95 % interval", "baseline", 2, _column(STATS, "bootstrap-t", "percentile", "max")),
]


def compare(readme_text=None, results=RESULTS):
    """``[(README row, column, README figure, benchmark value or None, problem or None)]`` for :data:`CLAIMS`."""
    rows = table_rows(SECTION, readme_text)
    texts = {p.name: p.read_text(encoding="utf-8") for p in Path(results).glob("*.md")}
    out = []
    for key, col, idx, source in CLAIMS:
        token, value, problem = None, None, None
        try:
            cell = row_with(SECTION, key, rows)[col]
            toks = numbers(cell)
            token = toks[idx]
            value = source(texts)
            # counts ("12 AR(1) settings") and ratios printed without decimals round like any figure
            assert_printed(value, token, f"'{key}' {col} #{idx}")
        except KeyError as exc:
            problem = f"no result file {exc}: run the benchmark with --out benchmarks/results/{exc.args[0]}"
        except (AssertionError, IndexError) as exc:
            problem = str(exc) or type(exc).__name__
        out.append((key, col, token, value, problem))
    return out


def main(argv=None):
    bad = 0
    for key, col, token, value, problem in compare():
        status = "ok " if problem is None else "BAD"
        bad += problem is not None
        print(f"{status} {key[:34]:34s} {col:8s} README {token!s:>8s}  benchmark {value!s:>10s}"
              + (f"  {problem}" if problem else ""))
    print(f"{len(CLAIMS) - bad} of {len(CLAIMS)} README figures are their benchmark's output")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
