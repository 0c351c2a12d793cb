"""What a headset's tracking cameras see: a cheap, geometric feature-visibility model.

The room's trackable features are stood in for by weighted points (:func:`xrlab.sim.scene.feature_points`:
dense on the projected brick walls, the carpet, the drawn whiteboard and the furnished table;
sparse on blank surfaces; a few per metre along every edge; the floor mats in both
conditions). A device's cameras are cones given in its profile (yaw and pitch of the optical
axis in the head frame, horizontal and vertical field of view). At each time the *feature
count* ``n`` is the summed weight of the points inside the union of the cones, in front of
their surface and within range; motion blur removes a share ``exp(-(omega / omega_blur)^2)``
(the camera's exposure is longer in the darker featureless room: ``omega_blur`` is scaled by
``blur_featureless``). The visibility is ``q = 1 - exp(-n / n_half)``. Occlusion between
objects is ignored (the furniture is low, the walls are far).
"""

from __future__ import annotations

import numpy as np

from xrlab.sim.scene import feature_points

__all__ = ["feature_count", "visibility"]

MAX_RANGE = 7.0  # m


def _cam_dirs(cams):
    """Unit optical axes and half-angle tangents of the camera cones, head frame (x fwd, y left, z up)."""
    out = []
    for c in cams:
        yaw, pitch = np.deg2rad(c["yaw"]), np.deg2rad(c["pitch"])
        ax = np.array([np.cos(pitch) * np.cos(yaw), np.cos(pitch) * np.sin(yaw), np.sin(pitch)])
        # camera right (left-handed image x) and up axes
        left = np.array([-np.sin(yaw), np.cos(yaw), 0.0])
        up = np.cross(ax, left)
        out.append((ax, left, up, np.tan(np.deg2rad(c["hfov"]) / 2), np.tan(np.deg2rad(c["vfov"]) / 2)))
    return out


def feature_count(p, R, cams, env, *, step=1):
    """Summed weight of the feature points inside the union of the camera cones.

    Parameters
    ----------
    p : (N, 3) array
        Device positions, Vicon world, m.
    R : (N, 3, 3) array
        Head orientations (camera cones are fixed in the head frame).
    cams : list of dict
        ``yaw``, ``pitch`` (deg, optical axis in the head frame), ``hfov``, ``vfov`` (deg).
    env : str
        ``"featurerich"`` or ``"featureless"``.
    step : int
        Evaluate every ``step``-th pose and interpolate linearly (the count varies slowly).
    """
    pts, wts, nrm = feature_points(env)
    idx = np.arange(0, len(p), step)
    if idx[-1] != len(p) - 1:
        idx = np.append(idx, len(p) - 1)
    P, RR = p[idx], R[idx]
    d = pts[None, :, :] - P[:, None, :]  # (n, P, 3)
    dist = np.linalg.norm(d, axis=2)
    front = np.einsum("npk,pk->np", d, nrm) < 0  # camera on the lit side of the surface
    ok = front & (dist < MAX_RANGE) & (dist > 0.05)
    # into head coordinates
    dh = np.einsum("nji,npj->npi", RR, d)
    vis = np.zeros(ok.shape, bool)
    for ax, left, up, th, tv in _cam_dirs(cams):
        z = dh @ ax
        x = dh @ left
        y = dh @ up
        zz = np.maximum(z, 1e-9)
        vis |= (z > 0) & (np.abs(x) <= th * zz) & (np.abs(y) <= tv * zz)
    n = (vis & ok).astype(float) @ wts
    if len(idx) == len(p):
        return n
    return np.interp(np.arange(len(p)), idx, n)


def visibility(p, R, omega, cams, env, *, n_half, omega_blur, blur_featureless=0.6, step=1):
    """Feature visibility ``q`` in (0, 1] per pose (see the module docstring).

    ``omega`` (N,) is the angular speed in rad/s; ``n_half`` the feature count giving
    ``q = 0.63``; ``omega_blur`` (rad/s) the rotation rate at which blur removes 63 % of them.
    """
    n = feature_count(p, R, cams, env, step=step)
    wb = omega_blur * (blur_featureless if env == "featureless" else 1.0)
    n_eff = n * np.exp(-(np.asarray(omega) / wb) ** 2)
    return np.clip(1.0 - np.exp(-n_eff / n_half), 1e-3, 1.0)
