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

from ..errors import XrlabError
from ._write import check_finite, open_for_write, write_lines

__all__ = ["write_realsense_imu", "write_camera_list", "camera_file_names"]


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
