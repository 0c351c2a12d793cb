"""The ORB-SLAM3 stereo-inertial baseline (ORB3) on the RealSense, as a tracking model.

Not ORB-SLAM3 itself: the estimate is :func:`xrlab.sim.tracking.simulate_tracking` of the
RealSense body's true motion with the ``ORB3`` profile (2 cameras, narrow 87 x 58 deg field
of view), driven by the feature visibility ``q = 1 - exp(-N / kp_half)`` from the keypoint
count ``N`` of each frame (:mod:`xrlab.sim.sensors`), plus ORB-SLAM3's tracking states
(``eTrackingState``: 1 NOT_INITIALIZED, 2 OK, 3 RECENTLY_LOST, 4 LOST):

- the first ~0.3 s are NOT_INITIALIZED;
- tracking is lost when fewer than ``kp_lost`` keypoints are found for 3 frames in a row, or
  at the tracking model's loss events; while lost the pose is propagated by the IMU (the
  model's dead reckoning) and the state is RECENTLY_LOST;
- if features return within ``recently_lost_s`` (ORB-SLAM3's 5 s) the same map resumes (state OK, the IMU drift
  partly corrected: a jump);
- otherwise the state becomes LOST, the map is reset (relocalisation and loop closure are off,
  as in the paper), NOT_INITIALIZED for 0.3-0.6 s, and a new map starts: its origin is the body
  pose at that moment (gravity-aligned, z up), so positions jump back to ~0.

Poses are those of the RealSense body (IMU) frame in the current map's world, RealSense body
axes. ``xr/ORB_traj.csv`` keeps the OK rows only, as the authors' ``process_raw_SLAM_data``.
"""

from __future__ import annotations

import numpy as np

from xrlab.core.rotations import quat_from_matrix
from xrlab.sim.tracking import simulate_tracking

__all__ = ["simulate_orb", "TRACK_NOT_INITIALIZED", "TRACK_OK", "TRACK_RECENTLY_LOST", "TRACK_LOST"]

TRACK_NOT_INITIALIZED, TRACK_OK, TRACK_RECENTLY_LOST, TRACK_LOST = 1, 2, 3, 4


def _yaw(psi):
    c, s = np.cos(psi), np.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _runs(mask):
    """(start, end) inclusive index runs of True in a boolean array."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1))


def simulate_orb(kin, n_keypoints, prof, rng, *, body=None):
    """Simulate ORB3 on frames with body kinematics ``kin`` and keypoint counts ``n_keypoints``.

    ``body`` is the head-pivot kinematics at the same times (drives the translational drift).

    Returns
    -------
    dict with ``state`` (N,) int, ``p`` (N, 3), ``R`` (N, 3, 3) in the current map's world,
    ``map_id`` (N,), ``q`` (N,), ``truth`` (dict: maps, lost intervals, events).
    """
    recently_lost_s = float(prof["recently_lost_s"])
    t = kin.t
    n = len(t)
    N = np.asarray(n_keypoints, float)
    q = np.clip(1.0 - np.exp(-N / prof["kp_half"]), 1e-3, 1.0)
    est = simulate_tracking(kin, q, prof, rng, body=body)
    lost = est.lost.copy()
    few = N < prof["kp_lost"]
    for s, e in _runs(few):
        if e - s + 1 >= 3:
            lost[s + 2:e + 1] = True
    state = np.full(n, TRACK_OK)
    init_end = np.searchsorted(t, t[0] + 0.3)
    state[:init_end] = TRACK_NOT_INITIALIZED
    map_start = [0]
    new_map = np.zeros(n, bool)
    for s, e in _runs(lost):
        dur = t[e] - t[s]
        state[s:e + 1] = TRACK_RECENTLY_LOST
        if dur > recently_lost_s:
            k_lost = np.searchsorted(t, t[s] + recently_lost_s)
            state[k_lost:e + 1] = TRACK_LOST
            k_init = min(n - 1, e + 1 + int(rng.uniform(0.3, 0.6) * 30))
            state[e + 1:k_init] = TRACK_NOT_INITIALIZED
            if k_init < n:
                new_map[k_init] = True
                map_start.append(k_init)
    map_id = np.cumsum(new_map)
    # positions/orientations in each map's world
    p = np.empty((n, 3))
    R = np.empty((n, 3, 3))
    maps = []
    for m, k0 in enumerate(map_start):
        k1 = map_start[m + 1] if m + 1 < len(map_start) else n
        fwd = est.R[k0][:, 2]  # RealSense z = forward
        psi = float(np.arctan2(fwd[1], fwd[0]))
        Rw = _yaw(-psi)
        scale = 1.0 + (0.0 if m == 0 else float(rng.normal(0, prof["map_scale_sd"])))
        sl = slice(k0, k1)
        p[sl] = scale * (est.p[sl] - est.p[k0]) @ Rw.T
        R[sl] = np.einsum("ij,njk->nik", Rw, est.R[sl])
        maps.append({"start_s": float(t[k0]), "end_s": float(t[k1 - 1]), "scale": scale})
    # frozen pose while LOST / NOT_INITIALIZED (the tracker has no new pose)
    frozen = (state == TRACK_LOST) | (state == TRACK_NOT_INITIALIZED)
    for s, e in _runs(frozen):
        src = s - 1 if s > 0 else e + 1
        if src < n:
            p[s:e + 1] = p[src]
            R[s:e + 1] = R[src]
    lost_iv = [(float(t[s]), float(t[e])) for s, e in _runs(state != TRACK_OK)]
    truth = {"maps": maps, "not_ok_intervals": lost_iv, "events": est.events,
             "ok_fraction": float(np.mean(state == TRACK_OK)), "mean_q": float(q.mean())}
    return {"state": state, "p": p, "R": R, "quat": quat_from_matrix(R), "map_id": map_id, "q": q, "truth": truth}
