"""Statistics for the analysis layer: correlations with honest uncertainty, OLS, R², Bland–Altman.

The authors' correlation figure is a plain ``np.mean`` of 16 per-scenario Pearson r between
RPE and trailing-smoothed features, with no uncertainty; the samples are 30 Hz frames, strongly
autocorrelated, so an i.i.d. p-value or interval would be far too optimistic
(reference-testbed §3.5, §5 item 12). This module gives every correlation

- a **p-value from the effective sample size** (Bretherton et al. 1999, AR(1) form):
  ``n_eff = n (1 - ρx ρy) / (1 + ρx ρy)`` with ρ the lag-1 autocorrelations of the two series
  (of their ranks for Spearman), clipped to ``[2, n]``; the t statistic
  ``r sqrt((n_eff - 2) / (1 - r²))`` is referred to Student's t with ``n_eff - 2`` d.o.f.;
- a **confidence interval from a circular block bootstrap** of the (x, y) pairs, blocks of
  ``block_len`` consecutive samples (default: the Politis–White (2004) automatic circular-block
  length with the Patton–Politis–White (2009) correction, the maximum of the lengths for x, y
  and the correlation's influence-function series, clipped to ``[1, min(3 sqrt(n), n / 3)]``);
  with ``groups`` (e.g. scenarios of a pooled series) blocks never cross a group boundary.
  ``block_bootstrap=False`` gives the Fisher-z interval with ``n_eff`` instead.

The bootstrap interval is a **symmetric bootstrap-t on Fisher's z** (``interval="bootstrap_t"``,
the default): ``tanh(ẑ ± q ŝ)``, ``ẑ = atanh r``, q the ``1 - α`` quantile of
``|atanh r* - ẑ| / ŝ*`` over the resamples. ``ŝ*`` is the within-resample block estimate of
Götze & Künsch (1996): the correlation's influence function ``ψ_t`` evaluated with each
resample's own moments, summed per block (the resample's blocks are independent draws), the
spread of the block sums (centred within each group) giving ``var(r*)``, then the delta method
for atanh. ``ŝ`` for the data is the exact block-bootstrap variance of ``mean(ψ)`` plus its
block-boundary bias ``G / (n ℓ)`` (``G = Σ |k| γ_ψ(k)``, estimated with the Politis–White
flat-top window; the bias of the block variance is ``-G / (n ℓ)``, Künsch 1989, Politis & White
2004), so that ``(ẑ - z) / ŝ`` and its bootstrap copy have the same scale. Why not the
percentile interval of r* (still offered as ``interval="percentile"``): at n of a few
hundred the block bootstrap variance is too small (by ``1 - c/ℓ`` from the blocks' joins, and
by ``1 - ℓ/n`` from centring) and the percentile interval also ignores that the variance itself
is estimated from few blocks; studentizing absorbs the second and the ``G / ℓ`` term the first.

Measured coverage of the 95 % intervals over repeated draws of bivariate AR(1) pairs (same φ,
innovations correlated ρ; tests/test_stats_coverage.py, 400 draws per setting, Monte-Carlo s.e.
≈ 1.1 points; and 1000 draws per setting with n_boot = 400 in a separate run): bootstrap-t
0.93–0.97 over n ∈ {300, 1000}, φ ∈ {0.3, 0.6, 0.8}, ρ ∈ {0, 0.5} (mean 0.948), against
0.89–0.95 for the percentile interval (mean 0.922; 0.905 at n = 300, φ = 0.6, ρ = 0.5 over the
200 draws of the original check, bootstrap-t 0.925 there, 0.951 over 1000 draws); Spearman
0.95; pooled over 5 segments of 120 with ``groups`` 0.93–0.95 (percentile 0.90–0.91); trailing
10-sample moving averages 0.94–0.96, t(4) innovations 0.95, a persistent smoothed feature
against a log-normal error (n = 1000) 0.95. Fisher with ``n_eff`` is 0.95 when the series are
AR(1) (its model) but 0.97–0.99 for moving averages or AR(2) and 0.90 with t(4) innovations;
the naive i.i.d. Fisher interval 0.6–0.93. Spearman resamples are re-ranked (exactly
``spearmanr`` of each resample, in O(n_boot·n)); their ``ŝ*`` is that of Pearson's r of the
re-ranked values, which the bootstrap-t uses consistently on both sides.

The authors' recipe, reproduced and then made honest::

    merged, report = features.merge_on_time(errors, frame_features, nan_policy="fill_short")
    table = correlation_table(long_df, "RPE", features.AUTHORS_FEATURES, smooth_window=5)
    figure_values = average_authors_way(table)      # r_mean = their np.mean over 16 scenarios
    per_device = pooled(long_df, "RPE", features.AUTHORS_FEATURES, smooth_window=5)  # + p_bh, p_holm

Everything takes ``nan_policy``: ``"omit"`` (default) drops incomplete pairs and counts them in
``n_omitted``; ``"raise"`` refuses them.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import pandas as pd
from scipy import stats as _st

from xrlab.analysis.features.merge import smooth_trailing
from xrlab.errors import StatsError

#: ``1 - |r|`` at or below this is a perfectly linear sample: ``r`` computed in float64 from a few
#: hundred points carries a rounding error of ~1e-14, so a sample on a line can give
#: ``r = -0.9999999999999999`` as well as ``-1.0`` (which ``1 - r*r`` then divides by)
LINEAR_TOLERANCE = 1e-12

#: a series whose RMS deviation from its own mean is at most this fraction of its largest
#: magnitude is constant: the computed mean of n equal float64 values is not always that value,
#: so ``x - mean(x)`` of a constant series is rounding noise (measured: at most 5.4e-16 of |x|
#: for n up to 1e6), not exactly 0, and ``r`` or ``R²`` divided by its square would be noise too
CONSTANT_TOLERANCE = 1e-13

__all__ = [
    "LINEAR_TOLERANCE",
    "CONSTANT_TOLERANCE",
    "pearson_r",
    "CorrelationResult",
    "BootstrapResult",
    "OlsResult",
    "RSquared",
    "correlate",
    "correlation_table",
    "average_authors_way",
    "pooled",
    "adjust_pvalues",
    "effective_sample_size",
    "lag1_autocorrelation",
    "block_length",
    "fisher_ci",
    "ols",
    "r2_regression",
    "r2_identity",
    "r_squared",
    "bland_altman",
    "bootstrap_ci",
]


# --------------------------------------------------------------------------------------------
# small helpers


def _vec(a, name):
    v = np.asarray(a, dtype=np.float64)
    if v.ndim == 0 or sum(d > 1 for d in v.shape) > 1:
        raise StatsError(f"{name} must be one-dimensional, got shape {v.shape}")
    return v.reshape(-1)


def _is_constant(v, d=None):
    """True when the series ``v`` is constant to :data:`CONSTANT_TOLERANCE` (``d``: ``v - mean(v)``
    if already computed); an empty series is constant."""
    if len(v) == 0:
        return True
    if d is None:
        d = v - v.mean()
    scale = float(np.max(np.abs(v)))
    return math.sqrt(float(d @ d) / len(v)) <= CONSTANT_TOLERANCE * scale


def _pairs(x, y, nan_policy, extra=None):
    x = _vec(x, "x")
    y = _vec(y, "y")
    if len(x) != len(y):
        raise StatsError(f"x has {len(x)} samples, y has {len(y)}")
    ok = np.isfinite(x) & np.isfinite(y)
    n_bad = int((~ok).sum())
    if n_bad and nan_policy == "raise":
        raise StatsError(f"{n_bad} pairs with NaN/inf; clean them or use nan_policy='omit'")
    if nan_policy not in ("omit", "raise"):
        raise StatsError(f"nan_policy must be 'omit' or 'raise', got {nan_policy!r}")
    if extra is not None:
        extra = np.asarray(extra)[ok]
    return x[ok], y[ok], n_bad, extra


def lag1_autocorrelation(x):
    """Sample lag-1 autocorrelation ``sum (x_t - m)(x_{t+1} - m) / sum (x_t - m)²`` (NaN if
    constant to :data:`CONSTANT_TOLERANCE`, or fewer than 3 samples)."""
    x = _vec(x, "x")
    if len(x) < 3:
        return float("nan")
    d = x - x.mean()
    if _is_constant(x, d):
        return float("nan")
    return float(d[:-1] @ d[1:]) / float(d @ d)


def effective_sample_size(x, y):
    """Bretherton et al. (1999) effective sample size for a correlation of two AR(1)-like series.

    ``n_eff = n (1 - ρx ρy) / (1 + ρx ρy)``, ρ the lag-1 autocorrelations, clipped to ``[2, n]``
    (negative products would give ``n_eff > n``; they are not rewarded).
    """
    x = _vec(x, "x")
    n = len(x)
    r1, r2 = lag1_autocorrelation(x), lag1_autocorrelation(y)
    if not (np.isfinite(r1) and np.isfinite(r2)):
        return float(n)
    p = r1 * r2
    return float(min(max(n * (1.0 - p) / (1.0 + p), 2.0), n))


def _autocov(z, max_lag):
    n = len(z)
    d = z - z.mean()
    nfft = 1 << int(math.ceil(math.log2(2 * n)))
    f = np.fft.rfft(d, nfft)
    ac = np.fft.irfft(f * np.conj(f), nfft)[: max_lag + 1] / n
    return ac


def _pw_max_lag(n):
    kn = max(5, int(math.ceil(math.sqrt(math.log10(n)))))
    m_max = int(math.ceil(math.sqrt(n))) + kn
    return kn, m_max


def _pw_parts(ac, n):
    """Politis–White quantities from autocovariances ``ac[0..]`` of a series of length n.

    Returns ``(b, g0, G)``: the circular-block length (float ≥ 1), the flat-top lag-window
    long-run variance ``g0 = Σ λ(k/M) γ(k)`` and ``G = Σ λ(k/M) |k| γ(k)`` (sums over both signs
    of k), ``λ`` the trapezoid flat-top window and ``M`` chosen by their rule. The circular block
    bootstrap variance of a mean with blocks of length b is ``(g0 - G / b) / n`` to first order
    (Politis & White 2004, §2), which is what :func:`correlate` corrects for.
    """
    kn, m_max = _pw_max_lag(n)
    if ac[0] <= 0:
        return 1.0, 0.0, 0.0
    rho = np.abs(ac / ac[0])
    crit = 2.0 * math.sqrt(math.log10(n) / n)
    m_hat = None
    for m in range(0, m_max + 1):
        window = rho[m + 1: m + 1 + kn]
        if len(window) == kn and np.all(window < crit):
            m_hat = m
            break
    big_m = m_max if m_hat is None else 2 * max(m_hat, 1)
    big_m = min(big_m, m_max, len(ac) - 1)
    if big_m < 1:
        return 1.0, float(ac[0]), 0.0
    k = np.arange(1, big_m + 1)
    lam = np.where(k / big_m <= 0.5, 1.0, 2.0 * (1.0 - k / big_m))
    g = 2.0 * np.sum(lam * k * ac[1: big_m + 1])
    g0 = ac[0] + 2.0 * np.sum(lam * ac[1: big_m + 1])
    if g0 <= 0:
        return 1.0, float(g0), float(g)
    d_cb = 4.0 / 3.0 * g0 * g0
    b = (2.0 * g * g / d_cb) ** (1.0 / 3.0) * n ** (1.0 / 3.0)
    return float(max(b, 1.0)), float(g0), float(g)


def _politis_white(z):
    """Politis–White / Patton–Politis–White circular-block length of one series (float ≥ 1)."""
    z = np.asarray(z, dtype=np.float64)
    n = len(z)
    if n < 8 or _is_constant(z):  # a constant series' autocovariances are rounding noise
        return 1.0
    kn, m_max = _pw_max_lag(n)
    return _pw_parts(_autocov(z, min(m_max + kn, n - 1)), n)[0]


def block_length(*series, rule="politis_white"):
    """Block length (samples) for a block bootstrap of statistics of ``series``.

    Parameters
    ----------
    *series : array_like (n,)
        One or more series of the same length; the longest block any of them needs is returned.
    rule : {"politis_white", "cube_root"}
        ``politis_white``: automatic circular-block length (Politis & White 2004, corrected by
        Patton, Politis & White 2009); ``cube_root``: ``ceil(n ** (1/3))``.

    Returns
    -------
    int
        Clipped to ``[1, min(3 sqrt(n), n / 3)]``.
    """
    n = len(series[0])
    b_max = max(1, int(min(3.0 * math.sqrt(n), n / 3.0)))
    if rule == "cube_root":
        b = math.ceil(n ** (1.0 / 3.0))
    elif rule == "politis_white":
        b = max(_politis_white(s) for s in series)
    else:
        raise StatsError(f"rule must be 'politis_white' or 'cube_root', got {rule!r}")
    return int(min(max(round(b), 1), b_max))


def fisher_ci(r, n, alpha=0.05, *, spearman=False):
    """Fisher-z interval ``tanh(atanh r ± z_{1-α/2} se)``, ``se = sqrt(c / (n - 3))``.

    ``c = 1`` for Pearson, 1.06 for Spearman (Fieller, Hartley & Pearson 1957). ``n`` may be an
    effective sample size. NaN when ``n <= 3`` or r is NaN.
    """
    if not np.isfinite(r) or n <= 3:
        return float("nan"), float("nan")
    z = math.atanh(min(max(r, -1 + 1e-15), 1 - 1e-15))
    se = math.sqrt((1.06 if spearman else 1.0) / (n - 3))
    q = _st.norm.ppf(1 - alpha / 2)
    return math.tanh(z - q * se), math.tanh(z + q * se)


def pearson_r(x, y):
    """Pearson's r of two equal-length 1-D float arrays, clipped to [-1, 1]; NaN (no warning) when
    either series is constant (to :data:`CONSTANT_TOLERANCE`: a constant series' deviations from
    its computed mean are rounding noise, whose r would be noise). No NaN handling: drop missing
    pairs first."""
    dx = x - x.mean()
    dy = y - y.mean()
    if _is_constant(x, dx) or _is_constant(y, dy):
        return float("nan")
    den = math.sqrt(float(dx @ dx) * float(dy @ dy))
    return float(np.clip(float(dx @ dy) / den, -1.0, 1.0))


def _group_bounds(groups, n):
    if groups is None:
        return [(0, n)]
    g = np.asarray(groups)
    if len(g) != n:
        raise StatsError(f"groups has {len(g)} labels for {n} samples")
    change = np.flatnonzero(g[1:] != g[:-1]) + 1
    edges = np.concatenate([[0], change, [n]])
    return list(zip(edges[:-1].tolist(), edges[1:].tolist()))


def _draw_starts(bounds, block_len, n_boot, rng):
    """Block starts per group: list of (B, k_g) int arrays (circular blocks within the group)."""
    out = []
    for a, b in bounds:
        ng = b - a
        lg = min(block_len, ng)
        k = -(-ng // lg)
        out.append(rng.integers(0, ng, size=(n_boot, k)))
    return out


def _boot_indices(bounds, block_len, starts):
    """(B, n) resample indices for the given block starts (reference / rank statistics)."""
    parts = []
    for (a, b), s in zip(bounds, starts):
        ng = b - a
        lg = min(block_len, ng)
        k = s.shape[1]
        idx = (s[:, :, None] + np.arange(lg)) % ng  # (B, k, lg)
        idx = idx.reshape(len(s), k * lg)[:, :ng]
        parts.append(idx + a)
    return np.concatenate(parts, axis=1)


def _block_layout(bounds, block_len):
    """Per group ``(a, ng, lg, k, last)``: start, length, block length, blocks, last block's length."""
    out = []
    for a, b in bounds:
        ng = b - a
        lg = min(block_len, ng)
        k = -(-ng // lg)
        out.append((a, ng, lg, k, ng - (k - 1) * lg))
    return out


def _block_sum_tables(z, bounds, block_len):
    """Per group, sums of ``z`` (n, p) over the circular block of full / last-block length
    starting at each position of the group: list of ``(full, part)``, each (ng, p)."""
    tables = []
    for a, ng, lg, k, last in _block_layout(bounds, block_len):
        zg = z[a:a + ng]
        c = np.vstack([np.zeros((1, z.shape[1])), np.cumsum(np.vstack([zg, zg[:lg]]), axis=0)])
        pos = np.arange(ng)
        tables.append((c[pos + lg] - c[pos], c[pos + last] - c[pos]))
    return tables


def _boot_block_sums(tables, starts, rows):
    """(b, K, p) sums of each block of the resamples ``rows`` (K blocks over all groups, in the
    order of :func:`_boot_indices`), from :func:`_block_sum_tables`."""
    parts = []
    for (full, part), s in zip(tables, starts):
        ss = s[rows]
        parts.append(full[ss[:, :-1]])
        parts.append(part[ss[:, -1]][:, None, :])
    return np.concatenate(parts, axis=1)


def _block_lengths(bounds, block_len):
    """Length of each of the K blocks of a resample and the slice of blocks of each group."""
    lens, slices, j = [], [], 0
    for a, ng, lg, k, last in _block_layout(bounds, block_len):
        lens.append(np.r_[np.full(k - 1, float(lg)), float(last)])
        slices.append(slice(j, j + k))
        j += k
    return np.concatenate(lens), slices


def _r_and_se_from_block_sums(bs, lens, slices, n, group_sizes):
    """Correlation r* and the studentizing standard error of atanh(r*) of each resample.

    ``bs`` (b, K, 5): block sums of ``x, y, x², y², xy`` of each resample. The standard error is
    the within-resample block estimate (Götze & Künsch 1996): the influence function of r,
    ``ψ_t = (x_t - x̄)(y_t - ȳ)/(s_x s_y) - r/2 ((x_t - x̄)²/s_x² + (y_t - ȳ)²/s_y²)`` with the
    resample's own moments, summed over each block ``S_j`` (the resample's blocks are independent
    draws), ``var(r*) ≈ Σ_g Σ_{j in g} (S_j - ℓ_j ψ̄_g)² / n²`` (centred within each group, as
    the blocks are drawn within groups), then the delta method ``/(1 - r*²)`` for atanh.
    """
    m = bs.sum(axis=1) / n
    mx, my, mxx, myy, mxy = m.T
    with np.errstate(invalid="ignore", divide="ignore"):
        vx = mxx - mx * mx
        vy = myy - my * my
        sxy = np.sqrt(vx * vy)
        r = (mxy - mx * my) / sxy
        sx_, sy_, sxx, syy, sxyb = np.moveaxis(bs, 2, 0)
        a, b = mx[:, None], my[:, None]
        cov = sxyb - a * sy_ - b * sx_ + lens * (a * b)
        var_x = sxx - 2.0 * a * sx_ + lens * (a * a)
        var_y = syy - 2.0 * b * sy_ + lens * (b * b)
        psi = cov / sxy[:, None] - 0.5 * r[:, None] * (var_x / vx[:, None] + var_y / vy[:, None])
        ss = np.einsum("ij,ij->i", psi, psi)
        for sl, ng in zip(slices, group_sizes):  # Σ_j (S_j - ℓ_j ψ̄_g)², ψ̄_g = Σ_j S_j / n_g
            pg, lg = psi[:, sl], lens[sl]
            mg = pg.sum(axis=1) / ng
            ss += mg * (mg * float(lg @ lg) - 2.0 * (pg @ lg))
        se = np.sqrt(np.maximum(ss, 0.0)) / n / (1.0 - r * r)
    bad = ~((vx > 1e-12 * np.maximum(mxx, 1e-300)) & (vy > 1e-12 * np.maximum(myy, 1e-300)))
    r[bad] = np.nan
    return np.clip(r, -1.0, 1.0), se


def _studentizing_se(psi, bounds, block_len):
    """Standard error of ``mean(psi)`` for the original sample, matched to the resamples' block
    estimate: the exact circular-block-bootstrap variance of the mean of ``psi`` (centred within
    each group) plus the Politis–White estimate ``G / ℓ`` of its block-boundary bias (the block
    bootstrap variance is ``(σ² - G/ℓ)/n``, ``G = Σ |k| γ(k)``; never used to narrow it)."""
    n = len(psi)
    c = psi.copy()
    for a, b in bounds:
        c[a:b] -= c[a:b].mean()
    var = 0.0
    for (a, ng, lg, k, last), (full, part) in zip(_block_layout(bounds, block_len),
                                                  _block_sum_tables(c[:, None], bounds, block_len)):
        var += (k - 1) * float(full.var()) + float(part.var())
    # within-group autocovariances of the centred influence series, for G
    kn, m_max = _pw_max_lag(n)
    max_lag = min(m_max + kn, n - 1)
    ac = np.zeros(max_lag + 1)
    for a, b in bounds:
        if b - a >= 2:
            acg = _autocov(c[a:b], min(max_lag, b - a - 1)) * (b - a)
            ac[: len(acg)] += acg
    ac /= n
    _, _, g = _pw_parts(ac, n)
    if g > 0:
        var += sum(ng * g / lg for a, ng, lg, k, last in _block_layout(bounds, block_len))
    return math.sqrt(var) / n


def _tie_groups(v):
    """(group of each sample, start of each group in sorted order, sort order) for ranking."""
    order = np.argsort(v, kind="stable")
    sv = v[order]
    new = np.concatenate([[True], sv[1:] != sv[:-1]])
    gid_sorted = np.cumsum(new) - 1
    gid = np.empty(len(v), dtype=np.intp)
    gid[order] = gid_sorted
    return gid, np.flatnonzero(new), order


def _resample_ranks(w, gid, starts, order):
    """Average ranks (1-based, ties averaged) of every original sample within resamples given
    by multiplicities ``w`` (B, n): what ``rankdata`` of the resampled values would assign."""
    c = np.add.reduceat(w[:, order], starts, axis=1)  # (B, G) draws per tie group
    below = np.cumsum(c, axis=1) - c
    avg = below + (c + 1.0) / 2.0
    return avg[:, gid]


def _spearman_block_sums(x, y, idx, block_pos, chunk=64):
    """Block sums of ``u, v, u², v², uv`` for the resamples ``idx`` (B, n), ``u, v`` the ranks of
    x and y re-ranked within each resample (ties averaged, scaled to ``(rank - (n+1)/2) / n``),
    blocks starting at positions ``block_pos`` of the resample: (B, K, 5), in O(B·n) without
    sorting each resample. Yields chunks of rows."""
    n = len(x)
    gx, sx_, ox = _tie_groups(x)
    gy, sy_, oy = _tie_groups(y)
    mid = (n + 1.0) / 2.0
    for a in range(0, len(idx), chunk):
        ii = idx[a:a + chunk]
        b = len(ii)
        flat = (ii + (np.arange(b) * n)[:, None]).ravel()
        w = np.bincount(flat, minlength=b * n).reshape(b, n).astype(np.float64)
        u = np.take_along_axis((_resample_ranks(w, gx, sx_, ox) - mid) / n, ii, axis=1)
        v = np.take_along_axis((_resample_ranks(w, gy, sy_, oy) - mid) / n, ii, axis=1)
        z = np.stack([u, v, u * u, v * v, u * v], axis=2)  # (b, n, 5)
        yield np.add.reduceat(z, block_pos, axis=1)


# --------------------------------------------------------------------------------------------
# correlation


@dataclass(frozen=True)
class CorrelationResult:
    """A correlation coefficient with its uncertainty.

    Attributes
    ----------
    r : float
        Pearson r (``np.corrcoef``) or Spearman ρ (``scipy.stats.spearmanr``).
    ci_low, ci_high : float
        ``1 - alpha`` confidence interval (``ci_method``).
    p_value : float
        Two-sided, H0: no correlation, from ``n_eff`` (see module docstring).
    n : int
        Pairs used.
    n_eff : float
        Effective sample size.
    method : str
    ci_method : str
        ``"block_bootstrap_t"`` (default), ``"block_bootstrap"`` (percentile, on request),
        ``"fisher_neff"``, ``"exact"`` (``|r| = 1``: the interval is ``[r, r]``), or ``"none"``
        when no interval could be formed.
    block_len : int or None
    n_boot : int
        Bootstrap resamples with a defined r (and, for the bootstrap-t, a defined studentized
        statistic); 0 without bootstrap.
    n_omitted : int
        Pairs dropped for NaN/inf.
    """

    r: float
    ci_low: float
    ci_high: float
    p_value: float
    n: int
    n_eff: float
    method: str
    ci_method: str = "block_bootstrap"
    block_len: int | None = None
    n_boot: int = 0
    n_omitted: int = 0

    def as_dict(self):
        return asdict(self)


def _p_from_neff(r, n_eff):
    if not np.isfinite(r) or n_eff <= 2:
        return float("nan")
    if 1.0 - abs(r) <= LINEAR_TOLERANCE:
        return 0.0
    df = n_eff - 2.0
    t = r * math.sqrt(df / (1.0 - r * r))
    return float(2.0 * _st.t.sf(abs(t), df))


def correlate(x, y, method="pearson", *, block_bootstrap=True, n_boot=2000, block_len=None, alpha=0.05,
              seed=0, groups=None, nan_policy="omit", interval="bootstrap_t"):
    """Correlation of two time series with autocorrelation-aware uncertainty.

    Parameters
    ----------
    x, y : array_like (n,)
        Paired samples in time order (e.g. a smoothed feature and the RPE, one per frame).
    method : {"pearson", "spearman"}
    block_bootstrap : bool
        Interval from a circular block bootstrap (default) or, if False, the Fisher-z interval
        with ``n_eff``.
    interval : {"bootstrap_t", "percentile"}
        Which block-bootstrap interval: the symmetric bootstrap-t on Fisher's z (default; close
        to nominal coverage, see the module docstring) or the percentile interval of r* (the
        former default, which undercovers at n of a few hundred).
    n_boot : int
        Bootstrap resamples.
    block_len : int, "cube_root" or None
        Block length in samples; ``None``: Politis–White automatic (see module docstring).
    alpha : float
        1 - confidence level.
    seed : int or numpy.random.Generator
    groups : array_like (n,), optional
        Labels of contiguous segments (e.g. scenarios of a pooled series): blocks are drawn
        within each segment, never across a boundary, each segment keeping its length.
    nan_policy : {"omit", "raise", "propagate"}
        ``propagate``: any NaN makes the whole result NaN, as ``np.corrcoef`` (the authors').

    Returns
    -------
    CorrelationResult
        All NaN (with n) when fewer than 4 pairs or a constant series.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(1)
    >>> x = rng.standard_normal(500); y = x + rng.standard_normal(500)
    >>> res = correlate(x, y, n_boot=500)
    >>> round(res.r, 2), res.ci_low < res.r < res.ci_high
    (0.65, True)
    """
    if method not in ("pearson", "spearman"):
        raise StatsError(f"method must be 'pearson' or 'spearman', got {method!r}")
    if interval not in ("bootstrap_t", "percentile"):
        raise StatsError(f"interval must be 'bootstrap_t' or 'percentile', got {interval!r}")
    nan = float("nan")
    if nan_policy == "propagate":  # np.corrcoef's behaviour, for reproducing the authors exactly
        xv, yv = _vec(x, "x"), _vec(y, "y")
        if len(xv) == len(yv) and not (np.isfinite(xv).all() and np.isfinite(yv).all()):
            return CorrelationResult(nan, nan, nan, nan, len(xv), nan, method, "none", None, 0, 0)
        nan_policy = "omit"
    x, y, n_bad, groups = _pairs(x, y, nan_policy, groups)
    n = len(x)
    spearman = method == "spearman"
    x_raw, y_raw = x, y
    if spearman:
        x = _st.rankdata(x)
        y = _st.rankdata(y)
    r = pearson_r(x, y) if n >= 2 else float("nan")
    if n < 4 or not np.isfinite(r):
        return CorrelationResult(r, nan, nan, nan, n, nan, method, "none", None, 0, n_bad)
    n_eff = effective_sample_size(x, y)
    p = _p_from_neff(r, n_eff)
    if not block_bootstrap:
        lo, hi = fisher_ci(r, n_eff, alpha, spearman=spearman)
        return CorrelationResult(r, lo, hi, p, n, n_eff, method, "fisher_neff", None, 0, n_bad)
    sx = (x - x.mean()) / x.std()
    sy = (y - y.mean()) / y.std()
    infl = sx * sy - 0.5 * r * (sx * sx + sy * sy)  # influence series of r (block length, studentizing)
    if block_len is None or block_len == "politis_white":
        L = block_length(sx, sy, infl)
    elif block_len == "cube_root":
        L = block_length(sx, rule="cube_root")
    else:
        L = int(block_len)
        if L < 1:
            raise StatsError(f"block_len must be ≥ 1, got {block_len!r}")
    rng = np.random.default_rng(seed)
    bounds = _group_bounds(groups, n)
    starts = _draw_starts(bounds, L, int(n_boot), rng)
    lens, slices = _block_lengths(bounds, L)
    sizes = [b - a for a, b in bounds]
    if spearman:  # re-rank every resample (ranks of the full sample would be an approximation)
        block_pos = np.concatenate([a + np.arange(k) * lg for a, ng, lg, k, last in _block_layout(bounds, L)])
        chunks = _spearman_block_sums(x_raw, y_raw, _boot_indices(bounds, L, starts), block_pos)
    else:
        tables = _block_sum_tables(np.column_stack([sx, sy, sx * sx, sy * sy, sx * sy]), bounds, L)
        chunks = (_boot_block_sums(tables, starts, slice(i, i + 128)) for i in range(0, int(n_boot), 128))
    rb, seb = (np.concatenate(v) for v in zip(*(_r_and_se_from_block_sums(bs, lens, slices, n, sizes)
                                                 for bs in chunks)))
    ok = np.isfinite(rb)
    if interval == "percentile":
        rb = rb[ok]
        if len(rb) < 10:
            lo = hi = nan
        else:
            lo, hi = (float(v) for v in np.quantile(rb, [alpha / 2, 1 - alpha / 2]))
        return CorrelationResult(r, lo, hi, p, n, n_eff, method, "block_bootstrap", L, int(len(rb)), n_bad)
    if 1.0 - abs(r) <= LINEAR_TOLERANCE:  # a perfectly linear sample: so is every resample, and z and its SE are infinite
        return CorrelationResult(r, r, r, p, n, n_eff, method, "exact", L, int(ok.sum()), n_bad)
    # symmetric bootstrap-t on Fisher's z (see the module docstring)
    zh = math.atanh(min(max(r, -1 + 1e-15), 1 - 1e-15))
    se = _studentizing_se(infl, bounds, L) / (1.0 - r * r)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.abs(np.arctanh(rb[ok]) - zh) / seb[ok]
    t = t[np.isfinite(t)]
    if len(t) < 10 or not (np.isfinite(se) and se > 0):
        lo = hi = nan
    else:
        q = float(np.quantile(t, 1 - alpha))
        lo, hi = math.tanh(zh - q * se), math.tanh(zh + q * se)
    return CorrelationResult(r, lo, hi, p, n, n_eff, method, "block_bootstrap_t", L, int(len(t)), n_bad)


def adjust_pvalues(p, method="bh"):
    """Multiple-comparison adjusted p-values; NaN entries are left out of the family and stay NaN.

    Parameters
    ----------
    p : array_like
    method : {"bh", "holm"}
        Benjamini–Hochberg false-discovery rate, or Holm's step-down family-wise error rate
        (``statsmodels.stats.multitest.multipletests`` ``fdr_bh`` / ``holm``).
    """
    from statsmodels.stats.multitest import multipletests

    names = {"bh": "fdr_bh", "holm": "holm"}
    if method not in names:
        raise StatsError(f"method must be 'bh' or 'holm', got {method!r}")
    p = np.asarray(p, dtype=np.float64)
    out = np.full(p.shape, np.nan)
    ok = np.isfinite(p)
    if ok.any():
        out[ok] = multipletests(p[ok], method=names[method])[1]
    return out


def _as_list(v):
    if v is None:
        return []
    return [v] if isinstance(v, str) else list(v)


def _add_adjusted(table, adjust, family):
    for m in adjust:
        col = f"p_{m}"
        if not family:
            table[col] = adjust_pvalues(table["p_value"].to_numpy(), m)
        else:
            vals = np.full(len(table), np.nan)
            for idx in table.groupby(family, sort=False, dropna=False).indices.values():
                vals[idx] = adjust_pvalues(table["p_value"].to_numpy()[idx], m)
            table[col] = vals
    return table


_RESULT_COLS = ["method", "r", "ci_low", "ci_high", "p_value", "n", "n_eff", "ci_method", "block_len",
                "n_boot", "n_omitted"]


def _correlate_by_group(df, error_col, feature_cols, by, method, smooth_window, adjust, family,
                        correlate_kwargs, group_col=None):
    """The loop of :func:`correlation_table` and :func:`pooled`: one :func:`correlate` per ``by``
    group, error and feature, the tidy table, its adjusted p-values and ``attrs["by"]``.

    With ``group_col`` (pooled), each group's rows are put in contiguous segments of
    ``group_col`` (order of first appearance), smoothing is done within each segment, the block
    bootstrap draws within segments (``groups=``) and ``n_groups`` counts the segments.
    """
    by = _as_list(by)
    errors = _as_list(error_col)
    feats = _as_list(feature_cols)
    missing = [c for c in by + errors + feats + ([group_col] if group_col is not None else [])
               if c not in df.columns]
    if missing:
        raise StatsError(f"columns not in the frame: {missing}")
    rows = []
    groups = df.groupby(by, sort=False, dropna=False).indices.items() if by else [((), np.arange(len(df)))]
    for key, idx in groups:
        key = key if isinstance(key, tuple) else (key,)
        sub = df.iloc[idx]
        extra, segments = {}, None
        if group_col is not None:
            # keep each scenario contiguous (order of first appearance)
            labels = sub[group_col].to_numpy()
            uniq, first = np.unique(labels, return_index=True)
            order_groups = uniq[np.argsort(first)]
            pos = np.concatenate([np.flatnonzero(labels == g) for g in order_groups])
            sub = sub.iloc[pos]
            labels = labels[pos]
            segments = _group_bounds(labels, len(labels))
            extra = {"groups": labels}
        for e in errors:
            yv = sub[e].to_numpy(np.float64)
            for f in feats:
                xv = sub[f].to_numpy(np.float64)
                if smooth_window:
                    xv = (smooth_trailing(xv, smooth_window) if segments is None
                          else np.concatenate([smooth_trailing(xv[a:b], smooth_window) for a, b in segments]))
                res = correlate(xv, yv, method, **extra, **correlate_kwargs)
                row = dict(zip(by, key))
                if len(errors) > 1:
                    row["error"] = e
                row["feature"] = f
                row.update({k: getattr(res, k) for k in _RESULT_COLS})
                if segments is not None:
                    row["n_groups"] = len(order_groups)
                rows.append(row)
    cols = (by + (["error"] if len(errors) > 1 else []) + ["feature"] + _RESULT_COLS
            + (["n_groups"] if group_col is not None else []))
    table = pd.DataFrame(rows, columns=cols)
    table = _add_adjusted(table, adjust, _as_list(family))
    table.attrs["by"] = by
    return table


def correlation_table(df, error_col, feature_cols, by=("device", "scenario"), method="pearson", *,
                      smooth_window=None, adjust=("bh", "holm"), family=None, **correlate_kwargs):
    """Correlation of an error with each feature, per group (device × scenario by default).

    Parameters
    ----------
    df : pandas.DataFrame
        Long format: one row per frame, columns ``by``, the error(s) and the features, rows in
        time order within each group.
    error_col : str or list of str
        Error column(s) (e.g. ``"RPE"``); with several, an ``error`` column names each.
    feature_cols : sequence of str
    by : sequence of str
        Grouping columns; one correlation per group and feature.
    method : {"pearson", "spearman"}
    smooth_window : int, optional
        Smooth each feature (not the error) within its group with the authors' trailing moving
        average (:func:`xrlab.analysis.features.smooth_trailing`) before correlating; the authors used 5.
    adjust : sequence of {"bh", "holm"}
        Adds ``p_bh`` / ``p_holm``, adjusted over the family.
    family : sequence of str, optional
        Columns that split the table into separate families (default: the whole table is one
        family, e.g. device × scenario × feature).
    **correlate_kwargs
        Passed to :func:`correlate` (``block_bootstrap``, ``interval``, ``n_boot``,
        ``block_len``, ``alpha``, ``seed``, ``nan_policy``).

    Returns
    -------
    pandas.DataFrame
        Tidy: ``by``, [``error``], ``feature``, ``method``, ``r``, ``ci_low``, ``ci_high``,
        ``p_value``, ``n``, ``n_eff``, ``ci_method``, ``block_len``, ``n_boot``, ``n_omitted``,
        ``p_bh``, ``p_holm``. ``attrs["by"]`` records the grouping.
    """
    return _correlate_by_group(df, error_col, feature_cols, by, method, smooth_window, adjust, family,
                               correlate_kwargs)


def average_authors_way(table, *, over="scenario", value="r", keys=None, ci=True, n_boot=2000, alpha=0.05,
                        seed=0):
    """Average per-scenario correlations as the authors did, and a NaN-aware variant.

    Parameters
    ----------
    table : pandas.DataFrame
        Output of :func:`correlation_table`.
    over : str
        The column averaged over (the authors: the 16 scenarios).
    value : str
    keys : sequence of str, optional
        Grouping of the result (default: ``table.attrs["by"]`` without ``over``, plus ``error``
        if present, plus ``feature``).
    ci : bool
        Add ``nanmean_ci_low/high``: a percentile bootstrap interval of the nanmean treating
        the scenarios as i.i.d. (they are separate recordings; :func:`bootstrap_ci`, whose
        coverage over few scenarios is well below nominal), and ``nanmean_no_interval``: why a
        row has none (fewer than two finite values, all equal), ``""`` when it has one.

    Returns
    -------
    pandas.DataFrame
        ``keys``, ``r_mean`` (the authors' ``np.mean``: NaN as soon as one scenario is NaN),
        ``r_nanmean`` (``np.nanmean``, labelled as such), ``n_groups``, ``n_nan`` and the
        interval columns.
    """
    if keys is None:
        by = table.attrs.get("by", ["device", over])
        keys = [c for c in by if c != over] + [c for c in ("error", "feature") if c in table.columns]
    keys = _as_list(keys)
    rows = []
    for key, idx in table.groupby(keys, sort=False, dropna=False).indices.items():
        key = key if isinstance(key, tuple) else (key,)
        v = table[value].to_numpy(np.float64)[idx]
        finite = v[np.isfinite(v)]
        row = dict(zip(keys, key))
        row["r_mean"] = float(np.mean(v)) if np.all(np.isfinite(v)) else float("nan")
        row["r_nanmean"] = float(finite.mean()) if len(finite) else float("nan")
        row["n_groups"] = int(len(v))
        row["n_nan"] = int(len(v) - len(finite))
        if ci:
            if len(finite):
                b = bootstrap_ci(finite, np.mean, n_boot=n_boot, alpha=alpha, seed=seed)
                row["nanmean_ci_low"], row["nanmean_ci_high"], row["nanmean_no_interval"] = (
                    b.ci_low, b.ci_high, b.no_interval)
            else:
                row["nanmean_ci_low"] = row["nanmean_ci_high"] = float("nan")
                row["nanmean_no_interval"] = f"no finite {value} in {len(v)} {over} values"
        rows.append(row)
    return pd.DataFrame(rows)


def pooled(df, error_col, feature_cols, by=("device",), group_col="scenario", method="pearson", *,
           smooth_window=None, adjust=("bh", "holm"), family=None, **correlate_kwargs):
    """One correlation per ``by`` group and feature over all its scenarios concatenated.

    The authors' pooled variant (printed for AVP only). The block bootstrap draws blocks within
    each scenario (``groups=group_col``) so that no block spans two recordings; smoothing, if
    asked for, is applied within each scenario. Note that pooling mixes within- and
    between-scenario variation (a scenario with high error and dark frames drives r by
    itself). ``p_bh`` / ``p_holm`` are adjusted over the device × feature family.

    Parameters and result as :func:`correlation_table`, with ``n_groups`` (scenarios pooled).
    """
    return _correlate_by_group(df, error_col, feature_cols, by, method, smooth_window, adjust, family,
                               correlate_kwargs, group_col=group_col)


# --------------------------------------------------------------------------------------------
# regression and agreement


@dataclass(frozen=True)
class OlsResult:
    """Ordinary least squares fit.

    Attributes
    ----------
    r2, r2_adj : float
        Coefficient of determination and its adjusted version (with an intercept: centred).
    n, n_omitted : int
        Rows used / dropped for NaN.
    coefficients : pandas.DataFrame
        Tidy: ``term, coef, std_err, t, p_value, ci_low, ci_high``.
    cov_type : str
    results : statsmodels RegressionResults
        The full statsmodels result, for anything else.
    """

    r2: float
    r2_adj: float
    n: int
    n_omitted: int
    coefficients: pd.DataFrame
    cov_type: str
    results: object


def ols(y, X, *, add_constant=True, alpha=0.05, cov_type="nonrobust", hac_maxlags=None, names=None,
        nan_policy="omit"):
    """OLS of ``y`` on ``X`` (statsmodels) with a tidy coefficient table.

    Parameters
    ----------
    y : array_like (n,)
    X : array_like (n,) or (n, k), or pandas.DataFrame / Series (names from the columns)
    add_constant : bool
        Prepend an intercept column ``const``.
    alpha : float
        For the coefficient intervals.
    cov_type : {"nonrobust", "HC3", "HAC"}
        ``HAC`` (Newey–West) respects autocorrelated residuals, with ``hac_maxlags`` lags
        (default ``floor(4 (n / 100) ** (2/9))``).
    names : sequence of str, optional
        Regressor names (default ``x0, x1, ...`` or the DataFrame columns).
    nan_policy : {"omit", "raise"}

    Returns
    -------
    OlsResult
    """
    import statsmodels.api as sm

    if isinstance(X, pd.Series):
        names = names or [X.name if X.name is not None else "x0"]
    if isinstance(X, pd.DataFrame):
        names = names or [str(c) for c in X.columns]
    yv = _vec(y, "y")
    Xv = np.asarray(X, dtype=np.float64)
    if Xv.ndim == 1:
        Xv = Xv[:, None]
    if len(Xv) != len(yv):
        raise StatsError(f"y has {len(yv)} rows, X has {len(Xv)}")
    names = list(names) if names is not None else [f"x{i}" for i in range(Xv.shape[1])]
    if len(names) != Xv.shape[1]:
        raise StatsError(f"{len(names)} names for {Xv.shape[1]} regressors")
    ok = np.isfinite(yv) & np.all(np.isfinite(Xv), axis=1)
    n_bad = int((~ok).sum())
    if n_bad and nan_policy == "raise":
        raise StatsError(f"{n_bad} rows with NaN/inf; clean them or use nan_policy='omit'")
    yv, Xv = yv[ok], Xv[ok]
    if add_constant:
        Xv = np.column_stack([np.ones(len(Xv)), Xv])
        names = ["const"] + names
    if len(yv) <= Xv.shape[1]:
        raise StatsError(f"{len(yv)} rows for {Xv.shape[1]} coefficients: not enough data")
    model = sm.OLS(yv, Xv)
    if cov_type == "HAC":
        lags = hac_maxlags if hac_maxlags is not None else int(4 * (len(yv) / 100.0) ** (2.0 / 9.0))
        res = model.fit(cov_type="HAC", cov_kwds={"maxlags": int(lags)})
    elif cov_type in ("nonrobust", "HC0", "HC1", "HC2", "HC3"):
        res = model.fit(cov_type=cov_type)
    else:
        raise StatsError(f"cov_type must be 'nonrobust', 'HC0'..'HC3' or 'HAC', got {cov_type!r}")
    ci = np.asarray(res.conf_int(alpha))
    coef = pd.DataFrame({
        "term": names,
        "coef": np.asarray(res.params),
        "std_err": np.asarray(res.bse),
        "t": np.asarray(res.tvalues),
        "p_value": np.asarray(res.pvalues),
        "ci_low": ci[:, 0],
        "ci_high": ci[:, 1],
    })
    return OlsResult(float(res.rsquared), float(res.rsquared_adj), int(len(yv)), n_bad, coef, cov_type, res)


def r2_regression(y, x, *, nan_policy="omit"):
    """R² of the least-squares line of ``y`` on ``x`` (with intercept) = Pearson r².

    Symmetric in x and y; says how well *some* affine map of x predicts y, so a biased or
    mis-scaled x can still score 1.
    """
    x, y, _, _ = _pairs(x, y, nan_policy)
    r = pearson_r(x, y) if len(x) >= 2 else float("nan")
    return r * r


def r2_identity(y_true, y_pred, *, nan_policy="omit"):
    """Coefficient of determination of ``y_pred`` taken as a prediction of ``y_true``.

    ``1 - sum (y_true - y_pred)² / sum (y_true - mean(y_true))²`` (sklearn's ``r2_score``): the
    identity line is the model, so bias and scale errors lower it; it can be negative, and it
    is not symmetric: the variance in the denominator is that of ``y_true``. NaN with fewer than
    two pairs or a constant ``y_true`` (to :data:`CONSTANT_TOLERANCE`).

    Examples
    --------
    >>> r2_identity([1.0, 2.0, 3.0, 4.0], [1.0, 2.0, 3.0, 5.0])  # 1 - 1 / 5
    0.8
    >>> round(r2_identity([1.0, 2.0, 3.0, 5.0], [1.0, 2.0, 3.0, 4.0]), 4)  # 1 - 1 / 8.75
    0.8857
    """
    yt, yp, _, _ = _pairs(y_true, y_pred, nan_policy)
    if len(yt) < 2:
        return float("nan")
    d = yt - yt.mean()
    if _is_constant(yt, d):  # no variance to explain (to CONSTANT_TOLERANCE)
        return float("nan")
    return 1.0 - float(((yt - yp) ** 2).sum()) / float(d @ d)


@dataclass(frozen=True)
class RSquared:
    """Both R² readings of "R² of AVP-based vs mocap-based errors" (the paper does not say which).

    ``regression``: :func:`r2_regression` (squared Pearson r); ``identity``:
    :func:`r2_identity` (the AVP-based values used directly as predictions of the
    mocap-based ones). ``n``: pairs used.
    """

    regression: float
    identity: float
    n: int


def r_squared(y_true, y_pred, *, nan_policy="omit"):
    """:class:`RSquared` of predictions ``y_pred`` (e.g. AVP-GT errors) of ``y_true`` (mocap-GT).

    Examples
    --------
    >>> r = r_squared([1.0, 2.0, 3.0, 4.0], [2.0, 3.0, 4.0, 5.0])  # perfect line, biased by +1
    >>> round(r.regression, 6), round(r.identity, 6)
    (1.0, 0.2)
    """
    yt, yp, _, _ = _pairs(y_true, y_pred, nan_policy)
    return RSquared(r2_regression(yp, yt), r2_identity(yt, yp), int(len(yt)))


def bland_altman(a, b, *, alpha=0.05, limits_sd=1.96, n_eff=None, nan_policy="omit"):
    """Bland–Altman agreement of two measurements of the same quantity.

    Differences are ``d = a - b``. Bias = mean(d), ``sd`` = std(d, ddof=1), limits of agreement
    ``bias ± limits_sd · sd``. Intervals (Bland & Altman 1986, 1999): bias ± t·sd/sqrt(n), and
    each limit ± t·sd·sqrt(1/n + limits_sd² / (2 (n - 1))), t the ``1 - alpha/2`` quantile of
    Student's t with n - 1 d.o.f. These assume independent pairs; for time series pass an
    effective sample size ``n_eff`` (e.g. :func:`effective_sample_size` of ``d`` with itself) to
    use instead of n in the intervals.

    Returns
    -------
    dict
        ``bias, sd, loa_low, loa_high, n, n_eff, n_omitted, bias_ci_low, bias_ci_high,
        loa_low_ci_low, loa_low_ci_high, loa_high_ci_low, loa_high_ci_high, limits_sd,
        difference`` (the string ``"a - b"``).

    Examples
    --------
    >>> ba = bland_altman([1.0, 2.0, 3.0, 4.0], [0.0, 1.0, 2.0, 3.0])
    >>> ba["bias"], ba["sd"], ba["loa_low"]
    (1.0, 0.0, 1.0)
    """
    a, b, n_bad, _ = _pairs(a, b, nan_policy)
    d = a - b
    n = len(d)
    nan = float("nan")
    out = {"difference": "a - b", "n": n, "n_omitted": n_bad, "limits_sd": limits_sd}
    if n < 2:
        out.update(bias=float(d.mean()) if n else nan, sd=nan, loa_low=nan, loa_high=nan, n_eff=nan,
                   bias_ci_low=nan, bias_ci_high=nan, loa_low_ci_low=nan, loa_low_ci_high=nan,
                   loa_high_ci_low=nan, loa_high_ci_high=nan)
        return out
    bias = float(d.mean())
    sd = float(d.std(ddof=1))
    ne = float(n if n_eff is None else min(max(n_eff, 2.0), n))
    t = float(_st.t.ppf(1 - alpha / 2, ne - 1))
    se_bias = sd / math.sqrt(ne)
    se_loa = sd * math.sqrt(1.0 / ne + limits_sd ** 2 / (2.0 * (ne - 1.0)))
    lo, hi = bias - limits_sd * sd, bias + limits_sd * sd
    out.update(bias=bias, sd=sd, loa_low=lo, loa_high=hi, n_eff=ne,
               bias_ci_low=bias - t * se_bias, bias_ci_high=bias + t * se_bias,
               loa_low_ci_low=lo - t * se_loa, loa_low_ci_high=lo + t * se_loa,
               loa_high_ci_low=hi - t * se_loa, loa_high_ci_high=hi + t * se_loa)
    return out


# --------------------------------------------------------------------------------------------
# generic bootstrap


@dataclass(frozen=True)
class BootstrapResult:
    """Percentile bootstrap interval of a statistic.

    Attributes
    ----------
    estimate : float
        ``statistic(values)`` of the finite values.
    ci_low, ci_high : float
        The ``1 - alpha`` percentile interval; both NaN when there is none, never a zero-width
        interval (``no_interval`` says why).
    n, n_boot, block_len, n_omitted : int
        Values used, resamples with a finite statistic (0 without an interval), block length,
        values dropped for NaN/inf.
    no_interval : str
        Why there is no interval (``""`` when there is one): fewer than two values, values all
        equal, or replicates that do not vary.
    """

    estimate: float
    ci_low: float
    ci_high: float
    n: int
    n_boot: int
    block_len: int
    n_omitted: int = 0
    no_interval: str = ""

    def as_dict(self):
        return asdict(self)


def bootstrap_ci(values, statistic=np.mean, *, n_boot=2000, alpha=0.05, block_len=None, seed=0,
                 nan_policy="omit"):
    """Percentile bootstrap interval of ``statistic(values)``.

    Parameters
    ----------
    values : array_like (n,)
        E.g. per-scenario means (i.i.d. resampling), or a time series (use ``block_len``).
    statistic : callable
        ``statistic(a)`` of a 1-D array; called as ``statistic(resamples, axis=1)`` when it
        accepts ``axis`` (numpy reductions do), else row by row.
    n_boot : int
    alpha : float
    block_len : None, int or "auto"
        None or 1: i.i.d. resampling; an int: circular blocks of that many samples; "auto":
        :func:`block_length` (Politis–White).
    seed : int or numpy.random.Generator
        With a Generator, the same ``n_boot x n`` draws are taken from it whether or not an
        interval results, so the intervals of later calls on the same stream do not depend on
        whether an earlier one had one.
    nan_policy : {"omit", "raise"}

    Returns
    -------
    BootstrapResult
        No interval (``ci_low``/``ci_high`` NaN, the reason in ``no_interval``) from fewer than
        two finite values, from values that are all equal (to :data:`CONSTANT_TOLERANCE`) or
        when the replicates do not vary: a zero-width interval would claim a certainty that
        resampling one value (or copies of it) cannot give.

    Raises
    ------
    StatsError
        No finite value at all (there is no estimate either); NaN/inf with ``nan_policy="raise"``;
        ``block_len < 1``.

    Notes
    -----
    **Coverage at small n.** The percentile interval of a mean over n independent values covers
    the true mean less often than its nominal level when n is small. At n = 2 and 3 it is the
    range of the values (a resample made only of the lowest one has probability n^-n, 25 % and
    3.7 %), which holds the mean only when the values are not all on one side of it: 0.50 and
    0.75 for a symmetric distribution, less for a skewed one. Measured, nominal 95 %, n_boot =
    2000, 20,000 draws per cell, Monte-Carlo s.e. 0.15-0.35 points
    (``python benchmarks/bench_bootstrap_small_n.py``, ``benchmarks/results/bench_bootstrap_small_n.md``):

    ======================  =====  =====  =====  =====  ======
    values                  n = 2  n = 3  n = 4  n = 8  n = 16
    ======================  =====  =====  =====  =====  ======
    normal                  0.500  0.746  0.795  0.885  0.918
    uniform                 0.498  0.752  0.808  0.898  0.926
    log-normal (σ = 0.5)    0.477  0.718  0.767  0.861  0.903
    exponential             0.465  0.692  0.748  0.843  0.894
    ======================  =====  =====  =====  =====  ======

    (The Student-t interval of the same draws: 0.95 for normal values at every n, 0.88-0.95
    otherwise.) So the "95 %" intervals of :func:`xrlab.analysis.study.overall_table` (16
    scenarios) hold the mean 0.89-0.93 of the time, and those over fewer scenarios far less.

    Examples
    --------
    >>> res = bootstrap_ci([1.0, 2.0, 3.0, 4.0, 5.0], n_boot=1000)
    >>> res.estimate, res.ci_low <= 3.0 <= res.ci_high
    (3.0, True)
    >>> one = bootstrap_ci([2.5])
    >>> one.estimate, one.ci_low, one.no_interval
    (2.5, nan, '1 value: an interval needs at least two')
    """
    v = _vec(values, "values")
    if nan_policy not in ("omit", "raise"):
        raise StatsError(f"nan_policy must be 'omit' or 'raise', got {nan_policy!r}")
    ok = np.isfinite(v)
    n_bad = int((~ok).sum())
    if n_bad and nan_policy == "raise":
        raise StatsError(f"{n_bad} NaN/inf values; clean them or use nan_policy='omit'")
    v = v[ok]
    n = len(v)
    if n == 0:
        raise StatsError("bootstrap_ci: no finite values")
    est = float(statistic(v))
    if block_len is None:
        L = 1
    elif block_len == "auto":
        L = block_length(v)
    else:
        L = int(block_len)
        if L < 1:
            raise StatsError(f"block_len must be ≥ 1, got {block_len!r}")
    rng = np.random.default_rng(seed)
    bounds = [(0, n)]
    idx = _boot_indices(bounds, min(L, n), _draw_starts(bounds, min(L, n), int(n_boot), rng))
    nan = float("nan")
    if n < 2:
        return BootstrapResult(est, nan, nan, n, 0, L, n_bad, f"{n} value: an interval needs at least two")
    if _is_constant(v):
        return BootstrapResult(est, nan, nan, n, 0, L, n_bad,
                               f"all {n} values equal: resampling them gives no spread")
    samples = v[idx]
    try:
        reps = np.asarray(statistic(samples, axis=1), dtype=np.float64)
        if reps.shape != (len(samples),):
            raise TypeError
    except TypeError:
        reps = np.array([statistic(s) for s in samples], dtype=np.float64)
    reps = reps[np.isfinite(reps)]
    if len(reps) < 2:
        return BootstrapResult(est, nan, nan, n, int(len(reps)), L, n_bad,
                               f"{len(reps)} of {len(samples)} bootstrap replicates of the statistic finite")
    if _is_constant(reps):
        return BootstrapResult(est, nan, nan, n, int(len(reps)), L, n_bad,
                               f"the {len(reps)} bootstrap replicates of the statistic do not vary")
    lo, hi = (float(q) for q in np.quantile(reps, [alpha / 2, 1 - alpha / 2]))
    return BootstrapResult(est, lo, hi, n, int(len(reps)), L, n_bad)
