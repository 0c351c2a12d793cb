"""Inject XR tracking effects with known truth, for the measures of :mod:`xrlab.core.xr_measures`.

- :func:`head_motion_with_still`: a rotation-rich head motion (the calibration motion of
  :mod:`xrlab.sim.motion`, Vicon world, z up) that stops for given still periods;
- :func:`inject_jitter`: white position and orientation noise of a given 3-D RMS, where asked;
- :func:`inject_drift`: a position error growing at a given rate (m/min) along a direction and a
  heading error growing at a given rate (deg/min) about the up axis;
- :func:`inject_latency`: a device trajectory that reports the reference pose of ``lag(t)``
  seconds ago on a clock ``clock_offset_s`` behind (``t_ref = t_dev + clock_offset_s``), with
  :func:`lag_ramp` for a lag ramping linearly over the recording;
- :func:`inject_stated_covariance`: an estimate whose errors are drawn from the covariance it
  states (``columns["covariance"]``), for :func:`xrlab.core.consistency.nees`.

All return new :class:`~xrlab.core.trajectory.Trajectory` objects; seconds, metres, degrees.
"""

from __future__ import annotations

import numpy as np

from xrlab.core.rotations import quat_from_matrix
from xrlab.core.trajectory import Trajectory
from xrlab.sim.motion import make_motion

__all__ = ["head_motion_with_still", "inject_jitter", "inject_drift", "inject_latency", "lag_ramp",
           "inject_stated_covariance"]


def _rotvec_matrices(rv):
    from scipy.spatial.transform import Rotation

    return Rotation.from_rotvec(rv).as_matrix()


def head_motion_with_still(duration_s, rate_hz, *, still=(), seed=0, name="ref"):
    """The calibration head motion sampled at ``rate_hz`` for ``duration_s``, frozen during
    each ``(t0, t1)`` in ``still`` (the motion's clock stops there and resumes after).

    Returns a ``vicon``-frame Trajectory, timestamps from 0.
    """
    rng = np.random.default_rng(seed)
    motion = make_motion("calibrate", 50, rng)
    t = np.arange(0.0, duration_s, 1.0 / rate_hz)
    tau = t.copy()
    for t0, t1 in sorted(still):   # motion time: stops during [t0, t1]
        tau = np.where(t >= t1, tau - (t1 - t0), np.where(t > t0, tau - (t - t0), tau))
    p, R = motion.pose(tau)
    return Trajectory(t, p, quat_from_matrix(R), name=name, frame="vicon")


def _mask(traj, where):
    if where is None:
        return np.ones(len(traj), bool)
    if callable(where):
        return np.asarray(where(traj.timestamps), bool)
    m = np.zeros(len(traj), bool)
    for t0, t1 in where:
        m |= (traj.timestamps >= t0) & (traj.timestamps <= t1)
    return m


def inject_jitter(traj, *, rms_m=0.0, rms_deg=0.0, where=None, seed=0):
    """``traj`` with white noise of 3-D RMS ``rms_m`` on the positions (``rms_m / sqrt 3`` per
    axis) and ``rms_deg`` on the orientations (a body-frame rotation vector with
    ``rms_deg / sqrt 3`` per axis), on the poses inside ``where`` (a list of ``(t0, t1)``, a
    function of the timestamps, or None for all)."""
    rng = np.random.default_rng(seed)
    m = _mask(traj, where)
    k = int(m.sum())
    p = traj.positions.copy()
    p[m] += rng.normal(0.0, rms_m / np.sqrt(3.0), (k, 3))
    R = traj.rotation_matrices()
    rv = rng.normal(0.0, np.deg2rad(rms_deg) / np.sqrt(3.0), (k, 3))
    R[m] = R[m] @ _rotvec_matrices(rv)
    return traj.replace(positions=p, orientations=quat_from_matrix(R))


def inject_drift(traj, *, m_per_min=0.0, direction=(1.0, 0.0, 0.0), deg_per_min=0.0, up=(0.0, 0.0, 1.0),
                 t0=None, where=None):
    """``traj`` with an error growing linearly in time from ``t0`` (default the first pose):
    position ``+ m_per_min * (t - t0) / 60 * direction`` and orientation rotated in the world
    about ``up`` by ``deg_per_min * (t - t0) / 60``. With ``where`` (as in :func:`inject_jitter`)
    the error grows only inside those poses and holds its value elsewhere."""
    t = traj.timestamps
    t0 = t[0] if t0 is None else float(t0)
    m = _mask(traj, where)
    # drifting time: the steps that end inside `where` after t0
    clock = np.cumsum(np.where(m & (t > t0), np.diff(t, prepend=t[0]), 0.0))
    d = np.asarray(direction, float)
    d = d / np.linalg.norm(d)
    u = np.asarray(up, float)
    u = u / np.linalg.norm(u)
    p = traj.positions + (m_per_min * clock / 60.0)[:, None] * d
    ang = np.deg2rad(deg_per_min) * clock / 60.0
    R = _rotvec_matrices(ang[:, None] * u) @ traj.rotation_matrices()
    return traj.replace(positions=p, orientations=quat_from_matrix(R))


def lag_ramp(t, start_s, end_s, t_start, t_end):
    """A lag (s) going linearly from ``start_s`` at ``t_start`` to ``end_s`` at ``t_end``, held
    outside that interval."""
    f = np.clip((np.asarray(t, float) - t_start) / (t_end - t_start), 0.0, 1.0)
    return start_s + (end_s - start_s) * f


def inject_latency(ref, lag, *, clock_offset_s=0.0, rate_hz=None, name="dev"):
    """A device trajectory that, at device time ``t``, reports the reference pose at
    ``t + clock_offset_s - lag(t)`` (so ``t_ref = t_dev + clock_offset_s`` and the device is
    ``lag`` seconds late).

    Parameters
    ----------
    ref : Trajectory
    lag : float or callable
        Seconds, or a function of the device time (e.g. ``lambda t: lag_ramp(t, 0.02, 0.06, a, b)``).
    clock_offset_s : float
    rate_hz : float, optional
        Device sampling rate (default: the reference's timestamps minus the clock offset).

    Returns
    -------
    Trajectory
        Only device times whose source time lies inside ``ref`` are kept.
    """
    if rate_hz is None:
        td = ref.timestamps - clock_offset_s
    else:
        td = np.arange(ref.timestamps[0] - clock_offset_s, ref.timestamps[-1] - clock_offset_s, 1.0 / rate_hz)
    lag_v = lag(td) if callable(lag) else np.full(len(td), float(lag))
    src = td + clock_offset_s - lag_v
    ok = ref.interpolation_mask(src)
    moved = ref.interpolate(src[ok])
    return Trajectory(td[ok], moved.positions, moved.orientations, name=name, frame=ref.frame)


def inject_stated_covariance(traj, *, position_sd_m=(0.01, 0.01, 0.01), orientation_sd_rad=(0.01, 0.01, 0.01),
                             orientation_error="body", seed=0, name="est"):
    """``traj`` with errors drawn from a stated, diagonal per-pose covariance, which the result
    carries as ``columns["covariance"]`` ``(N, 6, 6)`` (order x y z rx ry rz, m² and rad²).

    The position error is in the world frame (``p_true = p_est + e_p``); the orientation error
    in the body frame, ``R_true = R_est Exp(e_R)`` (``orientation_error="body"``, OpenVINS'
    convention) or the world frame, ``R_true = Exp(e_R) R_est`` (``"world"``); see
    :mod:`xrlab.core.consistency`. ``*_sd`` are the standard deviations per axis.
    """
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(seed)
    n = len(traj)
    sp, sr = np.asarray(position_sd_m, float), np.asarray(orientation_sd_rad, float)
    e_p = rng.normal(size=(n, 3)) * sp
    e_r = rng.normal(size=(n, 3)) * sr
    R_true = Rotation.from_quat(traj.orientations)
    R_est = R_true * Rotation.from_rotvec(-e_r) if orientation_error == "body" else Rotation.from_rotvec(-e_r) * R_true
    cov = np.zeros((n, 6, 6))
    cov[:, :3, :3] = np.diag(sp ** 2)
    cov[:, 3:, 3:] = np.diag(sr ** 2)
    return Trajectory(traj.timestamps, traj.positions - e_p, R_est.as_quat(), name=name, frame=traj.frame,
                      columns={"covariance": cov})
