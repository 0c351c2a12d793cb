"""EuRoC MAV files (ASL format): ground truth, IMU and Leica position CSVs.

All are comma separated, with a ``#timestamp [ns],...`` header, integer nanosecond stamps
(parsed exactly as int64, then split into whole seconds + fraction so float64 seconds lose
nothing beyond their own ~2.4e-7 s spacing at epoch 1.4e9 s). Integral stamps written in
scientific notation (``1.40363657975856E+018``: a spreadsheet round trip) are accepted and
counted in ``repaired["scientific_ns"]``; the text's precision is what remains (15 digits =
10 µs here), and stamps that collapse onto each other are dropped as duplicates.

``state_groundtruth_estimate0/data.csv``
    ``ns, p_RS_R_x, p_RS_R_y, p_RS_R_z, q_RS_w, q_RS_x, q_RS_y, q_RS_z, [v, b_w, b_a...]``:
    the quaternion is **w first** in the file and converted to x y z w. Extra columns ignored.
``imu0/data.csv``
    ``ns, w_x, w_y, w_z [rad/s], a_x, a_y, a_z [m/s²]`` -> :class:`~xrlab.io.imu.ImuSeries`.
``leica0/data.csv``
    ``ns, p_x, p_y, p_z [m]``: positions only (a prism). Returned as a Trajectory with
    **identity orientations** and ``meta["position_only"] = True``: use position metrics only.
"""

from __future__ import annotations

import numpy as np

from xrlab.errors import FormatError
from xrlab.io._common import make_imu, make_trajectory
from xrlab.io._text import nanoseconds_from_seconds, parse_table, seconds_from_int
from xrlab.io._write import fmt_repr, write_lines

__all__ = ["read_euroc_gt", "read_euroc_imu", "read_euroc_leica", "write_euroc_gt", "write_euroc_imu",
           "EUROC_GT_HEADER", "EUROC_IMU_HEADER"]

EUROC_GT_HEADER = ("#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], "
                   "q_RS_z []")
EUROC_IMU_HEADER = ("#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],"
                    "a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]")
_NS = 10 ** 9


def read_euroc_gt(path, *, name=None, frame="unknown", on_bad_lines="raise", time_order="sort"):
    """Read an EuRoC ground-truth CSV (w-first quaternion converted to x y z w).

    The column count is the header's, or without a header 8 or 17 (the ASL
    ``state_groundtruth_estimate0`` layout with velocity and biases), whichever is more common
    (a tie goes to the earlier line). Columns after the eighth are ignored. ``time_order`` as
    in :func:`~xrlab.io.read_tum`.

    Returns
    -------
    (Trajectory, LoadReport)
        Seconds (from integer ns), metres, xyzw.
    """
    fmt = "euroc"
    tab = parse_table(path, fmt, ncols=None, sep=",", int_cols=(0,), on_bad_lines=on_bad_lines,
                      allowed_ncols=(8, 17), expect="ns, px, py, pz, qw, qx, qy, qz[, ...]")
    if tab.ncols < 8:
        if len(tab.line_no) or tab.report.refused_total:
            raise FormatError(tab.lines.path, None, f"{tab.ncols} columns, an EuRoC ground truth has at least 8 "
                              "(ns, p xyz, q wxyz); a TUM file? use format='tum'")
    v = tab.values
    if v.shape[1] < 8:
        v = np.full((len(v), 8), np.nan)
    t = seconds_from_int(tab.ints.get(0, np.zeros(len(v), np.int64)), _NS)
    q = v[:, [5, 6, 7, 4]]
    return make_trajectory(tab.lines.path, fmt, t, v[:, 1:4], q, tab.line_no, tab.report, name=name, frame=frame,
                           on_bad_lines=on_bad_lines, expect="ns, px, py, pz, qw, qx, qy, qz", time_order=time_order)


def read_euroc_imu(path, *, name=None, frame="unknown", on_bad_lines="raise"):
    """Read an EuRoC IMU CSV: ``ns, gyro xyz [rad/s], accel xyz [m/s²]``.

    Tolerates the spreadsheet-mangled copy (stamps in scientific notation, residue lines after
    the data: ``refused["junk_after_data"]``).

    Returns
    -------
    (ImuSeries, LoadReport)
    """
    fmt = "euroc-imu"
    tab = parse_table(path, fmt, ncols=7, sep=",", int_cols=(0,), on_bad_lines=on_bad_lines,
                      expect="ns, wx, wy, wz, ax, ay, az")
    v = tab.values
    t = seconds_from_int(tab.ints[0], _NS)
    return make_imu(tab.lines.path, fmt, t, v[:, 1:4], v[:, 4:7], tab.line_no, tab.report, name=name,
                    frame=frame, expect="ns, wx, wy, wz, ax, ay, az")


def read_euroc_leica(path, *, name=None, frame="unknown", on_bad_lines="raise"):
    """Read an EuRoC Leica (laser tracker) CSV: ``ns, x, y, z`` of the prism, metres.

    Returns
    -------
    (Trajectory, LoadReport)
        Identity orientations, ``meta["position_only"] = True`` (the prism has no attitude;
        its lever arm to the body is in ``leica0/sensor.yaml``).
    """
    fmt = "euroc-leica"
    tab = parse_table(path, fmt, ncols=4, sep=",", int_cols=(0,), on_bad_lines=on_bad_lines,
                      expect="ns, x, y, z")
    v = tab.values
    t = seconds_from_int(tab.ints[0], _NS)
    q = np.tile([0.0, 0.0, 0.0, 1.0], (len(v), 1))
    tab.report.notes.append("positions only: orientations set to identity (meta['position_only'])")
    return make_trajectory(tab.lines.path, fmt, t, v[:, 1:4], q, tab.line_no, tab.report, name=name, frame=frame,
                           on_bad_lines=on_bad_lines, meta={"position_only": True}, expect="ns, x, y, z",
                           check_quat=False)


def _ns_text(t):
    return [str(x) for x in nanoseconds_from_seconds(t).tolist()]


def write_euroc_gt(path, traj):
    """Write an EuRoC ground-truth CSV (8 columns: ns, p, q **w x y z**), header included."""
    q = traj.orientations[:, [3, 0, 1, 2]]
    rows = fmt_repr(np.column_stack([traj.positions, q]))
    return write_lines(path, (",".join([n] + r) for n, r in zip(_ns_text(traj.timestamps), rows)),
                       header=EUROC_GT_HEADER)


def write_euroc_imu(path, imu):
    """Write an EuRoC IMU CSV (ns, gyro rad/s, accel m/s²), header included."""
    rows = fmt_repr(np.column_stack([imu.gyro, imu.accel]))
    return write_lines(path, (",".join([n] + r) for n, r in zip(_ns_text(imu.timestamps), rows)),
                       header=EUROC_IMU_HEADER)
