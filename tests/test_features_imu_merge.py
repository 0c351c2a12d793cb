"""IMU features, resampling, merge_on_time's NaN policies and smooth_trailing."""

import numpy as np
import pandas as pd
import pytest

from xrlab.errors import FeatureError
from xrlab.analysis.features import (
    AUTHORS_IMU_COLUMNS,
    imu_features,
    imu_features_from_series,
    leading_nan_count,
    merge_on_time,
    resample_to,
    smooth_trailing,
)


def imu_stream(n=1000, seed=0):
    rng = np.random.default_rng(seed)
    t = 10.0 + np.cumsum(rng.uniform(0.004, 0.006, n))  # ~200 Hz with jitter
    gyro = rng.normal(0, 0.5, (n, 3))
    accel = rng.normal(0, 0.3, (n, 3)) + [0.0, -9.81, 0.0]
    return t, gyro, accel


def test_authors_columns_and_magnitudes():
    t, g, a = imu_stream(300)
    df = imu_features(t, g, a)
    assert list(df.columns) == ["t", *AUTHORS_IMU_COLUMNS, "ACC", "AngVel"]
    np.testing.assert_array_equal(df[["ACCx", "ACCy", "ACCz"]].to_numpy(), np.abs(a))
    np.testing.assert_array_equal(df[["AngVelx", "AngVely", "AngVelz"]].to_numpy(), np.abs(g))
    np.testing.assert_allclose(df["ACC"], np.sqrt((a ** 2).sum(1)), rtol=1e-15)
    np.testing.assert_allclose(df["AngVel"], np.sqrt((g ** 2).sum(1)), rtol=1e-15)
    assert df["ACCy"].mean() == pytest.approx(9.81, abs=0.05)  # gravity kept, as the authors did


def test_window_statistics_equal_brute_force():
    t, g, a = imu_stream(400, 1)
    w = 0.1
    df = imu_features(t, g, a, window_s=w, stats=("mean", "std", "max"))
    x = np.abs(a[:, 2])
    for i in [0, 1, 5, 57, 200, 399]:
        sel = (t > t[i] - w - 1e-12) & (t <= t[i])
        assert df["ACCz_mean"][i] == pytest.approx(x[sel].mean(), rel=1e-9, abs=1e-12)
        assert df["ACCz_std"][i] == pytest.approx(x[sel].std(), rel=1e-7, abs=1e-9)
        assert df["ACCz_max"][i] == x[sel].max()


def test_resample_methods_against_brute_force():
    t = np.array([0.0, 0.1, 0.2, 0.5, 0.6])
    v = np.array([0.0, 1.0, 2.0, 5.0, 6.0])
    q = np.array([-0.05, 0.0, 0.05, 0.14, 0.3, 0.45, 0.6, 0.7])
    back, okb = resample_to(t, v, q, method="backward", tolerance=0.12)
    np.testing.assert_array_equal(back, [np.nan, 0.0, 0.0, 1.0, 2.0, np.nan, 6.0, 6.0])
    near, okn = resample_to(t, v, q, method="nearest", tolerance=0.12)
    np.testing.assert_array_equal(near, [0.0, 0.0, 0.0, 1.0, 2.0, 5.0, 6.0, 6.0])
    lin, okl = resample_to(t, v, q, method="interp", tolerance=0.12)
    np.testing.assert_allclose(lin, [np.nan, 0.0, 0.5, 1.4, np.nan, np.nan, 6.0, np.nan])
    assert okb.sum() == 6 and okn.sum() == 8 and okl.sum() == 4
    lin_all, _ = resample_to(t, v, q, method="interp", tolerance=None)
    np.testing.assert_allclose(lin_all[1:7], np.interp(q[1:7], t, v))
    with pytest.raises(FeatureError, match="method"):
        resample_to(t, v, q, method="cubic")


def test_resampled_to_frame_times_and_unmatched_count():
    t, g, a = imu_stream(1000, 2)
    frames = np.arange(t[0] - 0.2, t[-1] + 0.2, 1 / 30)
    df = imu_features(t, g, a, at_times=frames, method="backward", tolerance=0.05)
    np.testing.assert_array_equal(df["t"], frames)
    before = frames < t[0]
    after = frames - t[-1] > 0.05
    assert df.attrs["n_unmatched"] == int(before.sum() + after.sum())
    k = np.flatnonzero(~before & ~after)[5]
    j = np.searchsorted(t, frames[k], side="right") - 1
    assert df["AngVely"][k] == abs(g[j, 1])


def test_gravity_removal():
    n = 2000
    t = np.arange(n) / 200.0
    dyn = np.column_stack([np.sin(2 * np.pi * 2.0 * t), np.zeros(n), np.zeros(n)])  # 2 Hz, 1 m/s²
    a = dyn + [0.0, -9.81, 0.0]
    df = imu_features(t, np.zeros((n, 3)), a, remove_gravity=True, gravity_window_s=1.0)
    mid = slice(300, n - 300)
    assert np.abs(df["DynACCy"][mid]).max() < 1e-9
    np.testing.assert_allclose(df["DynACCx"][mid], np.abs(dyn[mid, 0]), atol=0.02)
    assert df["ACCy"][mid].mean() == pytest.approx(9.81)  # the authors' column keeps gravity
    with pytest.raises(FeatureError, match="gravity_window_s"):
        imu_features(t, np.zeros((n, 3)), a, remove_gravity=True, gravity_window_s=0)


def test_bad_imu_input():
    t, g, a = imu_stream(10)
    with pytest.raises(FeatureError, match="strictly increasing"):
        imu_features(t[::-1], g, a)
    with pytest.raises(FeatureError, match=r"\(N, 3\)"):
        imu_features(t, g[:, :2], a)
    with pytest.raises(FeatureError, match="window statistics"):
        imu_features(t, g, a, window_s=0.1, stats=("mode",))


def test_imu_series_wrapper():
    from xrlab.io import ImuSeries

    t, g, a = imu_stream(50)
    imu = ImuSeries(t, g, a, name="realsense")
    pd.testing.assert_frame_equal(imu_features_from_series(imu, window_s=0.05),
                                  imu_features(t, g, a, window_s=0.05))


# ---------------------------------------------------------------------------------------------
# merging


def frames_and_errors(seed=0):
    rng = np.random.default_rng(seed)
    t_frames = 100.0 + np.arange(300) / 30.0
    feat = pd.DataFrame({"t": t_frames, "Brightness": rng.uniform(50, 150, 300),
                         "NumberKeyPoints": rng.integers(100, 1250, 300).astype(float)})
    t_err = 100.2 + np.arange(900) / 100.0
    rpe = rng.uniform(0, 0.02, 900)
    rpe[rng.random(900) < 0.7] = np.nan  # RPE only at the ends of 0.1 m pairs
    err = pd.DataFrame({"t": t_err, "APE": rng.uniform(0, 0.05, 900), "RPE": rpe})
    return err, feat


def brute_backward(err, feat, tol):
    """The authors' backward merge by a loop over frames: each frame takes the latest error
    sample at or before it, if at most ``tol`` s before; else NaN errors (an independent
    reference, not the pandas.merge_asof that merge_on_time is built on)."""
    te = err["t"].to_numpy()
    rows = []
    for _, f in feat.iterrows():
        before = np.flatnonzero(te <= f["t"])
        j = before[-1] if len(before) else None
        ok = j is not None and f["t"] - te[j] <= tol
        rows.append({"t": f["t"], "APE": err["APE"].iloc[j] if ok else np.nan,
                     "RPE": err["RPE"].iloc[j] if ok else np.nan,
                     "Brightness": f["Brightness"], "NumberKeyPoints": f["NumberKeyPoints"]})
    return pd.DataFrame(rows)


def test_backward_merge_equals_a_loop_over_frames():
    err, feat = frames_and_errors()
    merged, rep = merge_on_time(err, feat, nan_policy="keep")
    want = brute_backward(err, feat, 0.05)
    pd.testing.assert_frame_equal(merged, want)
    assert rep.n_left == 300 and rep.n_right == 900
    assert rep.n_matched + rep.n_unmatched == rep.n_left
    # frames before the first error sample, and more than 0.05 s after the last one
    last = err["t"].iloc[-1]
    assert rep.n_unmatched == int((feat["t"] < 100.2).sum() + (feat["t"] - last > 0.05).sum())
    assert rep.n_rows_out == 300 and rep.n_trimmed_start == 0


@pytest.mark.parametrize("policy", ["keep", "trim", "fill_short", "drop"])
def test_policy_counts_add_up(policy):
    err, feat = frames_and_errors(1)
    merged, rep = merge_on_time(err, feat, nan_policy=policy)
    assert rep.n_rows_out == len(merged) == rep.n_left - rep.n_trimmed_start - rep.n_rows_dropped
    # rows with a NaN, from the loop reference (the "keep" output) rather than the merged frame
    cols = list(rep.columns)
    ref_nan = brute_backward(err, feat, 0.05)[cols].isna().any(axis=1).to_numpy()
    assert ref_nan.sum() > 0
    if policy == "keep":
        assert rep.n_rows_with_nan == int(ref_nan.sum())
    if policy == "trim":
        assert rep.n_rows_with_nan == int(ref_nan[rep.n_trimmed_start:].sum())
    if policy == "fill_short":  # filling only removes NaN; the rows left with one are in the output
        assert rep.n_rows_with_nan <= int(ref_nan[rep.n_trimmed_start:].sum())
        assert rep.n_rows_with_nan == len(merged) - len(merged.dropna(subset=cols))
    if policy == "drop":
        assert rep.n_rows_dropped == int(ref_nan.sum())
    raw, _ = merge_on_time(err, feat, nan_policy="keep")
    n_nan_after_trim = int(raw.iloc[rep.n_trimmed_start:][list(rep.columns)].isna().sum().sum())
    if policy in ("keep", "trim", "fill_short"):
        assert rep.n_values_filled + rep.n_values_unfilled == n_nan_after_trim
        assert int(merged[list(rep.columns)].isna().sum().sum()) == rep.n_values_unfilled
    if policy in ("trim", "fill_short"):
        assert rep.n_trimmed_start == int(leading_nan_count(raw, rep.columns).max())
        assert merged[list(rep.columns)].iloc[0].notna().any()
    if policy == "drop":
        assert rep.n_rows_with_nan == 0 and rep.n_trimmed_start == 0
    if policy == "keep":
        assert rep.n_values_filled == 0


def test_fill_short_runs_only():
    t = np.arange(30, dtype=float)
    x = np.arange(30, dtype=float)
    x[[0, 1]] = np.nan  # leading: trimmed
    x[5:8] = np.nan  # 3: filled
    x[10:20] = np.nan  # 10 = max_fill: not filled
    x[27:] = np.nan  # touches the end: not filled
    feat = pd.DataFrame({"t": t, "f": np.ones(30)})
    err = pd.DataFrame({"t": t, "e": x})
    merged, rep = merge_on_time(err, feat, tolerance=0.01, nan_policy="fill_short", max_fill=10)
    assert rep.n_trimmed_start == 2 and rep.n_runs_filled == 1 and rep.n_values_filled == 3
    assert rep.n_runs_unfilled == 2 and rep.n_values_unfilled == 13
    np.testing.assert_allclose(merged["e"][3:6], [5.0, 6.0, 7.0])  # linear in time
    assert merged["e"][8:18].isna().all() and merged["e"][25:].isna().all()
    _, rep11 = merge_on_time(err, feat, tolerance=0.01, nan_policy="fill_short", max_fill=11)
    assert rep11.n_runs_filled == 2 and rep11.n_values_filled == 13


def test_merge_refuses_bad_input():
    err, feat = frames_and_errors()
    with pytest.raises(FeatureError, match="sorted"):
        merge_on_time(err, feat.iloc[::-1], nan_policy="keep")
    with pytest.raises(FeatureError, match="both frames"):
        merge_on_time(err.assign(Brightness=1.0), feat)
    with pytest.raises(FeatureError, match="time column"):
        merge_on_time(err.rename(columns={"t": "TimeStamp"}), feat)
    with pytest.raises(FeatureError, match="nan_policy"):
        merge_on_time(err, feat, nan_policy="interpolate")


def test_nearest_direction():
    err = pd.DataFrame({"t": [0.0, 1.0], "e": [1.0, 2.0]})
    feat = pd.DataFrame({"t": [0.96, 0.5]}).sort_values("t").assign(f=1.0)
    m, rep = merge_on_time(err, feat, direction="nearest", tolerance=0.05, nan_policy="keep")
    assert m["e"].tolist()[1] == 2.0 and np.isnan(m["e"].tolist()[0]) and rep.n_matched == 1


# ---------------------------------------------------------------------------------------------
# smoothing


def test_smooth_trailing_equals_loop_with_edge_padding():
    rng = np.random.default_rng(0)
    x = rng.normal(size=50)
    y = smooth_trailing(x, 5)
    padded = np.concatenate([[x[0]] * 4, x])
    want = np.array([padded[i:i + 5].mean() for i in range(50)])
    np.testing.assert_allclose(y, want, rtol=1e-13)
    assert y[0] == x[0] and len(y) == len(x)
    xn = x.copy()
    xn[20] = np.nan
    yn = smooth_trailing(xn, 5)
    assert np.isnan(yn[20:25]).all() and np.isfinite(np.delete(yn, range(20, 25))).all()


def test_smooth_trailing_dataframe_groups():
    df = pd.DataFrame({"t": np.arange(6.0), "scenario": ["a"] * 3 + ["b"] * 3,
                       "f": [0.0, 3.0, 6.0, 100.0, 100.0, 103.0], "n": [1, 2, 3, 4, 5, 6]})
    out = smooth_trailing(df, 2, by="scenario")
    np.testing.assert_array_equal(out["t"], df["t"])  # time is never smoothed
    np.testing.assert_allclose(out["f"], [0.0, 1.5, 4.5, 100.0, 100.0, 101.5])
    np.testing.assert_allclose(out["n"], [1.0, 1.5, 2.5, 4.0, 4.5, 5.5])
    s = smooth_trailing(df["f"], 3)
    assert isinstance(s, pd.Series) and s.index.equals(df.index)
    with pytest.raises(FeatureError, match="window"):
        smooth_trailing(df, 0)
