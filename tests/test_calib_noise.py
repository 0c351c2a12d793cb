"""The calibration's noise model (xrlab.core.calib.noise): ARMA fit, whitening, binning, the
spectral sandwich and its degrees of freedom, and what they do for a calibration with a drifting
device."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.signal import lfilter

from xrlab.core.calib import CalibrationOptions, calibrate
from xrlab.core.calib import noise
from xrlab.errors import CalibrationError, XrlabError
from xrlab.sim.calibration import simulate_calibration_run


def _arma_series(ar, ma, n, seed=0):
    e = np.random.default_rng(seed).standard_normal(n)
    return lfilter(np.r_[1.0, ma], np.r_[1.0, -np.asarray(ar)], e)


@pytest.mark.parametrize("ar, ma", [((1.5, -0.56), (0.4, 0.0)), ((0.9, 0.0), (-0.5, 0.2)), ((1.8, -0.81), (-0.6, 0.1))])
def test_fit_arma_recovers_the_coefficients(ar, ma):
    x = _arma_series(ar, ma, 20000, seed=1)
    m = noise.fit_arma(x, p=2, q=2)
    # the AR polynomial's roots, which is what whitening needs; common factors aside, the coefficients
    np.testing.assert_allclose(np.sort_complex(np.roots(np.r_[1, -m.ar])), np.sort_complex(np.roots(np.r_[1, -np.asarray(ar)])),
                               atol=0.05)
    assert m.sigma == pytest.approx(1.0, rel=0.03)


def test_fit_arma_matches_statsmodels_innovation_variance():
    statsmodels = pytest.importorskip("statsmodels.tsa.arima.model")
    x = _arma_series((1.6, -0.64), (-0.3, 0.1), 3000, seed=4)
    mine = noise.fit_arma(x)
    ref = statsmodels.ARIMA(x - x.mean(), order=(2, 0, 2), trend="n").fit()
    # conditional least squares vs exact maximum likelihood: the same model to the start-up transient
    assert mine.sigma ** 2 == pytest.approx(ref.params[-1], rel=0.02)


def test_whitening_an_arma_series_gives_white_noise():
    x = _arma_series((1.7, -0.72), (0.5, 0.1), 20000, seed=2)
    w = noise.whiten(x, noise.fit_arma(x))
    assert np.std(w) == pytest.approx(1.0, rel=0.02)
    for lag in (1, 2, 5, 20):
        assert abs(np.corrcoef(w[lag:], w[:-lag])[0, 1]) < 0.03


@settings(max_examples=30)
@given(st.lists(st.floats(-3, 3), min_size=1, max_size=4))
def test_pacf_transform_is_stationary_and_invertible(u):
    phi = noise._from_pacf(np.array(u))
    roots = np.roots(np.r_[1.0, -phi])
    assert np.all(np.abs(roots) < 1.0)          # stationary (AR) / invertible (MA, same polynomial form)
    np.testing.assert_allclose(noise._to_pacf(phi), u, atol=1e-6)   # and the inverse takes it back


def test_fit_arma_refuses_short_or_constant_series():
    with pytest.raises(CalibrationError, match="too few"):
        noise.fit_arma(np.arange(10.0))
    with pytest.raises(CalibrationError, match="constant"):
        noise.fit_arma(np.full(500, 2.0))


def test_bin_series_averages_fills_short_gaps_and_splits_at_long_ones():
    t = (np.arange(1000) + 0.5) * 0.01                               # 5 samples per 0.05 s bin, none on an edge
    keep = ~(((t > 2.0) & (t < 2.12)) | ((t > 5.0) & (t < 7.0)))   # a 0.12 s and a 2 s gap
    x = np.column_stack([t, 2 * t])[keep]
    segs = noise.bin_series(t[keep], x, 0.05, max_empty=5)
    assert len(segs) == 2                                           # the 2 s gap splits, the short one is filled
    first = segs[0]
    np.testing.assert_allclose(first[:, 1], 2 * first[:, 0], rtol=1e-12)
    assert len(first) == pytest.approx(5.0 / 0.05, abs=1)           # 0 .. 5 s in 0.05 s bins
    np.testing.assert_allclose(np.diff(first[:, 0]), 0.05, atol=0.011)  # bin means one bin apart, the filled ones too
    # weights: a zero-weight row does not enter its bin's mean
    w = np.ones(keep.sum())
    x2 = x.copy()
    x2[10, 0] += 100.0
    w[10] = 0.0
    without = noise.bin_series(np.delete(t[keep], 10), np.delete(x, 10, axis=0), 0.05, max_empty=5)[0]
    np.testing.assert_allclose(noise.bin_series(t[keep], x2, 0.05, max_empty=5, weights=w)[0], without, rtol=1e-12)


def test_outlier_weights_find_glitches_not_drift():
    rng = np.random.default_rng(3)
    t = np.arange(0, 60, 1 / 72)
    drift = np.cumsum(rng.normal(0, 1e-4, (len(t), 3)), axis=0)      # a few centimetres of slow drift
    r = drift + rng.normal(0, 5e-4, (len(t), 3))
    glitch = rng.choice(len(t), 40, replace=False)
    r[glitch] += 0.05
    w = noise.outlier_weights(r)
    assert np.all(w[glitch] < 0.2)
    others = np.setdiff1d(np.arange(len(t)), glitch)
    assert np.mean(w[others] == 1.0) > 0.97


def test_sandwich_equals_the_normal_matrix_for_white_noise():
    rng = np.random.default_rng(5)
    m, k = 4000, 3
    J = rng.standard_normal((m, k))
    e = rng.standard_normal(m)
    B, spectra = noise.spectral_sandwich([(e, J)])
    np.testing.assert_allclose(B, J.T @ J, rtol=0.1, atol=0.05 * m)
    # many ordinates average into the variance: the degrees of freedom are large
    A_inv = np.linalg.inv(J.T @ J)
    assert noise.satterthwaite_dof(spectra, A_inv @ np.array([1.0, 0, 0])) > 200


def test_sandwich_widens_for_colour_left_after_whitening():
    """A regressor living at low frequency, noise with extra power there: the sandwich sees it."""
    m = 4000
    t = np.arange(m)
    J = np.column_stack([np.sin(2 * np.pi * t / 400.0)])
    e = np.random.default_rng(6).standard_normal(m) + 3 * lfilter([1.0], [1.0, -0.99], np.random.default_rng(7).standard_normal(m)) * 0.14
    B, _ = noise.spectral_sandwich([(e, J)])
    assert B[0, 0] > 3 * (J.T @ J)[0, 0]


def test_loewner_max_is_at_least_both():
    rng = np.random.default_rng(8)
    A = rng.standard_normal((3, 3))
    B = rng.standard_normal((3, 3))
    C1, C2 = A @ A.T + 0.1 * np.eye(3), B @ B.T + 0.1 * np.eye(3)
    M = noise.loewner_max(C1, C2)
    for C in (C1, C2):
        assert np.linalg.eigvalsh(M - C).min() > -1e-10


def test_variance_grows_with_the_driver_and_is_normalised():
    rng = np.random.default_rng(9)
    d = rng.uniform(0, 2, 5000)
    e = rng.standard_normal(5000) * np.sqrt(0.2 + d)
    c = noise.fit_variance(e, d[:, None])
    assert c[1] / c[0] == pytest.approx(1 / 0.2, rel=0.2)
    assert np.mean(c[0] + c[1] * d) == pytest.approx(1.0, rel=1e-9)


def _drifting(run, seed=0, sd=0.006, tau_s=3.0):
    """``run``'s device with a smooth world-frame drift of ``sd`` m added (two-stage first-order filter)."""
    t = run.device.timestamps
    dt = float(np.median(np.diff(t)))
    a = np.exp(-dt / tau_s)
    w = np.random.default_rng(seed).standard_normal((len(t), 3)) * np.sqrt(1 - a * a)
    d = lfilter([1 - a], [1, -a], lfilter([1.0], [1, -a], w, axis=0), axis=0)
    d *= sd / d.std(axis=0)
    return run.device.replace(positions=run.device.positions + d)


@pytest.mark.slow
def test_generalised_least_squares_beats_ordinary_under_drift_and_states_it_honestly():
    """Eight simulated runs with a smooth drift: the GLS lever arm is closer to the truth than the
    ordinary least squares', and its 95 % region holds the truth where the ordinary one's (independent
    residuals) mostly does not."""
    gls_err, ols_err, gls_in, ols_in = [], [], 0, 0
    for seed in range(8):
        run = simulate_calibration_run(duration_s=60.0, seed=seed)
        dev = _drifting(run, seed=seed)
        gls = calibrate(run.reference, dev, time_offset="estimate")
        ols = calibrate(run.reference, dev, time_offset="estimate", options=CalibrationOptions(noise="white"))
        gls_err.append(np.linalg.norm(gls.lever_arm_m - run.lever_arm_m))
        ols_err.append(np.linalg.norm(ols.lever_arm_m - run.lever_arm_m))
        gls_in += gls.lever_arm_in_region(run.lever_arm_m)
        ols_in += ols.lever_arm_in_region(run.lever_arm_m)
        assert abs(gls.time_offset_s - run.time_offset_s) < 2e-3
        assert gls.noise["model"] == "arma(2,2)" and np.isfinite(gls.dof) and gls.dof > 5
    assert np.sqrt(np.mean(np.square(gls_err))) < 0.8 * np.sqrt(np.mean(np.square(ols_err)))
    assert gls_in >= 7 and ols_in <= 4


def test_white_noise_keeps_the_former_solver_and_its_fields():
    run = simulate_calibration_run(duration_s=30.0, seed=2)
    ols = calibrate(run.reference, run.device, options=CalibrationOptions(noise="white"))
    assert ols.noise == {"model": "white"} and ols.dof == float("inf")
    assert ols.lever_arm_covariance_m2.shape == (3, 3)
    doc = ols.to_dict()
    assert doc["dof"] is None and doc["lever_arm_region_95"]["threshold"] == pytest.approx(7.8147, abs=1e-3)


def test_region_threshold_follows_the_degrees_of_freedom():
    run = simulate_calibration_run(duration_s=30.0, seed=2)
    cal = calibrate(run.reference, run.device)
    import dataclasses

    chi2_3 = 7.8147
    assert dataclasses.replace(cal, dof=float("inf")).lever_arm_region_threshold() == pytest.approx(chi2_3, abs=1e-3)
    assert dataclasses.replace(cal, dof=20.0).lever_arm_region_threshold() > chi2_3 * 1.1
    assert dataclasses.replace(cal, dof=3.0).lever_arm_region_threshold() == float("inf")


@pytest.mark.parametrize("bad, match", [
    (dict(noise="gaussian"), "noise must be one of"),
    (dict(bin_s=0.0), "bin_s must be positive"),
    (dict(bin_s=float("nan")), "bin_s must be positive"),
    (dict(gls_iterations=0), "gls_iterations must be an integer"),
])
def test_bad_noise_options_are_refused(bad, match):
    with pytest.raises(XrlabError, match=match):
        CalibrationOptions(**bad)
