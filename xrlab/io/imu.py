"""Containers for sensor streams that are not poses: :class:`ImuSeries` and :class:`FrameList`.

Both are frozen dataclasses with read-only arrays, like :class:`xrlab.core.trajectory.Trajectory`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from xrlab.core import frames as _frames
from xrlab.errors import XrlabError
from xrlab.core.trajectory import readonly_copy

__all__ = ["ImuSeries", "FrameList"]


def _readonly(a, shape_tail, what, name):
    # a private read-only copy, as Trajectory's: never alias (or freeze) the caller's array
    a = readonly_copy(a)
    if a.shape[1:] != shape_tail:
        raise XrlabError(f"{name!r}: {what} must be (N{''.join(', ' + str(s) for s in shape_tail)}), got {a.shape}")
    return a


def _check_times(t, name):
    if len(t) and not np.isfinite(t).all():
        raise XrlabError(f"{name!r}: {int((~np.isfinite(t)).sum())} non-finite timestamps; drop them when reading")
    if len(t) > 1:
        dt = np.diff(t)
        if not np.all(dt > 0):
            k = int(np.argmax(~(dt > 0)))
            raise XrlabError(
                f"{name!r}: timestamps must be strictly increasing; t[{k}]={t[k]!r} >= t[{k + 1}]={t[k + 1]!r} "
                "(readers sort and drop duplicates by policy)")


@dataclass(frozen=True, eq=False)
class ImuSeries:
    """An IMU stream: angular rate and specific force at common timestamps.

    Parameters
    ----------
    timestamps : array_like (N,)
        Seconds, float64, strictly increasing.
    gyro : array_like (N, 3)
        Angular rate, rad/s, in the sensor frame.
    accel : array_like (N, 3)
        Specific force (includes gravity reaction), m/s², in the sensor frame.
    name : str
        Label, e.g. ``"realsense"`` or ``"imu0"``.
    frame : str
        Axis convention of the sensor (``"realsense"``: x right, y down, z forward) or ``"unknown"``.
    meta : dict
        Provenance (source file, load report...).
    """

    timestamps: np.ndarray
    gyro: np.ndarray
    accel: np.ndarray
    name: str = ""
    frame: str = "unknown"
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        t = readonly_copy(np.asarray(self.timestamps, dtype=np.float64).reshape(-1))
        g = _readonly(self.gyro, (3,), "gyro", self.name)
        a = _readonly(self.accel, (3,), "accel", self.name)
        if len(g) != len(t) or len(a) != len(t):
            raise XrlabError(f"{self.name!r}: {len(t)} timestamps but gyro {g.shape}, accel {a.shape}")
        _check_times(t, self.name)
        for label, v in (("gyro", g), ("accel", a)):
            if len(v) and not np.isfinite(v).all():
                raise XrlabError(f"{self.name!r}: non-finite {label} samples; drop them when reading")
        _frames.handedness(self.frame)
        object.__setattr__(self, "timestamps", t)
        object.__setattr__(self, "gyro", g)
        object.__setattr__(self, "accel", a)
        object.__setattr__(self, "meta", dict(self.meta))

    def __len__(self):
        return len(self.timestamps)

    def __repr__(self):
        span = f"{self.timestamps[0]:.3f}..{self.timestamps[-1]:.3f} s" if len(self) else "empty"
        return f"ImuSeries({self.name!r}, n={len(self)}, {span}, frame={self.frame!r})"

    def __getitem__(self, index):
        """Slice, mask or index-array selection (an int gives a 1-sample series)."""
        if isinstance(index, (int, np.integer)):
            index = slice(index, index + 1 if index != -1 else None)
        return ImuSeries(self.timestamps[index], self.gyro[index], self.accel[index],
                         name=self.name, frame=self.frame, meta=self.meta)

    @property
    def rate(self):
        """Median sample rate, Hz (nan for fewer than two samples)."""
        return float(1.0 / np.median(np.diff(self.timestamps))) if len(self) > 1 else float("nan")

    def to_dataframe(self):
        """Columns ``t gx gy gz ax ay az`` (s, rad/s, m/s²)."""
        import pandas as pd

        return pd.DataFrame(np.column_stack([self.timestamps, self.gyro, self.accel]),
                            columns=["t", "gx", "gy", "gz", "ax", "ay", "az"])


@dataclass(frozen=True, eq=False)
class FrameList:
    """The images of one camera: timestamps and file paths.

    Parameters
    ----------
    timestamps : array_like (N,)
        Seconds, strictly increasing.
    paths : sequence of str
        Image paths exactly as written in the list file (e.g. ``./data/cam0/12.345678.png``).
    camera : str
        Camera name, e.g. ``"cam0"`` (RealSense IR left) or ``"cam1"`` (IR right).
    files : sequence of pathlib.Path, optional
        The images on disk, resolved by the reader (the collector renames ``data/`` after
        recording, so the written paths are stale; readers look in ``<list dir>/<camera>/``).
        Defaults to ``paths``.
    meta : dict
        Provenance.
    """

    timestamps: np.ndarray
    paths: tuple
    camera: str = ""
    files: tuple = None
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        t = readonly_copy(np.asarray(self.timestamps, dtype=np.float64).reshape(-1))
        paths = tuple(str(p) for p in self.paths)
        if len(paths) != len(t):
            raise XrlabError(f"camera {self.camera!r}: {len(t)} timestamps but {len(paths)} paths")
        _check_times(t, self.camera)
        files = tuple(Path(p) for p in (self.files if self.files is not None else paths))
        if len(files) != len(t):
            raise XrlabError(f"camera {self.camera!r}: {len(t)} timestamps but {len(files)} files")
        object.__setattr__(self, "timestamps", t)
        object.__setattr__(self, "paths", paths)
        object.__setattr__(self, "files", files)
        object.__setattr__(self, "meta", dict(self.meta))

    def __len__(self):
        return len(self.timestamps)

    def __repr__(self):
        span = f"{self.timestamps[0]:.3f}..{self.timestamps[-1]:.3f} s" if len(self) else "empty"
        return f"FrameList({self.camera!r}, n={len(self)}, {span})"

    def missing_files(self):
        """The resolved image files that do not exist."""
        return [f for f in self.files if not f.exists()]
