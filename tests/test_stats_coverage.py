"""Interval coverage of :func:`xrlab.analysis.stats.correlate` on autocorrelated series, over repeated draws.

Bivariate AR(1) pairs: both series with the same φ, innovations correlated with ρ, so the true
correlation is ρ (Spearman: ``6/π asin(ρ/2)``). The nominal level is 95 %. The Monte-Carlo
standard error of one coverage estimate is ≈ 1.5 points with 200 draws, ≈ 1.1 with 400; bounds
per setting are 0.92–0.975 (≥ 2 s.e. either side of the ≈ 0.945–0.955 the method reaches with
many draws), and the mean over the grid (≈ 0.3 points s.e.) must be within 0.935–0.965.

The default interval is the symmetric block bootstrap-t on Fisher's z (see the module docstring
of :mod:`xrlab.analysis.stats`); the former percentile interval (``interval="percentile"``) is printed
alongside: it undercovers (≈ 0.90 at n = 300, φ = 0.6 to 0.8). The i.i.d. Fisher interval
ignores the autocorrelation and covers far less often.
"""

import math

import numpy as np
import pytest
from scipy import signal

from xrlab.analysis.stats import correlate, fisher_ci

N, PHI, RHO, DRAWS = 300, 0.6, 0.5, 400
LO, HI = 0.92, 0.975


def ar1_draws(n, phi, rho, draws, seed=2024, burn=200):
    rng = np.random.default_rng(seed)
    for _ in range(draws):
        e = rng.standard_normal((n + burn, 2))
        e[:, 1] = rho * e[:, 0] + math.sqrt(1 - rho ** 2) * e[:, 1]
        xy = signal.lfilter([1.0], [1.0, -phi], e, axis=0)[burn:]
        yield xy[:, 0], xy[:, 1]


def covers(res, truth):
    return res.ci_low <= truth <= res.ci_high


@pytest.mark.timeout(120)
def test_coverage_near_nominal_and_naive_undercovers():
    hit_boot = hit_pct = hit_neff = hit_naive = 0
    for i, (x, y) in enumerate(ar1_draws(N, PHI, RHO, DRAWS)):
        boot = correlate(x, y, n_boot=300, seed=i)
        hit_pct += covers(correlate(x, y, n_boot=300, seed=i, interval="percentile"), RHO)
        neff = correlate(x, y, block_bootstrap=False)
        lo, hi = fisher_ci(boot.r, N)  # what an i.i.d. analysis would report
        hit_boot += covers(boot, RHO)
        hit_neff += covers(neff, RHO)
        hit_naive += lo <= RHO <= hi
    cov_boot, cov_pct, cov_neff, cov_naive = (h / DRAWS for h in (hit_boot, hit_pct, hit_neff, hit_naive))
    print(f"coverage: block bootstrap-t {cov_boot:.3f}, percentile {cov_pct:.3f}, n_eff Fisher {cov_neff:.3f}, "
          f"naive {cov_naive:.3f}")
    assert boot.ci_method == "block_bootstrap_t"
    assert LO <= cov_boot <= HI
    assert 0.91 <= cov_neff <= 0.99
    assert cov_naive <= 0.87
    assert cov_boot - cov_naive >= 0.05


GRID = [(n, phi, rho) for n in (300, 1000) for phi in (0.3, 0.6, 0.8) for rho in (0.0, 0.5)]
GRID_DRAWS = 400


@pytest.mark.timeout(600)  # CPU-bound: timed out at 150 s on the loaded 2-core machine
def test_bootstrap_t_coverage_over_a_grid_of_settings():
    rows = []
    for n, phi, rho in GRID:
        hit_t = hit_pct = hit_naive = 0
        for i, (x, y) in enumerate(ar1_draws(n, phi, rho, GRID_DRAWS, seed=int(1000 * phi + 10 * rho + n))):
            t = correlate(x, y, n_boot=300, seed=i)
            pct = correlate(x, y, n_boot=300, seed=i, interval="percentile")
            lo, hi = fisher_ci(t.r, n)
            hit_t += covers(t, rho)
            hit_pct += covers(pct, rho)
            hit_naive += lo <= rho <= hi
        rows.append((n, phi, rho, hit_t / GRID_DRAWS, hit_pct / GRID_DRAWS, hit_naive / GRID_DRAWS))
    print("\n    n   phi  rho  bootstrap-t  percentile  naive")
    for n, phi, rho, ct, cp, cn in rows:
        print(f"{n:5d}  {phi:.1f}  {rho:.1f}  {ct:11.3f}  {cp:10.3f}  {cn:.3f}")
    cov_t = np.array([r[3] for r in rows])
    cov_pct = np.array([r[4] for r in rows])
    print(f"mean   bootstrap-t {cov_t.mean():.3f}  percentile {cov_pct.mean():.3f}")
    for (n, phi, rho, ct, _, cn) in rows:
        assert LO <= ct <= HI, (n, phi, rho, ct)
        if phi >= 0.6:
            assert cn <= 0.87, (n, phi, rho, cn)  # the i.i.d. interval undercovers
    assert 0.935 <= cov_t.mean() <= 0.965
    assert cov_t.mean() - cov_pct.mean() >= 0.01  # the percentile interval undercovers


@pytest.mark.timeout(60)
def test_spearman_bootstrap_t_coverage():
    draws = 300
    truth = 6 / math.pi * math.asin(RHO / 2)
    hit = hit_naive = 0
    for i, (x, y) in enumerate(ar1_draws(N, PHI, RHO, draws, seed=7)):
        res = correlate(x, y, "spearman", n_boot=300, seed=i)
        lo, hi = fisher_ci(res.r, N, spearman=True)
        hit += covers(res, truth)
        hit_naive += lo <= truth <= hi
    print(f"Spearman coverage: bootstrap-t {hit / draws:.3f}, naive {hit_naive / draws:.3f}")
    assert LO <= hit / draws <= HI
    assert hit_naive / draws <= 0.87


@pytest.mark.timeout(60)
def test_grouped_bootstrap_t_coverage():
    """Pooled correlation over 5 independent segments of 120 samples, blocks kept inside each."""
    draws, k, m = 500, 5, 120
    gen = ar1_draws(m, PHI, RHO, draws * k, seed=11)
    labels = np.repeat(np.arange(k), m)
    hit = hit_pct = 0
    for i in range(draws):
        parts = [next(gen) for _ in range(k)]
        x = np.concatenate([p[0] for p in parts])
        y = np.concatenate([p[1] for p in parts])
        res = correlate(x, y, n_boot=300, seed=i, groups=labels)
        pct = correlate(x, y, n_boot=300, seed=i, groups=labels, interval="percentile")
        hit += covers(res, RHO)
        hit_pct += covers(pct, RHO)
    print(f"grouped coverage: bootstrap-t {hit / draws:.3f}, percentile {hit_pct / draws:.3f}")
    assert LO <= hit / draws <= HI


@pytest.mark.timeout(60)
def test_coverage_without_the_ar1_shape_that_n_eff_assumes():
    """Trailing 10-sample moving averages of correlated white noise: the lag-1 n_eff formula
    misjudges this dependence (it overcovers), the bootstrap needs no model of it."""
    draws, w = 300, 10
    rng = np.random.default_rng(5)
    hit = hit_neff = 0
    for i in range(draws):
        e = rng.standard_normal((N + w, 2))
        e[:, 1] = RHO * e[:, 0] + math.sqrt(1 - RHO ** 2) * e[:, 1]
        xy = signal.lfilter(np.ones(w) / w, [1.0], e, axis=0)[w:]
        x, y = xy[:, 0], xy[:, 1]
        hit += covers(correlate(x, y, n_boot=300, seed=i), RHO)
        hit_neff += covers(correlate(x, y, block_bootstrap=False), RHO)
    print(f"moving-average coverage: bootstrap-t {hit / draws:.3f}, n_eff Fisher {hit_neff / draws:.3f}")
    assert LO <= hit / draws <= HI
