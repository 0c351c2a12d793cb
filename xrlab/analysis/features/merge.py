"""Merging per-pose errors with per-frame features on time, with explicit NaN policies.

The authors built ``orb_combined.csv`` with ``pd.merge_asof(ORB_log, error_df, on='TimeStamp',
tolerance=0.05)`` (backward), i.e. one row per camera frame carrying the latest error sample
at or before it; then they dropped the first ``max over columns of the leading-NaN count`` rows
and (probably) linearly filled NaN runs shorter than 10 rows (reference-testbed §1.7, §3.4).
:func:`merge_on_time` does the same with every step named and counted in a
:class:`MergeReport`; :func:`smooth_trailing` is their 5-sample trailing moving average.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import pandas as pd
from numpy.lib.stride_tricks import sliding_window_view

from xrlab.errors import FeatureError


__all__ = ["MergeReport", "merge_on_time", "smooth_trailing", "leading_nan_count", "nan_runs"]

NAN_POLICIES = ("trim", "fill_short", "keep", "drop")


@dataclass(frozen=True)
class MergeReport:
    """What :func:`merge_on_time` did; the row counts add up.

    ``n_rows_out == n_left - n_trimmed_start - n_rows_dropped``, and
    ``n_matched + n_unmatched == n_left``.

    Attributes
    ----------
    policy : str
    n_left, n_right : int
        Rows of the features (left, one output row each) and of the errors.
    n_matched, n_unmatched : int
        Left rows that did / did not get an error row within the tolerance.
    n_trimmed_start : int
        Rows dropped at the start (the authors' leading-NaN trim).
    n_runs_filled, n_values_filled : int
        Interior NaN runs (per column) shorter than ``max_fill`` that were filled linearly.
    n_runs_unfilled, n_values_unfilled : int
        NaN runs (per column) left as NaN (too long, or touching the end).
    n_rows_with_nan : int
        Output rows still holding a NaN in the considered columns.
    n_rows_dropped : int
        Rows removed by the ``"drop"`` policy.
    n_rows_out : int
    columns : tuple of str
        The columns the policy looked at.
    """

    policy: str
    n_left: int
    n_right: int
    n_matched: int
    n_unmatched: int
    n_trimmed_start: int
    n_runs_filled: int
    n_values_filled: int
    n_runs_unfilled: int
    n_values_unfilled: int
    n_rows_with_nan: int
    n_rows_dropped: int
    n_rows_out: int
    columns: tuple

    def as_dict(self):
        return asdict(self)


def leading_nan_count(df, columns=None):
    """Per column, the number of NaN rows before the first valid one (all rows if none)."""
    cols = list(df.columns if columns is None else columns)
    isna = df[cols].isna().to_numpy()
    n = len(df)
    first_valid = np.where(isna.all(axis=0), n, np.argmax(~isna, axis=0))
    return pd.Series(first_valid.astype(int), index=cols)


def nan_runs(mask):
    """Start and length of each run of True in a 1-D boolean mask."""
    m = np.asarray(mask, dtype=bool).astype(np.int8)
    d = np.diff(np.concatenate([[0], m, [0]]))
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1)
    return starts, ends - starts


def _fill_short(df, cols, t, max_fill):
    """Linearly fill interior NaN runs shorter than ``max_fill`` rows (in ``t``); returns counts."""
    n_runs = n_vals = u_runs = u_vals = 0
    n = len(df)
    for c in cols:
        x = df[c].to_numpy(dtype=np.float64, copy=True)
        starts, lengths = nan_runs(np.isnan(x))
        for s, ln in zip(starts, lengths):
            interior = s > 0 and s + ln < n
            if interior and ln < max_fill:
                t0, t1 = t[s - 1], t[s + ln]
                w = (t[s:s + ln] - t0) / (t1 - t0)
                x[s:s + ln] = (1.0 - w) * x[s - 1] + w * x[s + ln]
                n_runs += 1
                n_vals += int(ln)
            else:
                u_runs += 1
                u_vals += int(ln)
        df[c] = x
    return n_runs, n_vals, u_runs, u_vals


def merge_on_time(errors_df, features_df, *, on="t", direction="backward", tolerance=0.05,
                  nan_policy="trim", max_fill=10, columns=None):
    """Attach to every feature row the error sample nearest in time; apply a NaN policy.

    Parameters
    ----------
    errors_df : pandas.DataFrame
        Per-pose errors with a time column ``on`` (e.g. ``t, RPE, APE``), seconds.
    features_df : pandas.DataFrame
        Per-frame features with the same time column; one output row per feature row
        (the authors' ``merge_asof(ORB_log, error_df)``).
    on : str
        Time column, seconds, sorted ascending in both frames.
    direction : {"backward", "nearest", "forward"}
        ``pandas.merge_asof`` direction; ``backward`` (the authors'): the latest error sample
        at or before the frame.
    tolerance : float or None
        Seconds; rows without an error sample within it get NaN errors.
    nan_policy : {"trim", "fill_short", "keep", "drop"}
        ``trim``: drop the first ``max over columns of the leading-NaN count`` rows (the
        authors' trim). ``fill_short``: trim, then fill interior NaN runs shorter than
        ``max_fill`` rows by linear interpolation in time (the authors'
        ``interpolate_consecutive_nulls`` with ``max_null_length=10``); longer runs and runs
        touching the end stay NaN. ``keep``: nothing. ``drop``: drop every row with a NaN.
    max_fill : int
        Runs of at most ``max_fill - 1`` rows are filled.
    columns : sequence of str, optional
        Columns the policy looks at; default: every numeric column except ``on``.

    Returns
    -------
    (pandas.DataFrame, MergeReport)

    Examples
    --------
    >>> import pandas as pd
    >>> err = pd.DataFrame({"t": [0.00, 0.10, 0.20], "RPE": [1.0, 2.0, 3.0]})
    >>> feat = pd.DataFrame({"t": [0.0, 0.05, 0.1, 0.15, 0.2], "Brightness": [10.0] * 5})
    >>> merged, rep = merge_on_time(err, feat, tolerance=0.01, nan_policy="fill_short")
    >>> merged["RPE"].tolist(), rep.n_values_filled
    ([1.0, 1.5, 2.0, 2.5, 3.0], 2)
    """
    if nan_policy not in NAN_POLICIES:
        raise FeatureError(f"nan_policy must be one of {NAN_POLICIES}, got {nan_policy!r}")
    for name, d in (("errors_df", errors_df), ("features_df", features_df)):
        if on not in d.columns:
            raise FeatureError(f"{name} has no time column {on!r} (columns: {list(d.columns)})")
        tt = d[on].to_numpy(dtype=np.float64)
        if np.isnan(tt).any():
            raise FeatureError(f"{name}: {int(np.isnan(tt).sum())} NaN times in column {on!r}")
        if len(tt) > 1 and np.any(np.diff(tt) < 0):
            raise FeatureError(f"{name}: column {on!r} is not sorted ascending; sort it first")
    clash = (set(errors_df.columns) & set(features_df.columns)) - {on}
    if clash:
        raise FeatureError(f"columns in both frames: {sorted(clash)}; rename them first")
    marker = "__xrlab_matched__"
    right = errors_df.copy()
    right[on] = right[on].astype(np.float64)
    right[marker] = True
    left = features_df.copy()
    left[on] = left[on].astype(np.float64)
    merged = pd.merge_asof(left, right, on=on, direction=direction,
                           tolerance=None if tolerance is None else float(tolerance))
    matched = merged[marker].eq(True).to_numpy()
    merged = merged.drop(columns=marker)
    # errors first, as in the authors' orb_combined.csv (RPE, APE, then the log columns)
    err_cols = [c for c in errors_df.columns if c != on]
    merged = merged[[on] + err_cols + [c for c in features_df.columns if c != on]]
    if columns is None:
        columns = [c for c in merged.columns if c != on and pd.api.types.is_numeric_dtype(merged[c])]
    else:
        missing = [c for c in columns if c not in merged.columns]
        if missing:
            raise FeatureError(f"columns not in the merged frame: {missing}")
        columns = list(columns)
    n_left = len(merged)
    n_trim = 0
    filled = (0, 0, 0, 0)
    n_dropped = 0
    if nan_policy in ("trim", "fill_short") and columns and n_left:
        n_trim = int(leading_nan_count(merged, columns).max())
        merged = merged.iloc[n_trim:].reset_index(drop=True)
    if nan_policy == "fill_short":
        filled = _fill_short(merged, columns, merged[on].to_numpy(np.float64), int(max_fill))
    elif columns and len(merged):
        # count the NaN runs left as they are
        runs = [nan_runs(merged[c].isna().to_numpy()) for c in columns]
        filled = (0, 0, sum(len(s) for s, _ in runs), int(sum(ln.sum() for _, ln in runs)))
    if nan_policy == "drop" and columns:
        bad = merged[columns].isna().any(axis=1).to_numpy()
        n_dropped = int(bad.sum())
        merged = merged.loc[~bad].reset_index(drop=True)
        filled = (0, 0, 0, 0)
    n_with_nan = int(merged[columns].isna().any(axis=1).sum()) if columns else 0
    report = MergeReport(policy=nan_policy, n_left=n_left, n_right=len(errors_df),
                         n_matched=int(matched.sum()), n_unmatched=int((~matched).sum()),
                         n_trimmed_start=n_trim, n_runs_filled=filled[0], n_values_filled=filled[1],
                         n_runs_unfilled=filled[2], n_values_unfilled=filled[3],
                         n_rows_with_nan=n_with_nan, n_rows_dropped=n_dropped,
                         n_rows_out=len(merged), columns=tuple(columns))
    merged.attrs["merge_report"] = report
    return merged, report


def _smooth_1d(x, window):
    x = np.asarray(x, dtype=np.float64)
    if len(x) == 0:
        return x.copy()
    padded = np.concatenate([np.repeat(x[:1], window - 1), x])
    return sliding_window_view(padded, window).sum(axis=-1) / window


def smooth_trailing(data, window=5, *, columns=None, by=None, exclude=("t", "TimeStamp")):
    """The authors' trailing moving average: ``y[i] = mean(x[i-w+1 .. i])``, edge-padded.

    Before the first sample the series is padded with its first value, so the output has the
    input's length and ``y[0] = x[0]``. A NaN affects only the ``window`` outputs whose
    window contains it.

    Parameters
    ----------
    data : pandas.DataFrame, pandas.Series or array_like (N,)
    window : int
        Samples (the authors: 5).
    columns : sequence of str, optional
        DataFrame columns to smooth; default every numeric column not in ``exclude`` and not
        in ``by``.
    by : str or list of str, optional
        Smooth within each group (e.g. ``["device", "scenario"]``) so that no window spans two
        recordings; group order and row order are kept.
    exclude : sequence of str
        Columns never smoothed by default (time columns).

    Returns
    -------
    Same type as ``data``: a copy with the smoothed values.

    Examples
    --------
    >>> smooth_trailing([0.0, 5.0, 10.0], window=2).tolist()
    [0.0, 2.5, 7.5]
    """
    window = int(window)
    if window < 1:
        raise FeatureError(f"window must be ≥ 1 sample, got {window}")
    if isinstance(data, pd.Series):
        return pd.Series(_smooth_1d(data.to_numpy(np.float64), window), index=data.index, name=data.name)
    if not isinstance(data, pd.DataFrame):
        return _smooth_1d(data, window)
    by_cols = [] if by is None else ([by] if isinstance(by, str) else list(by))
    if columns is None:
        columns = [c for c in data.columns if c not in set(exclude) | set(by_cols)
                   and pd.api.types.is_numeric_dtype(data[c]) and not pd.api.types.is_bool_dtype(data[c])]
    out = data.copy()
    if not by_cols:
        for c in columns:
            out[c] = _smooth_1d(data[c].to_numpy(np.float64), window)
        return out
    for c in columns:
        x = data[c].to_numpy(np.float64)
        y = np.empty_like(x)
        for idx in data.groupby(by_cols, sort=False, dropna=False).indices.values():
            y[idx] = _smooth_1d(x[idx], window)
        out[c] = y
    return out
