"""Closed-form pieces of the extrinsic calibration (the start of the least-squares solve).

Notation (used throughout :mod:`xrlab.core.calib`): reference poses ``A_k = T_W'M(t_k + offset)``
(marker body ``M`` in the mocap world ``W'``), device poses ``B_k = T_WD(t_k)`` (device ``D`` in
its own world ``W``), unknown ``X = T_MD`` and ``Y = T_W'W`` with ``A_k X = Y B_k``.

- Rotation of ``X`` (hand-eye, ``AX = XB``): for pairs ``(i, j)`` the relative motions
  ``A_i^-1 A_j = X (B_i^-1 B_j) X^-1``, so their rotation vectors obey ``alpha = R_X beta``.
  This is Park & Martin's (1994) log-map formulation; we solve its least-squares problem
  ``min sum |alpha - R beta|^2`` over proper rotations exactly by SVD (Wahba's problem, with the
  determinant correction), which Park's ``(M^T M)^-1/2 M^T`` only approximates.
- Rotation of ``Y``: the chordal mean of ``R_A R_X R_B^T`` (SVD projection).
- Translations: for fixed rotations, ``p_A + R_A p_X - R_Y p_B - p_Y = 0`` is linear in
  ``(p_X, p_Y)``; ordinary least squares.

Everything here is vectorised over poses; nothing loops in Python over samples.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from xrlab.errors import CalibrationError
from xrlab.core.rotations import nearest_rotation, umeyama

__all__ = [
    "rotvec_from_matrix",
    "RotationExcitation",
    "relative_rotation_vectors",
    "rotation_excitation",
    "hand_eye_rotation",
    "check_rotation_observable",
    "world_rotation",
    "linear_translations",
    "lever_arm_information",
    "check_lever_arm_observable",
    "alternate_translation_only",
]

_AXES = "xyz"


def rotvec_from_matrix(R):
    """Rotation vectors (rad, axis * angle) of rotation matrices ``(N, 3, 3)``; vectorised.

    Uses ``theta = atan2(|v| / 2, (trace - 1) / 2)`` and ``rotvec = v theta / (2 sin theta)`` with
    ``v = vee(R - R^T)``: exact and stable for angles up to about 170 degrees; larger angles (where
    the axis is ill-conditioned in this form) go through scipy.
    """
    from scipy.spatial.transform import Rotation  # local import: keeps scipy (~0.4 s) out of `import xrlab`

    R = np.asarray(R, dtype=np.float64)
    v = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], axis=1)
    s = 0.5 * np.linalg.norm(v, axis=1)
    c = 0.5 * (R[:, 0, 0] + R[:, 1, 1] + R[:, 2, 2] - 1.0)
    theta = np.arctan2(s, c)
    small = s < 1e-12
    k = np.where(small, 0.5, 0.5 * theta / np.where(small, 1.0, s))
    out = v * k[:, None]
    big = theta > np.radians(170.0)
    if big.any():
        out[big] = Rotation.from_matrix(R[big]).as_rotvec()
    return out


def _fmt_axis(u):
    return "(" + ", ".join(f"{c:+.2f}" for c in u) + ")"


def relative_rotation_vectors(R_a, R_b, *, n_keyframes=160, min_angle_rad=np.radians(2.0),
                              max_angle_rad=np.radians(150.0)):
    """Rotation vectors of relative motions between spaced key frames.

    Picks ``n_keyframes`` poses evenly over the run and forms all pairs ``i < j``; keeps the pairs
    whose reference relative rotation is between ``min_angle_rad`` (below it, noise dominates the
    axis) and ``max_angle_rad`` (near pi the axis sign is ambiguous).

    Parameters
    ----------
    R_a, R_b : (N, 3, 3)
        Reference and device rotations at the same instants.

    Returns
    -------
    alpha, beta : (K, 3) arrays
        ``log(R_a[i]^T R_a[j])`` and ``log(R_b[i]^T R_b[j])`` in radians (marker and device frames).
    """
    n = len(R_a)
    idx = np.unique(np.linspace(0, n - 1, min(n, n_keyframes)).round().astype(int))
    Ra, Rb = R_a[idx], R_b[idx]
    ii, jj = np.triu_indices(len(idx), k=1)
    alpha = rotvec_from_matrix(np.swapaxes(Ra, 1, 2)[ii] @ Ra[jj])
    beta = rotvec_from_matrix(np.swapaxes(Rb, 1, 2)[ii] @ Rb[jj])
    ang = np.linalg.norm(alpha, axis=1)
    keep = (ang >= min_angle_rad) & (ang <= max_angle_rad)
    return alpha[keep], beta[keep]


@dataclass(frozen=True)
class RotationExcitation:
    """How much, and about which axes, the reference rotated during the run.

    Attributes
    ----------
    axes : (3, 3) array
        Rows: principal axes (marker frame) of the relative rotation vectors, strongest first.
    rms_deg : (3,) array
        RMS relative rotation about each principal axis, degrees.
    n_pairs : int
        Relative motions used.
    """

    axes: np.ndarray
    rms_deg: np.ndarray
    n_pairs: int

    @property
    def off_axis_deg(self):
        """RMS rotation (deg) off the dominant axis: what makes the hand-eye rotation observable."""
        return float(np.hypot(self.rms_deg[1], self.rms_deg[2]))


def rotation_excitation(alpha):
    """Principal axes and RMS angles (degrees) of relative rotation vectors ``alpha`` (K, 3) rad."""
    if len(alpha) == 0:
        return RotationExcitation(np.eye(3), np.zeros(3), 0)
    S = alpha.T @ alpha / len(alpha)
    w, V = np.linalg.eigh(S)
    order = np.argsort(w)[::-1]
    return RotationExcitation(V[:, order].T, np.degrees(np.sqrt(np.clip(w[order], 0, None))), len(alpha))


def _motion_advice():
    return ("record a slow calibration run that turns the head (yaw), nods (pitch) and tilts it "
            "(roll), each by 15-30 degrees, while moving a little")


def check_rotation_observable(exc, min_rotation_deg, *, what="the rotation of the extrinsic X"):
    """Raise :class:`CalibrationError` unless the rotations span at least two axes."""
    if exc.n_pairs == 0 or exc.rms_deg[0] < min_rotation_deg:
        raise CalibrationError(
            f"the reference barely rotates (RMS relative rotation {exc.rms_deg[0]:.2f} deg over "
            f"{exc.n_pairs} key-frame pairs, need >= {min_rotation_deg} deg): {what} cannot be observed "
            f"from translation alone; {_motion_advice()}"
        )
    if exc.off_axis_deg < min_rotation_deg:
        raise CalibrationError(
            f"the reference rotates about one axis only, {_fmt_axis(exc.axes[0])} in the marker frame "
            f"(RMS {exc.rms_deg[0]:.1f} deg about it, {exc.off_axis_deg:.2f} deg about the other two, need "
            f">= {min_rotation_deg} deg): {what} about that axis cannot be observed; rotate also about a "
            f"second axis: {_motion_advice()}"
        )


def hand_eye_rotation(alpha, beta):
    """Solve ``alpha = R beta`` for a proper rotation ``R`` in least squares (Park's log-map AX=XB).

    Parameters
    ----------
    alpha, beta : (K, 3) arrays
        Relative rotation vectors of the reference (marker frame) and the device (device frame).

    Returns
    -------
    R : (3, 3) array
        ``R_X``, the device axes in the marker frame.
    rms_rad : float
        RMS of ``|alpha - R beta|`` at the solution, radians.

    Notes
    -----
    Rotation vectors are axial: a mirrored (left-handed) device still fits a proper rotation
    here, so handedness is checked elsewhere (:func:`xrlab.core.align.check_mirror`, on positions
    and world-frame relative rotations).
    """
    R = nearest_rotation(alpha.T @ beta)
    rms = float(np.sqrt(np.mean(np.sum((alpha - beta @ R.T) ** 2, axis=1))))
    return R, rms


def world_rotation(R_a, R_x, R_b):
    """Chordal L2 mean of ``R_a R_x R_b^T``: the world rotation ``R_Y`` for a known ``R_X``."""
    return nearest_rotation(np.tensordot(R_a @ R_x, R_b, axes=([0, 2], [0, 2])))


def linear_translations(p_a, R_a, p_b, R_y):
    """Least-squares ``(p_X, p_Y)`` of ``p_a + R_a p_X = R_y p_b + p_Y`` for fixed rotations.

    Eliminating ``p_Y`` (it is the mean residual) leaves ``(R_a - mean R_a) p_X = c - mean c``
    with ``c = R_y p_b - p_a``; solved by ``lstsq`` on the stacked ``(3N, 3)`` system.

    Returns
    -------
    p_x, p_y : (3,) arrays, metres
    """
    c = p_b @ R_y.T - p_a
    A = R_a - R_a.mean(axis=0)
    b = c - c.mean(axis=0)
    p_x = np.linalg.lstsq(A.reshape(-1, 3), b.reshape(-1), rcond=None)[0]
    p_y = (p_a + R_a @ p_x - p_b @ R_y.T).mean(axis=0)
    return p_x, p_y


def lever_arm_information(R_a):
    """Eigen-decomposition of ``mean (R_a - mean R_a)^T (R_a - mean R_a)``.

    The square root of an eigenvalue is, roughly, the RMS rotation (rad) that moves a lever arm
    along the eigenvector; a lever-arm component along a direction with a zero eigenvalue is
    indistinguishable from the world translation.

    Returns
    -------
    sqrt_eig : (3,) array, ascending, radians (approximately)
    vectors : (3, 3) array, columns are the directions (marker frame)
    """
    A = R_a - R_a.mean(axis=0)
    info = np.tensordot(A, A, axes=([0, 1], [0, 1])) / len(A)
    w, V = np.linalg.eigh(info)
    return np.sqrt(np.clip(w, 0, None)), V


def check_lever_arm_observable(R_a, min_rotation_deg, *, rotation_fixed=False):
    """Raise :class:`CalibrationError` unless every lever-arm component is observable."""
    s, V = lever_arm_information(R_a)
    if np.degrees(s[0]) < min_rotation_deg:
        u = V[:, 0]
        extra = (" Even with the rotation fixed to identity (the authors' translation-only model) the lever "
                 "arm needs SOME rotation: without it, a lever arm is indistinguishable from the world "
                 "translation." if rotation_fixed else "")
        what = ("the reference barely rotates" if np.degrees(s[-1]) < min_rotation_deg
                else f"the reference rotated (almost) only about {_fmt_axis(u)} (marker frame)")
        raise CalibrationError(
            f"the lever arm along {_fmt_axis(u)} (marker frame) is not observable: {what}, so a lever arm "
            f"along it moves the device like a change of the world origin (RMS rotation moving it "
            f"{np.degrees(s[0]):.2f} deg, need >= {min_rotation_deg} deg).{extra} {_motion_advice()}"
        )
    return s, V


def lever_arm_cross_covariance(p_c, R_c, x_c):
    """Umeyama's cross-covariance ``Sigma(t) = mean (p_c + R_c t) x_c^T`` of lever-arm-shifted
    reference positions and device positions, which is affine in the lever arm ``t``.

    Parameters
    ----------
    p_c : (N, 3), R_c : (N, 3, 3), x_c : (N, 3)
        Centred reference positions, centred reference rotations and centred device positions.

    Returns
    -------
    C0 : (3, 3)
        ``Sigma(0)``.
    Ck : (3, 3, 3)
        ``d Sigma / d t_k``, so ``Sigma(t) = C0 + sum_k t_k Ck[k]``.
    """
    n = len(p_c)
    return p_c.T @ x_c / n, np.einsum("nik,nj->kij", R_c, x_c) / n


def alternate_translation_only(p_a, R_a, p_b, *, iterations=200, tol_m=1e-9):
    """The authors' model's closed-form start: ``R_X = I``, alternate Umeyama (Y) and linear lever arm.

    Starts from a zero lever arm, aligns the device positions onto the lever-arm-shifted
    reference positions ``p_a + R_a p_X`` with Umeyama (SE(3)), solves the lever arm linearly
    for that world rotation, and repeats until the lever arm moves less than ``tol_m``.

    Both steps are affine in the unknowns, so after one pass over the poses (sums of outer
    products) every iteration costs O(1): the Umeyama cross-covariance is
    ``C0 + sum_k p_X[k] C_k`` and the lever-arm normal equations are 3 x 3.

    Returns
    -------
    p_x : (3,) lever arm, metres (marker frame)
    R_y : (3, 3), p_y : (3,)
        World alignment ``T_W'W``.

    Raises
    ------
    AlignmentError
        Static or collinear device positions (via :func:`xrlab.core.rotations.umeyama`).
    """
    umeyama(p_b, p_a)  # validates shapes and refuses static / collinear motion with a clear message
    mb = p_b.mean(axis=0)
    pa_c, Ra_c, pb_c = p_a - p_a.mean(axis=0), R_a - R_a.mean(axis=0), p_b - mb
    C0, Ck = lever_arm_cross_covariance(pa_c, Ra_c, pb_c)
    AtA = np.tensordot(Ra_c, Ra_c, axes=([0, 1], [0, 1]))      # lever-arm normal matrix
    Atpa = np.einsum("nij,ni->j", Ra_c, pa_c)
    H = np.einsum("nij,nk->ijk", Ra_c, pb_c)                   # A^T R_y p_b = sum_ik R_y[i,k] H[i,:,k]
    mean_pa, mean_Ra = p_a.mean(axis=0), R_a.mean(axis=0)

    def rotation_for(p_x):
        return nearest_rotation(C0 + np.tensordot(p_x, Ck, axes=1))

    p_x = np.zeros(3)
    for _ in range(iterations):
        R_y = rotation_for(p_x)
        new = np.linalg.solve(AtA, np.einsum("ik,ijk->j", R_y, H) - Atpa)
        done = np.linalg.norm(new - p_x) < tol_m
        p_x = new
        if done:
            break
    R_y = rotation_for(p_x)
    p_y = mean_pa + mean_Ra @ p_x - R_y @ mb
    return p_x, R_y, p_y
