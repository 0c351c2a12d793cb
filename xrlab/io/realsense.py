"""The testbed's RealSense D435i collector: IMU CSV and camera lists (reference-testbed.md §1.4).

``sensor/imu/data.csv``
    no header, comma separated ``t,gx,gy,gz,ax,ay,az``, 6 decimals, t in **seconds** (host clock),
    gyro rad/s, accel m/s², RealSense axes (x right, y down, z forward: frame ``"realsense"``).
``sensor/cam0.csv`` / ``cam1.csv``
    no header, single space: ``t ./data/cam0/<t %.6f>.png`` (t with 6 decimals). cam0 = IR left,
    cam1 = IR right; images are 8-bit grey 640x480 PNGs in ``sensor/cam0/``.
"""

from __future__ import annotations

import numpy as np

from pathlib import Path

from xrlab.errors import XrlabError
from xrlab.io._common import keep_rows, make_imu, reader_meta
from xrlab.io._text import parse_table
from xrlab.io._write import check_finite, open_for_write, write_lines
from xrlab.io.imu import FrameList

__all__ = ["read_realsense_imu", "read_camera_list", "write_realsense_imu", "write_camera_list",
           "camera_file_names"]


def read_realsense_imu(path, *, name="realsense", frame="realsense", on_bad_lines="raise"):
    """Read the collector's ``imu/data.csv``: ``t,gx,gy,gz,ax,ay,az`` (s, rad/s, m/s²), no header.

    An optional header line is tolerated. Frame ``"realsense"`` (x right, y down, z forward).
    Policies as every reader (see :mod:`xrlab.io._text`, :mod:`xrlab.io._common`).

    Returns
    -------
    (ImuSeries, LoadReport)
    """
    fmt = "realsense-imu"
    expect = "t, gx, gy, gz, ax, ay, az"
    tab = parse_table(path, fmt, ncols=7, sep=",", on_bad_lines=on_bad_lines, expect=expect)
    v = tab.values
    return make_imu(tab.lines.path, fmt, v[:, 0], v[:, 1:4], v[:, 4:7], tab.line_no, tab.report, name=name,
                    frame=frame, expect=expect)


def read_camera_list(path, *, camera=None, image_dir=None, on_bad_lines="raise"):
    """Read a camera list (``sensor/cam0.csv``): ``t <image path>`` per line, single space.

    Parameters
    ----------
    camera : str, optional
        Camera name (default: the file stem, e.g. ``"cam0"``).
    image_dir : path, optional
        Where the images are. Default ``<list dir>/<camera>/``: the paths written by the
        collector (``./data/cam0/...``) go stale when it renames ``data/``, so only the file
        name is kept and joined to this folder. Existence is not checked
        (:meth:`FrameList.missing_files`).

    Returns
    -------
    (FrameList, LoadReport)
    """
    fmt = "camera-list"
    tab = parse_table(path, fmt, ncols=2, sep=None, text_cols=(1,), on_bad_lines=on_bad_lines,
                      expect="t ./data/cam0/<t>.png")
    rep = tab.report
    t = tab.values[:, 0]
    idx = keep_rows(tab.lines.path, t, tab.line_no, rep, "t ./data/cam0/<t>.png")
    p = Path(tab.lines.path)
    cam = p.stem if camera is None else str(camera)
    folder = Path(image_dir) if image_dir is not None else p.parent / cam
    paths = [tab.text[1][k] for k in idx]
    files = [folder / Path(s.replace("\\", "/")).name for s in paths]
    meta = reader_meta(p, fmt, rep, {"image_dir": str(folder)})
    return FrameList(t[idx], paths, camera=cam, files=files, meta=meta), rep


def write_realsense_imu(path, imu):
    """Write an :class:`~xrlab.io.imu.ImuSeries` as the collector's ``imu/data.csv``.

    Every value is printed with 6 decimals (``%.6f``), t in seconds. Returns the path.
    """
    a = np.column_stack([imu.timestamps, imu.gyro, imu.accel])
    p = open_for_write(path)
    with open(p, "w", encoding="utf-8", newline="\n") as f:
        if len(a):
            np.savetxt(f, a, fmt="%.6f", delimiter=",")
    return p


def camera_file_names(times):
    """The collector's image file names ``<t %.6f>.png`` for times in seconds."""
    t = check_finite(np.asarray(times, dtype=np.float64).reshape(-1), "times", "camera_file_names")
    return [f"{x:.6f}.png" for x in t.tolist()]


def write_camera_list(path, times, image_dir_name="cam0"):
    """Write a camera list (``sensor/cam0.csv``): ``t ./data/<image_dir_name>/<t %.6f>.png``.

    Parameters
    ----------
    path : str or os.PathLike
        Output file; parent folders are created.
    times : array_like (N,)
        Frame timestamps, seconds, strictly increasing, distinct at 1 µs (the file names).
    image_dir_name : str
        ``"cam0"`` or ``"cam1"``.

    Returns
    -------
    list of str
        The PNG file names (``"<t %.6f>.png"``), in order, for the caller to write the images to
        ``<sensor dir>/<image_dir_name>/``.
    """
    names = camera_file_names(times)
    if len(set(names)) != len(names):
        raise XrlabError("write_camera_list: two frame times round to the same microsecond (same PNG name)")
    write_lines(path, (f"{n[:-4]} ./data/{image_dir_name}/{n}" for n in names))
    return names
