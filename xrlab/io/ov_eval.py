"""OpenVINS' ov_eval text format: TUM poses followed by their covariance.

One pose per line, space separated, ``#`` comments (OpenVINS ``ov_eval/src/utils/Loader.cpp``,
``Loader::load_data``, and ``Recorder.h``, which writes it from ROS ``PoseWithCovarianceStamped``
/ ``Odometry`` messages)::

    timestamp(s) tx ty tz qx qy qz qw Pr11 Pr12 Pr13 Pr22 Pr23 Pr33 Pt11 Pt12 Pt13 Pt22 Pt23 Pt33

``Pr``: the upper triangle of the 3x3 orientation covariance (rad²), ``Pt``: of the position
covariance (m²). The Trajectory's ``columns["covariance"]`` holds them as one ``(N, 6, 6)`` matrix
per pose in xrlab's order ``x y z rx ry rz`` (the ROS order): position block ``[0:3, 0:3]``,
orientation block ``[3:6, 3:6]``, cross terms 0 (the format has none). Frames, as ov_eval uses
them (``ResultTrajectory::calculate_nees``): the position covariance is in the estimate's world
frame, the orientation covariance is of a **body-frame** (local) error, ``R_true = R_est
Exp(dtheta)``; ``meta["covariance_orientation_frame"] = "body"`` says so
(:func:`xrlab.core.consistency.nees`).

A line of 8 fields (ov_eval also reads poses without covariance) is read as a TUM file would be
(:func:`xrlab.io.read_tum`); a file of 20-field lines keeps every covariance. Quaternions are
``qx qy qz qw``, the numbers as in a TUM file.
"""

from __future__ import annotations

import numpy as np

from xrlab.errors import XrlabError
from xrlab.io._common import make_trajectory
from xrlab.io._text import parse_table
from xrlab.io._write import fmt_repr, write_lines

__all__ = ["read_ov_eval", "write_ov_eval", "OV_EVAL_FIELDS"]

#: the fields of one line of the format
OV_EVAL_FIELDS = ("t", "tx", "ty", "tz", "qx", "qy", "qz", "qw", "Pr11", "Pr12", "Pr13", "Pr22", "Pr23", "Pr33",
                  "Pt11", "Pt12", "Pt13", "Pt22", "Pt23", "Pt33")
_EXPECT = "t x y z qx qy qz qw and the 6 + 6 upper-triangle covariance values (20 fields)"
_UPPER = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))


def _sym(upper):
    """``(N, 6)`` upper triangles (11 12 13 22 23 33) -> ``(N, 3, 3)`` symmetric matrices."""
    m = np.zeros((len(upper), 3, 3))
    for k, (i, j) in enumerate(_UPPER):
        m[:, i, j] = upper[:, k]
        m[:, j, i] = upper[:, k]
    return m


def read_ov_eval(path, *, name=None, frame="unknown", on_bad_lines="raise", time_order="sort"):
    """Read an ov_eval trajectory with covariance (20 space-separated numbers per line).

    Parameters
    ----------
    path : str or os.PathLike
    name, frame, on_bad_lines, time_order
        As :func:`xrlab.io.read_tum`.

    Returns
    -------
    (Trajectory, LoadReport)
        Seconds, metres, xyzw; ``columns["covariance"]`` ``(N, 6, 6)`` (m², rad²; order x y z
        rx ry rz) and ``meta["covariance_orientation_frame"] = "body"``.
    """
    fmt = "ov-eval"
    tab = parse_table(path, fmt, ncols=len(OV_EVAL_FIELDS), sep=None, on_bad_lines=on_bad_lines, expect=_EXPECT)
    v = tab.values
    cov = np.zeros((len(v), 6, 6))
    cov[:, 3:, 3:] = _sym(v[:, 8:14])
    cov[:, :3, :3] = _sym(v[:, 14:20])
    tab.report.notes.append("covariance: Pr (orientation, body frame, rad^2) and Pt (position, m^2) upper "
                            "triangles -> columns['covariance'] (order x y z rx ry rz)")
    return make_trajectory(tab.lines.path, fmt, v[:, 0], v[:, 1:4], v[:, 4:8], tab.line_no, tab.report,
                           name=name, frame=frame, on_bad_lines=on_bad_lines, expect=_EXPECT,
                           time_order=time_order, columns={"covariance": cov},
                           meta={"covariance_orientation_frame": "body"})


def write_ov_eval(path, traj):
    """Write ``traj`` in ov_eval's format with covariance (the inverse of :func:`read_ov_eval`).

    Parameters
    ----------
    path : str or os.PathLike
        Output file; parent folders are created.
    traj : Trajectory
        With ``columns["covariance"]`` ``(N, 6, 6)`` (order x y z rx ry rz; the cross terms are not
        written, the format has none).

    Returns
    -------
    pathlib.Path
        Floats are Python ``repr`` (they read back exactly).

    Raises
    ------
    XrlabError
        Without a covariance column.
    """
    cov = traj.columns.get("covariance")
    if cov is None or cov.shape[1:] != (6, 6):
        raise XrlabError(f"write_ov_eval: trajectory {traj.name!r} has no (N, 6, 6) 'covariance' column "
                         f"(columns: {sorted(traj.columns) or 'none'}); write a TUM file instead")
    pr = np.column_stack([cov[:, 3 + i, 3 + j] for i, j in _UPPER])
    pt = np.column_stack([cov[:, i, j] for i, j in _UPPER])
    a = np.column_stack([traj.timestamps, traj.positions, traj.orientations, pr, pt])
    return write_lines(path, (" ".join(r) for r in fmt_repr(a)))
