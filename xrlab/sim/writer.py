"""Write a simulated recording in the authors' folder layout, with xrlab's io writers only.

``<root>/<recording>/data0/``::

    gt/<Device>_<YYYY-mm-dd_HH-MM-SS>.csv   Vicon logger (TUM bytes, Vicon world)   io.write_vicon_csv
    gt/gt_ORB.csv                           AVP mocap + ORB lever arm (TUM)          io.write_tum
    xr/AppleVisionPro_<Y_m_d_H_M_S>.csv     AVP app (ARKit, header, spaces)          io.write_arkit_csv
    xr/<Device>_<yyyy_MM_dd_HH_mm>.csv      Unity apps (left-handed, header, commas) io.write_unity_csv
    xr/ORB_traj.csv, xr/ORB_log.csv         ORB3 (TrackMode == 2 rows / all rows)     io.write_tum, io.write_orb_log
    sensor/imu/data.csv                     RealSense IMU                            io.write_realsense_imu
    sensor/cam0.csv, sensor/cam1.csv        camera lists (every frame)               io.write_camera_list
    sensor/cam0/<t>.png, sensor/cam1/<t>.png  the rendered frames (see ``frames``)
    truth.json                              what produced it (tests and "did we recover it" cells)

File-name times: the Vicon logger names its file by its start (UTC here, so the dataset does
not depend on the machine's time zone); the AVP upload server by the upload time
(``%Y_%m_%d_%H_%M_%S``); the Unity apps by the minute they save (``yyyy_MM_dd_HH_mm``).

The camera lists name every captured frame, as the collector does (its paths go stale anyway
when it renames ``data/``); the PNGs exist for the frames the ``frames`` mode rendered
(truth.json ``realsense.frames_rendered``; :meth:`xrlab.io.FrameList.missing_files` tells which).
``sensor/timestamp.txt`` is not written: how the authors made it (and its units) is not in
their repository, and ORB-SLAM3 is not run here.
"""

from __future__ import annotations

import json
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from xrlab import io

__all__ = ["write_recording"]


def _stamp(epoch, fmt):
    return datetime.fromtimestamp(epoch, tz=timezone.utc).strftime(fmt)


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (np.floating,)):
        return float(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.bool_,)):
        return bool(x)
    return x


def write_recording(rec, root):
    """Write ``rec`` (:class:`xrlab.sim.testbed.SimulatedRecording`) under ``root``; returns the trial folder.

    PNG frames are not written here: :func:`xrlab.sim.testbed.simulate_recording` writes them
    while rendering (pass ``image_dir``).
    """
    spec = rec.spec
    trial = Path(root) / spec.name / "data0"
    gt_dir, xr_dir, sensor_dir = trial / "gt", trial / "xr", trial / "sensor"
    t_log = _stamp(spec.epoch, "%Y-%m-%d_%H-%M-%S")
    duration = rec.truth["duration_s"]
    files = {}
    for dev, traj in rec.gt.items():
        p = io.write_vicon_csv(gt_dir / f"{traj.name}_{t_log}.csv", traj)
        files[f"gt:{dev}"] = str(p.relative_to(trial))
    for dev, traj in rec.xr.items():
        if traj.frame == "arkit":
            p = io.write_arkit_csv(xr_dir / f"{traj.name}_{_stamp(spec.epoch + duration + 17.0, '%Y_%m_%d_%H_%M_%S')}.csv",
                                   traj)
        else:
            p = io.write_unity_csv(xr_dir / f"{traj.name}_{_stamp(spec.epoch + duration + 9.0, '%Y_%m_%d_%H_%M')}.csv",
                                   traj)
        files[f"xr:{dev}"] = str(p.relative_to(trial))
    s = rec.sensors
    if s is not None:
        io.write_tum(gt_dir / "gt_ORB.csv", s.gt_orb)
        io.write_tum(xr_dir / "ORB_traj.csv", s.orb_traj)
        io.write_orb_log(xr_dir / "ORB_log.csv", s.orb_log)
        io.write_realsense_imu(sensor_dir / "imu" / "data.csv", s.imu)
        for cam in ("cam0", "cam1"):
            io.write_camera_list(sensor_dir / f"{cam}.csv", s.cam_times, cam)
    truth = dict(rec.truth)
    truth["files"] = files
    (trial / "truth.json").write_text(json.dumps(_jsonable(truth), indent=1) + "\n", encoding="utf-8")
    return trial
