"""Turning parsed rows into a Trajectory / ImuSeries with the shared time and quaternion policies.

Policies (all counted in the :class:`~xrlab.io.report.LoadReport`):

unsorted
    rows are stably sorted on time; a row that comes after a later timestamp is counted in
    ``repaired["unsorted"]``.
duplicate timestamps
    after the sort, a row whose float64 time (seconds) equals the previous one is dropped;
    the one earlier in the file is kept (``refused["duplicate_timestamp"]``).
time_order (the readers that take it: TUM, Vicon, EuRoC ground truth)
    ``"sort"`` (default) applies the two policies above. ``"file"`` keeps every row in file
    order, as evo reads it: unsorted rows and repeated stamps are kept and counted in
    ``repaired["unsorted_kept"]`` / ``repaired["repeated_timestamp_kept"]``, and the Trajectory
    is marked (:data:`~xrlab.core.trajectory.REPEATED_TIMESTAMPS_KEY` when the times only repeat,
    :data:`~xrlab.core.trajectory.FILE_ORDER_KEY` when they go back). ``"raise"`` refuses the file
    at its first unsorted or repeated row.
quaternions
    norm farther than :data:`xrlab.core.trajectory.QUAT_NORM_TOLERANCE` from 1 (or 0) is a bad
    line (raise or skip by ``on_bad_lines``: ``refused["bad_quaternion"]``); a norm off by more
    than :data:`~xrlab.io.report.RENORM_REPORT_THRESHOLD` (1e-4) but within the tolerance is
    renormalised (``repaired["renormalised_quaternion"]``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from xrlab.errors import FormatError, XrlabError
from xrlab.core.trajectory import FILE_ORDER_KEY, QUAT_NORM_TOLERANCE, REPEATED_TIMESTAMPS_KEY, Trajectory
from xrlab.io.imu import ImuSeries
from xrlab.io.report import RENORM_REPORT_THRESHOLD

__all__ = []


TIME_ORDERS = ("sort", "file", "raise")


def order_rows(t, line_no, rep, time_order="sort", path=None):
    """Apply the ``time_order`` policy (module doc). Returns the row index to keep, in order.

    With ``"sort"``: stable sort on ``t``, duplicates dropped (the first kept). With ``"file"``:
    every row, in file order. With ``"raise"``: every row, or :class:`FormatError` (``path``).
    """
    if time_order not in TIME_ORDERS:
        raise XrlabError(f"time_order must be one of {TIME_ORDERS}, got {time_order!r}")
    t = np.asarray(t, dtype=np.float64)
    line_no = np.asarray(line_no)
    if len(t) == 0:
        return np.zeros(0, dtype=np.int64)
    cm = np.maximum.accumulate(t)
    late = np.nonzero(t[1:] < cm[:-1])[0] + 1
    order = np.argsort(t, kind="stable")
    ts = t[order]
    dup = np.zeros(len(ts), bool)
    dup[1:] = ts[1:] == ts[:-1]
    if time_order == "raise" and (len(late) or dup.any()):
        k = int(min(late[0] if len(late) else len(t), order[dup].min() if dup.any() else len(t)))
        what = "repeats an earlier timestamp" if dup.any() and k == int(order[dup].min()) else \
            "is earlier than a row above it"
        raise FormatError(path, int(line_no[k]), f"t = {float(t[k])!r} {what} ({len(late)} unsorted rows, "
                          f"{int(dup.sum())} repeated stamps); pass time_order='sort' (command line: --stamps "
                          "sort) to sort and drop repeats, or 'file' (--stamps evo) to keep the rows as evo does")
    if time_order == "file":
        if len(late):
            rep.repair("unsorted_kept", line_no[late])
            rep.notes.append(f"{len(late)} rows out of time order: kept in file order (time_order='file')")
        if dup.any():
            rep.repair("repeated_timestamp_kept", np.sort(line_no[order][dup]))
            rep.notes.append(f"{int(dup.sum())} rows repeat an earlier timestamp: kept (time_order='file')")
        return np.arange(len(t))
    if len(late):
        rep.repair("unsorted", line_no[late])
        rep.notes.append(f"{len(late)} rows out of time order: stably sorted")
    if dup.any():
        rep.refuse("duplicate_timestamp", np.sort(line_no[order][dup]))
    return order[~dup]


def _order_key(t):
    """The Trajectory meta that lets rows kept in file order through: {} when ``t`` increases."""
    d = np.diff(t)
    if np.any(d < 0):
        return {FILE_ORDER_KEY: True}
    if np.any(d == 0):
        return {REPEATED_TIMESTAMPS_KEY: True}
    return {}


def check_quaternions(path, q, line_no, rep, on_bad_lines, order="x y z w"):
    """Mask of rows with a usable quaternion; raises or counts the others."""
    q = np.asarray(q, dtype=np.float64)
    n = np.linalg.norm(q, axis=1) if len(q) else np.zeros(0)
    off = np.abs(n - 1.0)
    bad = ~(off <= QUAT_NORM_TOLERANCE)
    if bad.any():
        k = int(np.argmax(bad))
        if on_bad_lines == "raise":
            raise FormatError(
                path, int(line_no[k]),
                f"quaternion ({order}) = {np.array2string(q[k], precision=6, separator=', ')} has norm {n[k]:.6g}, "
                f"not 1 ({int(bad.sum())} such rows); check the column order, or pass on_bad_lines='skip' "
                "to drop and count them")
        rep.refuse("bad_quaternion", np.asarray(line_no)[bad])
    renorm = ~bad & (off > RENORM_REPORT_THRESHOLD)
    if renorm.any():
        rep.repair("renormalised_quaternion", np.asarray(line_no)[renorm])
    return ~bad


def no_data(path, rep, expect):
    e = FormatError(path, None, f"no usable data lines ({rep.lines_total} lines: {_brief(rep)}); expected {expect}")
    e.report = rep
    return e


def _brief(rep):
    parts = [f"{getattr(rep, k)} {k}" for k in ("header", "comment", "blank") if getattr(rep, k)]
    parts += [f"{v} {k}" for k, v in sorted(rep.refused.items())]
    return ", ".join(parts) or "empty file"


def default_name(path, name):
    return Path(path).stem if name is None else str(name)


def keep_rows(path, t, line_no, rep, expect, time_order="sort"):
    """:func:`order_rows`, then :func:`finish_report` with the rows left. Returns the row index to keep."""
    idx = order_rows(t, line_no, rep, time_order, path)
    finish_report(path, rep, len(idx), expect)
    return idx


def finish_report(path, rep, n_kept, expect):
    """Record ``n_kept`` data lines, check that every line is accounted for, and raise
    :func:`no_data` if none is kept."""
    rep.data_lines_kept = int(n_kept)
    rep.check()
    if not n_kept:
        raise no_data(path, rep, expect)


def reader_meta(path, fmt, rep, extra=None):
    """The ``meta`` of every reader's result: ``load_report``, ``source``, ``format``, then ``extra``."""
    m = {"load_report": rep, "source": str(path), "format": fmt}
    m.update(extra or {})
    return m


def make_trajectory(path, fmt, t, p, q, line_no, rep, *, name=None, frame="unknown", on_bad_lines="raise",
                    meta=None, expect="", check_quat=True, time_order="sort", columns=None):
    """Apply the quaternion and time policies and build the Trajectory; finish the report.

    ``columns`` (name -> array with one row per parsed row, like ``t``) become the Trajectory's
    per-pose :attr:`~xrlab.core.trajectory.Trajectory.columns`, the same rows kept and in the same
    order as the poses."""
    t = np.asarray(t, dtype=np.float64)
    line_no = np.asarray(line_no)
    keep = check_quaternions(path, q, line_no, rep, on_bad_lines) if check_quat else np.ones(len(t), bool)
    t, p, q, line_no = t[keep], np.asarray(p)[keep], np.asarray(q)[keep], line_no[keep]
    idx = keep_rows(path, t, line_no, rep, expect, time_order)
    m = reader_meta(path, fmt, rep, {**(meta or {}), **_order_key(t[idx])})
    cols = {k: np.asarray(v)[keep][idx] for k, v in (columns or {}).items()}
    try:
        tr = Trajectory(t[idx], p[idx], q[idx], name=default_name(path, name), frame=frame, meta=m, columns=cols)
    except XrlabError as e:  # should not happen after the checks above; name the file anyway
        raise FormatError(path, None, str(e)) from None
    return tr, rep


def make_imu(path, fmt, t, gyro, accel, line_no, rep, *, name=None, frame="unknown", meta=None, expect=""):
    """Apply the time policies and build the ImuSeries; finish the report."""
    idx = keep_rows(path, t, line_no, rep, expect)
    return ImuSeries(np.asarray(t)[idx], np.asarray(gyro)[idx], np.asarray(accel)[idx],
                     name=default_name(path, name), frame=frame, meta=reader_meta(path, fmt, rep, meta)), rep
