"""The Vicon motion capture: 100 Hz marker-body poses with sub-millimetre noise and occlusion gaps.

Each rigid body's pose is sampled on the mocap frame clock (``t_k = t_start + k / 100``, the
ROS header stamp is the capture time), with white position noise (``pos_sd``, default 0.25 mm
per axis: the room is calibrated below 0.4 mm) and rotation noise (``rot_sd``, 0.03 deg).
Occlusions remove whole rows: gaps start as a Poisson process (``gap_rate`` per second) and last
3-25 frames (30-250 ms), as when the helmet turns markers away from cameras; the logger writes
nothing for frames the body was not tracked.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from xrlab.core.rotations import quat_from_matrix
from xrlab.core.trajectory import Trajectory

__all__ = ["MOCAP_RATE", "mocap_times", "sample_body"]

MOCAP_RATE = 100.0


def mocap_times(t_start, t_end):
    """Mocap frame times (s, trial clock) from ``t_start`` to ``t_end`` inclusive at 100 Hz."""
    n = int(np.floor((t_end - t_start) * MOCAP_RATE + 1e-9)) + 1
    return t_start + np.arange(n) / MOCAP_RATE


def _gap_mask(n, rng, gap_rate, min_len=3, max_len=25):
    keep = np.ones(n, bool)
    n_gaps = rng.poisson(gap_rate * n / MOCAP_RATE)
    starts = rng.integers(5, max(6, n - 5), n_gaps)
    lens = rng.integers(min_len, max_len + 1, n_gaps)
    for s, ln in zip(starts, lens):
        keep[s:s + ln] = False
    return keep


def sample_body(motion, T_HM, t, rng, *, epoch, name, pos_sd=0.00025, rot_sd_deg=0.03, gap_rate=1 / 15):
    """The logged trajectory of one marker body.

    Parameters
    ----------
    motion : HeadMotion
    T_HM : (4, 4)
        Marker body in the head frame.
    t : (N,) array
        Mocap frame times, s on the trial clock.
    rng : numpy.random.Generator
    epoch : float
        Mocap (ROS) epoch seconds of trial time 0.
    name : str
        Vicon object name (e.g. ``"AppleVisionPro"``).

    Returns
    -------
    traj : Trajectory
        Frame ``"vicon"``, timestamps in epoch seconds, rows of occluded frames removed.
    n_missing : int
        Frames removed by occlusion.
    """
    pH, RH = motion.pose(t)
    p = pH + np.einsum("nij,j->ni", RH, T_HM[:3, 3])
    R = RH @ T_HM[:3, :3]
    p = p + rng.normal(0.0, pos_sd, p.shape)
    dR = Rotation.from_rotvec(rng.normal(0.0, np.deg2rad(rot_sd_deg), (len(t), 3))).as_matrix()
    R = R @ dR
    keep = _gap_mask(len(t), rng, gap_rate)
    q = quat_from_matrix(R[keep])
    traj = Trajectory(epoch + t[keep], p[keep], q, name=name, frame="vicon",
                      meta={"source": "xrlab.sim.mocap"})
    return traj, int((~keep).sum())
