"""Benchmark: coverage of :func:`xrlab.analysis.stats.bootstrap_ci` (the percentile interval of a mean) at small n.

    python benchmarks/bench_bootstrap_small_n.py [--quick] [--out benchmarks/results/bench_bootstrap_small_n.md]

The overall tables' "95 %" intervals (:func:`xrlab.analysis.study.overall_table`, ``ci=True``)
are this interval over 16 scenarios, fewer when a device was not scored everywhere. For n = 2, 3,
4, 8 and 16 independent values from a few distributions with a known mean, the share of draws
whose interval holds the true mean, with ``n_boot = 2000`` resamples as ``overall_table`` uses;
beside it the Student-t interval ``mean ± t(n-1) s / sqrt(n)`` (exactly 95 % for normal values),
and, for n = 1, that no interval is given. The Monte-Carlo standard error is given in the header.

Distributions (true mean in brackets): normal (0), uniform on [0, 1] (0.5), log-normal with
σ = 0.5 (exp(0.125); per-scenario tracking errors are skewed like this), exponential (1).
"""

from __future__ import annotations

import argparse
import math
import platform
import time
from pathlib import Path

import numpy as np
from scipy import stats as st

from xrlab.analysis.stats import bootstrap_ci

NS = (2, 3, 4, 8, 16)
DISTRIBUTIONS = {
    "normal": (lambda rng, n: rng.standard_normal(n), 0.0),
    "uniform": (lambda rng, n: rng.uniform(0.0, 1.0, n), 0.5),
    "log-normal (σ = 0.5)": (lambda rng, n: rng.lognormal(0.0, 0.5, n), math.exp(0.125)),
    "exponential": (lambda rng, n: rng.exponential(1.0, n), 1.0),
}


def coverage(draws, n_boot, seed=2025):
    """``{(distribution, n): (bootstrap coverage, t coverage, intervals given)}``."""
    out = {}
    for k, (name, (draw, mean)) in enumerate(DISTRIBUTIONS.items()):
        for n in NS:
            rng = np.random.default_rng([seed, k, n])
            hit_b = hit_t = given = 0
            tq = st.t.ppf(0.975, n - 1)
            for _ in range(draws):
                v = draw(rng, n)
                b = bootstrap_ci(v, n_boot=n_boot, seed=rng)
                if np.isfinite(b.ci_low):
                    given += 1
                    hit_b += b.ci_low <= mean <= b.ci_high
                half = tq * v.std(ddof=1) / math.sqrt(n)
                hit_t += abs(v.mean() - mean) <= half
            out[(name, n)] = (hit_b / draws, hit_t / draws, given / draws)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="2,000 draws per cell instead of 20,000")
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "bench_bootstrap_small_n.md")
    args = ap.parse_args(argv)
    draws, n_boot = (2000, 2000) if args.quick else (20000, 2000)
    t0 = time.perf_counter()
    cov = coverage(draws, n_boot)
    one = bootstrap_ci([1.0])
    se = 100 * math.sqrt(0.95 * 0.05 / draws)
    head = "| values | " + " | ".join(f"n = {n}" for n in NS) + " |"
    rule = "|---|" + "---:|" * len(NS)
    boot = [head, rule] + [f"| {name} | " + " | ".join(f"{cov[(name, n)][0]:.3f}" for n in NS) + " |"
                           for name in DISTRIBUTIONS]
    tint = [head, rule] + [f"| {name} | " + " | ".join(f"{cov[(name, n)][1]:.3f}" for n in NS) + " |"
                           for name in DISTRIBUTIONS]
    given = min(v[2] for v in cov.values())
    out = ["# bench_bootstrap_small_n: coverage of bootstrap_ci at small n", "",
           f"{platform.processor() or platform.machine()}, Python {platform.python_version()}; "
           f"{draws} draws per cell, n_boot = {n_boot}, nominal 95 %; Monte-Carlo s.e. ≈ {se:.2f} points "
           f"(at 0.95); {time.perf_counter() - t0:.0f} s", "",
           "## Percentile bootstrap (xrlab.analysis.stats.bootstrap_ci, the overall tables' interval)", "",
           *boot, "",
           "At n = 2 and 3 the interval is the range of the values (a resample made only of the lowest value has "
           "probability n^-n, 25 % and 3.7 %, above 2.5 %), so it holds the mean only when the values are not all on one side "
           "of it: 1 - 2 · 2^-n = 0.500 and 0.750 for a symmetric distribution, less for a skewed one. "
           f"Share of draws with an interval: {given:.3f} at least (no interval only when every value is equal). "
           f"n = 1: no interval (`{one.no_interval}`).", "",
           "## Student-t interval, for comparison (exact for normal values)", "",
           *tint, ""]
    text = "\n".join(out)
    print(text)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
