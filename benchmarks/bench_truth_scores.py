"""Benchmark: how much the estimated calibration and clock offsets move the overall tables, against
the same tables scored with the simulator's truth.

    python benchmarks/bench_truth_scores.py [--data DIR] [--work DIR] [--out benchmarks/results/bench_truth_scores.md]

Scores a simulated dataset every way with :func:`xrlab.analysis.study.load_or_score`: as always
(the calibration xrlab derives from the ``Calib_<Device>`` recordings, the sound way's data-driven
clock offsets, the authors' ways on the recorded clocks), with ``truth=True`` (each recording's true
extrinsics and clock offsets from its ``truth.json``, applied in every way), and with one of the
two from the truth (``truth="offsets"``: the estimated calibration alone; ``truth="extrinsics"``:
the estimated clocks alone), and writes the overall tables side by side
(:func:`xrlab.analysis.truth.overall_against_truth`: mean per device, RPE and APE, cm, the change
in % and each part's) with the sentences :func:`xrlab.analysis.truth.describe_overall_against_truth`
generates from them. The README's
subsection "Scored with the truth" is this file's table on the default dataset (seed 0).

``--data`` defaults to :func:`xrlab.config.data_root` (``data/default``, what ``make reproduce``
generates); when that folder does not exist the default dataset (seed 0) is simulated into a
temporary folder first. The scores are cached in ``--work`` (default: xrlab's cache folder).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
DEFAULT_OUT = HERE / "results" / "bench_truth_scores.md"


def _pct(v):
    return f"{round(float(v), 1) + 0.0:+.1f} %"


def table_markdown(table, *, parts=True):
    """The side-by-side table: one row per way and device, RPE and APE estimated / truth / change
    (and, with ``parts``, the calibration's and the clocks' share of the change)."""
    cols = ["estimated_cm", "truth_cm", "change_pct"] + (["calibration_pct", "clock_pct"] if parts else [])
    per = " | ".join(["{m} estimated (cm)", "{m} truth (cm)", "{m} change"]
                     + (["{m} calibration alone", "{m} clocks alone"] if parts else []))
    head = "| way | device | " + " | ".join(per.format(m=m) for m in ("RPE", "APE")) + " |"
    lines = [head, "|---|---|" + "---:|" * (2 * len(cols))]
    wide = table.pivot_table(index=["way", "device"], columns="metric", values=cols, sort=False)
    for (way, dev), r in wide.iterrows():
        cells = []
        for m in ("RPE", "APE"):
            cells += [f"{r[('estimated_cm', m)]:.2f}", f"{r[('truth_cm', m)]:.2f}"]
            cells += [_pct(r[(c, m)]) for c in cols[2:]]
        lines.append(f"| {way} | {dev} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None):
    from xrlab import config
    from xrlab.analysis import study, truth

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, help="a simulated dataset (default: xrlab.config.data_root())")
    ap.add_argument("--work", type=Path, help="cache folder (default: xrlab.config.cache_dir())")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="xrlab-truth-scores-") as tmp:
        root, how = args.data, "given"
        if root is None:
            root, how = config.data_root(), "xrlab.config.data_root()"
            if not root.exists():
                from xrlab.sim import generate_dataset

                root, how = Path(tmp) / "default", "the default dataset (seed 0), simulated for this run"
                generate_dataset(root, seed=0, progress=False)
        estimated = study.load_or_score(root, work=args.work, progress=False)
        with_truth = study.load_or_score(root, work=args.work, progress=False, truth=True)
        parts = {t: study.load_or_score(root, work=args.work, progress=False, truth=t).scores
                 for t in ("extrinsics", "offsets")}
        table = truth.overall_against_truth(estimated.scores, with_truth.scores, true_extrinsics=parts["extrinsics"],
                                            true_offsets=parts["offsets"])
        prose = truth.describe_overall_against_truth(table)
        orb3 = with_truth.log.attrs["calibration"].get("orb3", "")
    text = "\n".join([
        "# bench_truth_scores: the overall tables scored with the estimates and with the truth", "",
        f"{platform.processor() or platform.machine()}, Python {platform.python_version()}; dataset {root} ({how}); "
        f"`python benchmarks/bench_truth_scores.py`; {time.perf_counter() - t0:.0f} s (cache: "
        f"{estimated.log.attrs['cache']['status']} / {with_truth.log.attrs['cache']['status']}), load average "
        f"{os.getloadavg()[0]:.1f}.", "",
        "Mean of the per-scenario means per device (`xrlab.analysis.study.overall_table`, statistic `mean`), "
        "each way scored with the calibration xrlab derives from the `Calib_<Device>` recordings and the "
        "clock offsets it estimates (*estimated*: the sound way's data-driven offsets, the authors' ways on "
        "the recorded clocks) and with each recording's `truth.json` (*truth*: `T_marker_device_rh_axes`, its "
        "lever arm for the authors' ways, and the true clock offsets in every way; `score_dataset(..., "
        f"truth=True)`; ORB3: {orb3}). Change = 100 (estimated / truth − 1); *calibration alone*: the "
        "estimated calibration with the true clock offsets (`truth=\"offsets\"`) against the truth, *clocks alone*: "
        "the true extrinsics with the clocks as estimated (`truth=\"extrinsics\"`).", "",
        table_markdown(table), "", prose, "",
        "## The README's table (the same numbers without the parts)", "", table_markdown(table, parts=False), ""])
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
