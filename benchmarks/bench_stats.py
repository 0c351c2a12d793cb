"""Benchmark: :func:`xrlab.analysis.stats.correlate` intervals, runtime per call and coverage over draws.

    python benchmarks/bench_stats.py [--quick] [--out benchmarks/results/bench_stats.md]

Tables:

1. **Runtime** of one call at the size :mod:`xrlab.analysis.correlation` uses (n = 1800, n_boot = 500):
   Pearson, Spearman, Pearson with 6 groups; bootstrap-t (default) and percentile intervals.
2. **Coverage** of the 95 % intervals over repeated draws of bivariate AR(1) pairs (same φ,
   innovations correlated ρ, true correlation ρ): block bootstrap-t, block-bootstrap
   percentile, Fisher with n_eff, naive i.i.d. Fisher.
"""

from __future__ import annotations

import argparse
import math
import platform
import time
from pathlib import Path

import numpy as np
from scipy import signal

from xrlab.analysis.stats import correlate, fisher_ci


def ar1_pair(rng, n, phi, rho, burn=200):
    e = rng.standard_normal((n + burn, 2))
    e[:, 1] = rho * e[:, 0] + math.sqrt(1 - rho ** 2) * e[:, 1]
    xy = signal.lfilter([1.0], [1.0, -phi], e, axis=0)[burn:]
    return xy[:, 0], xy[:, 1]


def runtime_table(reps):
    x, y = ar1_pair(np.random.default_rng(0), 1800, 0.9, 0.3)
    groups = np.repeat(np.arange(6), 300)
    lines = ["| call (n = 1800, n_boot = 500) | bootstrap-t ms | percentile ms |", "|---|---:|---:|"]
    for label, kw in [("pearson", {}), ("spearman", {"method": "spearman"}), ("pearson, 6 groups", {"groups": groups})]:
        row = []
        for interval in ("bootstrap_t", "percentile"):
            correlate(x, y, n_boot=500, interval=interval, **kw)
            ts = []
            for i in range(reps):
                t0 = time.perf_counter()
                correlate(x, y, n_boot=500, seed=i, interval=interval, **kw)
                ts.append(time.perf_counter() - t0)
            row.append(1e3 * float(np.median(ts)))
        lines.append(f"| {label} | {row[0]:.2f} | {row[1]:.2f} |")
    return lines


def coverage_table(draws, n_boot):
    lines = ["| n | φ | ρ | bootstrap-t | percentile | n_eff Fisher | naive |", "|---:|---:|---:|---:|---:|---:|---:|"]
    for n in (300, 1000):
        for phi in (0.3, 0.6, 0.8):
            for rho in (0.0, 0.5):
                rng = np.random.default_rng(2024)
                hits = np.zeros(4)
                for i in range(draws):
                    x, y = ar1_pair(rng, n, phi, rho)
                    t = correlate(x, y, n_boot=n_boot, seed=i)
                    p = correlate(x, y, n_boot=n_boot, seed=i, interval="percentile")
                    f = correlate(x, y, block_bootstrap=False)
                    lo, hi = fisher_ci(t.r, n)
                    hits += [t.ci_low <= rho <= t.ci_high, p.ci_low <= rho <= p.ci_high,
                             f.ci_low <= rho <= f.ci_high, lo <= rho <= hi]
                c = hits / draws
                lines.append(f"| {n} | {phi} | {rho} | {c[0]:.3f} | {c[1]:.3f} | {c[2]:.3f} | {c[3]:.3f} |")
    return lines


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer draws (200) and timing repetitions")
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "bench_stats.md")
    args = ap.parse_args(argv)
    draws, n_boot, reps = (200, 300, 5) if args.quick else (1000, 500, 15)
    out = ["# bench_stats: correlate intervals", "",
           f"{platform.processor() or platform.machine()}, Python {platform.python_version()}", "",
           "## Runtime per call (median)", "", *runtime_table(reps), "",
           (f"## Coverage of 95 % intervals ({draws} draws per setting, n_boot = {n_boot}; "
            f"Monte-Carlo s.e. ≈ {100 * math.sqrt(0.95 * 0.05 / draws):.1f} points)"), "",
           *coverage_table(draws, n_boot), ""]
    text = "\n".join(out)
    print(text)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
