"""One simulated XR device: its frame clock, its tracking estimate, its world frame and its log.

Frame times. The AVP app sleeps 11.111 ms between captures plus the capture itself, so it
logs at about 87.7 Hz (``rate_hz``) with ``period_jitter_s`` of jitter; the Unity apps log once
per rendered frame at the render rate (MQ3 72 Hz, HL2 / ML2 / XR2U 60 Hz), occasionally
dropping a frame (``drop_prob``: that interval doubles).

Pose. The pose logged for a frame captured at true time ``t`` is the device's true pose at
``t - latency_s`` (HL2 lags, paper §5.1; MQ3's prediction slightly overshoots, a negative
latency), corrupted by :func:`xrlab.sim.tracking.simulate_tracking`, and expressed in the
device's own world: gravity-aligned, origin and heading at the device's session start (before
the recording), in the device's convention -- ARKit (right-handed, y up, -z forward) for the
AVP, Unity (left-handed, y up, +z forward) for the others, with body axes in the same convention.

Timestamp. ``t_written = t + r(t)`` where ``r`` is the residual the sync protocol left
(:mod:`xrlab.sim.clocks`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from xrlab.core.frames import convert_pq
from xrlab.core.rotations import quat_from_matrix
from xrlab.core.trajectory import Trajectory
from xrlab.sim.features import visibility
from xrlab.sim.tracking import simulate_tracking

__all__ = ["frame_times", "simulate_device", "DeviceRun"]


def frame_times(t_start, t_end, rate_hz, period_jitter_s, drop_prob, rng):
    """Capture times (s) of a logging loop between ``t_start`` and ``t_end``."""
    n = int((t_end - t_start) * rate_hz * 1.02) + 10
    per = 1.0 / rate_hz + rng.normal(0.0, period_jitter_s, n)
    per = np.maximum(per, 0.25 / rate_hz)
    if drop_prob > 0:
        per = per + (rng.uniform(0, 1, n) < drop_prob) / rate_hz
    t = t_start + rng.uniform(0, 1.0 / rate_hz) + np.concatenate([[0.0], np.cumsum(per[:-1])])
    return t[t <= t_end]


@dataclass(frozen=True)
class DeviceRun:
    """A simulated device log and what produced it."""

    traj: Trajectory        # as written: epoch timestamps on the mocap clock, device world, file convention
    t_capture: np.ndarray   # true capture times, trial clock (s)
    q: np.ndarray           # feature visibility per frame
    lost: np.ndarray        # dead-reckoning frames
    truth: dict
    noise: object = None    # xrlab.sim.tracking.TrackingNoise of the position error


def _yaw_matrix(psi):
    c, s = np.cos(psi), np.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def simulate_device(dev, name, motion, T_HD, env, prof, clock, rng, *, t_start, t_end, epoch,
                    shared=None, drift_scale=1.0, feature_rate_hz=10.0, view=None):
    """Simulate the log of device ``dev`` for one recording.

    Parameters
    ----------
    dev : str
        Device id (``"AVP"``, ``"MQ3"``...).
    name : str
        File / object name (``"AppleVisionPro"``...).
    motion : HeadMotion
    T_HD : (4, 4)
        Device centre and axes in the head frame (internal axes: x fwd, y left, z up).
    env : str
        ``"featurerich"`` or ``"featureless"``.
    prof : dict
        The device profile.
    clock : ClockModel
        The device's sync residual.
    rng : numpy.random.Generator
    t_start, t_end : float
        Logging interval on the trial clock, s.
    epoch : float
        Mocap epoch of trial time 0, s.
    shared : callable, optional
        ``shared(t) -> (N, 3)`` error shared with another device (case study), m.
    drift_scale : float
        Scale of the device's own drift (the case study moves part of it into ``shared``).
    view : xrlab.sim.sensors.ForwardView, optional
        The forward view of the recording's RealSense (scenario recordings): its texture
        ``u = N / (N + view_kp_half)`` enters the visibility that drives the jitter as
        ``q_local = q_cones^(1 - w) u^w`` with ``w = view_weight`` (profile; 0 or no view: the
        cones alone). The drift keeps ``q_cones``: the map holds on to features all around.
    """
    t_cap = frame_times(t_start, t_end, prof["rate_hz"], prof["period_jitter_s"],
                        prof["drop_prob"], rng)
    lat = float(prof["latency_s"])
    kin = motion.kinematics(t_cap - lat, T_HD)
    R_head = kin.R @ T_HD[:3, :3].T
    q = visibility(kin.p, R_head, kin.angular_speed, prof["cameras"], env, n_half=prof["n_half"],
                   omega_blur=prof["omega_blur"], blur_featureless=prof["blur_featureless"],
                   step=max(1, int(round(prof["rate_hz"] / feature_rate_hz))))
    w_view = float(prof["view_weight"])
    if view is not None and w_view > 0:
        # the headset's forward cameras look where the RealSense on the same helmet looks: the
        # texture and blur of that view weigh in with the count in the device's own cones
        u = np.clip(view.texture(t_cap - lat, prof["view_kp_half"]), 1e-3, 1.0)
        q_local = q ** (1.0 - w_view) * u ** w_view
    else:
        q_local = q
    sh = shared(t_cap - lat) if shared is not None else None
    body = motion.kinematics(t_cap - lat)
    est = simulate_tracking(kin, q, prof, rng, shared=sh, body=body, drift_scale=drift_scale, q_local=q_local)

    # the device's world: gravity aligned, origin and heading at its session start
    t_origin = t_start - float(rng.uniform(3.0, 20.0))
    k0 = motion.kinematics(np.array([t_origin]), T_HD)
    fwd = k0.R[0][:, 0]
    psi0 = float(np.arctan2(fwd[1], fwd[0]) + rng.normal(0, np.deg2rad(2.0)))
    Rw = _yaw_matrix(-psi0)
    p_w = (est.p - k0.p[0]) @ Rw.T
    R_w = np.einsum("ij,njk->nik", Rw, est.R)
    conv = "arkit" if prof["api"] == "arkit" else "unity"
    p_f, R_f = convert_pq(p_w, R_w, "vicon", conv)
    t_w = clock.written(epoch + t_cap)
    traj = Trajectory(t_w, p_f, quat_from_matrix(R_f), name=name, frame=conv,
                      meta={"source": "xrlab.sim", "device": dev})
    T_world = np.eye(4)
    T_world[:3, :3] = Rw
    T_world[:3, 3] = -Rw @ k0.p[0]
    truth = {
        "latency_s": lat,
        "sync_residual_at_sync_s": clock.residual_at_sync,
        "sync_residual_mean_s": float(np.mean(clock.residual(epoch + t_cap))),
        "clock_drift": clock.drift,
        "sync_offset_applied_s": clock.offset,
        # xrlab.core.conventions.TRUE_OFFSET
        "time_offset_s": float(-(np.mean(clock.residual(epoch + t_cap)) + lat)),
        "T_deviceworld_vicon_internal": T_world.tolist(),
        "world_convention": conv,
        "events": est.events,
        "mean_feature_visibility": float(np.mean(q)),
        "lost_fraction": float(np.mean(est.lost)),
        "n_frames": int(len(t_cap)),
    }
    return DeviceRun(traj, t_cap, q, est.lost, truth, est.noise)
