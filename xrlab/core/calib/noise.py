"""The noise model of calibration residuals: what makes the calibration's least squares generalised.

A headset's tracking error during a calibration run is not white: it drifts, slowly and
smoothly, with a correlation time of seconds, plus a little fast jitter. Ordinary least squares
weighs every pose alike and so lets the drift pull the lever arm wherever the drift happens to
resemble the lever arm's own signal (the marker rotation times the lever arm); its standard errors,
which assume independent residuals, are then far too small. This module gives the pieces of a
feasible generalised least squares (GLS) instead:

1. :func:`bin_series` averages the per-pose residuals (and the Jacobian rows, the same linear
   operation) on a uniform grid of ``bin_s`` seconds: the lever arm lives below 1 Hz, the grid
   puts every device rate on one footing and averages the jitter.
2. :func:`fit_arma` fits an ARMA(p, q) model to each residual component by conditional least
   squares (stationary and invertible by construction); ARMA(2, 2) is the discrete form of a
   smooth second-order drift plus white noise. :func:`whiten` applies its inverse filter to the
   residuals and the Jacobian columns alike, so ordinary least squares on the whitened problem is
   GLS under the model.
3. :func:`spectral_sandwich` estimates the covariance of the estimate *without* trusting the
   model: the spectrum of the whitened residuals (a Daniell-smoothed periodogram) weighs the
   whitened Jacobian frequency by frequency, so any colour left after whitening (a model too
   short of memory, a drift that varies with the motion) widens the covariance where it matters.
   :func:`satterthwaite_dof` gives the degrees of freedom of that estimate, for intervals that
   allow for its own uncertainty (few independent cycles of a slow drift in a minute).

Everything here is numpy/scipy, vectorised over samples; the ARMA fit is a small
``scipy.optimize.least_squares`` over ``p + q`` parameters per component.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from xrlab.errors import CalibrationError

__all__ = ["Arma", "bin_series", "outlier_weights", "fit_arma", "whiten", "fit_variance", "variance_scale",
           "spectral_sandwich", "satterthwaite_dof", "loewner_max"]

#: bins after the start of a whitened segment dropped, while the inverse filter settles
BURN_IN = 8


def bin_series(t, values, bin_s, *, max_empty=10, weights=None):
    """Average rows of ``values`` in time bins of ``bin_s`` seconds, filling short empty runs.

    Parameters
    ----------
    t : ndarray (n,)
        Increasing times, seconds.
    values : ndarray (n, ...)
        Rows to average (residual components, Jacobian rows).
    bin_s : float
        Bin width, seconds.
    max_empty : int
        Runs of at most this many empty bins (motion-capture occlusions) are filled by linear
        interpolation of the neighbouring bins; a longer gap splits the series into segments.
    weights : ndarray (n,), optional
        Weights of the rows in their bin's average (default 1; :func:`outlier_weights`).

    Returns
    -------
    segments : list of ndarray (m_k, ...)
        The binned series, one array per contiguous segment, in time order.
    """
    t = np.asarray(t, dtype=np.float64)
    a = np.asarray(values, dtype=np.float64)
    b = np.floor((t - t[0]) / bin_s).astype(np.int64)
    nb = int(b[-1]) + 1
    w = np.ones(len(t)) if weights is None else np.asarray(weights, dtype=np.float64)
    cnt = np.bincount(b, weights=w, minlength=nb)
    flat = np.zeros((nb, int(np.prod(a.shape[1:], dtype=np.int64))))
    np.add.at(flat, b, a.reshape(len(a), -1) * w[:, None])
    ok = cnt > 0
    flat[ok] /= cnt[ok, None]
    # split at long gaps, fill short ones
    idx = np.flatnonzero(ok)
    cuts = np.flatnonzero(np.diff(idx) > max_empty + 1)
    segments = []
    for part in np.split(idx, cuts + 1):
        lo, hi = int(part[0]), int(part[-1]) + 1
        seg = flat[lo:hi].copy()
        miss = ~ok[lo:hi]
        if miss.any():
            x = np.arange(hi - lo)
            for c in range(seg.shape[1]):
                seg[miss, c] = np.interp(x[miss], x[~miss], seg[~miss, c])
        segments.append(seg.reshape((hi - lo,) + a.shape[1:]))
    return segments


def outlier_weights(residuals, *, window=21, k=3.0):
    """Huber weights of single-pose glitches, for :func:`bin_series`.

    A glitch (a pose 5 cm off for one frame) would be averaged into its bin before any robust
    weighting of the binned series could see it; and against a drift of centimetres a global
    scale cannot tell it apart. So each component's residual is compared with its own running
    median over ``window`` poses, the local scale is ``1.4826 x`` the median absolute departure,
    and a pose departing by more than ``k`` local scales in any component gets the Huber weight
    ``k scale / |departure|`` (the smallest over its components).

    Parameters
    ----------
    residuals : ndarray (n, c)
        Per-pose residual components, time order.
    window : int
        Running-median length, poses (odd).
    k : float
        Huber threshold, local scales.

    Returns
    -------
    ndarray (n,)
        Weights in (0, 1].
    """
    from scipy.ndimage import median_filter  # local import: keeps scipy (~0.4 s) out of `import xrlab`

    r = np.asarray(residuals, dtype=np.float64)
    dep = r - median_filter(r, size=(window, 1), mode="nearest")
    scale = 1.4826 * np.median(np.abs(dep), axis=0)
    scale = np.where(scale > 0, scale, np.inf)
    ratio = np.abs(dep) / scale
    return np.min(np.minimum(1.0, k / np.maximum(ratio, 1e-300)), axis=1)


@dataclass(frozen=True)
class Arma:
    """An ARMA(p, q) model ``(1 - sum ar_k B^k) x_t = (1 + sum ma_k B^k) e_t`` (``B`` the lag).

    Attributes
    ----------
    ar, ma : ndarray
        Coefficients (stationary AR, invertible MA).
    sigma : float
        Standard deviation of the innovations ``e_t`` (the series' unit).
    n : int
        Samples it was fitted on.
    """

    ar: np.ndarray
    ma: np.ndarray
    sigma: float
    n: int

    def to_dict(self):
        return {"ar": [float(v) for v in self.ar], "ma": [float(v) for v in self.ma],
                "sigma": float(self.sigma), "n": int(self.n)}


def _from_pacf(u):
    """Polynomial coefficients from partial autocorrelations ``tanh(u)`` (Durbin-Levinson):
    stationary for the AR side, invertible for the MA side, for any real ``u``."""
    r = np.tanh(np.asarray(u, dtype=np.float64))
    phi = np.zeros(0)
    for k, rk in enumerate(r):
        phi = np.concatenate([phi - rk * phi[::-1], [rk]]) if k else np.array([rk])
    return phi


def _to_pacf(phi, limit=0.999):
    """The inverse of :func:`_from_pacf` (clipped inside the stationary region)."""
    phi = np.asarray(phi, dtype=np.float64).copy()
    r = np.zeros(len(phi))
    for k in range(len(phi) - 1, -1, -1):
        rk = float(np.clip(phi[k], -limit, limit))
        r[k] = rk
        if k:
            phi = (phi[:k] + rk * phi[:k][::-1]) / (1.0 - rk * rk)
    return np.arctanh(r)


def _innovations(x, ar, ma):
    from scipy.signal import lfilter  # local import: keeps scipy (~0.4 s) out of `import xrlab`

    return lfilter(np.concatenate([[1.0], -ar]), np.concatenate([[1.0], ma]), x, axis=0)


def fit_arma(x, *, p=2, q=2, start=None):
    """Fit an ARMA(p, q) to a series by conditional least squares.

    Parameters
    ----------
    x : ndarray (n,)
        The series (its mean is removed first).
    p, q : int
        AR and MA orders.
    start : Arma, optional
        A model of the same orders to start from (a fit to a nearby series: the iterations of a
        generalised least squares), instead of a least-squares AR(p) with MA 0.

    Returns
    -------
    Arma

    Raises
    ------
    CalibrationError
        Fewer than ``5 (p + q) + BURN_IN`` samples, or a constant series.

    Notes
    -----
    The innovations ``e = (AR / MA) x`` are computed by a recursive filter from zero initial
    conditions and their sum of squares (after :data:`BURN_IN` samples) is minimised over the
    partial autocorrelations of both polynomials (``tanh`` of free parameters), which keeps the
    AR side stationary and the MA side invertible. The start is a least-squares AR(p) and MA 0.
    Conditional least squares and exact maximum likelihood differ by the start-up transient only.

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.signal import lfilter
    >>> e = np.random.default_rng(0).standard_normal(4000)
    >>> x = lfilter([1.0, 0.4], [1.0, -1.5, 0.56], e)          # AR (1.5, -0.56), MA (0.4)
    >>> m = fit_arma(x, p=2, q=1)
    >>> np.round(m.ar, 1).tolist(), np.round(m.ma, 1).tolist()
    ([1.5, -0.6], [0.4])
    """
    from scipy.optimize import least_squares  # local import: keeps scipy (~0.4 s) out of `import xrlab`

    x = np.asarray(x, dtype=np.float64)
    n = len(x)
    if n < 5 * (p + q) + BURN_IN:
        raise CalibrationError(f"{n} samples are too few for an ARMA({p}, {q}) noise model; a longer "
                               "recording, or CalibrationOptions(noise='white')")
    x = x - x.mean()
    scale = float(np.std(x))
    if not scale > 0:
        raise CalibrationError("a constant residual series: nothing to fit a noise model to")
    x = x / scale
    if start is not None and len(start.ar) == p and len(start.ma) == q:
        u0 = np.concatenate([_to_pacf(start.ar), _to_pacf(start.ma)])
    elif p:
        X = np.column_stack([x[p - k - 1:n - k - 1] for k in range(p)])
        ar0 = np.linalg.lstsq(X, x[p:], rcond=None)[0]
        u0 = np.concatenate([_to_pacf(ar0), np.zeros(q)])
    else:
        u0 = np.zeros(q)

    def fun(u):
        return _innovations(x, _from_pacf(u[:p]), _from_pacf(u[p:]))[BURN_IN:]

    # a relative tolerance of 1e-8 on the sum of squares: the whitening needs the model's shape, not
    # its last digits (the coefficients' own sampling error is ~1/sqrt(n))
    res = least_squares(fun, u0, method="lm" if n - BURN_IN > p + q else "trf", xtol=1e-8, ftol=1e-8)
    ar, ma = _from_pacf(res.x[:p]), _from_pacf(res.x[p:])
    e = fun(res.x)
    return Arma(ar, ma, float(np.sqrt(np.mean(e * e))) * scale, n)


def whiten(a, model):
    """The innovations of ``a`` (along axis 0) under ``model``, divided by its ``sigma`` and with
    the first :data:`BURN_IN` rows dropped: unit-variance white noise when ``a`` is the modelled
    series. Linear in ``a``, so apply it to the residuals and the Jacobian columns alike."""
    return _innovations(np.asarray(a, dtype=np.float64), model.ar, model.ma)[BURN_IN:] / model.sigma


def fit_variance(innovations, drivers):
    """Coefficients ``c >= 0`` of ``E[e_t^2] = c_0 + sum_j c_j d_{j,t}``: how the innovation variance
    grows with the motion.

    A tracker drifts faster while it moves (a visual-inertial estimate integrates the motion), so
    the innovations of its error are larger at the fast moments of a run than at the still ones; a
    stationary model would weigh both alike. Non-negative least squares of the squared
    innovations on the drivers (e.g. the reference's speed and angular speed); the coefficients
    are scaled so that the fitted variance averages 1 over the sample.

    Parameters
    ----------
    innovations : ndarray (m,)
        Whitened residuals (unit variance on average).
    drivers : ndarray (m, j)
        Non-negative motion measures at the same times.

    Returns
    -------
    ndarray (1 + j,)
    """
    from scipy.optimize import nnls  # local import: keeps scipy (~0.4 s) out of `import xrlab`

    X = np.column_stack([np.ones(len(innovations)), np.asarray(drivers, dtype=np.float64)])
    c = nnls(X, np.asarray(innovations, dtype=np.float64) ** 2)[0]
    mean = float(np.mean(X @ c))
    if not mean > 0:
        return np.concatenate([[1.0], np.zeros(X.shape[1] - 1)])
    return c / mean


def variance_scale(drivers, coef, *, floor=0.05):
    """``1 / sqrt(v_t)`` with ``v_t = max(coef . [1, drivers_t], floor)``: multiply whitened rows by it."""
    X = np.column_stack([np.ones(len(drivers)), np.asarray(drivers, dtype=np.float64)])
    return 1.0 / np.sqrt(np.maximum(X @ coef, floor))


def _rfft_weights(n):
    """Multiplicities of the ``rfft`` ordinates in Parseval's sum (1 for DC and Nyquist, else 2)."""
    w = np.full(n // 2 + 1, 2.0)
    w[0] = 1.0
    if n % 2 == 0:
        w[-1] = 1.0
    return w


def _daniell(p, m):
    """Moving average of ``2 m + 1`` ordinates, reflected at both ends (same length)."""
    if m <= 0 or len(p) < 2:
        return p.copy()
    m = min(m, len(p) - 1)
    k = np.ones(2 * m + 1) / (2 * m + 1)
    pp = np.concatenate([p[1:m + 1][::-1], p, p[-m - 1:-1][::-1]])
    return np.convolve(pp, k, mode="valid")


def spectral_sandwich(pieces, *, half_width=4):
    """``sum_f J(f)^H S(f) J(f)``: the middle of the covariance sandwich, from whitened pieces.

    Parameters
    ----------
    pieces : list of (ndarray (m,), ndarray (m, k))
        Whitened residual series and whitened Jacobian (one per residual component and segment).
    half_width : int
        The Daniell window's half-width, in frequency ordinates (``2 half_width + 1`` of them are
        averaged: the spectral estimate at each frequency has about ``2 (2 half_width + 1)``
        degrees of freedom).

    Returns
    -------
    B : ndarray (k, k)
        With ``A = sum J^T J`` (the whitened normal matrix), ``A^-1 B A^-1`` is the covariance of
        the estimate that allows for whatever colour the whitening left (``B = A`` for white).
    spectra : list of (ndarray, ndarray, ndarray, int)
        Per piece: the residual periodogram, its smoothed version, the Jacobian's rfft and the
        piece's length, for :func:`satterthwaite_dof`.
    """
    B = None
    spectra = []
    for e, J in pieces:
        m = len(e)
        E = np.fft.rfft(e)
        F = np.fft.rfft(J, axis=0)
        P = np.abs(E) ** 2
        S = _daniell(P, half_width)
        w = _rfft_weights(m) * S / (m * m)
        Bk = np.einsum("f,fi,fj->ij", w, F.conj(), F).real
        B = Bk if B is None else B + Bk
        spectra.append((P, S, F, m))
    return B, spectra


def satterthwaite_dof(spectra, direction, *, half_width=4):
    """Degrees of freedom of ``direction^T A^-1 B A^-1 direction`` (:func:`spectral_sandwich`).

    The variance estimate is a positive combination ``sum_f d_f P_f`` of periodogram ordinates
    ``P_f`` (each about ``S_f`` times an exponential variable); Satterthwaite's approximation
    treats it as a scaled chi-square with ``2 (sum d_f S_f)^2 / sum d_f^2 S_f^2`` degrees of
    freedom.

    Parameters
    ----------
    spectra : list
        The second output of :func:`spectral_sandwich`.
    direction : ndarray (k,)
        ``A^-1 u`` for the parameter combination ``u`` whose variance is wanted.
    half_width : int
        As for :func:`spectral_sandwich`.
    """
    num = den = 0.0
    for P, S, F, m in spectra:
        c = _rfft_weights(m) / (m * m) * np.abs(F @ direction) ** 2
        d = _daniell(c, half_width)  # the same moving average, applied to the weights of P
        num += float(np.sum(d * S))
        den += float(np.sum(d * d * S * S))
    return 2.0 * num * num / den if den > 0 else float("inf")


def loewner_max(C_model, C_sandwich):
    """A covariance at least as large as both, direction by direction.

    ``L V diag(max(w, 1)) V^T L^T`` with ``C_model = L L^T`` and ``L^-1 C_sandwich L^-T = V diag(w)
    V^T``: the model's covariance wherever the sandwich is smaller (a sampling fluke of the
    spectral estimate), the sandwich's wherever it is larger (colour left after whitening).
    """
    L = np.linalg.cholesky(C_model)
    Li = np.linalg.inv(L)
    w, V = np.linalg.eigh(Li @ C_sandwich @ Li.T)
    return L @ (V * np.maximum(w, 1.0)) @ V.T @ L.T
