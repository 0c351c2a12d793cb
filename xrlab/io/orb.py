"""The customized ORB-SLAM3 log (``logs/log.csv`` and the testbed's ``xr/ORB_log.csv``).

Comma separated with a header. The column order of the authors' binary is not public
(reference-testbed.md §1.6); :data:`ORB_LOG_COLUMNS` is the order xrlab writes. Readers find
columns by name, so any order is read.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from xrlab.errors import FormatError, XrlabError
from xrlab.core.trajectory import Trajectory
from xrlab.io._common import check_quaternions, default_name, finish_report, no_data, order_rows, reader_meta
from xrlab.io._text import parse_table
from xrlab.io._write import open_for_write

__all__ = ["ORB_LOG_COLUMNS", "ORB_POSE_COLUMNS", "OrbLog", "read_orb_log", "write_orb_log"]

#: ORB-SLAM3 tracking state "OK"
TRACK_OK = 2


@dataclass(frozen=True, eq=False)
class OrbLog:
    """An ORB-SLAM3 log: the whole table and the trajectory of its tracked rows.

    Attributes
    ----------
    table : pandas.DataFrame
        Every valid row (all TrackModes), sorted by TimeStamp, duplicates dropped.
    trajectory : Trajectory
        The rows with ``TrackMode == 2`` (ORB-SLAM3 ``OK``): TimeStamp s, PX..PZ m, QX..QW xyzw.
    """

    table: object
    trajectory: Trajectory


def read_orb_log(path, *, name="ORB3", frame="unknown", on_bad_lines="raise"):
    """Read an ORB-SLAM3 log CSV (``logs/log.csv``, ``xr/ORB_log.csv``): comma, header.

    Columns are found by name (any order); every column must be numeric. Needs
    :data:`ORB_POSE_COLUMNS` and ``TrackMode``.

    The report describes the trajectory: rows with ``TrackMode != 2`` are in the table but
    counted as ``refused["track_lost"]``; ``data_lines_kept`` is the trajectory length.

    Returns
    -------
    (OrbLog, LoadReport)
    """
    import pandas as pd

    fmt = "orb-log"
    tab = parse_table(path, fmt, ncols=None, sep=",", on_bad_lines=on_bad_lines,
                      expect="the header's columns, all numeric")
    rep = tab.report
    if tab.header is None:
        if not len(tab.line_no) and not rep.refused_total:
            rep.check()
            raise no_data(tab.lines.path, rep, f"a header with {ORB_LOG_COLUMNS}")
        raise FormatError(tab.lines.path, None, "no header line; an ORB-SLAM3 log starts with the column names "
                          f"({', '.join(ORB_LOG_COLUMNS)})")
    header = [h.strip() for h in tab.header]
    need = ORB_POSE_COLUMNS + ["TrackMode"]
    missing = [c for c in need if c not in header]
    if missing:
        raise FormatError(tab.lines.path, 1, f"the header lacks {missing}; got {header}")
    if len(set(header)) != len(header):
        raise FormatError(tab.lines.path, 1, f"duplicate column names in the header {header}")
    v = tab.values
    col = {c: header.index(c) for c in header}
    q = v[:, [col[c] for c in ("QX", "QY", "QZ", "QW")]]
    ok = check_quaternions(tab.lines.path, q, tab.line_no, rep, on_bad_lines, order="QX QY QZ QW")
    v, line_no = v[ok], tab.line_no[ok]
    t = v[:, col["TimeStamp"]]
    idx = order_rows(t, line_no, rep)
    v, line_no = v[idx], line_no[idx]
    df = pd.DataFrame(v, columns=header)
    df["TrackMode"] = df["TrackMode"].round().astype(np.int64)  # a required column (checked above)
    tracked = (df["TrackMode"] == TRACK_OK).to_numpy()
    rep.refuse("track_lost", line_no[~tracked])
    finish_report(tab.lines.path, rep, int(tracked.sum()), "rows with TrackMode == 2")
    w = v[tracked]
    meta = reader_meta(tab.lines.path, fmt, rep)
    traj = Trajectory(w[:, col["TimeStamp"]], w[:, [col["PX"], col["PY"], col["PZ"]]],
                      w[:, [col["QX"], col["QY"], col["QZ"], col["QW"]]], name=default_name(path, name),
                      frame=frame, meta=meta)
    return OrbLog(df, traj), rep

ORB_POSE_COLUMNS = ["TimeStamp", "PX", "PY", "PZ", "QX", "QY", "QZ", "QW"]
ORB_LOG_COLUMNS = [
    "TimeStamp", "TrackMode", "PX", "PY", "PZ", "QX", "QY", "QZ", "QW",
    "Brightness", "Contrast", "Entropy", "Laplacian", "MatchedInlier", "NumberKeyPoints",
    "ACCx", "ACCy", "ACCz", "AngVelx", "AngVely", "AngVelz",
]


def write_orb_log(path, dataframe):
    """Write an ORB-SLAM3 log CSV (comma, header, no index).

    Parameters
    ----------
    path : str or os.PathLike
        Output file; parent folders are created.
    dataframe : pandas.DataFrame
        Must hold every column of :data:`ORB_LOG_COLUMNS` (TimeStamp in s; PX..PZ m; QX..QW
        xyzw; TrackMode int, 2 = OK; ACC m/s²; AngVel rad/s). They are written in that order,
        any extra columns after them. Floats use pandas' default (round-trip) text.

    Returns
    -------
    pathlib.Path
    """
    missing = [c for c in ORB_LOG_COLUMNS if c not in dataframe.columns]
    if missing:
        raise XrlabError(f"write_orb_log: DataFrame lacks columns {missing}; expected {ORB_LOG_COLUMNS}")
    cols = ORB_LOG_COLUMNS + [c for c in dataframe.columns if c not in ORB_LOG_COLUMNS]
    p = open_for_write(path)
    dataframe[cols].to_csv(p, index=False, lineterminator="\n")
    return p
