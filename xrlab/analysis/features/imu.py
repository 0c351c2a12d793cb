"""IMU features for the correlation analysis: absolute per-axis rates, magnitudes, windows.

The authors correlated RPE with ``abs()`` of the six raw IMU channels as logged by their
ORB-SLAM3 (``ACCx ACCy ACCz AngVelx AngVely AngVelz``), gravity **not** removed
(reference-testbed §3.5), so ``|ACCy|`` of the RealSense (y down) is ≈ g plus vertical
dynamics. :func:`imu_features` reproduces those columns and adds, on request, magnitudes,
gravity-removed variants and trailing-window statistics, resampled to frame times.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from xrlab.errors import FeatureError


__all__ = ["imu_features", "imu_features_from_series", "resample_to", "AUTHORS_IMU_COLUMNS"]

AUTHORS_IMU_COLUMNS = ("ACCx", "ACCy", "ACCz", "AngVelx", "AngVely", "AngVelz")


def _check(timestamps, gyro, accel):
    t = np.asarray(timestamps, dtype=np.float64).reshape(-1)
    g = np.asarray(gyro, dtype=np.float64)
    a = np.asarray(accel, dtype=np.float64)
    if g.shape != (len(t), 3) or a.shape != (len(t), 3):
        raise FeatureError(f"IMU: {len(t)} timestamps but gyro {g.shape} and accel {a.shape}; "
                           "expected (N, 3) each")
    if len(t) < 1:
        raise FeatureError("IMU: no samples")
    if not np.all(np.isfinite(t)):
        raise FeatureError(f"IMU: {int((~np.isfinite(t)).sum())} non-finite timestamps")
    if len(t) > 1 and not np.all(np.diff(t) > 0):
        k = int(np.argmax(~(np.diff(t) > 0)))
        raise FeatureError(f"IMU: timestamps must be strictly increasing; t[{k}]={t[k]!r} >= t[{k + 1}]={t[k + 1]!r}")
    return t, g, a


def resample_to(t_src, values, at_times, *, method="backward", tolerance=0.05):
    """Sample a time series at other times.

    Parameters
    ----------
    t_src : array_like (N,)
        Source times, seconds, strictly increasing.
    values : array_like (N,) or (N, K)
    at_times : array_like (M,)
        Query times, seconds (any order).
    method : {"backward", "nearest", "interp"}
        ``backward``: the last sample at or before the query time (``pandas.merge_asof``'s
        default, the authors' choice for merging); ``nearest``: the closest sample;
        ``interp``: linear interpolation between the two bracketing samples (never
        extrapolates).
    tolerance : float or None
        Seconds. ``backward``/``nearest``: the chosen sample must lie within it;
        ``interp``: the bracketing samples must lie within it of the query time (so a gap
        in the source longer than 2·tolerance is not bridged). ``None``: no limit.

    Returns
    -------
    (out (M, K) or (M,), valid (M,) bool)
        NaN where no sample qualifies.
    """
    t_src = np.asarray(t_src, dtype=np.float64)
    v = np.asarray(values, dtype=np.float64)
    one_d = v.ndim == 1
    v2 = v.reshape(len(t_src), -1)
    q = np.asarray(at_times, dtype=np.float64).reshape(-1)
    tol = np.inf if tolerance is None else float(tolerance)
    n = len(t_src)
    out = np.full((len(q), v2.shape[1]), np.nan)
    right = np.searchsorted(t_src, q, side="right")  # first index with t_src > q
    if method == "backward":
        idx = right - 1
        ok = (idx >= 0)
        ok[ok] &= (q[ok] - t_src[idx[ok]]) <= tol
        out[ok] = v2[idx[ok]]
    elif method == "nearest":
        lo = np.clip(right - 1, 0, n - 1)
        hi = np.clip(right, 0, n - 1)
        pick = np.where(np.abs(q - t_src[lo]) <= np.abs(t_src[hi] - q), lo, hi)
        ok = np.abs(t_src[pick] - q) <= tol
        out[ok] = v2[pick[ok]]
    elif method == "interp":
        lo = right - 1
        ok = (lo >= 0) & (right < n)
        exact = (lo >= 0) & (lo < n)
        exact[exact] &= t_src[lo[exact]] == q[exact]
        li, hi = lo[ok], right[ok]
        ok_gap = ((q[ok] - t_src[li]) <= tol) & ((t_src[hi] - q[ok]) <= tol)
        sel = np.flatnonzero(ok)[ok_gap]
        li, hi = li[ok_gap], hi[ok_gap]
        w = ((q[sel] - t_src[li]) / (t_src[hi] - t_src[li]))[:, None]
        out[sel] = (1.0 - w) * v2[li] + w * v2[hi]
        out[exact] = v2[lo[exact]]
        ok = np.zeros(len(q), bool)
        ok[sel] = True
        ok |= exact
    else:
        raise FeatureError(f"method must be 'backward', 'nearest' or 'interp', got {method!r}")
    return (out[:, 0] if one_d else out), ok


def _rolling(df, t, window_s, how, center=False):
    """Time-based rolling statistic over (t - window_s, t] (or centred) on a TimedeltaIndex."""
    idx = pd.to_timedelta(t - t[0], unit="s")
    r = df.set_axis(idx).rolling(pd.Timedelta(seconds=float(window_s)), min_periods=1, center=center)
    res = getattr(r, how)(**({"ddof": 0} if how == "std" else {}))
    return res.to_numpy()


def imu_features(timestamps, gyro, accel, *, at_times=None, window_s=None, stats=("mean", "std", "max"),
                 remove_gravity=False, gravity_window_s=1.0, method="backward", tolerance=0.05):
    """The authors' absolute IMU channels plus magnitudes, optionally windowed and resampled.

    Parameters
    ----------
    timestamps : array_like (N,)
        IMU sample times, seconds, strictly increasing.
    gyro : array_like (N, 3)
        Angular rate, rad/s, sensor frame.
    accel : array_like (N, 3)
        Specific force, m/s², sensor frame (includes the gravity reaction).
    at_times : array_like (M,), optional
        Output times (e.g. camera frame times); default: the IMU times.
    window_s : float, optional
        Add trailing-window statistics of every column over ``(t - window_s, t]``, named
        ``<col>_<stat>`` (population std, ddof 0). They are computed at the IMU sample times
        and then resampled like the instantaneous columns.
    stats : sequence of {"mean", "std", "max", "min", "median"}
    remove_gravity : bool
        Also give gravity-removed accelerations ``DynACCx, DynACCy, DynACCz, DynACC``:
        ``a - g_hat`` with ``g_hat(t)`` the centred moving mean of ``accel`` over
        ``gravity_window_s`` (a low-pass estimate of gravity in the sensor frame). It also
        removes linear accelerations slower than ≈ 1/gravity_window_s Hz and lags fast head
        rotations; the authors' columns keep gravity.
    gravity_window_s : float
        Seconds.
    method : {"backward", "nearest", "interp"}
        Resampling to ``at_times`` (see :func:`resample_to`); ``backward`` = the last IMU
        sample at or before the frame time.
    tolerance : float or None
        Seconds; output rows without a qualifying sample are NaN, counted in
        ``df.attrs["n_unmatched"]``.

    Returns
    -------
    pandas.DataFrame
        ``t``, ``ACCx ACCy ACCz`` (|a_i|, m/s²), ``AngVelx AngVely AngVelz`` (|ω_i|, rad/s),
        ``ACC`` (‖a‖, m/s²), ``AngVel`` (‖ω‖, rad/s), then the gravity-removed and window
        columns when asked for.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(5) / 200.0
    >>> g = np.zeros((5, 3)); a = np.tile([0.0, -9.81, 0.0], (5, 1))
    >>> imu_features(t, g, a)["ACCy"].tolist()
    [9.81, 9.81, 9.81, 9.81, 9.81]
    """
    t, g, a = _check(timestamps, gyro, accel)
    cols = {}
    for i, ax in enumerate("xyz"):
        cols[f"ACC{ax}"] = np.abs(a[:, i])
    for i, ax in enumerate("xyz"):
        cols[f"AngVel{ax}"] = np.abs(g[:, i])
    cols["ACC"] = np.linalg.norm(a, axis=1)
    cols["AngVel"] = np.linalg.norm(g, axis=1)
    if remove_gravity:
        if not gravity_window_s or gravity_window_s <= 0:
            raise FeatureError(f"gravity_window_s must be > 0 s, got {gravity_window_s!r}")
        g_hat = _rolling(pd.DataFrame(a), t, gravity_window_s, "mean", center=True)
        dyn = a - g_hat
        for i, ax in enumerate("xyz"):
            cols[f"DynACC{ax}"] = np.abs(dyn[:, i])
        cols["DynACC"] = np.linalg.norm(dyn, axis=1)
    base = pd.DataFrame(cols)
    if window_s is not None:
        if window_s <= 0:
            raise FeatureError(f"window_s must be > 0 s, got {window_s!r}")
        allowed = {"mean", "std", "max", "min", "median"}
        bad = [s for s in stats if s not in allowed]
        if bad:
            raise FeatureError(f"unknown window statistics {bad}; choose from {sorted(allowed)}")
        extra = {}
        names = list(base.columns)
        for s in stats:
            vals = _rolling(base[names], t, window_s, s)
            for j, c in enumerate(names):
                extra[f"{c}_{s}"] = vals[:, j]
        base = pd.concat([base, pd.DataFrame(extra)], axis=1)
    if at_times is None:
        out = base
        out.insert(0, "t", t)
        out.attrs["n_unmatched"] = 0
        return out
    q = np.asarray(at_times, dtype=np.float64).reshape(-1)
    vals, ok = resample_to(t, base.to_numpy(), q, method=method, tolerance=tolerance)
    out = pd.DataFrame(vals.reshape(len(q), -1), columns=base.columns)
    out.insert(0, "t", q)
    out.attrs["n_unmatched"] = int((~ok).sum())
    out.attrs["resample"] = {"method": method, "tolerance": tolerance}
    return out


def imu_features_from_series(imu, **kwargs):
    """:func:`imu_features` of an :class:`xrlab.io.ImuSeries` (``timestamps, gyro, accel``)."""
    return imu_features(imu.timestamps, imu.gyro, imu.accel, **kwargs)
