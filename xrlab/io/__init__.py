"""Reading and writing trajectories, IMU streams and camera lists in the formats of the
testbed and of common tools, with a :class:`LoadReport` of what was kept and refused.

Every format reader returns ``(data, LoadReport)``; the report accounts for every line of the
file (``lines_total == data_lines_kept + header + comment + blank + refused_total``) and is also
in ``data.meta["load_report"]``. Bad input raises :class:`~xrlab.errors.FormatError` (path, line,
fix), never a bare ``ValueError``/``IndexError``. The shared policies (BOM, CRLF, NaN, duplicate
and unsorted stamps, truncated last line, junk after the data, decimal commas) are documented in
:mod:`xrlab.io._text` and :mod:`xrlab.io._common`.

Per-pose values beside the pose (Aria MPS ``quality_score`` and velocities, the covariance of
ROS ``PoseWithCovarianceStamped``/``Odometry`` messages and of ov_eval files) are kept in
``traj.columns`` (:class:`~xrlab.core.trajectory.Trajectory`).

Frames: ``vicon`` files -> ``"vicon"``; ``arkit`` -> ``"arkit"``; ``unity``/``unity-ticks`` ->
``"unity"``; ``realsense-imu`` -> ``"realsense"``; everything else ``"unknown"`` unless ``frame=``
is passed. No reader converts between conventions (see :mod:`xrlab.core.frames`).

Examples
--------
>>> from xrlab import io                                    # doctest: +SKIP
>>> traj = io.read("gt/AppleVisionPro_2025.csv")            # doctest: +SKIP
>>> print(traj.meta["load_report"])                         # doctest: +SKIP
"""

from __future__ import annotations

import inspect

from xrlab.core import checks
from xrlab.errors import XrlabError
from xrlab.io.aria import read_aria_mps
from xrlab.io.dataset import Recording, discover, recordings_table  # noqa: F401
from xrlab.io.detect import FORMATS, TRAJECTORY_FORMATS, detect_format
from xrlab.io.euroc import read_euroc_gt, read_euroc_imu, read_euroc_leica, write_euroc_gt, write_euroc_imu
from xrlab.io.imu import FrameList, ImuSeries
from xrlab.io.named_csv import read_named_csv
from xrlab.io.ov_eval import read_ov_eval, write_ov_eval
from xrlab.io.orb import ORB_LOG_COLUMNS, OrbLog, read_orb_log, write_orb_log
from xrlab.io.realsense import (
    camera_file_names,
    read_camera_list,
    read_realsense_imu,
    write_camera_list,
    write_realsense_imu,
)
from xrlab.io.report import LoadReport
from xrlab.io.rosbag import bag_topics, read_bag, read_bag_tf, write_bag
from xrlab.io.tum import read_kitti, read_tum, read_vicon_csv, write_kitti, write_tum, write_vicon_csv
from xrlab.io.xr_logs import (
    read_arkit_csv,
    read_unity_csv,
    read_unity_ticks,
    write_arkit_csv,
    write_unity_csv,
    write_unity_ticks,
)

__all__ = [
    # containers and reports
    "LoadReport", "ImuSeries", "FrameList", "OrbLog", "ORB_LOG_COLUMNS", "FORMATS", "TRAJECTORY_FORMATS",
    # generic entry points
    "read", "read_with_report", "detect_format", "read_imu", "read_camera_list", "read_orb_log",
    # per-format readers
    "read_tum", "read_vicon_csv", "read_kitti", "read_euroc_gt", "read_euroc_imu", "read_euroc_leica",
    "read_arkit_csv", "read_unity_csv", "read_unity_ticks", "read_named_csv", "read_realsense_imu",
    "read_bag", "read_bag_tf", "bag_topics", "read_aria_mps", "read_ov_eval",
    # writers
    "write_tum", "write_vicon_csv", "write_kitti", "write_arkit_csv", "write_unity_csv", "write_unity_ticks",
    "write_euroc_gt", "write_euroc_imu", "write_realsense_imu", "write_camera_list", "camera_file_names",
    "write_orb_log", "write_bag", "write_ov_eval",
    # dataset layout
    "discover", "recordings_table", "Recording",
]


def _orb_traj(path, **kw):
    log, rep = read_orb_log(path, **kw)
    return log.trajectory, rep


_TRAJ_READERS = {
    "tum": read_tum, "vicon": read_vicon_csv, "kitti": read_kitti, "euroc": read_euroc_gt,
    "euroc-leica": read_euroc_leica, "arkit": read_arkit_csv, "unity": read_unity_csv,
    "unity-ticks": read_unity_ticks, "csv": read_named_csv, "bag": read_bag, "orb-log": (_orb_traj, read_orb_log),
    "aria": read_aria_mps, "ov-eval": read_ov_eval,
}
_IMU_READERS = {"euroc-imu": read_euroc_imu, "realsense-imu": read_realsense_imu}


def _call(fn, sig_fn, path, fmt, options):
    params = inspect.signature(sig_fn).parameters
    allowed = [k for k, v in params.items() if v.kind == v.KEYWORD_ONLY and not k.startswith("_")]
    bad = sorted(set(options) - set(allowed))
    if bad:
        raise XrlabError(f"format {fmt!r} takes no option{'s' if len(bad) > 1 else ''} {', '.join(bad)}; "
                         f"options: {', '.join(allowed)}")
    return fn(path, **options)


def _resolve(path, format, table, kind):
    reason = f"format={format!r} given"
    if format == "auto":
        format, reason = detect_format(path)
    if format not in table:
        other = {"euroc-imu": "read_imu", "realsense-imu": "read_imu", "camera-list": "read_camera_list"}
        hint = f"; use xrlab.io.{other[format]}()" if format in other else ""
        raise XrlabError(f"{path}: format {format!r} ({reason}) is not a {kind} format{hint}; "
                         f"{kind} formats: {', '.join(table)}")
    return format, reason


def read_with_report(path, format="auto", **options):
    """Read a trajectory file of any supported format.

    Parameters
    ----------
    path : str or os.PathLike
    format : str
        One of :data:`TRAJECTORY_FORMATS`, or ``"auto"`` (:func:`detect_format`).
    **options
        Passed to the format's reader (``name=``, ``frame=``, ``on_bad_lines=``, ``topic=``...);
        an option the reader does not take raises :class:`~xrlab.errors.XrlabError`.

    Returns
    -------
    (Trajectory, LoadReport)
        ``meta`` holds ``"load_report"``, ``"source"``, ``"format"`` and ``"format_reason"``.
    """
    checks.path(path, "path")
    fmt, reason = _resolve(path, format, _TRAJ_READERS, "trajectory")
    fn = _TRAJ_READERS[fmt]
    fn, sig = fn if isinstance(fn, tuple) else (fn, fn)
    traj, rep = _call(fn, sig, path, fmt, options)
    # traj was just built by the reader and owns its meta (Trajectory copies it); these keys do
    # not enter validation, so they are set in place rather than by re-validating replace(meta=)
    traj.meta.update(load_report=rep, source=str(path), format=fmt, format_reason=reason)
    return traj, rep


def read(path, format="auto", **options):
    """Read a trajectory file; like :func:`read_with_report` but returns only the Trajectory
    (the report is ``traj.meta["load_report"]``)."""
    return read_with_report(path, format, **options)[0]


def read_imu(path, format="auto", **options):
    """Read an IMU CSV (``euroc-imu`` or ``realsense-imu``; ``"auto"`` detects).

    Returns
    -------
    (ImuSeries, LoadReport)
    """
    fmt, reason = _resolve(path, format, _IMU_READERS, "IMU")
    imu, rep = _call(_IMU_READERS[fmt], _IMU_READERS[fmt], path, fmt, options)
    imu.meta["format_reason"] = reason
    return imu, rep
