"""Rotation and pose helpers on stacked arrays (vectorised, no Python loops over poses).

Conventions used everywhere in xrlab:

- quaternions are ``x y z w`` (scalar last, as scipy), shape ``(N, 4)``;
- rotation matrices are ``(N, 3, 3)`` and act on column vectors (``v_world = R @ v_body``);
- poses are ``(N, 4, 4)`` homogeneous matrices ``[[R, p], [0, 1]]`` of the body in the world;
- angles are radians.
"""

from __future__ import annotations

import numpy as np

from xrlab.errors import AlignmentError

__all__ = [
    "matrix_from_quat",
    "quat_from_matrix",
    "quat_multiply",
    "quat_conjugate",
    "quat_slerp",
    "quat_slerp_at",
    "quat_angle_between",
    "rotation_angle",
    "poses_from_pq",
    "pq_from_poses",
    "invert_poses",
    "umeyama",
    "nearest_rotation",
    "proper_trace",
    "zyx_euler",
    "pose_matrix",
]


def matrix_from_quat(q):
    """Rotation matrices from ``x y z w`` quaternions, normalising each one first.

    The normalisation makes the result exactly orthonormal for any non-zero input, the same
    as evo's (Gohlke's) ``quaternion_matrix``.

    Parameters
    ----------
    q : array_like, shape (N, 4) or (4,)

    Returns
    -------
    ndarray, shape (N, 3, 3) or (3, 3)
    """
    q = np.asarray(q, dtype=np.float64)
    single = q.ndim == 1
    q = np.atleast_2d(q)
    n = np.einsum("ij,ij->i", q, q)
    s = np.where(n > 4.0 * np.finfo(float).eps, 2.0 / np.where(n == 0, 1, n), 0.0)
    x, y, z, w = q.T
    xx, yy, zz = x * x * s, y * y * s, z * z * s
    xy, xz, yz = x * y * s, x * z * s, y * z * s
    wx, wy, wz = w * x * s, w * y * s, w * z * s
    R = np.empty((len(q), 3, 3))
    R[:, 0, 0] = 1.0 - yy - zz
    R[:, 0, 1] = xy - wz
    R[:, 0, 2] = xz + wy
    R[:, 1, 0] = xy + wz
    R[:, 1, 1] = 1.0 - xx - zz
    R[:, 1, 2] = yz - wx
    R[:, 2, 0] = xz - wy
    R[:, 2, 1] = yz + wx
    R[:, 2, 2] = 1.0 - xx - yy
    return R[0] if single else R


def quat_from_matrix(R):
    """``x y z w`` unit quaternions (w >= 0) from rotation matrices ``(N, 3, 3)`` or ``(3, 3)``."""
    from scipy.spatial.transform import Rotation  # local import: keeps scipy (~0.4 s) out of `import xrlab`

    R = np.asarray(R, dtype=np.float64)
    q = Rotation.from_matrix(R).as_quat()
    q = np.atleast_2d(q)
    q = np.where(q[:, 3:4] < 0, -q, q)
    return q[0] if R.ndim == 2 else q


def quat_multiply(a, b):
    """Hamilton product ``a * b`` of ``x y z w`` quaternions (broadcasting over rows)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


def quat_conjugate(q):
    """Conjugate (the inverse, for unit quaternions) of ``x y z w`` quaternions."""
    q = np.array(q, dtype=np.float64, copy=True)
    q[..., :3] *= -1.0
    return q


def quat_slerp(q0, q1, frac):
    """Spherical linear interpolation between rows of ``q0`` and ``q1`` at ``frac`` in [0, 1].

    Takes the short way (flips ``q1`` where ``q0 . q1 < 0``); falls back to normalised lerp
    for nearly identical rotations, where slerp is numerically 0/0.
    """
    q0 = np.atleast_2d(np.asarray(q0, dtype=np.float64))
    q1 = np.atleast_2d(np.asarray(q1, dtype=np.float64))
    frac = np.asarray(frac, dtype=np.float64).reshape(-1, 1)
    d = np.einsum("ij,ij->i", q0, q1)[:, None]
    q1 = np.where(d < 0, -q1, q1)
    d = np.abs(d)
    theta = np.arccos(np.clip(d, -1.0, 1.0))
    sin_t = np.sin(theta)
    small = sin_t < 1e-9
    safe = np.where(small, 1.0, sin_t)
    w0 = np.where(small, 1.0 - frac, np.sin((1.0 - frac) * theta) / safe)
    w1 = np.where(small, frac, np.sin(frac * theta) / safe)
    out = w0 * q0 + w1 * q1
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def quat_slerp_at(t, q, times):
    """Quaternions ``q`` sampled at increasing times ``t`` (s), slerped to ``times`` (s).

    Each time is bracketed by ``t[i] <= time < t[i + 1]`` (``searchsorted(..., "right")``,
    clipped to the first and last intervals) and the fraction is clipped to [0, 1], so times
    outside ``[t[0], t[-1]]`` get the end samples. Needs at least two samples.

    Parameters
    ----------
    t : ndarray (N,)
    q : ndarray (N, 4)
        ``x y z w``.
    times : ndarray (M,)

    Returns
    -------
    ndarray (M, 4)
        Unit quaternions.
    """
    j = np.clip(np.searchsorted(t, times, side="right"), 1, len(t) - 1)
    i = j - 1
    frac = np.clip((times - t[i]) / (t[j] - t[i]), 0.0, 1.0)
    return quat_slerp(q[i], q[j], frac)


def quat_angle_between(q0, q1):
    """Angle in radians, in [0, pi], of the rotation from ``q0`` to ``q1`` (``x y z w`` rows).

    ``2 atan2(|v|, |w|)`` of ``conj(q0) * q1 = (v, w)``: frame independent, the same for
    ``q`` and ``-q``, and accurate for tiny angles (no ``arccos``).
    """
    d = quat_multiply(quat_conjugate(q0), q1)
    return 2.0 * np.arctan2(np.linalg.norm(d[..., :3], axis=-1), np.abs(d[..., 3]))


def rotation_angle(R):
    """Rotation angle in radians, in [0, pi], of each matrix in ``R`` (shape (N, 3, 3) or (3, 3)).

    Uses ``atan2(|vee(R - R^T)| / 2, (trace R - 1) / 2)``, which is accurate to machine precision
    for tiny angles, where ``arccos((trace - 1) / 2)`` loses about half the digits.
    """
    R = np.asarray(R, dtype=np.float64)
    vx = R[..., 2, 1] - R[..., 1, 2]
    vy = R[..., 0, 2] - R[..., 2, 0]
    vz = R[..., 1, 0] - R[..., 0, 1]
    s = 0.5 * np.sqrt(vx * vx + vy * vy + vz * vz)
    c = 0.5 * (R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2] - 1.0)
    return np.arctan2(s, c)


def poses_from_pq(p, q):
    """``(N, 4, 4)`` homogeneous poses from positions ``(N, 3)`` [m] and ``x y z w`` quaternions."""
    p = np.asarray(p, dtype=np.float64)
    T = np.zeros((len(p), 4, 4))
    T[:, :3, :3] = matrix_from_quat(q)
    T[:, :3, 3] = p
    T[:, 3, 3] = 1.0
    return T


def pq_from_poses(T):
    """Positions ``(N, 3)`` and ``x y z w`` quaternions ``(N, 4)`` from ``(N, 4, 4)`` poses."""
    T = np.asarray(T, dtype=np.float64)
    return T[:, :3, 3].copy(), quat_from_matrix(T[:, :3, :3])


def pose_matrix(R=None, t=(0, 0, 0)):
    """A 4x4 homogeneous pose ``[[R, t], [0, 1]]`` (``R`` None: identity rotation)."""
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    T[:3, 3] = t
    return T


def invert_poses(T):
    """Inverse of rigid poses ``(..., 4, 4)`` using the transpose of the rotation block."""
    T = np.asarray(T, dtype=np.float64)
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    out = np.zeros_like(T)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, T[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def _reflection_fix(U, Vt):
    """``diag(1, 1, -1)`` when ``U Vt`` is a reflection (``det U det Vt < 0``), else the identity:
    the sign matrix ``S`` of ``R = U S Vt``."""
    S = np.eye(3)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0.0:
        S[2, 2] = -1.0
    return S


def nearest_rotation(M):
    """The proper rotation closest to the 3x3 matrix ``M`` in the Frobenius norm.

    ``U D V^T = svd(M)``, ``R = U S V^T`` with ``S = diag(1, 1, -1)`` when ``det U det V < 0``
    (so ``det R = +1``): the orthogonal Procrustes / chordal-mean projection.
    """
    U, _, Vt = np.linalg.svd(np.asarray(M, dtype=np.float64))
    return U @ _reflection_fix(U, Vt) @ Vt


def proper_trace(C):
    """``max trace(Q^T C)`` over proper rotations ``Q`` of 3x3 matrices ``C`` (shape (..., 3, 3)).

    The sum of the singular values of ``C``, the smallest taken with the sign of ``det U det V``
    (``U D V^T = svd(C)``): the attained value of the orthogonal Procrustes problem restricted to
    det +1 (Umeyama's ``trace(D S)``). Returns a float for one matrix, else an array (...,).
    """
    U, D, Vt = np.linalg.svd(C)
    s = np.where(np.linalg.det(U) * np.linalg.det(Vt) > 0, 1.0, -1.0)
    out = D[..., 0] + D[..., 1] + s * D[..., 2]
    return float(out) if out.ndim == 0 else out


def zyx_euler(R):
    """Intrinsic Z-Y-X Euler angles ``(yaw, pitch, roll)``, radians, of rotation matrices ``R``
    (shape (K, 3, 3)) with ``R = Rz(yaw) Ry(pitch) Rx(roll)``: Gohlke's
    ``euler_from_matrix(R, 'rzyx')`` (rpg_trajectory_evaluation's convention). At gimbal lock
    (``cos(pitch) <= 1e-12``) roll is 0 and yaw takes the whole rotation about z."""
    cy = np.sqrt(R[:, 0, 0] ** 2 + R[:, 1, 0] ** 2)
    regular = cy > 1e-12
    yaw = np.where(regular, np.arctan2(R[:, 1, 0], R[:, 0, 0]), np.arctan2(-R[:, 0, 1], R[:, 1, 1]))
    pitch = np.arctan2(-R[:, 2, 0], cy)
    roll = np.where(regular, np.arctan2(R[:, 2, 1], R[:, 2, 2]), 0.0)
    return yaw, pitch, roll


#: a second singular value below this many eps times the first counts as rank 1 (rounding level)
_ROUNDING_RANK_TOL = 1e3


def umeyama(x, y, *, with_scale=False, rank_test="strict"):
    """Least-squares similarity ``y ~ c R x + t`` (Umeyama 1991), as evo computes it.

    Parameters
    ----------
    x : array_like, shape (N, 3)
        Points to be moved (the estimate), metres.
    y : array_like, shape (N, 3)
        Target points (the reference), metres.
    with_scale : bool
        Estimate the scale ``c``; otherwise ``c = 1``.
    rank_test : {"strict", "evo"}
        When the points are degenerate. ``"strict"``: fewer than 3 points, evo's test, or
        collinear up to rounding (see Raises). ``"evo"``: evo's test only (what the authors'
        piecewise alignment relied on, :mod:`xrlab.core.authors`).

    Returns
    -------
    R : ndarray (3, 3)
        Rotation, det +1 (a reflection is never returned; see Notes).
    t : ndarray (3,)
        Translation, metres.
    c : float
        Scale.

    Raises
    ------
    AlignmentError
        Fewer than 3 points, or a covariance of rank < 2 (static or collinear points), where
        the rotation is not determined: evo's test (fewer than two singular values above eps)
        or a second singular value below 1000 eps times the first (collinear up to rounding,
        which evo lets through).

    Notes
    -----
    ``sigma_x^2 = mean |x - mu_x|^2``; ``Sigma = mean (y - mu_y)(x - mu_x)^T``;
    ``U D V^T = svd(Sigma)``; ``S = diag(1, 1, -1)`` when ``det U det V < 0``;
    ``R = U S V^T``, ``c = trace(D S) / sigma_x^2``, ``t = mu_y - c R mu_x``.
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if x.shape != y.shape or x.ndim != 2 or x.shape[1] != 3:
        raise AlignmentError(f"umeyama needs two (N, 3) arrays of equal shape, got {x.shape} and {y.shape}")
    if rank_test not in ("strict", "evo"):
        raise AlignmentError(f"rank_test must be 'strict' or 'evo', got {rank_test!r}")
    strict = rank_test == "strict"
    n = len(x)
    if n < (3 if strict else 1):
        raise AlignmentError(f"alignment needs at least {3 if strict else 1} matched positions, got {n}")
    mx = x.mean(axis=0)
    my = y.mean(axis=0)
    xc = x - mx
    yc = y - my
    sigma_x = np.einsum("ij,ij->", xc, xc) / n
    cov = yc.T @ xc / n
    U, D, Vt = np.linalg.svd(cov)
    eps = np.finfo(float).eps
    # evo's absolute test (singular values > eps), plus a relative one: exactly collinear points
    # leave rounding noise of ~eps * D[0] in D[1], which the absolute test lets through (the
    # rotation about the line would then be noise)
    if np.count_nonzero(D > eps) < 2 or (strict and D[1] <= _ROUNDING_RANK_TOL * eps * D[0]):
        what = "static (all positions equal)" if D[0] <= eps else "collinear (motion along one line)"
        raise AlignmentError(
            f"degenerate alignment: the {n} matched positions are {what}, so the rotation is not "
            "determined; record motion in at least two directions, or use align='origin' or 'none'"
        )
    S = _reflection_fix(U, Vt)
    R = U @ S @ Vt
    c = float(np.trace(np.diag(D) @ S) / sigma_x) if with_scale else 1.0
    t = my - c * R @ mx
    return R, t, c
