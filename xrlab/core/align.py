"""Aligning an estimated trajectory onto a reference: Umeyama SE(3) / Sim(3), scale only, origin,
yaw-only (4-DoF), and piecewise alignment across tracking loss and relocalisation jumps.

Every method moves ``est`` onto ``ref`` by a similarity applied on the left (a change of the
estimate's world frame), ``p' = c R p + t`` and ``R_k' = R R_k``, as evo does. Inputs are
*associated* trajectories of equal length (pose ``k`` of ``est`` belongs to pose ``k`` of
``ref``); association lives in :mod:`xrlab.core.associate`.

A mirrored estimate (a left-handed device against a right-handed reference) cannot be aligned
by any rotation, and Umeyama's determinant fix silently turns it into a wrong rotation (evo#323).
:func:`align` therefore refuses it: by the frame labels when both are known, and from the data
(:func:`check_mirror`) otherwise.

Units: seconds, metres, radians; quaternions ``x y z w``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from xrlab.core import checks
from xrlab.core import frames as _frames
from xrlab.errors import AlignmentError
from xrlab.core.rotations import invert_poses, matrix_from_quat, pose_matrix, proper_trace, umeyama
from xrlab.core.trajectory import Trajectory

__all__ = [
    "METHODS",
    "GRAVITY_AXES",
    "AlignmentResult",
    "MirrorCheck",
    "align",
    "umeyama_yaw",
    "check_mirror",
    "segment_tracking",
    "align_piecewise",
]

#: alignment methods accepted by :func:`align`
METHODS = ("none", "se3", "sim3", "scale", "origin", "yaw")

#: the gravity (up) axis of the frame conventions that have one
GRAVITY_AXES = {"vicon": "z", "arkit": "y", "openxr": "y", "unity": "y"}

_AXES = "xyz"
_EPS = np.finfo(float).eps

# data-driven mirror test (see check_mirror): a hypothesis wins when its residual is at most
# _MIRROR_RATIO times the other's and smaller by at least _MIRROR_MARGIN (residuals in [0, 4])
_MIRROR_RATIO = 0.25
_MIRROR_MARGIN = 0.02
_ROT_PAIR_MIN, _ROT_PAIR_MAX = 0.1, 2.6  # rad: relative rotations used as orientation evidence
_ROT_FIT_MAX = 0.5  # orientation block dropped when no rotation maps est's onto ref's this well
# positions and orientations of opposite handedness (check_mirror's "mismatched"): fitting both with
# one map costs at least this much more than fitting each with its own (of 4), and the separate
# fits are at most _MIRROR_RATIO times the joint one. Real Quest/EuRoC pairs: gap <= 2e-4.
_MISMATCH_MARGIN = 0.01
# ... or, along the reference's principal axes, est positions (rotated by the orientation fit)
# correlate with ref's with coefficients of both signs beyond +-_MISMATCH_CORR (see _axis_sign_mismatch)
_MISMATCH_CORR = 0.5
_ROWS = 1 << 16  # rows per block in check_mirror's sums over positions (bounds the temporaries)

_UNITY_MIRROR_HINT = (
    "if the estimate comes from a left-handed system (Unity: MQ3, HL2, ML2, XR2U apps), convert it "
    "first: (x, y, z) -> (x, y, -z) and (qx, qy, qz, qw) -> (-qx, -qy, qz, qw), i.e. "
    "est.replace(frame='unity').in_frame('arkit') [" + _frames.describe_conversion("unity", "arkit") + "] "
    "(xrlab ape/rpe: --est-frame unity)"
)


# ------------------------------------------------------------------------------------ results
@dataclass(frozen=True)
class MirrorCheck:
    """Outcome of the data-driven handedness test :func:`check_mirror`.

    Attributes
    ----------
    verdict : str
        ``"proper"`` (a rotation explains the data), ``"mirrored"`` (only a reflection does),
        ``"mismatched"`` (positions and orientations have opposite handedness: one map fits the
        positions, another of the other handedness the orientations, e.g. positions with one axis
        negated and quaternions left as they were) or ``"inconclusive"`` (too little motion or
        rotation to tell, e.g. planar motion with pure yaw).
    residual_proper, residual_mirrored : float
        Normalised residuals, in [0, 4], of the best fit under each hypothesis (0 = perfect).
    used_orientations : bool
        Whether relative rotations entered the test (they do when they are consistent).
    n_positions, n_rotation_pairs : int
        How much evidence was used.
    reason : str
        One line for humans.
    residual_separate : float
        Residual, in [0, 4], when positions and orientations each get their own map (positions a
        rotation or a reflection, orientations a rotation); NaN without orientation evidence. A
        joint residual well above it is the ``"mismatched"`` verdict.
    mirror_axis : ndarray (3,) or None
        For ``"mismatched"``: the unit axis, in the estimate's coordinates, along which its
        positions and its orientations disagree (the axis one of them has negated).
    """

    verdict: str
    residual_proper: float
    residual_mirrored: float
    used_orientations: bool
    n_positions: int
    n_rotation_pairs: int
    reason: str
    residual_separate: float = np.nan
    mirror_axis: np.ndarray | None = field(default=None, repr=False)


@dataclass(frozen=True)
class AlignmentResult:
    """The similarity found by :func:`align`: ``p' = scale * rotation @ p + translation``,
    ``R_k' = rotation @ R_k``.

    Attributes
    ----------
    method : str
        One of :data:`METHODS`.
    rotation : ndarray (3, 3)
        Proper rotation (det +1).
    translation : ndarray (3,)
        Metres.
    scale : float
        1 except for ``"sim3"`` and ``"scale"``.
    n_used : int
        Poses that determined the transform (0 for ``"none"``, 1 for ``"origin"``).
    rmse : float
        RMS position residual ``|p_ref - p_est'|`` over the fit window (the first ``n_to_align``
        poses, or all), metres.
    mirror_check : MirrorCheck or None
        The data-driven handedness test, when it ran.
    """

    method: str
    rotation: np.ndarray
    translation: np.ndarray
    scale: float
    n_used: int
    rmse: float
    mirror_check: MirrorCheck | None = field(default=None, repr=False)

    @property
    def matrix(self):
        """The 4x4 similarity ``[[scale R, t], [0, 1]]`` acting on homogeneous positions."""
        T = np.eye(4)
        T[:3, :3] = self.scale * self.rotation
        T[:3, 3] = self.translation
        return T

    def apply(self, traj):
        """Apply this alignment to a trajectory (e.g. the unassociated, full-rate estimate)."""
        if np.array_equal(self.rotation, np.eye(3)):
            # scale only / none / pure translation: the orientations are untouched, bit for bit
            return traj.replace(positions=self.scale * traj.positions + self.translation)
        return traj.transform(pose_matrix(self.rotation, self.translation), scale=self.scale)


# ------------------------------------------------------------------------------------ helpers
def _check_pair(ref, est):
    for label, tr in (("ref", ref), ("est", est)):
        if not isinstance(tr, Trajectory):
            raise AlignmentError(f"{label} must be an xrlab Trajectory, got {type(tr).__name__}")
    if len(est) != len(ref):
        raise AlignmentError(
            f"est {est.name!r} has {len(est)} poses and ref {ref.name!r} {len(ref)}: alignment needs "
            "associated trajectories of equal length (associate them first, xrlab.associate)"
        )
    if len(est) == 0:
        raise AlignmentError("cannot align empty trajectories")


def _refuse_frame_mismatch(ref, est):
    he, hr = _frames.handedness(est.frame), _frames.handedness(ref.frame)
    if "unknown" in (he, hr) or he == hr:
        return
    raise AlignmentError(
        f"est {est.name!r} is in the {est.frame!r} convention ({he}-handed) and ref {ref.name!r} in "
        f"{ref.frame!r} ({hr}-handed): no rotation aligns a mirrored trajectory. Convert first with "
        f"est.in_frame({ref.frame!r}) [{_frames.describe_conversion(est.frame, ref.frame)}]; "
        "check_handedness=False skips this check"
    )


def _gravity_axis(ref, est, gravity_axis):
    if gravity_axis is not None:
        if gravity_axis not in ("x", "y", "z"):
            raise AlignmentError(f"gravity_axis must be 'x', 'y' or 'z', got {gravity_axis!r}")
        return gravity_axis
    ge, gr = GRAVITY_AXES.get(est.frame), GRAVITY_AXES.get(ref.frame)
    if ge is not None and gr is not None and ge != gr:
        raise AlignmentError(
            f"yaw alignment needs a common gravity axis, but est {est.name!r} ({est.frame!r}) has "
            f"'{ge}' up and ref {ref.name!r} ({ref.frame!r}) '{gr}' up: convert first with "
            f"est.in_frame({ref.frame!r}) [{_frames.describe_conversion(est.frame, ref.frame)}]"
        )
    g = gr or ge
    if g is None:
        raise AlignmentError(
            f"yaw alignment needs the gravity axis: the frames ({est.frame!r}, {ref.frame!r}) do not "
            f"define one (known: {GRAVITY_AXES}); pass gravity_axis='x', 'y' or 'z'"
        )
    return g


def _n_window(n, n_to_align):
    if n_to_align is None:
        return n
    if isinstance(n_to_align, bool) or not isinstance(n_to_align, (int, np.integer)) or n_to_align < 1:
        raise AlignmentError(f"n_to_align must be a positive integer or None, got {n_to_align!r}")
    return min(int(n_to_align), n)


def umeyama_yaw(x, y, *, axis="z"):
    """Least-squares ``y ~ R x + t`` with ``R`` a rotation about one coordinate axis (4-DoF).

    The closed-form yaw-only Umeyama fit (rpg_trajectory_evaluation's ``posyaw`` with n > 1):
    with centred points, ``theta = atan2(sum(x_a y_b - x_b y_a), sum(x_a y_a + x_b y_b))`` where
    ``(a, b, axis)`` is a right-handed cyclic order of the axes (``z -> (x, y)``,
    ``x -> (y, z)``, ``y -> (z, x)``), and ``t = mean(y) - R mean(x)``.

    Parameters
    ----------
    x, y : array_like (N, 3)
        Points to move (estimate) and target points (reference), metres.
    axis : {'x', 'y', 'z'}
        The gravity (up) axis shared by both.

    Returns
    -------
    R : ndarray (3, 3)
    t : ndarray (3,)

    Raises
    ------
    AlignmentError
        Fewer than 2 points, all points equal, or motion only along the gravity axis (the yaw is
        then not determined).
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if x.shape != y.shape or x.ndim != 2 or x.shape[1] != 3:
        raise AlignmentError(f"umeyama_yaw needs two (N, 3) arrays of equal shape, got {x.shape} and {y.shape}")
    if axis not in ("x", "y", "z"):
        raise AlignmentError(f"axis must be 'x', 'y' or 'z', got {axis!r}")
    n = len(x)
    if n < 2:
        raise AlignmentError(f"yaw alignment needs at least 2 matched positions, got {n}")
    k = _AXES.index(axis)
    a, b = (k + 1) % 3, (k + 2) % 3
    mx, my = x.mean(axis=0), y.mean(axis=0)
    xc, yc = x - mx, y - my
    hx = np.einsum("ij,ij->", xc[:, [a, b]], xc[:, [a, b]]) / n
    hy = np.einsum("ij,ij->", yc[:, [a, b]], yc[:, [a, b]]) / n
    sin_part = np.sum(xc[:, a] * yc[:, b] - xc[:, b] * yc[:, a]) / n
    cos_part = np.sum(xc[:, a] * yc[:, a] + xc[:, b] * yc[:, b]) / n
    tx = np.einsum("ij,ij->", xc, xc) / n
    ty = np.einsum("ij,ij->", yc, yc) / n
    # absolute (like umeyama) and rounding-level relative tests
    if (min(hx, hy) <= _EPS or hx <= 1e3 * _EPS * tx or hy <= 1e3 * _EPS * ty
            or np.hypot(sin_part, cos_part) <= max(_EPS, 1e3 * _EPS * np.sqrt(hx * hy))):
        what = ("static (all positions equal)" if min(tx, ty) <= _EPS
                else f"moving only along the gravity axis '{axis}'")
        raise AlignmentError(
            f"degenerate yaw alignment: the {n} matched positions are {what}, so the yaw is not "
            "determined; record horizontal motion, or use method='origin' or 'none'"
        )
    theta = np.arctan2(sin_part, cos_part)
    c, s = np.cos(theta), np.sin(theta)
    R = np.eye(3)
    R[a, a], R[a, b], R[b, a], R[b, b] = c, -s, s, c
    t = my - R @ mx
    return R, t


# ------------------------------------------------------------------------------------ mirror test
def _orthogonal_fit(C, proper):
    """argmax over rotations (``proper``) or reflections Q of trace(Q^T C)."""
    U, _, Vt = np.linalg.svd(C)
    d = np.linalg.det(U) * np.linalg.det(Vt)
    flip = (d < 0) if proper else (d > 0)
    return U @ np.diag([1.0, 1.0, -1.0 if flip else 1.0]) @ Vt


def _relative_rotvecs(qe, qr, max_pairs):
    """World-frame relative rotations ``R_j R_i^T`` at log-spaced lags, as rotation vectors, from
    the ``(N, 4)`` quaternions ``qe``, ``qr`` (only the poses used are turned into matrices).

    These are invariant to a body-frame offset (hand-eye) and transform as axial vectors under a
    world change ``W``: ``v_est = det(W) W v_ref``.
    """
    from scipy.spatial.transform import Rotation  # local import: keeps scipy (~0.4 s) out of `import xrlab`

    n = len(qe)
    lags = np.unique(np.geomspace(1, max(n - 1, 1), num=min(16, max(n - 1, 1))).astype(int))
    per_lag = max(1, max_pairs // max(len(lags), 1))
    i_all, j_all = [], []
    for lag in lags:
        i = np.arange(0, n - lag)
        if len(i) > per_lag:
            i = i[np.linspace(0, len(i) - 1, per_lag).astype(int)]
        i_all.append(i)
        j_all.append(i + lag)
    i = np.concatenate(i_all)
    j = np.concatenate(j_all)
    De = np.einsum("nij,nkj->nik", matrix_from_quat(qe[j]), matrix_from_quat(qe[i]))
    Dr = np.einsum("nij,nkj->nik", matrix_from_quat(qr[j]), matrix_from_quat(qr[i]))
    ve = Rotation.from_matrix(De).as_rotvec()
    vr = Rotation.from_matrix(Dr).as_rotvec()
    ae, ar = np.linalg.norm(ve, axis=1), np.linalg.norm(vr, axis=1)
    keep = (ae >= _ROT_PAIR_MIN) & (ae <= _ROT_PAIR_MAX) & (ar >= _ROT_PAIR_MIN) & (ar <= _ROT_PAIR_MAX)
    return ve[keep], vr[keep]


def _centred_blocks(p_est, p_ref):
    """Row blocks ``(est, ref)`` of the positions minus their means (m): check_mirror's sums run
    over these, so that no ``(N, 3)`` temporary is made."""
    me, mr = p_est.mean(axis=0), p_ref.mean(axis=0)
    for s in range(0, len(p_est), _ROWS):
        yield p_est[s:s + _ROWS] - me, p_ref[s:s + _ROWS] - mr


def _axis_sign_mismatch(p_est, p_ref, sign, G_ref, Q):
    """Per principal axis of the reference positions, the correlation of the estimate's (centred,
    multiplied by ``sign``) positions brought into the reference's axes by the joint-fit rotation ``Q``.
    Consistent handedness gives a positive sign on every axis that moves; an axis of the other sign
    is a position/orientation mismatch, even along an axis of little motion (head height), which
    the residuals weigh too little. ``G_ref`` is the centred reference positions' ``pr^T pr``.
    Returns (est-frame axis, why) or (None, None)."""
    n = len(p_ref)
    w, U = np.linalg.eigh(G_ref)
    na2, nb2, ab = np.zeros(3), np.zeros(3), np.zeros(3)
    for be, br in _centred_blocks(p_est, p_ref):
        A, B = ((be if sign > 0 else -be) @ Q) @ U, br @ U
        na2 += np.einsum("ij,ij->j", A, A)
        nb2 += np.einsum("ij,ij->j", B, B)
        ab += np.einsum("ij,ij->j", A, B)
    na, nb = np.sqrt(na2), np.sqrt(nb2)
    moving = (na > 1e-9 * np.sqrt(n)) & (nb > 1e-9 * np.sqrt(n))
    rho = np.where(moving, ab / np.where(moving, na * nb, 1.0), 0.0)
    pos, neg = rho >= _MISMATCH_CORR, rho <= -_MISMATCH_CORR
    if not (pos.any() and neg.any()):
        return None, None
    k = int(np.flatnonzero(neg)[0]) if neg.sum() <= pos.sum() else int(np.flatnonzero(pos)[0])
    why = (f"after the rotation that best fits positions and orientations together, the positions correlate "
           f"with the reference's along its principal axes with coefficients "
           f"({', '.join(f'{r:.2f}' for r in rho)}): opposite signs (axis std "
           f"{', '.join(f'{np.sqrt(max(v, 0.0) / n):.3g}' for v in w)} m")
    return Q @ U[:, k], why


def _position_block(ref, est):
    """check_mirror's position evidence: ``(Cp, G_ref, usable)`` with ``Cp = pe^T pr / (|pe| |pr|)``
    of the centred positions (unit-free), ``G_ref = pr^T pr`` (m^2), and whether both move."""
    n = len(est)
    ee, rr, C_er, G_ref = 0.0, 0.0, np.zeros((3, 3)), np.zeros((3, 3))
    for be, br in _centred_blocks(est.positions, ref.positions):
        ee += np.einsum("ij,ij->", be, be)
        rr += np.einsum("ij,ij->", br, br)
        C_er += be.T @ br
        G_ref += br.T @ br
    ne, nr = np.sqrt(ee), np.sqrt(rr)
    usable = n >= 4 and ne > 1e-9 * np.sqrt(n) and nr > 1e-9 * np.sqrt(n)
    return (C_er / (ne * nr) if usable else np.zeros((3, 3))), G_ref, usable


def _rotation_block(ref, est, max_pairs):
    """check_mirror's orientation evidence: ``(Cv, used, n_pairs)``, the normalised cross-covariance
    of the relative rotation vectors, used only when some rotation maps est's onto ref's well
    (residual <= ``_ROT_FIT_MAX``) from at least 10 pairs; else zeros and ``used`` False."""
    if len(est) < 4:
        return np.zeros((3, 3)), False, 0
    ve, vr = _relative_rotvecs(est.orientations, ref.orientations, max_pairs)
    if len(ve) >= 10:
        Cv = (ve / np.linalg.norm(ve)).T @ (vr / np.linalg.norm(vr))
        if 2.0 - 2.0 * proper_trace(Cv) <= _ROT_FIT_MAX:
            return Cv, True, len(ve)
    return np.zeros((3, 3)), False, len(ve)


def check_mirror(ref, est, *, max_pairs=4000):
    """Test from the data whether ``est`` is a mirror image of ``ref`` (a reflection, det -1).

    Two hypotheses are fitted in closed form, each with one proper rotation ``Q``:

    - *proper*: ``p_est ~ c Q p_ref`` and ``v_est ~ Q v_ref``;
    - *mirrored*: ``p_est ~ -c Q p_ref`` (an improper map) and ``v_est ~ Q v_ref``,

    where ``p`` are centred positions and ``v`` rotation vectors of world-frame relative rotations
    ``R_j R_i^T`` (an axial vector under a reflection ``M`` becomes ``-M v``, so orientations of a
    mirrored trajectory agree with a *proper* rotation while its positions need the reflection).
    Positions and rotation vectors are each normalised to unit Frobenius norm, which makes the
    test independent of scale and units. A hypothesis wins when its residual is at most
    ``_MIRROR_RATIO`` (0.25) times the other's and smaller by at least ``_MIRROR_MARGIN`` (0.02);
    otherwise the verdict is ``"inconclusive"``. The orientation block is used only when some
    rotation maps est's relative rotations onto ref's well (residual <= ``_ROT_FIT_MAX`` (0.5) of
    2); inconsistent orientations (e.g. inverted quaternions) are ignored rather than trusted.

    Positions and orientations are also fitted *separately* (positions by the better of a rotation
    and a reflection, orientations by a rotation). When the joint fit is worse than the separate
    one by at least ``_MISMATCH_MARGIN`` (0.01) and by a factor ``1 / _MIRROR_RATIO``, or when,
    after the map that best fits positions and orientations together (as a rotation unless the
    data say "mirrored", and as a reflection when that fits better), the positions correlate with the reference's positive along one of its principal
    axes and negative along another (coefficients beyond +-0.5,
    ``_MISMATCH_CORR``; this catches a negated axis of little motion, e.g. head height), the two
    have opposite handedness relative to the reference: ``"mismatched"`` (e.g. a Unity log whose
    positions were converted, ``z -> -z``, but not its quaternions; a file written with the
    positions of one convention and the orientations of another). No frame conversion fixes that
    (one mirrors both); the file's writer must.

    Without orientation evidence this is Umeyama's question "is the best orthogonal fit a
    reflection, and does it explain the positions much better than the best rotation?". Planar
    motion with pure yaw is genuinely ambiguous (its mirror image equals a rotated copy) and
    comes out inconclusive, never as a false alarm.

    Parameters
    ----------
    ref, est : Trajectory
        Associated, equal length.
    max_pairs : int
        Cap on the relative rotations used.

    Returns
    -------
    MirrorCheck
    """
    _check_pair(ref, est)
    max_pairs = checks.integer(max_pairs, "max_pairs", low=10, error=AlignmentError)
    n = len(est)
    Cp, G_ref, blocks_pos = _position_block(ref, est)
    Cv, used_rot, n_pairs = _rotation_block(ref, est, max_pairs)
    n_blocks = int(blocks_pos) + int(used_rot)
    if not blocks_pos:
        return MirrorCheck("inconclusive", np.nan, np.nan, used_rot, n, n_pairs,
                           "too few poses or no position motion to test handedness")
    r0 = 2.0 * n_blocks - 2.0 * proper_trace(Cp + Cv)
    r1 = 2.0 * n_blocks - 2.0 * proper_trace(-Cp + Cv)
    r0, r1 = max(r0, 0.0), max(r1, 0.0)
    evidence = "positions and relative rotations" if used_rot else "positions only"
    r_sep = np.nan
    mirrored = r1 <= _MIRROR_RATIO * r0 and r0 - r1 >= _MIRROR_MARGIN
    if used_rot:
        pos_proper = proper_trace(Cp) >= proper_trace(-Cp)
        r_sep = max(4.0 - 2.0 * (max(proper_trace(Cp), proper_trace(-Cp)) + proper_trace(Cv)), 0.0)
        joint = min(r0, r1)
        axis, why = None, None
        if joint - r_sep >= _MISMATCH_MARGIN and r_sep <= _MIRROR_RATIO * joint:
            # est-frame reflection between what the positions and the orientations say:
            # W_pos W_rot^T, sign-corrected so that it is the reflection (det -1) either way
            M = _orthogonal_fit(Cp, pos_proper) @ _orthogonal_fit(Cv, True).T * (-1.0 if pos_proper else 1.0)
            w, V = np.linalg.eigh((M + M.T) / 2.0)
            axis = V[:, int(np.argmin(w))]
            why = (f"the positions match the reference through a {'rotation' if pos_proper else 'reflection'} "
                   f"and the orientations through a {'reflection' if pos_proper else 'rotation'} (residual "
                   f"{r_sep:.3g} fitted separately vs {joint:.3g} with one map, of 4")
        else:
            # the joint fit of each hypothesis (the proper one unless the data say "mirrored", and the
            # mirrored one when it fits better): for a mismatch along an axis of little motion it is the true map (that axis
            # weighs little), and the positions fix what the orientations leave free (single-axis
            # rotation). A negated height shows under the proper fit, negated pitch and roll under
            # the mirrored one.
            for sign in (-1.0,) if mirrored else (1.0, -1.0) if r1 < r0 else (1.0,):
                axis, why = _axis_sign_mismatch(est.positions, ref.positions, sign, G_ref,
                                                _orthogonal_fit(sign * Cp + Cv, True))
                if axis is not None:
                    why += f" under the {'proper' if sign > 0 else 'mirrored'} hypothesis"
                    if r1 < r0 and sign > 0:  # the data cannot tell this from a mirror of the whole estimate
                        why += (f"; a mirror image of the whole estimate fits better than a rotation (residual "
                                f"{r1:.3g} vs {r0:.3g}): if it is a left-handed log, convert it (--est-frame unity)")
                    break
        if axis is not None:
            axis = axis * np.sign(axis[np.argmax(np.abs(axis))])
            reason = f"mismatched from positions and relative rotations: {why}; {n} poses, {n_pairs} rotation pairs)"
            return MirrorCheck("mismatched", r0, r1, used_rot, n, n_pairs, reason, r_sep, axis)
    if mirrored:
        verdict = "mirrored"
    elif r0 <= _MIRROR_RATIO * r1 and r1 - r0 >= _MIRROR_MARGIN:
        verdict = "proper"
    else:
        verdict = "inconclusive"
    reason = (f"{verdict} from {evidence}: residual {r0:.3g} for the best rotation vs {r1:.3g} "
              f"for the best reflection (of {2 * n_blocks}; {n} poses, {n_pairs} rotation pairs)")
    return MirrorCheck(verdict, r0, r1, used_rot, n, n_pairs, reason, r_sep)


#: the verdicts of check_mirror that align refuses
REFUSED_VERDICTS = ("mirrored", "mismatched")


def _axis_name(axis):
    """'x', 'y' or 'z' when a unit axis is within ~8 deg of that coordinate axis, else the vector."""
    k = int(np.argmax(np.abs(axis)))
    if abs(axis[k]) >= 0.99:
        return "xyz"[k]
    return "(" + ", ".join(f"{v:.2f}" for v in axis) + ")"


def mirror_message(ref, est, mc):
    """What is wrong and what to do, for a :func:`check_mirror` verdict in :data:`REFUSED_VERDICTS`."""
    if mc.verdict == "mismatched":
        return (
            f"est {est.name!r}: its positions and its orientations have OPPOSITE HANDEDNESS relative to ref "
            f"{ref.name!r} ({mc.reason}); the two disagree along est's {_axis_name(mc.mirror_axis)} axis. "
            "A frame conversion cannot fix this (it mirrors both): the file was written with the positions "
            "of one convention and the orientations of another, e.g. z negated in the positions but the "
            "quaternions left unconverted (Unity -> ARKit also needs (qx, qy, qz, qw) -> (-qx, -qy, qz, qw)). "
            "Fix the export, then convert positions and orientations together where the conventions differ "
            "(est.replace(frame='unity').in_frame('arkit'); xrlab ape/rpe: --est-frame unity); "
            "check_handedness=False (--no-handedness-check) skips this check"
        )
    return (
        f"est {est.name!r} looks MIRRORED relative to ref {ref.name!r} ({mc.reason}); no rotation "
        f"aligns a reflection. {_UNITY_MIRROR_HINT}; for other conventions set frame= when reading "
        "and use est.in_frame(ref.frame). check_handedness=False (--no-handedness-check) skips this check"
    )


def _refuse_mirror(ref, est, mc):
    raise AlignmentError(mirror_message(ref, est, mc))


# ------------------------------------------------------------------------------------ align
def align(ref, est, *, method="se3", n_to_align=None, gravity_axis=None, check_handedness=True):
    """Align ``est`` onto ``ref`` (associated, equal length) and return the moved estimate.

    Parameters
    ----------
    ref, est : Trajectory
        Pose ``k`` of ``est`` is matched to pose ``k`` of ``ref``.
    method : {'none', 'se3', 'sim3', 'scale', 'origin', 'yaw'}
        - ``"none"``: identity.
        - ``"se3"``: Umeyama rotation + translation, left-multiplied onto every pose (evo ``-a``).
        - ``"sim3"``: Umeyama with scale; positions scaled about the world origin by ``c``, then
          left-multiplied: ``p' = R (c p) + t``, ``R_k' = R R_k`` (evo ``-as``).
        - ``"scale"``: only the positions multiplied by the ``c`` of the full Sim(3) fit, no
          rotation or translation (evo ``-s`` alone).
        - ``"origin"``: ``T = ref_0 est_0^-1`` left-multiplied (evo ``--align_origin``).
        - ``"yaw"``: 4-DoF, rotation about the gravity axis plus translation (:func:`umeyama_yaw`).
    n_to_align : int, optional
        Fit on the first ``n`` poses only (evo ``--n_to_align``); the transform is applied to all.
    gravity_axis : {'x', 'y', 'z'}, optional
        For ``"yaw"``; by default from ``ref.frame`` (``vicon`` z, ``arkit``/``openxr``/``unity``
        y), else from ``est.frame``; required for other frames.
    check_handedness : bool
        Refuse a mirrored estimate: by frame labels of known, opposite handedness, and from the
        data (:func:`check_mirror`). ``False`` skips both.

    Returns
    -------
    est_aligned : Trajectory
    result : AlignmentResult

    Raises
    ------
    AlignmentError
        Unequal lengths; degenerate input (static, collinear, or for ``"yaw"`` vertical-only
        motion); a mirrored estimate (the message names the conversion).

    Examples
    --------
    >>> import numpy as np
    >>> from xrlab.core.trajectory import Trajectory
    >>> rng = np.random.default_rng(0)
    >>> ref = Trajectory(np.arange(50.0), rng.normal(size=(50, 3)), np.tile([0, 0, 0, 1.0], (50, 1)))
    >>> est = ref.transform(np.diag([1.0, -1.0, -1.0, 1.0]))       # rotated 180 deg about x
    >>> aligned, res = align(ref, est, method="se3")
    >>> bool(np.allclose(aligned.positions, ref.positions)), round(res.rmse, 9)
    (True, 0.0)
    """
    _check_pair(ref, est)
    if method not in METHODS:
        raise AlignmentError(f"unknown alignment method {method!r}; choose one of {METHODS}")
    n = len(est)
    m = _n_window(n, n_to_align)
    if check_handedness:
        _refuse_frame_mismatch(ref, est)
    x, y = est.positions[:m], ref.positions[:m]
    R, t, c, n_used = np.eye(3), np.zeros(3), 1.0, m
    if method == "none":
        n_used = 0
    elif method == "se3":
        R, t, c = umeyama(x, y, with_scale=False)
    elif method == "sim3":
        R, t, c = umeyama(x, y, with_scale=True)
    elif method == "scale":
        _, _, c = umeyama(x, y, with_scale=True)
    elif method == "origin":
        T = ref[:1].poses()[0] @ invert_poses(est[:1].poses()[0])
        R, t, n_used = T[:3, :3], T[:3, 3], 1
    elif method == "yaw":
        R, t = umeyama_yaw(x, y, axis=_gravity_axis(ref, est, gravity_axis))
    mc = None
    if check_handedness:
        mc = check_mirror(ref, est)
        if mc.verdict in REFUSED_VERDICTS:
            _refuse_mirror(ref, est, mc)
    result = AlignmentResult(method, R, np.asarray(t, dtype=float), float(c), int(n_used), np.nan, mc)
    aligned = result.apply(est)
    d = ref.positions[:m] - aligned.positions[:m]
    rmse = float(np.sqrt(np.einsum("ij,ij->", d, d) / m))
    return aligned, dataclasses.replace(result, rmse=rmse)


# ------------------------------------------------------------------------------------ piecewise
_SEG_COLUMNS = ["segment", "start_idx", "end_idx", "t_start", "t_end", "n_poses", "kind", "reason"]


def _step_speeds(est):
    """Speeds of the steps i -> i+1 (m/s); a repeated timestamp (an associated trajectory may hold
    a pose twice) gives 0 for a zero step and inf otherwise, without dividing by zero."""
    step = est.step_lengths()
    dt = np.diff(est.timestamps)
    pos = dt > 0
    v = np.where(step > 0, np.inf, 0.0)
    v[pos] = step[pos] / dt[pos]
    return v


def segment_tracking(est, *, lost_speed=0.0, min_lost_steps=3, jump_speed=3.0, tracking=None, ok_states=None):
    """Split a trajectory into tracking segments, lost runs and relocalisation jumps.

    The testbed's rules (reference-testbed §3.2), without its bugs (a final lost run and the last
    segment are kept):

    - *lost run*: at least ``min_lost_steps`` consecutive steps ``i -> i+1`` with speed
      ``<= lost_speed`` m/s (default: exactly 0, a frozen pose repeated by the tracker). The
      repeated poses ``k+1 .. m+1`` of a run of steps ``k .. m`` are lost; pose ``k`` is the last
      tracked one (a run from step 0 makes pose 0 lost too).
    - *jump*: a step faster than ``jump_speed`` m/s (relocalisation) into a pose that is not
      lost starts a new segment at that pose (also right after a lost run, the usual case).
      ``jump_speed=None`` disables jumps.
    - ``tracking`` (optional, shape (N,)): the tracker's own state per pose, replacing the speed
      rule for lost poses. Booleans (True = tracking), or codes with ``ok_states`` the codes that
      mean tracking, e.g. ORB-SLAM3 ``eTrackingState`` OK=2 and OK_KLT=5: ``ok_states=(2, 5)``.

    Parameters
    ----------
    est : Trajectory
    lost_speed, jump_speed : float
        m/s.
    min_lost_steps : int
    tracking : array_like (N,), optional
    ok_states : sequence, optional

    Returns
    -------
    pandas.DataFrame
        One row per run, in order, covering every pose exactly once: ``segment`` (0, 1, ...),
        ``start_idx``, ``end_idx`` (inclusive pose indices), ``t_start``, ``t_end`` (s),
        ``n_poses``, ``kind`` (``"tracking"``; ``"jump"`` = a tracking segment that starts with a
        relocalisation jump; ``"lost"``) and ``reason``.
    """
    import pandas as pd  # local import: the core runs on numpy/scipy; only this table needs pandas

    if not isinstance(est, Trajectory):
        raise AlignmentError(f"est must be an xrlab Trajectory, got {type(est).__name__}")
    n = len(est)
    if n == 0:
        return pd.DataFrame({c: [] for c in _SEG_COLUMNS})
    speeds = _step_speeds(est)
    lost = np.zeros(n, bool)
    if tracking is not None:
        st = np.asarray(tracking).reshape(-1)
        if len(st) != n:
            raise AlignmentError(f"tracking has {len(st)} entries for {n} poses of {est.name!r}")
        if st.dtype == bool:
            lost = ~st
        else:
            if ok_states is None:
                raise AlignmentError("tracking holds state codes: pass ok_states (the codes that mean "
                                     "tracking, e.g. (2, 5) for ORB-SLAM3 OK and OK_KLT)")
            lost = ~np.isin(st, np.asarray(ok_states))
    elif n > 1:
        if min_lost_steps < 1:
            raise AlignmentError(f"min_lost_steps must be >= 1, got {min_lost_steps}")
        slow = speeds <= lost_speed
        # runs of slow steps: [s, e) in step indices
        edges = np.diff(np.concatenate([[0], slow.astype(np.int8), [0]]))
        s_idx, e_idx = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
        for s, e in zip(s_idx, e_idx):
            if e - s >= min_lost_steps:
                lost[(0 if s == 0 else s + 1):e + 1] = True
    jump = np.zeros(n, bool)  # jump[i]: step i-1 -> i is a jump
    if jump_speed is not None and n > 1:
        jump[1:] = (speeds > jump_speed) & ~lost[1:]
    start = np.ones(n, bool)
    start[1:] = (lost[1:] != lost[:-1]) | jump[1:]
    starts = np.flatnonzero(start)
    ends = np.concatenate([starts[1:] - 1, [n - 1]])
    t = est.timestamps
    kinds, reasons = [], []
    for s, e in zip(starts, ends):
        if lost[s]:
            kinds.append("lost")
            reasons.append("tracker state not OK" if tracking is not None
                           else f"position frozen for {e - s + 1} poses (speed <= {lost_speed} m/s)")
        elif jump[s]:
            kinds.append("jump")
            step = float(np.linalg.norm(est.positions[s] - est.positions[s - 1]))
            reasons.append(f"starts after a jump of {step:.3g} m at {speeds[s - 1]:.3g} m/s "
                           f"(> {jump_speed} m/s)")
        else:
            kinds.append("tracking")
            reasons.append("start of trajectory" if s == 0 else "tracking resumed")
    return pd.DataFrame({
        "segment": np.arange(len(starts)),
        "start_idx": starts,
        "end_idx": ends,
        "t_start": t[starts],
        "t_end": t[ends],
        "n_poses": ends - starts + 1,
        "kind": kinds,
        "reason": reasons,
    })


def align_piecewise(ref, est, *, method="sim3", segments=None, min_poses=10, gravity_axis=None,
                    check_handedness=True, **segment_kw):
    """Align each tracking segment of ``est`` onto ``ref`` separately (across tracking loss and
    relocalisation jumps), as the testbed did for ORB-SLAM3 -- without its bugs.

    Segments come from :func:`segment_tracking` (on ``est``; ``segment_kw`` such as
    ``jump_speed=``, ``tracking=``, ``ok_states=`` are passed on) or from ``segments``, a table of
    that layout. Each ``tracking``/``jump`` segment is aligned with :func:`align`. A segment with
    fewer than ``min_poses`` poses or a degenerate fit is reported ``failed`` with the reason and
    its poses are left out of the output -- never replaced by the reference. Lost runs are
    reported ``lost`` and left out. Inputs are not modified.

    Parameters
    ----------
    ref, est : Trajectory
        Associated, equal length.
    method : str
        Any :data:`METHODS` entry; ``"sim3"`` is the testbed's choice (it can hide scale error),
        ``"se3"`` the fair one.
    segments : pandas.DataFrame, optional
    min_poses : int
        Shortest segment that is aligned (at least 3).
    gravity_axis, check_handedness
        As in :func:`align` (the frame-label check runs once, the data-driven one per segment).

    Returns
    -------
    est_aligned : Trajectory
        The aligned poses of the aligned segments, in order; ``meta["aligned_index"]`` holds their
        indices into ``est``/``ref`` and ``meta["segment"]`` their segment numbers.
    segments : pandas.DataFrame
        The :func:`segment_tracking` columns plus ``status`` (``"aligned"``, ``"failed"``,
        ``"lost"``), ``scale`` and ``rmse_m`` (fit residual, m; NaN unless aligned).

    Raises
    ------
    AlignmentError
        Unequal lengths, frame labels of opposite handedness, or a segment found mirrored.
    """
    _check_pair(ref, est)
    if min_poses < 3:
        raise AlignmentError(f"min_poses must be >= 3, got {min_poses}")
    if check_handedness:
        _refuse_frame_mismatch(ref, est)
    if segments is None:
        segments = segment_tracking(est, **segment_kw)
    elif segment_kw:
        raise AlignmentError(f"pass either segments or segmentation options, not both ({sorted(segment_kw)})")
    seg = segments.copy().reset_index(drop=True)
    missing = [c for c in ("start_idx", "end_idx", "kind") if c not in seg.columns]
    if missing:
        raise AlignmentError(f"segments table lacks columns {missing}")
    if "reason" not in seg.columns:
        seg["reason"] = ""
    status = []
    scales = np.full(len(seg), np.nan)
    rmses = np.full(len(seg), np.nan)
    reasons = list(seg["reason"].astype(str))
    parts, index, seg_of = [], [], []
    for k, row in enumerate(seg.itertuples(index=False)):
        s, e = int(row.start_idx), int(row.end_idx)
        if not (0 <= s <= e < len(est)):
            raise AlignmentError(f"segment {k}: pose range {s}..{e} outside 0..{len(est) - 1}")
        if row.kind == "lost":
            status.append("lost")
            continue
        npose = e - s + 1
        if npose < min_poses:
            status.append("failed")
            reasons[k] = f"too short: {npose} poses < min_poses={min_poses}"
            continue
        sl = slice(s, e + 1)
        try:
            a, res = align(ref[sl], est[sl], method=method, gravity_axis=gravity_axis, check_handedness=False)
        except AlignmentError as err:
            status.append("failed")
            reasons[k] = f"alignment failed: {err}"
            continue
        if check_handedness:
            mc = check_mirror(ref[sl], est[sl])
            if mc.verdict in REFUSED_VERDICTS:
                _refuse_mirror(ref, est, mc)
        status.append("aligned")
        scales[k], rmses[k] = res.scale, res.rmse
        parts.append(a)
        index.append(np.arange(s, e + 1))
        seg_of.append(np.full(npose, k))
    seg["status"] = status
    seg["reason"] = reasons
    seg["scale"] = scales
    seg["rmse_m"] = rmses
    first = ["segment", "start_idx", "end_idx", "t_start", "t_end", "n_poses", "kind", "status", "reason",
             "scale", "rmse_m"]
    seg = seg[[c for c in first if c in seg.columns] + [c for c in seg.columns if c not in first]]
    idx = np.concatenate(index) if index else np.zeros(0, int)
    meta = dict(est.meta)
    meta["aligned_index"] = idx
    meta["segment"] = np.concatenate(seg_of) if seg_of else np.zeros(0, int)
    meta["alignment"] = f"piecewise {method}"
    if parts:
        out = est.replace(timestamps=est.timestamps[idx],
                          positions=np.concatenate([p.positions for p in parts]),
                          orientations=np.concatenate([p.orientations for p in parts]), meta=meta)
    else:
        out = est.replace(timestamps=np.zeros(0), positions=np.zeros((0, 3)),
                          orientations=np.zeros((0, 4)), meta=meta)
    return out, seg
