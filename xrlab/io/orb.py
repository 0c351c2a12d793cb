"""The customized ORB-SLAM3 log (``logs/log.csv`` and the testbed's ``xr/ORB_log.csv``).

Comma separated with a header. The column order of the authors' binary is not public
(reference-testbed.md §1.6); :data:`ORB_LOG_COLUMNS` is the order xrlab writes. Readers find
columns by name, so any order is read.
"""

from __future__ import annotations

from ..errors import XrlabError
from ._write import open_for_write

__all__ = ["ORB_LOG_COLUMNS", "ORB_POSE_COLUMNS", "write_orb_log"]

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
