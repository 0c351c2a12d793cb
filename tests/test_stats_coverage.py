"""Interval coverage of :func:`xrlab.stats.correlate` on autocorrelated series.

200 draws of n = 300 bivariate AR(1) pairs (φ = 0.6 for both series, innovations correlated
with ρ = 0.5, so the true correlation is 0.5). The nominal level is 95 %; the Monte-Carlo
standard error of a coverage estimate is ≈ 1.5 points. The i.i.d. Fisher interval ignores the
autocorrelation and covers far less often.
"""

import math

import numpy as np
import pytest
from scipy import signal

from xrlab.stats import correlate, fisher_ci

N, PHI, RHO, DRAWS = 300, 0.6, 0.5, 200


def draws():
    rng = np.random.default_rng(2024)
    for _ in range(DRAWS):
        e = rng.standard_normal((N + 200, 2))
        e[:, 1] = RHO * e[:, 0] + math.sqrt(1 - RHO ** 2) * e[:, 1]
        xy = signal.lfilter([1.0], [1.0, -PHI], e, axis=0)[200:]
        yield xy[:, 0], xy[:, 1]


@pytest.mark.timeout(120)
def test_coverage_near_nominal_and_naive_undercovers():
    hit_boot = hit_neff = hit_naive = 0
    for i, (x, y) in enumerate(draws()):
        boot = correlate(x, y, n_boot=300, seed=i)
        neff = correlate(x, y, block_bootstrap=False)
        lo, hi = fisher_ci(boot.r, N)  # what an i.i.d. analysis would report
        hit_boot += boot.ci_low <= RHO <= boot.ci_high
        hit_neff += neff.ci_low <= RHO <= neff.ci_high
        hit_naive += lo <= RHO <= hi
    cov_boot, cov_neff, cov_naive = (h / DRAWS for h in (hit_boot, hit_neff, hit_naive))
    print(f"coverage: block bootstrap {cov_boot:.3f}, n_eff Fisher {cov_neff:.3f}, naive {cov_naive:.3f}")
    assert 0.89 <= cov_boot <= 0.99
    assert 0.91 <= cov_neff <= 0.99
    assert cov_naive <= 0.87
    assert cov_boot - cov_naive >= 0.05
