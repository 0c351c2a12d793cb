"""Project Aria glasses: Meta's Machine Perception Services (MPS) trajectory CSVs.

The format is Meta's "MPS output - Trajectory" (projectaria_tools documentation,
``website/docs/data_formats/mps/slam/mps_trajectory.mdx``): comma-separated with a header row,
one pose per row at IMU rate (1 kHz).

- ``closed_loop_trajectory.csv`` (the mapped, loop-closed, bundle-adjusted trajectory, in a
  gravity-aligned world frame; also the Aria Digital Twin dataset's optical-tracking ground truth
  ``aria_gt_trajectory.csv``): ``graph_uid, tracking_timestamp_us, utc_timestamp_ns,
  {tx,ty,tz,qx,qy,qz,qw}_world_device, device_linear_velocity_{x,y,z}_device,
  angular_velocity_{x,y,z}_device, gravity_{x,y,z}_world, quality_score`` (newer files add
  ``geo_available`` and ``*_ecef_device`` columns);
- ``open_loop_trajectory.csv`` (the glasses' own visual-inertial odometry, in an arbitrary
  odometry frame): ``tracking_timestamp_us, utc_timestamp_ns, session_uid,
  {tx,ty,tz,qx,qy,qz,qw}_odometry_device, device_linear_velocity_{x,y,z}_odometry,
  angular_velocity_{x,y,z}_device, gravity_{x,y,z}_odometry, quality_score``.

What the reader does with them:

time
    ``tracking_timestamp_us``, the device clock in integer microseconds, read exactly and turned
    into float64 seconds. ``utc_timestamp_ns`` (wall clock, ``-1`` where unknown) is kept as the
    column ``utc_s`` (seconds, NaN where unknown) but never times the poses: in MPS closed-loop
    files it advances in 100 ms steps, repeated over ~100 rows.
poses
    ``T_world_device`` (closed loop) or ``T_odometry_device`` (open loop): metres, quaternion
    ``qx qy qz qw`` (Hamilton, scalar last, as xrlab holds them; no reordering), body = the
    Aria device frame. The trajectory's frame convention is ``"unknown"`` (``frame=`` sets it).
coordinate frames
    ``graph_uid`` (closed loop) / ``session_uid`` (open loop) names the coordinate frame: poses
    with different uids are in different frames. The column ``frame_index`` holds, per pose, the
    index of its uid in ``meta["frame_uids"]`` (in order of first appearance);
    ``meta["frame_changes"]`` lists ``(pose index, old uid, new uid)``. A change of frame splits
    the trajectory into segments as tracking loss does
    (:func:`xrlab.core.xr_measures.frame_segments`, for
    :func:`~xrlab.core.align.align_piecewise`): one alignment across two frames is meaningless.
per-pose columns
    :attr:`~xrlab.core.trajectory.Trajectory.columns`: ``quality_score`` (0..1, larger = more
    confident), ``angular_velocity_body`` (rad/s, device frame), ``linear_velocity_body`` (m/s,
    device frame; closed loop) or ``linear_velocity_world`` (m/s, odometry frame = the
    trajectory's world; open loop), ``gravity_world`` (m/s², the trajectory's world frame),
    ``utc_s``, ``frame_index``. Columns the file lacks are absent. Columns not read (``geo_available``, the ECEF
    pose) are named in the load report's notes.

The shared policies of :mod:`xrlab.io._text` and :mod:`xrlab.io._common` apply (NaN rows dropped,
unsorted rows sorted, repeated device stamps keep the first, a truncated last line dropped,
``on_bad_lines``).
"""

from __future__ import annotations

import numpy as np

from xrlab.errors import FormatError
from xrlab.io._common import make_trajectory
from xrlab.io._text import is_blank, is_number, load_lines, parse_table, seconds_from_int, split_fields

__all__ = ["read_aria_mps", "ARIA_TIME_COLUMN", "is_aria_header"]

#: the column that times the poses: the Aria device clock, integer microseconds
ARIA_TIME_COLUMN = "tracking_timestamp_us"
_UTC = "utc_timestamp_ns"
_FRAMES = ("world", "odometry")  # closed loop (and ADT ground truth), open loop
_UIDS = ("graph_uid", "session_uid")
_POSE = ("tx", "ty", "tz", "qx", "qy", "qz", "qw")


def is_aria_header(names):
    """True when a header (list of column names) is an MPS trajectory's: it has
    ``tracking_timestamp_us`` and the ``tx_world_device`` or ``tx_odometry_device`` column."""
    low = {n.strip().lower() for n in names}
    return ARIA_TIME_COLUMN in low and any(f"tx_{f}_device" in low for f in _FRAMES)


def _vector(col, names):
    """Indices of ``names`` (three of them, x y z), or None when any is missing."""
    idx = [col.get(n) for n in names]
    return None if any(i is None for i in idx) else idx


def _header(L):
    """``(names, name -> index, "world" or "odometry", header line index)`` of an MPS header."""
    first = next((i for i, s in enumerate(L.lines) if not is_blank(s, ",")), None)
    if first is None:
        raise FormatError(L.path, None, "empty file; expected an MPS trajectory CSV with a header row")
    names = split_fields(L.lines[first].lstrip("#"), ",")
    if all(is_number(x) for x in names):
        raise FormatError(L.path, first + 1, "no header row; an MPS trajectory CSV starts with its column names "
                          "(tracking_timestamp_us, tx_world_device, ...)")
    col = {n.lower(): i for i, n in enumerate(names)}
    if len(col) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise FormatError(L.path, first + 1, f"column names given twice in the header: {dup}")
    kinds = [f for f in _FRAMES if f"tx_{f}_device" in col]
    if ARIA_TIME_COLUMN not in col or not kinds:
        raise FormatError(L.path, first + 1, f"not an MPS trajectory header (needs {ARIA_TIME_COLUMN} and "
                          f"tx_world_device or tx_odometry_device): {names}")
    if len(kinds) > 1:
        raise FormatError(L.path, first + 1, "the header has both _world_device and _odometry_device pose "
                          "columns; an MPS trajectory has one of them")
    missing = [f"{c}_{kinds[0]}_device" for c in _POSE if f"{c}_{kinds[0]}_device" not in col]
    if missing:
        raise FormatError(L.path, first + 1, f"the header lacks the pose columns {missing}")
    return names, col, kinds[0], first


def _vectors(col, world):
    """The 3-vector columns present: xrlab column name -> the file's three column indices."""
    vectors = {
        "angular_velocity_body": _vector(col, [f"angular_velocity_{a}_device" for a in "xyz"]),
        "gravity_world": _vector(col, [f"gravity_{a}_{world}" for a in "xyz"]),
        # closed loop: the velocity in the device frame; open loop: in the odometry frame (its world)
        "linear_velocity_body": _vector(col, [f"device_linear_velocity_{a}_device" for a in "xyz"]),
        "linear_velocity_world": (_vector(col, [f"device_linear_velocity_{a}_odometry" for a in "xyz"])
                                  if world == "odometry" else None),
    }
    return {k: v for k, v in vectors.items() if v is not None}


def read_aria_mps(path, *, name=None, frame="unknown", on_bad_lines="raise"):
    """Read an Aria MPS trajectory CSV (open loop, closed loop, or ADT ``aria_gt_trajectory.csv``).

    Parameters
    ----------
    path : str or os.PathLike
    name : str, optional
        Default: the file stem (``closed_loop_trajectory``).
    frame : str
        Frame convention of the poses (default ``"unknown"``).
    on_bad_lines : {"raise", "skip"}
        Malformed rows: refuse the file naming the first (default), or drop and count them.

    Returns
    -------
    (Trajectory, LoadReport)
        Seconds on the device clock, metres, xyzw; per-pose columns and ``meta["frame_uids"]``,
        ``meta["frame_changes"]``, ``meta["aria_loop"]`` (``"closed"`` or ``"open"``) as in the
        module doc.

    Raises
    ------
    FormatError
        No header, a header without ``tracking_timestamp_us`` or without the seven
        ``{tx..qw}_world_device`` (or ``_odometry_device``) columns, or both kinds of pose
        columns; and the reader's usual refusals (line, reason, fix).
    """
    fmt = "aria"
    expect = "an MPS trajectory row (tracking_timestamp_us, the pose columns, ...)"
    L = load_lines(path)
    names, col, world, _ = _header(L)
    pose = [col[f"{c}_{world}_device"] for c in _POSE]
    t_col = col[ARIA_TIME_COLUMN]
    utc_col = col.get(_UTC)
    uid_name = next((u for u in _UIDS if u in col), None)
    uid_col = col.get(uid_name) if uid_name else None
    vectors = _vectors(col, world)
    q_col = col.get("quality_score")
    numeric = [t_col, *pose, *(i for v in vectors.values() for i in v)]
    numeric += [c for c in (utc_col, q_col) if c is not None]
    used = set(numeric) | ({uid_col} if uid_col is not None else set())
    tab = parse_table(L, fmt, ncols=len(names), sep=",", int_cols=tuple(c for c in (t_col, utc_col)
                                                                                 if c is not None),
                      use_cols=tuple(sorted(set(numeric))), text_cols=(uid_col,) if uid_col is not None else (),
                      on_bad_lines=on_bad_lines, expect=f"{len(names)} comma-separated fields like the header")
    rep = tab.report
    v = tab.values
    t = seconds_from_int(tab.ints[t_col], 10 ** 6)
    columns = {}
    for key, idx in vectors.items():
        columns[key] = v[:, idx]
    if q_col is not None:
        columns["quality_score"] = v[:, q_col]
    if utc_col is not None:
        ns = tab.ints[utc_col]
        utc = seconds_from_int(np.where(ns >= 0, ns, 0), 10 ** 9)
        columns["utc_s"] = np.where(ns >= 0, utc, np.nan)
    uids, changes_at_lines = [], []
    if uid_col is not None:
        text = tab.text[uid_col]
        index = {}
        for u in text:
            if u not in index:
                index[u] = len(index)
                uids.append(u)
        codes = np.fromiter((index[u] for u in text), np.int64, len(text))
        columns["frame_index"] = codes.astype(np.float64)
        k = np.flatnonzero(codes[1:] != codes[:-1]) + 1
        changes_at_lines = [(int(tab.line_no[i]), uids[codes[i - 1]], uids[codes[i]]) for i in k]
    rep.notes.append(f"time: {ARIA_TIME_COLUMN} (device clock, integer us)"
                     + (f"; {_UTC} kept as column utc_s" if utc_col is not None else ""))
    rep.notes.append(f"{'closed' if world == 'world' else 'open'} loop: poses T_{world}_device"
                     + (f"; frames named by {uid_name}" if uid_name else "; no frame uid column"))
    if changes_at_lines:
        rep.notes.append(f"{len(changes_at_lines)} change(s) of coordinate frame ({uid_name}), first at line "
                         f"{changes_at_lines[0][0]}: {changes_at_lines[0][1]} -> {changes_at_lines[0][2]}")
    unread = [names[i] for i in range(len(names)) if i not in used]
    if unread:
        rep.notes.append(f"columns not read: {', '.join(unread)}")
    tr, rep = make_trajectory(tab.lines.path, fmt, t, v[:, pose[:3]], v[:, pose[3:]], tab.line_no, rep, name=name,
                              frame=frame, on_bad_lines=on_bad_lines, expect=expect, columns=columns,
                              meta={"aria_loop": "closed" if world == "world" else "open",
                                    "frame_uid_column": uid_name, "frame_uids": uids})
    if "frame_index" in tr.columns:
        fi = tr.columns["frame_index"].astype(np.int64)
        k = np.flatnonzero(fi[1:] != fi[:-1]) + 1
        tr.meta["frame_changes"] = [(int(i), uids[fi[i - 1]], uids[fi[i]]) for i in k]
    else:
        tr.meta["frame_changes"] = []
    return tr, rep
