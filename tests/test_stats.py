"""Statistics against known truth and against scipy / statsmodels."""

import math

import numpy as np
import pandas as pd
import pytest
import statsmodels.api as sm
from scipy import signal
from scipy import stats as st
from statsmodels.stats.multitest import multipletests

from xrlab.analysis import stats as xs
from xrlab.analysis.features.merge import smooth_trailing
from xrlab.errors import StatsError
from xrlab.analysis.stats import (
    adjust_pvalues,
    average_authors_way,
    bland_altman,
    block_length,
    bootstrap_ci,
    correlate,
    correlation_table,
    effective_sample_size,
    ols,
    pooled,
    r2_identity,
    r2_regression,
    r_squared,
)


def ar1_pair(n, phi, rho, rng, burn=200):
    """Two AR(1) series with the same φ whose innovations correlate with ρ, so corr(x, y) = ρ."""
    e = rng.standard_normal((n + burn, 2))
    e[:, 1] = rho * e[:, 0] + math.sqrt(1 - rho * rho) * e[:, 1]
    x = signal.lfilter([1.0], [1.0, -phi], e, axis=0)[burn:]
    return x[:, 0], x[:, 1]


def test_pearson_equals_corrcoef_and_spearman_equals_scipy():
    rng = np.random.default_rng(0)
    x = rng.normal(size=200)
    y = 0.4 * x + rng.normal(size=200)
    assert correlate(x, y, n_boot=50).r == pytest.approx(np.corrcoef(x, y)[0, 1], abs=1e-14)
    xr = np.round(x * 2) / 2  # ties
    yr = np.round(y)
    res = correlate(xr, yr, "spearman", n_boot=50)
    assert res.r == pytest.approx(st.spearmanr(xr, yr).statistic, abs=1e-14)
    assert res.ci_low < res.r < res.ci_high


def test_correlation_recovered_on_ar1_with_known_dependence():
    rng = np.random.default_rng(1)
    x, y = ar1_pair(3000, 0.8, 0.5, rng)
    res = correlate(x, y, n_boot=500)
    assert abs(res.r - 0.5) < 0.06
    assert res.ci_low < 0.5 < res.ci_high
    assert res.block_len > 5  # the rule saw the autocorrelation
    # Bretherton: n (1 - φ²) / (1 + φ²) for two AR(1) with the same φ
    assert res.n_eff == pytest.approx(3000 * (1 - 0.64) / (1 + 0.64), rel=0.15)
    assert res.p_value < 1e-6


def test_n_eff_p_values_are_honest_for_independent_ar1():
    rng = np.random.default_rng(2)
    p_neff, p_naive = [], []
    for _ in range(200):
        x, y = ar1_pair(300, 0.8, 0.0, rng)
        p_neff.append(correlate(x, y, block_bootstrap=False).p_value)
        p_naive.append(st.pearsonr(x, y).pvalue)
    false_pos = np.mean(np.array(p_neff) < 0.05)
    assert 0.01 <= false_pos <= 0.10  # ≈ 5 % when H0 is true
    assert np.mean(np.array(p_naive) < 0.05) > 0.2  # the i.i.d. test finds "significance" everywhere


def test_effective_sample_size_formula():
    rng = np.random.default_rng(3)
    x, _ = ar1_pair(20000, 0.5, 0.0, rng)
    _, y = ar1_pair(20000, 0.9, 0.0, rng)
    p = 0.5 * 0.9
    assert effective_sample_size(x, y) == pytest.approx(20000 * (1 - p) / (1 + p), rel=0.03)
    # lag-1 autocorrelations of opposite sign would give n_eff > n: clipped to exactly n
    alt, _ = ar1_pair(500, -0.8, 0.0, rng)
    pos, _ = ar1_pair(500, 0.8, 0.0, rng)
    assert effective_sample_size(alt, pos) == 500.0
    # two persistent series (random walks) carry far fewer independent samples than n
    w = rng.normal(size=(500, 2))
    assert effective_sample_size(np.cumsum(w[:, 0]), np.cumsum(w[:, 1])) < 25


def test_block_length_grows_with_autocorrelation():
    rng = np.random.default_rng(4)
    iid = rng.normal(size=1000)
    weak, _ = ar1_pair(1000, 0.3, 0.0, rng)
    strong, _ = ar1_pair(1000, 0.95, 0.0, rng)
    b_iid, b_weak, b_strong = (block_length(s) for s in (iid, weak, strong))
    assert b_iid <= 4 and b_iid <= b_weak < b_strong
    assert b_strong <= min(3 * math.sqrt(1000), 1000 / 3)
    assert block_length(iid, rule="cube_root") == 10


def test_block_bootstrap_moments_equal_explicit_resamples():
    rng = np.random.default_rng(5)
    z = rng.normal(size=(103, 3))
    groups = np.repeat(["a", "b", "c"], [40, 7, 56])
    for bounds in ([(0, 103)], xs._group_bounds(groups, 103)):
        starts = xs._draw_starts(bounds, 9, 64, np.random.default_rng(0))
        idx = xs._boot_indices(bounds, 9, starts)
        assert idx.shape == (64, 103)
        for a, b in bounds:  # every resample keeps each group's size, drawing only within it
            assert ((idx[:, a:b] >= a) & (idx[:, a:b] < b)).all()
        # the block-sum tables correlate() uses, summed over each resample's blocks
        bs = xs._boot_block_sums(xs._block_sum_tables(z, bounds, 9), starts, slice(None))
        np.testing.assert_allclose(bs.sum(axis=1) / 103, z[idx].mean(axis=1), rtol=1e-12, atol=1e-12)


def test_bootstrap_replicates_match_direct_correlation():
    rng = np.random.default_rng(6)
    x, y = ar1_pair(250, 0.6, 0.3, rng)
    sx, sy = (x - x.mean()) / x.std(), (y - y.mean()) / y.std()
    bounds = [(0, 250)]
    starts = xs._draw_starts(bounds, 8, 100, np.random.default_rng(1))
    idx = xs._boot_indices(bounds, 8, starts)
    z = np.column_stack([sx, sy, sx * sx, sy * sy, sx * sy])
    lens, slices = xs._block_lengths(bounds, 8)
    bs = xs._boot_block_sums(xs._block_sum_tables(z, bounds, 8), starts, slice(None))
    fast, _ = xs._r_and_se_from_block_sums(bs, lens, slices, 250, [250])
    slow = np.array([np.corrcoef(x[i], y[i])[0, 1] for i in idx])
    np.testing.assert_allclose(fast, slow, atol=1e-12)


def test_spearman_bootstrap_reranks_each_resample_exactly():
    rng = np.random.default_rng(11)
    x = np.round(rng.normal(size=200), 1)  # many ties
    y = np.round(x + rng.normal(size=200), 1)
    bounds = [(0, 200)]
    idx = xs._boot_indices(bounds, 6, xs._draw_starts(bounds, 6, 40, rng))
    want = np.array([st.spearmanr(x[i], y[i]).statistic for i in idx])
    # the block sums and r* correlate(method="spearman") computes, with its block positions
    lens, slices = xs._block_lengths(bounds, 6)
    block_pos = np.concatenate([a + np.arange(k) * lg for a, ng, lg, k, last in xs._block_layout(bounds, 6)])
    bs = np.concatenate(list(xs._spearman_block_sums(x, y, idx, block_pos)))
    got, _ = xs._r_and_se_from_block_sums(bs, lens, slices, 200, [200])
    np.testing.assert_allclose(got, want, atol=1e-12)


def test_bootstrap_t_block_sums_and_studentizing_errors_equal_explicit_resamples():
    """r* and its block standard error (Götze–Künsch, centred per group) from the cumulative-sum
    block tables equal the same quantities computed on the explicit resampled series."""
    rng = np.random.default_rng(8)
    x, y = ar1_pair(131, 0.6, 0.4, rng)
    groups = np.repeat([0, 1, 2], [50, 9, 72])
    sx, sy = (x - x.mean()) / x.std(), (y - y.mean()) / y.std()
    z = np.column_stack([sx, sy, sx * sx, sy * sy, sx * sy])
    for bounds in ([(0, 131)], xs._group_bounds(groups, 131)):
        L = 11
        starts = xs._draw_starts(bounds, L, 30, np.random.default_rng(2))
        idx = xs._boot_indices(bounds, L, starts)
        lens, slices = xs._block_lengths(bounds, L)
        bs = xs._boot_block_sums(xs._block_sum_tables(z, bounds, L), starts, slice(None))
        r, se = xs._r_and_se_from_block_sums(bs, lens, slices, 131, [b - a for a, b in bounds])
        block_pos = np.concatenate([a + np.arange(k) * lg for a, ng, lg, k, last in xs._block_layout(bounds, L)])
        assert np.allclose(np.diff(np.r_[block_pos, 131]), lens)
        for b in range(len(idx)):
            xb, yb = x[idx[b]], y[idx[b]]
            rb = np.corrcoef(xb, yb)[0, 1]
            ux, uy = (xb - xb.mean()) / xb.std(), (yb - yb.mean()) / yb.std()
            psi = ux * uy - 0.5 * rb * (ux * ux + uy * uy)
            for a, e in bounds:
                psi[a:e] -= psi[a:e].mean()
            sums = np.add.reduceat(psi, block_pos)
            want = math.sqrt((sums ** 2).sum()) / 131 / (1 - rb * rb)
            assert r[b] == pytest.approx(rb, abs=1e-12)
            assert se[b] == pytest.approx(want, rel=1e-9)


def test_bootstrap_t_is_the_default_interval_and_percentile_stays_available():
    rng = np.random.default_rng(9)
    x, y = ar1_pair(400, 0.7, 0.5, rng)
    t = correlate(x, y, n_boot=400)
    pct = correlate(x, y, n_boot=400, interval="percentile")
    assert (t.ci_method, pct.ci_method) == ("block_bootstrap_t", "block_bootstrap")
    assert t.r == pytest.approx(pct.r, abs=1e-15) and t.block_len == pct.block_len  # r does not depend on the interval
    assert t.ci_low < t.r < t.ci_high and pct.ci_low < pct.r < pct.ci_high
    assert t.n_boot == 400
    assert t.ci_high - t.ci_low > pct.ci_high - pct.ci_low  # the percentile interval is too short here
    sp = correlate(x, y, "spearman", n_boot=200, groups=np.repeat([0, 1], 200))
    assert sp.ci_method == "block_bootstrap_t" and sp.ci_low < sp.r < sp.ci_high
    with pytest.raises(StatsError):
        correlate(x, y, interval="bca")


@pytest.mark.parametrize("alpha", [0.05, 0.2])
@pytest.mark.parametrize("groups", [None, np.repeat([0, 1, 2], [100, 37, 103])])
def test_percentile_interval_is_the_alpha_over_2_quantiles_of_explicit_resamples(alpha, groups):
    """The percentile interval's bounds are the alpha/2 and 1 - alpha/2 quantiles of r over the
    block-bootstrap resamples, rebuilt here from the same draws (circular blocks of 8 within each
    group) with np.corrcoef; bounds at alpha and 1 - alpha would be off by far more than 1e-9."""
    rng = np.random.default_rng(21)
    x, y = ar1_pair(240, 0.6, 0.4, rng)
    res = correlate(x, y, n_boot=500, block_len=8, seed=3, interval="percentile", groups=groups, alpha=alpha)
    bounds = xs._group_bounds(groups, 240)
    idx = xs._boot_indices(bounds, 8, xs._draw_starts(bounds, 8, 500, np.random.default_rng(3)))
    rb = np.array([np.corrcoef(x[i], y[i])[0, 1] for i in idx])
    want = np.quantile(rb, [alpha / 2, 1 - alpha / 2])
    assert res.ci_method == "block_bootstrap" and res.n_boot == 500
    assert (res.ci_low, res.ci_high) == (pytest.approx(want[0], abs=1e-9), pytest.approx(want[1], abs=1e-9))
    # the two sides are alpha/2 each: the share of resamples outside the interval is alpha (to one resample each)
    outside = np.mean((rb < res.ci_low - 1e-12) | (rb > res.ci_high + 1e-12))
    assert abs(outside - alpha) <= 2.5 / 500


def test_degenerate_and_nan_inputs():
    res = correlate(np.ones(50), np.arange(50.0))
    assert np.isnan(res.r) and res.n == 50
    x = np.arange(20.0)
    y = x ** 2
    y[[3, 7]] = np.nan
    res = correlate(x, y, n_boot=100)
    assert res.n == 18 and res.n_omitted == 2
    with pytest.raises(StatsError, match="NaN"):
        correlate(x, y, nan_policy="raise")
    with pytest.raises(StatsError, match="samples"):
        correlate(x, y[:5])
    with pytest.raises(StatsError, match="method"):
        correlate(x, x, "kendall")
    assert np.isnan(correlate([1.0, 2.0, 3.0], [1.0, 2.0, 4.0]).ci_low)
    prop = correlate(x, y, nan_policy="propagate")  # as np.corrcoef: any NaN makes r NaN
    assert np.isnan(prop.r) and np.isnan(prop.ci_low) and prop.n == 20 and prop.ci_method == "none"
    # without a NaN, propagate is the ordinary correlation
    clean = correlate(x, x ** 2, nan_policy="propagate", n_boot=50)
    assert clean.r == pytest.approx(np.corrcoef(x, x ** 2)[0, 1], abs=1e-14) and clean.n == 20


def synthetic_frames():
    """Long-format frames: 2 devices × 3 scenarios; RPE depends on AngVely for device A only."""
    rng = np.random.default_rng(7)
    rows = []
    for dev, gain in (("A", 1.0), ("B", 0.0)):
        for sc in ("s1", "s2", "s3"):
            n = 400
            f, _ = ar1_pair(n, 0.7, 0.0, rng)
            noise, _ = ar1_pair(n, 0.7, 0.0, rng)
            rows.append(pd.DataFrame({"device": dev, "scenario": sc, "t": np.arange(n) / 30.0,
                                      "AngVely": f, "Brightness": rng.normal(size=n),
                                      "RPE": gain * f + noise}))
    return pd.concat(rows, ignore_index=True)


def test_correlation_table_per_group_and_corrections():
    df = synthetic_frames()
    tab = correlation_table(df, "RPE", ["AngVely", "Brightness"], n_boot=200)
    assert len(tab) == 2 * 3 * 2 and tab.attrs["by"] == ["device", "scenario"]
    sub = df[(df.device == "A") & (df.scenario == "s2")]
    row = tab[(tab.device == "A") & (tab.scenario == "s2") & (tab.feature == "AngVely")].iloc[0]
    assert row.r == pytest.approx(np.corrcoef(sub.AngVely, sub.RPE)[0, 1], abs=1e-14)
    a = tab[(tab.device == "A") & (tab.feature == "AngVely")]
    assert (a.r > 0.5).all() and (a.p_holm < 0.01).all()
    np.testing.assert_allclose(tab.p_bh, multipletests(tab.p_value, method="fdr_bh")[1])
    np.testing.assert_allclose(tab.p_holm, multipletests(tab.p_value, method="holm")[1])
    # the authors' smoothing changes the feature, not the error
    sm_tab = correlation_table(df, "RPE", ["AngVely"], smooth_window=5, block_bootstrap=False)
    x = smooth_trailing(sub.AngVely.to_numpy(), 5)
    r = sm_tab[(sm_tab.device == "A") & (sm_tab.scenario == "s2")].r.iloc[0]
    assert r == pytest.approx(np.corrcoef(x, sub.RPE)[0, 1], abs=1e-14)


def test_average_authors_way_propagates_nan_and_nanmean_does_not():
    df = synthetic_frames()
    df.loc[(df.device == "B") & (df.scenario == "s3"), "Brightness"] = 4.0  # constant: r is NaN
    tab = correlation_table(df, "RPE", ["AngVely", "Brightness"], block_bootstrap=False)
    avg = average_authors_way(tab, n_boot=200)
    b = avg[(avg.device == "B") & (avg.feature == "Brightness")].iloc[0]
    per = tab[(tab.device == "B") & (tab.feature == "Brightness")].r.to_numpy()
    assert np.isnan(b.r_mean) and b.n_nan == 1 and b.n_groups == 3
    assert b.r_nanmean == pytest.approx(np.nanmean(per))
    a = avg[(avg.device == "A") & (avg.feature == "AngVely")].iloc[0]
    assert a.r_mean == pytest.approx(tab[(tab.device == "A") & (tab.feature == "AngVely")].r.mean())
    assert a.nanmean_ci_low <= a.r_nanmean <= a.nanmean_ci_high


def test_pooled_equals_concatenated_corrcoef():
    df = synthetic_frames()
    pool = pooled(df, "RPE", ["AngVely", "Brightness"], n_boot=200)
    assert len(pool) == 4 and (pool.n_groups == 3).all() and "p_bh" in pool
    a = df[df.device == "A"]
    r = pool[(pool.device == "A") & (pool.feature == "AngVely")].r.iloc[0]
    assert r == pytest.approx(np.corrcoef(a.AngVely, a.RPE)[0, 1], abs=1e-14)


def test_adjust_pvalues_known_values_and_nan():
    p = np.array([0.01, 0.04, 0.03, np.nan, 0.20])
    bh = adjust_pvalues(p, "bh")
    holm = adjust_pvalues(p, "holm")
    np.testing.assert_allclose(bh[[0, 1, 2, 4]], [0.04, 0.04 * 4 / 3, 0.04 * 4 / 3, 0.20])
    np.testing.assert_allclose(holm[[0, 1, 2, 4]], [0.04, 0.09, 0.09, 0.20])
    assert np.isnan(bh[3]) and np.isnan(holm[3])


def test_ols_equals_statsmodels():
    rng = np.random.default_rng(8)
    X = rng.normal(size=(120, 2))
    y = 1.5 + X @ [2.0, -0.5] + rng.normal(size=120)
    res = ols(y, pd.DataFrame(X, columns=["speed", "light"]))
    ref = sm.OLS(y, sm.add_constant(X)).fit()
    assert res.r2 == pytest.approx(ref.rsquared, abs=1e-12)
    assert res.r2_adj == pytest.approx(ref.rsquared_adj, abs=1e-12)
    assert res.coefficients.term.tolist() == ["const", "speed", "light"]
    np.testing.assert_allclose(res.coefficients.coef, ref.params, rtol=1e-12)
    np.testing.assert_allclose(res.coefficients.std_err, ref.bse, rtol=1e-12)
    np.testing.assert_allclose(res.coefficients[["ci_low", "ci_high"]], ref.conf_int(0.05), rtol=1e-12)
    np.testing.assert_allclose(res.coefficients.p_value, ref.pvalues, rtol=1e-10)
    # simple regression: R² = squared Pearson r; HAC widens nothing about the point estimate
    simple = ols(y, X[:, 0])
    assert simple.r2 == pytest.approx(np.corrcoef(y, X[:, 0])[0, 1] ** 2, abs=1e-12)
    hac = ols(y, X[:, 0], cov_type="HAC")
    np.testing.assert_allclose(hac.coefficients.coef, simple.coefficients.coef)
    y2 = y.copy()
    y2[5] = np.nan
    assert ols(y2, X).n_omitted == 1 and ols(y2, X).n == 119


def test_r_squared_variants():
    truth = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    assert r2_identity(truth, truth) == pytest.approx(1.0, abs=1e-12)
    assert r2_identity(truth, np.full(5, 3.0)) == pytest.approx(0.0, abs=1e-12)  # predicting the mean
    biased = 2 * truth + 1  # perfectly linear, wrong scale and offset
    assert r2_regression(biased, truth) == pytest.approx(1.0)
    assert r2_identity(truth, biased) < 0
    rng = np.random.default_rng(9)
    pred = truth + rng.normal(0, 0.3, 5)
    both = r_squared(truth, pred)
    ss = ((truth - pred) ** 2).sum() / ((truth - truth.mean()) ** 2).sum()
    assert both.identity == pytest.approx(1 - ss) and both.n == 5
    assert both.regression == pytest.approx(np.corrcoef(truth, pred)[0, 1] ** 2)
    assert both.regression >= both.identity  # OLS line is the best affine predictor


def test_r2_identity_is_not_symmetric_and_its_denominator_is_the_truths_variance():
    """r2_identity(y_true, y_pred) = 1 - SSE / SS_tot(y_true): swapping the arguments keeps SSE and
    changes SS_tot, so the two orders differ wherever the variances do."""
    truth = np.array([1.0, 2.0, 3.0, 4.0])
    pred = np.array([1.0, 2.0, 3.0, 5.0])
    assert r2_identity(truth, pred) == pytest.approx(1 - 1 / 5, rel=1e-12)       # SS_tot(truth) = 5
    assert r2_identity(pred, truth) == pytest.approx(1 - 1 / 8.75, rel=1e-12)    # SS_tot(pred) = 8.75
    rs = r_squared(truth, pred)  # r_squared(y_true, y_pred) reads them in that order too
    assert rs.identity == pytest.approx(0.8, rel=1e-12)
    # a prediction with half the spread of the truth: 1 - SSE/SS_tot is 0.75 one way, 0 the other
    t = np.array([-2.0, -1.0, 1.0, 2.0])
    assert r2_identity(t, t / 2) == pytest.approx(0.75, rel=1e-12)
    assert r2_identity(t / 2, t) == pytest.approx(0.0, abs=1e-12)


def test_bland_altman_known_data():
    b = np.array([10.0, 20.0, 30.0, 40.0, 50.0])
    a = b + np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    ba = bland_altman(a, b)
    sd = np.std([1, 2, 3, 4, 5], ddof=1)
    t4 = st.t.ppf(0.975, 4)
    assert ba["bias"] == pytest.approx(3.0, rel=1e-12) and ba["sd"] == pytest.approx(sd) and ba["n"] == 5
    assert ba["loa_low"] == pytest.approx(3 - 1.96 * sd) and ba["loa_high"] == pytest.approx(3 + 1.96 * sd)
    assert ba["bias_ci_low"] == pytest.approx(3 - t4 * sd / math.sqrt(5))
    se_loa = sd * math.sqrt(1 / 5 + 1.96 ** 2 / 8)
    assert ba["loa_high_ci_high"] == pytest.approx(3 + 1.96 * sd + t4 * se_loa)
    assert ba["loa_low_ci_low"] == pytest.approx(3 - 1.96 * sd - t4 * se_loa)
    assert ba["difference"] == "a - b"
    wider = bland_altman(a, b, n_eff=3)
    assert wider["bias_ci_high"] - wider["bias_ci_low"] > ba["bias_ci_high"] - ba["bias_ci_low"]


def test_bootstrap_ci():
    rng = np.random.default_rng(10)
    v = rng.normal(2.0, 1.0, 400)
    res = bootstrap_ci(v, n_boot=1000)
    assert res.estimate == pytest.approx(v.mean()) and res.ci_low < v.mean() < res.ci_high
    assert res.ci_high - res.ci_low == pytest.approx(2 * 1.96 / 20, rel=0.15)
    # a statistic without an axis argument gives the same replicates
    same = bootstrap_ci(v, lambda a: float(np.mean(a)), n_boot=1000)
    assert (same.ci_low, same.ci_high) == pytest.approx((res.ci_low, res.ci_high))
    x, _ = ar1_pair(400, 0.9, 0.0, rng)
    iid = bootstrap_ci(x, n_boot=500)
    blk = bootstrap_ci(x, n_boot=500, block_len="auto")
    assert blk.block_len > 1 and (blk.ci_high - blk.ci_low) > 1.8 * (iid.ci_high - iid.ci_low)
    with pytest.raises(StatsError):
        bootstrap_ci([np.nan])


def test_perfect_correlation_has_the_exact_interval():
    # |r| = 1 made the bootstrap-t divide by 1 - r^2 = 0 (seen through casestudy.agreement_table)
    from xrlab.analysis.stats import correlate

    x = np.linspace(0.0, 1.0, 200)
    for y, r in ((2.0 * x + 1.0, 1.0), (-3.0 * x, -1.0)):
        res = correlate(x, y)
        assert (res.r, res.ci_low, res.ci_high, res.ci_method) == (pytest.approx(r), res.r, res.r, "exact")
