"""Simulated calibration runs with a known extrinsic, world transform and clock offset.

A calibration run is a slow, smooth head-like motion recorded twice: by a reference (motion
capture: the marker rigid body ``M`` in the mocap world ``W'``) and by the device itself (its
frame ``D`` in its own world ``W``). The two are tied by

    T_W'M(t_dev + offset) @ X = Y @ T_WD(t_dev)

with ``X = T_MD`` (the device pose in the marker frame; its translation is the lever arm),
``Y = T_W'W`` (the device world in the mocap world) and the clock offset
``t_reference = t_device + offset``. :func:`simulate_calibration_run` returns both recordings
and the truth, so tests and benchmarks can check an estimator against it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from xrlab.errors import XrlabError
from xrlab.analysis.paper import AUTHORS_LEVER_ARMS_M
from xrlab.core.rotations import invert_poses, pose_matrix
from xrlab.core.trajectory import Trajectory

__all__ = ["SimulatedCalibrationRun", "simulate_calibration_run", "rigid", "MQ3_LEVER_ARM_M"]

#: the authors' hard-coded MetaQuest3 lever arm (reference-testbed.md 3.6), metres, marker frame
MQ3_LEVER_ARM_M = AUTHORS_LEVER_ARMS_M["MQ3"]


def rigid(rotvec_deg=(0.0, 0.0, 0.0), translation=(0.0, 0.0, 0.0)):
    """A 4x4 rigid transform from a rotation vector (degrees, axis * angle) and a translation (m)."""
    R = Rotation.from_rotvec(np.radians(np.asarray(rotvec_deg, dtype=float))).as_matrix()
    return pose_matrix(R, np.asarray(translation, dtype=float))


@dataclass(frozen=True)
class SimulatedCalibrationRun:
    """A simulated calibration recording and its truth.

    Attributes
    ----------
    reference : Trajectory
        Marker rigid-body poses ``T_W'M`` on the reference clock (s), with noise.
    device : Trajectory
        Device poses ``T_WD`` in the device's own world, on the device clock (s), with noise.
    extrinsic : ndarray (4, 4)
        True ``X = T_MD``; ``extrinsic[:3, 3]`` is the lever arm (m, marker frame).
    world : ndarray (4, 4)
        True ``Y = T_W'W``.
    time_offset_s : float
        True offset, ``t_reference = t_device + time_offset_s``.
    """

    reference: Trajectory
    device: Trajectory
    extrinsic: np.ndarray
    world: np.ndarray
    time_offset_s: float

    @property
    def lever_arm_m(self):
        """True lever arm (m): the device origin in the marker frame."""
        return self.extrinsic[:3, 3].copy()


def _head_motion(t, motion, spec):
    """Positions (N, 3) m and rotations of a smooth head-like motion at ``t`` (s); ``motion``
    (``"head"``, ``"yaw"`` or ``"translation"``) is checked by :func:`simulate_calibration_run`.

    ``spec`` holds per-axis sums of sinusoids with random (incommensurate) frequencies between
    0.04 and 0.3 Hz, so the motion does not repeat within a run (a periodic motion makes clock
    offsets ambiguous). RMS amplitudes: positions 0.2 m horizontally, 0.06 m vertically; yaw
    25 deg, pitch 12 deg, roll 8 deg.
    """
    t = np.asarray(t, dtype=float)[:, None, None]
    f, a, ph = spec

    def sums(k):
        return np.sum(a[k] * np.sin(2 * np.pi * f[k] * t + ph[k]), axis=-1)  # (N, 3)

    pos = np.array([0.0, 1.6, 0.0]) + sums(0)
    ang = sums(1)  # degrees about y (yaw), x (pitch), z (roll)
    if motion == "yaw":  # single-axis rotation (degenerate for the hand-eye rotation)
        ang[:, 1:] = 0.0
    elif motion == "translation":  # no rotation at all
        ang = np.zeros_like(ang)
    R = Rotation.from_euler("YXZ", ang, degrees=True)
    return pos, R


def _motion_spec(rng, n_terms=5):
    f = rng.uniform(0.04, 0.3, (2, 3, n_terms))
    w = rng.uniform(0.5, 1.0, (2, 3, n_terms)) / f  # slower terms larger, as in head motion
    w /= np.sqrt(np.sum(w ** 2, axis=-1, keepdims=True) / 2)  # unit RMS per axis
    scale = np.array([[0.2, 0.06, 0.2], [25.0, 12.0, 8.0]])[:, :, None]
    return f, w * scale, rng.uniform(0, 2 * np.pi, (2, 3, n_terms))


def _noisy(rng, pos, rot, sigma_m, sigma_rad):
    p = pos + rng.normal(0.0, sigma_m, pos.shape) if sigma_m else pos
    if sigma_rad:
        rot = Rotation.from_rotvec(rng.normal(0.0, sigma_rad, (len(pos), 3))) * rot
    return p, rot


def simulate_calibration_run(
    *,
    duration_s=60.0,
    ref_rate_hz=100.0,
    dev_rate_hz=72.0,
    extrinsic=None,
    world=None,
    time_offset_s=0.0,
    ref_noise_m=3e-4,
    ref_noise_deg=0.03,
    dev_noise_m=5e-4,
    dev_noise_deg=0.05,
    dev_jitter_s=1e-3,
    motion="head",
    seed=0,
):
    """Simulate one calibration run with known ``X``, ``Y`` and clock offset.

    Parameters
    ----------
    duration_s : float
        Length of the device recording, seconds. The reference covers it with 1 s to spare.
    ref_rate_hz, dev_rate_hz : float
        Sample rates (mocap typically 100 Hz; headsets 72-90 Hz).
    extrinsic : (4, 4) array, optional
        ``X = T_MD``. Default: the MQ3 lever arm :data:`MQ3_LEVER_ARM_M` with a 12 degree rotation.
    world : (4, 4) array, optional
        ``Y = T_W'W``. Default: a yaw of 70 degrees, a tilt of 3 degrees and (1.2, -0.4, 0.1) m.
    time_offset_s : float
        ``t_reference = t_device + time_offset_s``.
    ref_noise_m, ref_noise_deg, dev_noise_m, dev_noise_deg : float
        White noise on positions (m, per axis) and orientations (degrees, per axis).
    dev_jitter_s : float
        Uniform jitter (s, +-) of the device timestamps around its nominal rate.
    motion : {"head", "yaw", "translation"}
        ``"head"`` rotates about all three axes; ``"yaw"`` about one axis only; ``"translation"``
        not at all (the last two are the degenerate cases a calibration must refuse).
    seed : int
        Seed of the noise and the motion phases.

    Returns
    -------
    SimulatedCalibrationRun
    """
    if motion not in ("head", "yaw", "translation"):
        raise XrlabError(f"unknown motion {motion!r}; use 'head', 'yaw' or 'translation'")
    rng = np.random.default_rng(seed)
    spec = _motion_spec(rng)
    X = rigid((4.0, -10.0, 6.0), MQ3_LEVER_ARM_M) if extrinsic is None else np.asarray(extrinsic, float)
    Y = rigid((3.0, 70.0, 0.0), (1.2, -0.4, 0.1)) if world is None else np.asarray(world, float)

    # device clock: nominal rate with jitter; reference clock covers it (+-1 s) after the offset
    n_dev = int(duration_s * dev_rate_hz)
    t_dev = 5.0 + np.arange(n_dev) / dev_rate_hz + rng.uniform(-dev_jitter_s, dev_jitter_s, n_dev)
    t_dev = np.maximum.accumulate(t_dev + np.arange(n_dev) * 1e-9)
    t0 = t_dev[0] + time_offset_s - 1.0
    t_ref = t0 + np.arange(int((duration_s + 2.0) * ref_rate_hz)) / ref_rate_hz

    # reference: the marker pose at reference time
    p, rot = _head_motion(t_ref, motion, spec)
    p_m, rot_m = _noisy(rng, p, rot, ref_noise_m, np.radians(ref_noise_deg))
    ref = Trajectory(t_ref, p_m, rot_m.as_quat(), name="mocap", frame="unknown", meta={"simulated": True})

    # device: T_WD(t_dev) = Y^-1 T_W'M(t_dev + offset) X, then noise in its own world
    p, rot = _head_motion(t_dev + time_offset_s, motion, spec)
    T_m = np.zeros((n_dev, 4, 4))
    T_m[:, :3, :3] = rot.as_matrix()
    T_m[:, :3, 3] = p
    T_m[:, 3, 3] = 1.0
    T_d = invert_poses(Y) @ T_m @ X
    p_d, rot_d = _noisy(rng, T_d[:, :3, 3], Rotation.from_matrix(T_d[:, :3, :3]), dev_noise_m, np.radians(dev_noise_deg))
    dev = Trajectory(t_dev, p_d, rot_d.as_quat(), name="device", frame="unknown", meta={"simulated": True})
    return SimulatedCalibrationRun(ref, dev, X, Y, float(time_offset_s))
