"""The RealSense D435i IMU (200 Hz), synthesised from the ground-truth kinematics.

Axes: the RealSense body frame, x right, y down, z forward (motion correction off, so the raw
axes). Gyroscope: body angular velocity + bias + white noise; accelerometer: specific force
``R^T (a - g)`` with ``g = (0, 0, -9.80665)`` m/s^2 in the z-up Vicon world (so a level,
resting camera reads ``ACCy = -9.81``) + bias + white noise. Noise densities and bias random
walks are the authors' ORB-SLAM3 yaml values (reference-testbed §1.5): the discrete white-noise
standard deviation is ``density * sqrt(rate)``, the bias step ``walk * sqrt(dt)``.

Timing as the collector writes it: accelerometer and gyroscope run at 200 Hz each with their
own stamps (the gyro phase-shifted); a row is written when both have a new sample, stamped
with the accelerometer time, carrying the latest gyro sample (up to 5 ms older).
"""

from __future__ import annotations

import numpy as np

from xrlab.sim.rig import REALSENSE

__all__ = ["GRAVITY", "simulate_imu"]

GRAVITY = 9.80665


def simulate_imu(kin_fn, t_start, t_end, rng, *, rate=None):
    """IMU samples between ``t_start`` and ``t_end`` (trial clock, s).

    Parameters
    ----------
    kin_fn : callable
        ``kin_fn(t) -> Kinematics`` of the RealSense body (Vicon world).
    rng : numpy.random.Generator

    Returns
    -------
    t_acc : (N,) accelerometer stamps (true time, s); the row stamps
    gyro : (N, 3) rad/s
    accel : (N, 3) m/s^2
    truth : dict (biases, gyro phase)
    """
    rs = REALSENSE
    rate = rate or rs["imu_rate"]
    dt = 1.0 / rate
    n = int(np.floor((t_end - t_start) * rate))
    t_acc = t_start + np.arange(n) * dt + rng.normal(0, 2e-5, n)
    t_acc = np.maximum.accumulate(t_acc + np.arange(n) * 1e-9)
    phase = float(rng.uniform(0.0, dt))
    t_gyr = t_acc - phase
    ka = kin_fn(t_acc)
    kg = kin_fn(t_gyr)
    g_w = np.array([0.0, 0.0, -GRAVITY])
    f_w = ka.a - g_w
    accel = np.einsum("nji,nj->ni", ka.R, f_w)
    gyro = kg.omega.copy()
    bg0 = rng.normal(0, 0.003, 3)
    ba0 = rng.normal(0, 0.05, 3)
    bg = bg0 + np.cumsum(rng.normal(0, rs["gyro_walk"] * np.sqrt(dt), (n, 3)), axis=0)
    ba = ba0 + np.cumsum(rng.normal(0, rs["acc_walk"] * np.sqrt(dt), (n, 3)), axis=0)
    gyro += bg + rng.normal(0, rs["noise_gyro"] * np.sqrt(rate), (n, 3))
    accel += ba + rng.normal(0, rs["noise_acc"] * np.sqrt(rate), (n, 3))
    truth = {"gyro_bias_start": bg0.tolist(), "accel_bias_start": ba0.tolist(), "gyro_phase_s": phase,
             "rate_hz": rate}
    return t_acc, gyro, accel, truth
