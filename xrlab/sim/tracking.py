"""The visual-inertial tracking-error model of a simulated device.

Not white noise: the estimate of a VIO headset is the true motion, integrated with errors
whose size follows the conditions (motion, visual features), plus short-term jitter.

Model (all in the Vicon world, before the device's own world frame is applied)
------------------------------------------------------------------------------
With ``q(t)`` in (0, 1] the share of useful visual features the device's cameras see
(:mod:`xrlab.sim.features`), the *feature penalty* is ``g = 1 + beta (1/max(q, q_min) - 1)``
the *translational intensity* ``m_t = k_v v_sat tanh(|v| / v_sat) + k_a |a|`` (m/s, m/s^2, of
the head pivot, i.e. the user's own translation;
the speed term saturates above ``v_sat``: walking faster adds less than starting to walk), which needs visual
features to be observed (velocity and scale), and the *rotational intensity*
``m_r = m0 + k_w |omega|`` (rad/s), which the gyroscope carries.

1. **Integrated motion with scale and yaw error**: ``p_int = p_0 + cumsum((1 + s) Rz(theta) dp)``
   where ``dp`` are the true steps, ``s ~ N(0, scale_sd)`` one per recording, and ``theta(t)``
   a smooth heading drift (below). A yaw error therefore displaces the estimate in proportion
   to the distance walked, as in a real VIO.
2. **Drift** ``d(t)``: a random walk whose rate ``drift * (m_r + m_t g^kappa)`` (m/sqrt(s))
   grows with speed, acceleration and rotation rate and shrinks with the features seen, pulled back
   toward the truth by the map with time constant ``tau_drift * g`` (a mean-reverting walk,
   Ornstein-Uhlenbeck), then smoothed by a second stage with the same time constant (the
   filter's output is smooth, so the drift contributes little to 10-cm RPE). Vertical
   components are scaled by ``vertical`` (gravity makes height observable).
3. **Heading drift** ``theta(t)``: the same two-stage walk in yaw, rate
   ``yaw_drift * (0.2 + |omega|) * g^kappa`` rad/sqrt(s).
4. **Jitter** ``j(t)``: an AR(1) sequence (correlation time ``tau_jitter``) of standard
   deviation ``jitter * (1 + j_w |omega| + j_v |v| + j_a |a|) g_j^kappa_jitter`` (m), where
   ``g_j`` is the feature penalty with ``beta_jitter`` (default ``beta``): the visual update
   damps the frame-to-frame error whatever the motion that excites it, so fewer features raise
   the jitter of a turn as much as that of a step.
5. **Relocalisation jumps**: Poisson events at rate ``reloc_rate * (g - 1)`` (1/s); each pulls
   the accumulated drift back by a fraction ``reloc_pull`` in one frame and adds a random
   offset of ``reloc_sd`` (m); the correction then relaxes with the drift time constant.
6. **Tracking loss** (weak devices in poor scenes): Poisson events at rate
   ``loss_rate * max(0, g - loss_g)``; for ``loss_s`` seconds the device dead-reckons on its
   IMU (error ``0.5 b t^2``, ``b ~ N(0, loss_acc)`` m/s^2 horizontal), then relocalises and
   keeps 20 % of that error, which relaxes like a jump.
7. **Orientation**: ``R_est = Rz(theta) R_true dR`` with a small rotation jitter ``rot_jitter``
   (rad); it does not enter the position metrics.

Latency and clocks are applied by the caller (:mod:`xrlab.sim.testbed`): the pose in a frame is
the true pose at ``t_capture - latency``; the file's timestamp is ``t_capture + residual``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter
from scipy.spatial.transform import Rotation

from xrlab.sim.motion import Kinematics

__all__ = ["TrackingResult", "TrackingNoise", "simulate_tracking", "feature_penalty", "smooth_walk"]


@dataclass(frozen=True)
class TrackingResult:
    """A simulated estimate in the Vicon world (before the device's world frame is applied).

    ``p`` (N, 3) m, ``R`` (N, 3, 3); ``lost`` (N,) bool (dead reckoning); ``events`` dict of
    the event times (s, trial clock) and drawn constants, for truth.json; ``noise``: the
    second-order statistics of the position error's Gaussian parts (:class:`TrackingNoise`), for
    the best-possible-estimator bounds of :mod:`xrlab.sim.calibration_floor`.
    """

    p: np.ndarray
    R: np.ndarray
    lost: np.ndarray
    events: dict
    noise: object = None


@dataclass(frozen=True)
class TrackingNoise:
    """What generated a simulated position error's Gaussian parts, per frame (see the module
    docstring, items 2 and 4): the drift's diffusion rate ``drift_rate`` (m/sqrt(s)), its time
    constant ``tau_drift_s`` and step ``dt_s`` (:func:`smooth_walk`), the vertical scale
    ``vertical``, the jitter's standard deviation ``jitter_sd_m`` (m) and correlation time
    ``tau_jitter_s``. Scale, heading drift, jumps and tracking loss are not included."""

    drift_rate: np.ndarray
    tau_drift_s: float
    dt_s: float
    vertical: float
    jitter_sd_m: np.ndarray
    tau_jitter_s: float
    drift_scale: float = 1.0


def feature_penalty(q, beta, q_min):
    """``g = 1 + beta (1 / max(q, q_min) - 1)``: 1 with full features, larger with fewer."""
    return 1.0 + beta * (1.0 / np.maximum(q, q_min) - 1.0)


def smooth_walk(rate, dt, tau, rng, dims=3):
    """Two-stage mean-reverting random walk (smooth drift) driven at ``rate(t)`` per sqrt(s).

    ``rate`` (N,) is the instantaneous diffusion rate, ``dt`` the (median) step in s, ``tau``
    the reversion time constant in s (scalar). Returns ``(N, dims)``.
    """
    n = len(rate)
    alpha = float(np.exp(-dt / max(tau, dt)))
    w = rng.standard_normal((n, dims)) * (rate * np.sqrt(dt))[:, None]
    x1 = lfilter([1.0], [1.0, -alpha], w, axis=0)
    # second stage: unit-gain low-pass of the first (a smooth curve through the walk)
    x2 = lfilter([1.0 - alpha], [1.0, -alpha], x1, axis=0)
    return x2


def _ar1(n, dt, tau, rng, dims=3):
    alpha = float(np.exp(-dt / max(tau, 1e-6)))
    w = rng.standard_normal((n, dims)) * np.sqrt(1 - alpha ** 2)
    zi = rng.standard_normal((1, dims)) * alpha  # start in the stationary distribution
    y, _ = lfilter([1.0], [1.0, -alpha], w, axis=0, zi=zi)
    return y


def _rz(theta):
    c, s = np.cos(theta), np.sin(theta)
    R = np.zeros((len(theta), 3, 3))
    R[:, 0, 0] = c
    R[:, 0, 1] = -s
    R[:, 1, 0] = s
    R[:, 1, 1] = c
    R[:, 2, 2] = 1.0
    return R


def _relax_steps(t, times, vectors, tau):
    """Sum of steps ``v_k`` at ``t_k`` relaxing as ``exp(-(t - t_k) / tau)`` -> (N, 3)."""
    out = np.zeros((len(t), 3))
    for tk, vk in zip(times, vectors):
        m = t >= tk
        out[m] += vk[None, :] * np.exp(-(t[m] - tk) / tau)[:, None]
    return out


def _poisson_times(t, rate, rng):
    """Event times of an inhomogeneous Poisson process with ``rate(t)`` (1/s) on grid ``t``."""
    if len(t) < 2:
        return np.zeros(0)
    dt = np.diff(t, prepend=t[0])
    lam = np.cumsum(np.maximum(rate, 0) * dt)
    total = lam[-1]
    if total <= 0:
        return np.zeros(0)
    k = rng.poisson(total)
    u = np.sort(rng.uniform(0, total, k))
    return t[np.clip(np.searchsorted(lam, u), 0, len(t) - 1)]


def simulate_tracking(kin: Kinematics, q, prof, rng, *, shared=None, body=None, drift_scale=1.0, q_local=None):
    """Simulate a device's estimate of the motion ``kin`` (true device kinematics).

    Parameters
    ----------
    kin : Kinematics
        The true device-centre kinematics at the times whose pose each frame shows (i.e.
        already shifted by the device latency), Vicon world; ``kin.t`` in seconds.
    q : array_like (N,)
        Feature visibility in (0, 1] at those times (drives the drift, jumps and tracking loss).
    q_local : array_like (N,), optional
        The visibility that drives the jitter (default ``q``): the frame-to-frame error
        answers to the view of the moment (:mod:`xrlab.sim.devices` adds the forward view).
    prof : dict
        The device's error profile (see ``profiles.json``).
    rng : numpy.random.Generator
    shared : (N, 3) array, optional
        An error component shared with another device (the case-study rig), metres; added to
        the drift.
    drift_scale : float
        Multiplies the device's own drift (the case study gives part of it to ``shared``).
    body : Kinematics, optional
        Kinematics of the head pivot at the same times: its speed and acceleration (the user's
        own translation, not the swing of the device about the neck) drive ``m_t``. Default:
        the device's.

    Returns
    -------
    TrackingResult
    """
    t = kin.t
    n = len(t)
    dt = float(np.median(np.diff(t))) if n > 1 else 0.01
    q = np.asarray(q, dtype=float)
    g = feature_penalty(q, prof["beta"], prof["q_min"])
    speed, acc, w = kin.speed, kin.accel_norm, kin.angular_speed
    b_speed, b_acc = (body.speed, body.accel_norm) if body is not None else (speed, acc)
    v_sat = prof["v_sat"]
    m_trans = prof["k_v"] * v_sat * np.tanh(b_speed / v_sat) + prof["k_a"] * b_acc  # needs features
    m_rot = prof["m0"] + prof["k_w"] * w                 # gyro-dominated
    vert = np.array([1.0, 1.0, prof["vertical"]])
    events = {}

    # 1-3: heading drift, scale, integration
    s = float(rng.normal(0.0, prof["scale_sd"]))
    g_mean = float(np.mean(g))
    yaw_rate = prof["yaw_drift"] * (0.2 + w) * g ** prof["kappa"]
    theta = smooth_walk(yaw_rate, dt, prof["tau_drift"] * g_mean, rng, dims=1)[:, 0]
    dp = np.diff(kin.p, axis=0)
    steps = (1.0 + s) * np.einsum("nij,nj->ni", _rz(theta[1:]), dp)
    p = np.vstack([kin.p[:1], kin.p[:1] + np.cumsum(steps, axis=0)])
    events["scale_error"] = s

    rate = prof["drift"] * (m_rot + m_trans * g ** prof["kappa"])
    drift = smooth_walk(rate, dt, prof["tau_drift"] * g_mean, rng) * vert * drift_scale
    if shared is not None:
        drift = drift + shared

    # 5: relocalisation jumps
    tj = _poisson_times(t, prof["reloc_rate"] * (g - 1.0), rng)
    vecs = []
    for tk in tj:
        k = min(np.searchsorted(t, tk), n - 1)
        v = -prof["reloc_pull"] * drift[k] + rng.normal(0, prof["reloc_sd"], 3) * vert
        vecs.append(v)
    jumps = _relax_steps(t, tj, vecs, prof["tau_drift"] * g_mean)
    events["reloc_times"] = [float(x) for x in tj]

    # 6: tracking loss (dead reckoning, then relocalisation)
    lost = np.zeros(n, bool)
    loss = np.zeros((n, 3))
    tl = _poisson_times(t, prof["loss_rate"] * np.maximum(0.0, g - prof["loss_g"]), rng)
    loss_events = []
    t_free = -np.inf
    for ts in tl:
        if ts < t_free:
            continue
        dur = float(rng.uniform(0.5, 1.5) * prof["loss_s"])
        te = ts + dur
        b = rng.normal(0, prof["loss_acc"], 3) * np.array([1, 1, 0.3])
        mask = (t >= ts) & (t < te)
        tau_ = t[mask] - ts
        loss[mask] += 0.5 * b[None, :] * tau_[:, None] ** 2
        lost |= mask
        resid = 0.2 * 0.5 * b * dur ** 2
        loss += _relax_steps(t, [te], [resid], prof["tau_drift"] * g_mean)
        loss_events.append((float(ts), float(te)))
        t_free = te + 1.0
    events["loss_intervals"] = loss_events

    # 4: jitter
    q_j = q if q_local is None else np.asarray(q_local, dtype=float)
    g_j = feature_penalty(q_j, prof.get("beta_jitter", prof["beta"]), prof["q_min"])
    jit_sd = prof["jitter"] * (1.0 + prof["j_w"] * w + prof["j_v"] * speed + prof["j_a"] * acc) \
        * g_j ** prof["kappa_jitter"]
    jitter = _ar1(n, dt, prof["tau_jitter"], rng) * jit_sd[:, None]

    p_est = p + drift + jumps + loss + jitter

    # 7: orientation
    dR = Rotation.from_rotvec(rng.normal(0, prof["rot_jitter"], (n, 3))).as_matrix()
    R_est = _rz(theta) @ kin.R @ dR
    noise = TrackingNoise(np.asarray(rate, float), float(prof["tau_drift"] * g_mean), dt, float(prof["vertical"]),
                          np.asarray(jit_sd, float), float(prof["tau_jitter"]), float(drift_scale))
    return TrackingResult(p_est, R_est, lost, events, noise)
