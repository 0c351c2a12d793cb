"""Drift over path length: the KITTI odometry segment measure and rpg's sub-trajectory variant.

Both take two *associated* trajectories of equal length (pose k of ``ref`` belongs with pose k
of ``est``, as :func:`xrlab.core.metrics.ape` / :func:`~xrlab.core.metrics.rpe` take them), measure path
length on the **reference**, and score segments ``(f, l)`` of a nominal length ``L`` by the
error pose of the segment's relative motion.

:func:`segment_drift` -- KITTI devkit ``evaluate_odometry.cpp`` (``calcSequenceErrors``):

- start frames ``f = 0, s, 2s, ...`` (``step_frames = s``, KITTI: 10, one second at 10 Hz);
- for each length ``L``, the last frame ``l`` is the *first* frame with
  ``dist[l] > dist[f] + L`` (strictly; ``dist`` = cumulative ground-truth path); starts with no
  such frame give no segment;
- ``E = inv(inv(P_f) P_l) inv(G_f) G_l`` (``P`` = estimate, ``G`` = reference);
- ``t_err = |t(E)| / L`` (m/m), ``r_err = acos(max(min(0.5 (tr R_E - 1), 1), -1)) / L``
  (rad/m; KITTI's angle formula);
- reported: the mean over all segments of all lengths (``t_err`` in %, ``r_err`` in deg/m,
  the devkit's ``stats.txt`` in those units) and the mean per length.

``dtype="float32"`` reproduces the devkit's single precision (path distances accumulated in
float, the ``>`` test in float, the error formulas in float on the double-precision error
pose); the default ``float64`` does everything in double. Single precision matters at room
scale: ``acos`` of a float near 1 resolves angles of about 3.5e-4 rad only, 0.04 deg/m on a
0.5 m segment (measured: float32 and float64 r_err differ by up to 9e-4 rad/m on 0.5-5 m
segments), so use float64 for headsets and float32 to reproduce a KITTI table. Differences from the devkit: the
per-length means are reported for every length with its count ``n`` (the devkit's plots drop
lengths with fewer than 3 segments), and degrees are ``180 / pi`` (the devkit's gnuplot
scripts multiply by 57.3).

:func:`subtrajectory_drift` -- rpg_trajectory_evaluation's relative error
(``compute_relative_error``, ``compute_comparison_indices_length``):

- lengths default to 10, 20, 30, 40, 50 % of the reference path, truncated to 2 decimals;
- *every* pose is a start; its end is the pose ``j >= i`` whose path distance is nearest to
  ``dist[i] + L`` (the first such pose on ties), kept if that difference is ``< 0.2 L``;
- the error ``T_err = R_c2 (inv(G_i^-1 G_j) P_i^-1 P_j) R_c2^T`` (the inverse of KITTI's, turned
  into the world frame by the estimate's end rotation): its translation norm and angle are
  exactly KITTI's for the same pair; yaw and gravity (roll/pitch) come from its ``ZYX`` Euler
  angles about the gravity axis (rpg assumes z up; here the frame convention's up axis).
- xrlab differs from rpg where rpg has a bug: rpg appends only the starts that found an end and
  then uses the list position as the start index, so a start without an end (a gap in the
  ground truth larger than the tolerance) shifts every later pair; here each pair keeps its own
  start. rpg takes the path length for the default lengths from the raw ground truth (before
  association and cropping); here from the associated reference.
  rpg scales the estimate's relative translations by the Sim(3) scale and ignores the rigid part
  of the alignment: pass ``est`` Sim(3)-aligned (:func:`xrlab.core.align.align`) for the same numbers.

trajectopy's metre-based RPE is of the same family (KITTI's error formulas on
``inv(dG) dP``) but divides by each pair's *actual* reference path length, takes as end the
first pose whose path is ``>=`` the target (``searchsorted``, left) and chains consecutive pairs
unless all pairs are asked for; rpg and KITTI divide by the nominal ``L``. OpenVINS' ov_eval
computes relative errors over segment lengths hard-coded in its binaries (8-40 m).

Room-scale lengths (:data:`ROOM_LENGTHS_M`): KITTI's 100-800 m are car drives. The paper's
trials (§4.1) are walked in a 6 x 6 m mocap room: patrol (side to side with U-turns), lateral
shift, a semicircle around a table (inspect) and head rotation while standing. xrlab's
simulator of that protocol (:mod:`xrlab.sim.motion`: 3.5 m patrol legs, +-0.8 m shifts, a
1.3 m-radius semicircle) gives 31-60 m of head path per 60 s walking trial and under 1 m for
rotate. ``0.5, 1, 2, 3, 5`` m spans one side-step to a patrol leg and a bit more, so every
length has many segments per trial and a segment stays within one or two legs (the drift of
continuous tracking, not of the whole trial). A trial shorter than a length simply gives no
segment of it; lengths are always a parameter.

Units: metres, radians inside; the summary is in % and deg/m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from xrlab.core.frames import up_permutation
from xrlab.core.metrics import MetricResult, check_associated, gravity_axis_of, statistics
from xrlab.core.rotations import zyx_euler
from xrlab.errors import MetricError

__all__ = [
    "KITTI_LENGTHS_M",
    "ROOM_LENGTHS_M",
    "RPG_FRACTIONS",
    "SegmentDrift",
    "segment_drift",
    "subtrajectory_drift",
    "check_lengths",
    "kitti_segments",
    "rpg_segments",
]

#: KITTI odometry benchmark segment lengths, metres
KITTI_LENGTHS_M = (100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0)
#: room-scale default for headsets, metres (see the module docstring for why)
ROOM_LENGTHS_M = (0.5, 1.0, 2.0, 3.0, 5.0)
#: rpg_trajectory_evaluation's default sub-trajectory lengths, fractions of the path length
RPG_FRACTIONS = (0.1, 0.2, 0.3, 0.4, 0.5)
#: rpg's default tolerance on a sub-trajectory's length, as a fraction of it
RPG_TOLERANCE = 0.2


def check_lengths(lengths):
    """Validated segment lengths as a tuple of floats (metres): non-empty, positive, finite,
    no repeats. Raises :class:`~xrlab.errors.MetricError` naming the bad value."""
    try:
        vals = [float(v) for v in lengths]
    except (TypeError, ValueError):
        raise MetricError(f"segment lengths must be numbers (metres), got {lengths!r}") from None
    if not vals:
        raise MetricError("no segment lengths given")
    for v in vals:
        if not (math.isfinite(v) and v > 0):
            raise MetricError(f"segment length {v!r} m: lengths must be positive and finite")
    if len(set(vals)) != len(vals):
        dup = sorted({v for v in vals if vals.count(v) > 1})
        raise MetricError(f"segment length(s) {dup} given more than once")
    return tuple(vals)


def _label(v):
    return f"{v:g}"


# --------------------------------------------------------------------------- result
@dataclass(frozen=True, eq=False)
class SegmentDrift:
    """Drift errors of one trajectory pair over path segments of nominal lengths.

    Attributes
    ----------
    method : str
        ``"kitti"`` (:func:`segment_drift`) or ``"rpg"`` (:func:`subtrajectory_drift`).
    lengths : tuple of float
        The nominal lengths asked for, metres, in the order given.
    first, last : ndarray (K,) int
        Start and end pose index of each segment, into the associated trajectories.
    length : ndarray (K,)
        Nominal length ``L`` of each segment, metres (what the errors are divided by).
    trans_m : ndarray (K,)
        ``|t(E)|`` of the segment's error pose, metres.
    rot_rad : ndarray (K,)
        Rotation angle of the error pose, radians (KITTI's ``acos`` formula).
    yaw_rad, gravity_rad : ndarray (K,) or None
        rpg only: ``|yaw|`` and ``sqrt(pitch^2 + roll^2)`` of the world-frame error, radians.
    info : dict
        ``step_frames`` / ``tolerance``, ``dtype``, ``path_length_m``, ``ref_name``,
        ``est_name``, ``gravity_axis`` (rpg).
    """

    method: str
    lengths: tuple
    first: np.ndarray
    last: np.ndarray
    length: np.ndarray
    trans_m: np.ndarray
    rot_rad: np.ndarray
    yaw_rad: np.ndarray | None = None
    gravity_rad: np.ndarray | None = None
    info: dict = field(default_factory=dict)

    def __len__(self):
        return len(self.first)

    @property
    def t_err(self):
        """``|t(E)| / L`` per segment, m/m (x 100 = %)."""
        return self.trans_m / self.length

    @property
    def r_err(self):
        """Angle of ``E`` / ``L`` per segment, rad/m."""
        return self.rot_rad / self.length

    def summary(self, labels=None):
        """``{"n", "t_err_pct", "r_err_deg_per_m", "lengths": {label: {"n", "t_err_pct",
        "r_err_deg_per_m"}}}``: means over all segments and per length (``None`` where a length
        has no segment). ``labels`` names the lengths (default ``f"{L:g}"``, e.g. ``"100"``,
        ``"0.5"``); the CLI passes them as the user wrote them."""
        labels = [_label(v) for v in self.lengths] if labels is None else [str(s) for s in labels]
        if len(labels) != len(self.lengths):
            raise MetricError(f"{len(labels)} labels for {len(self.lengths)} lengths")
        t, r = np.asarray(self.t_err, np.float64), np.asarray(self.r_err, np.float64)

        def block(m):
            n = int(m.sum())
            return {"n": n,
                    "t_err_pct": float(100.0 * t[m].mean()) if n else None,
                    "r_err_deg_per_m": float(np.rad2deg(r[m].mean())) if n else None}

        out = block(np.ones(len(t), bool))
        out["lengths"] = {lab: block(self.length == L) for lab, L in zip(labels, self.lengths)}
        return out

    @property
    def stats(self):
        """:meth:`summary` with the default labels."""
        return self.summary()

    def to_frame(self):
        """One row per segment: ``first, last, length_m, trans_m, rot_deg, t_err_pct,
        r_err_deg_per_m`` (+ ``yaw_deg, gravity_deg`` for rpg); the method in ``df.attrs``."""
        import pandas as pd  # local import: the core runs on numpy/scipy; only this table needs pandas

        d = {"first": self.first, "last": self.last, "length_m": self.length, "trans_m": self.trans_m,
             "rot_deg": np.rad2deg(self.rot_rad), "t_err_pct": 100.0 * self.t_err,
             "r_err_deg_per_m": np.rad2deg(self.r_err)}
        if self.yaw_rad is not None:
            d["yaw_deg"] = np.rad2deg(self.yaw_rad)
            d["gravity_deg"] = np.rad2deg(self.gravity_rad)
        df = pd.DataFrame(d)
        df.attrs.update({"method": self.method, **self.info})
        return df

    def to_metric_result(self, ref, est):
        """The per-segment translational drift ``t_err`` (in %) as a :class:`~xrlab.core.metrics.MetricResult`.

        ``ref``, ``est``: the associated trajectories the drift was computed on. Segments come in
        time order (by end pose, then start), not grouped by length; ``timestamps_*`` are the
        segments' end stamps and ``pairs`` their ``(first, last)`` pose indices. This is what
        ``xrlab drift --save-results`` (evo's zip: ``error_array`` = t_err % per segment) and
        ``--save-plot`` write.
        """
        order = np.lexsort((np.asarray(self.first), np.asarray(self.last)))
        err = 100.0 * np.asarray(self.t_err, dtype=np.float64)[order]
        last = np.asarray(self.last, dtype=np.int64)[order]
        first = np.asarray(self.first, dtype=np.int64)[order]
        info = {"relation": "t_err", "unit": "%", "ref_name": ref.name, "est_name": est.name,
                "method": self.method, "lengths_m": ",".join(f"{v:g}" for v in self.lengths)}
        return MetricResult("drift", err, statistics(err), ref.timestamps[last], est.timestamps[last],
                            np.column_stack([first, last]), info)

    def __repr__(self):
        s = self.stats
        t = "n/a" if s["t_err_pct"] is None else f"{s['t_err_pct']:.4g} %"
        r = "n/a" if s["r_err_deg_per_m"] is None else f"{s['r_err_deg_per_m']:.4g} deg/m"
        return f"SegmentDrift({self.method}, n={s['n']}, t_err={t}, r_err={r})"


# --------------------------------------------------------------------------- segments
def _path(positions, dtype):
    """Cumulative path ``(N,)`` from the first pose: float64, or the devkit's float32 walk."""
    p = np.asarray(positions, dtype=np.float64)
    d = np.diff(p, axis=0)
    if dtype == "float32":
        d32 = d.astype(np.float32)  # float dx = (double) - (double)
        step = np.sqrt(d32[:, 0] * d32[:, 0] + d32[:, 1] * d32[:, 1] + d32[:, 2] * d32[:, 2])
        out = np.zeros(len(p), np.float32)
        np.cumsum(step, dtype=np.float32, out=out[1:])  # sequential float accumulation
        return out
    out = np.zeros(len(p))
    np.cumsum(np.sqrt(np.sum(d * d, axis=1)), out=out[1:])
    return out


def kitti_segments(dist, lengths, *, step_frames=10):
    """KITTI's segment choice on a cumulative path ``dist`` (non-decreasing, float32 or 64).

    For ``f = 0, step, 2 step, ...`` and each length ``L`` (in the given order, as the devkit
    loops): ``l`` = first index ``>= f`` with ``dist[l] > dist[f] + L`` (in ``dist``'s precision).

    Returns
    -------
    first, last, which : ndarray of int
        Start, end, and index of the length into ``lengths`` of every segment found, ordered
        by start frame then length.
    """
    dist = np.asarray(dist)
    starts = np.arange(0, len(dist), int(step_frames))
    Ls = np.asarray(lengths, dtype=dist.dtype)
    target = dist[starts][:, None] + Ls[None, :]        # in dist's precision, as the devkit
    last = np.searchsorted(dist, target.ravel(), side="right").reshape(target.shape)
    ok = last < len(dist)
    f = np.broadcast_to(starts[:, None], ok.shape)[ok]
    w = np.broadcast_to(np.arange(len(Ls))[None, :], ok.shape)[ok]
    return f.astype(np.int64), last[ok].astype(np.int64), w.astype(np.int64)


def rpg_segments(dist, length, tol):
    """rpg's pairs for one sub-trajectory length on a float64 cumulative path ``dist``.

    For every start ``i``: among ``j >= i`` the first ``j`` minimising
    ``|dist[j] - (dist[i] + length)|``, kept if that is ``< tol`` (strict), exactly as rpg's
    double loop, in ``O(N log N)``.

    Returns
    -------
    first, last : ndarray of int
    """
    D = np.asarray(dist, dtype=np.float64)
    N = len(D)
    i = np.arange(N)
    target = D + float(length)
    k = np.searchsorted(D, target, side="left")                 # first j with D[j] >= target
    has_hi = k < N
    e_hi = np.where(has_hi, np.abs(D[np.minimum(k, N - 1)] - target), np.inf)
    has_lo = k - 1 >= i
    lo_val = D[np.clip(k - 1, 0, N - 1)]
    e_lo = np.where(has_lo, np.abs(lo_val - target), np.inf)
    lo_first = np.maximum(np.searchsorted(D, lo_val, side="left"), i)   # first of its run
    use_lo = has_lo & (e_lo <= e_hi)
    j = np.where(use_lo, lo_first, k)
    e = np.where(use_lo, e_lo, e_hi)
    keep = e < float(tol)
    return i[keep].astype(np.int64), j[keep].astype(np.int64)


# --------------------------------------------------------------------------- errors
def _relative(R, p, f, l):
    """Rotation ``(K,3,3)`` and translation ``(K,3)`` of ``inv(T_f) T_l``."""
    Rf = R[f]
    Rrel = np.einsum("kji,kjl->kil", Rf, R[l])
    trel = np.einsum("kji,kj->ki", Rf, p[l] - p[f])
    return Rrel, trel


def _kitti_errors(ref, est, f, l, dtype):
    """``|t(E)|`` and KITTI's angle of ``E = inv(dP_est) dP_ref`` for pairs ``(f, l)``."""
    Rg, pg = ref.rotation_matrices(), ref.positions
    Rp, pp = est.rotation_matrices(), est.positions
    Rdg, tdg = _relative(Rg, pg, f, l)
    Rdp, tdp = _relative(Rp, pp, f, l)
    RE = np.einsum("kji,kjl->kil", Rdp, Rdg)                      # R_dp^T R_dg
    tE = np.einsum("kji,kj->ki", Rdp, tdg - tdp)                  # R_dp^T (t_dg - t_dp)
    if dtype == "float32":
        a, b, c = (RE[:, i, i].astype(np.float32) for i in range(3))
        s = (a + b) + c                                          # float a + b + c
        d = (0.5 * (s.astype(np.float64) - 1.0)).astype(np.float32)   # 0.5*(... - 1.0) in double
        rot = np.arccos(np.maximum(np.minimum(d, np.float32(1.0)), np.float32(-1.0)))
        t32 = tE.astype(np.float32)
        trans = np.sqrt(t32[:, 0] * t32[:, 0] + t32[:, 1] * t32[:, 1] + t32[:, 2] * t32[:, 2])
        return trans, rot
    tr = RE[:, 0, 0] + RE[:, 1, 1] + RE[:, 2, 2]
    rot = np.arccos(np.clip(0.5 * (tr - 1.0), -1.0, 1.0))
    return np.sqrt(np.sum(tE * tE, axis=1)), rot


def _check_step(step_frames):
    if isinstance(step_frames, bool) or not isinstance(step_frames, (int, np.integer)) or step_frames < 1:
        raise MetricError(f"step_frames must be a positive integer, got {step_frames!r}")
    return int(step_frames)


def segment_drift(ref, est, *, lengths=ROOM_LENGTHS_M, step_frames=10, dtype="float64"):
    """KITTI's drift over path segments (devkit ``calcSequenceErrors``; see the module docstring).

    Parameters
    ----------
    ref, est : Trajectory
        Associated (equal length); ``ref`` gives the path lengths. KITTI files associate by
        index (:func:`xrlab.core.associate.associate_by_index`). No alignment is needed (the
        measure uses relative motion only), but a Sim(3) scale changes it.
    lengths : sequence of float
        Nominal segment lengths, metres (default :data:`ROOM_LENGTHS_M`; KITTI's are
        :data:`KITTI_LENGTHS_M`).
    step_frames : int
        A segment starts at every ``step_frames``-th pose (KITTI: 10).
    dtype : {"float64", "float32"}
        ``"float32"`` reproduces the devkit's single precision.

    Returns
    -------
    SegmentDrift
        ``.stats`` is ``{"n", "t_err_pct", "r_err_deg_per_m", "lengths": {...}}``.

    Raises
    ------
    MetricError
        Unequal lengths, bad options, or no segment at all (the path is shorter than every L).

    Examples
    --------
    >>> import numpy as np
    >>> from xrlab.core.trajectory import Trajectory
    >>> t = np.arange(101) * 0.1
    >>> q = np.tile([0, 0, 0, 1.0], (101, 1))
    >>> ref = Trajectory(t, np.column_stack([t, 0 * t, 0 * t]), q)
    >>> est = Trajectory(t, np.column_stack([1.01 * t, 0 * t, 0 * t]), q)   # 1 % scale error
    >>> res = segment_drift(ref, est, lengths=[1, 2])
    >>> float((res.trans_m / (0.1 * (res.last - res.first))).max().round(9))  # 1 % of its path
    0.01
    >>> round(res.stats["t_err_pct"], 2)   # / L: segments end at the first pose *past* L
    1.08
    """
    lengths = check_lengths(lengths)
    step = _check_step(step_frames)
    if dtype not in ("float64", "float32"):
        raise MetricError(f"dtype must be 'float64' or 'float32', got {dtype!r}")
    check_associated(ref, est, "segment drift")
    dist = _path(ref.positions, dtype)
    f, l, w = kitti_segments(dist, lengths, step_frames=step)
    path = float(dist[-1])
    if len(f) == 0:
        raise MetricError(
            f"no segment of any length {list(lengths)} m: the reference {ref.name!r} path is "
            f"{path:.4g} m long ({len(ref)} poses); pass shorter lengths")
    trans, rot = _kitti_errors(ref, est, f, l, dtype)
    L = np.asarray(lengths, dtype=np.float64)[w]
    if dtype == "float32":  # the devkit stores t_err/len and r_err/len as float
        L32 = L.astype(np.float32)
        trans = (trans / L32).astype(np.float64) * L
        rot = (rot / L32).astype(np.float64) * L
    return SegmentDrift(
        method="kitti", lengths=lengths, first=f, last=l, length=L, trans_m=trans.astype(np.float64),
        rot_rad=rot.astype(np.float64),
        info={"step_frames": step, "dtype": dtype, "path_length_m": path, "ref_name": ref.name,
              "est_name": est.name})


# --------------------------------------------------------------------------- rpg
def subtrajectory_drift(ref, est, *, fractions=RPG_FRACTIONS, lengths=None, tolerance=RPG_TOLERANCE,
                        gravity_axis=None):
    """rpg_trajectory_evaluation's relative error over sub-trajectory lengths.

    Parameters
    ----------
    ref, est : Trajectory
        Associated (equal length); Sim(3)-aligned ``est`` reproduces rpg's scale handling.
    fractions : sequence of float
        Sub-trajectory lengths as fractions of the reference path, each truncated to 2
        decimals (rpg's default 10-50 %). Ignored when ``lengths`` is given.
    lengths : sequence of float, optional
        Sub-trajectory lengths in metres instead.
    tolerance : float
        A pair is kept when its path length is within ``tolerance * L`` of ``L`` (strictly).
    gravity_axis : {"x", "y", "z"}, optional
        Up axis for yaw/gravity (default: the reference frame convention's, else z as rpg).

    Returns
    -------
    SegmentDrift
        ``method="rpg"``; per length, segments from every start pose that has an end.
    """
    check_associated(ref, est, "sub-trajectory drift")
    if not (math.isfinite(tolerance) and tolerance > 0):
        raise MetricError(f"tolerance must be a positive fraction, got {tolerance!r}")
    dist = _path(ref.positions, "float64")
    path = float(dist[-1])
    if lengths is None:
        fr = check_lengths(fractions)
        lengths = [math.trunc(p * path * 100.0) / 100.0 for p in fr]   # rpg's truncate(., 2)
        if any(v <= 0 for v in lengths):
            raise MetricError(f"the reference path ({path:.4g} m) is too short for sub-trajectories "
                              f"of {list(fr)} of it at 1 cm resolution")
    lengths = check_lengths(lengths)
    axis, axis_why = gravity_axis_of(ref, gravity_axis, default="z")
    F, Lst, W = [], [], []
    for k, L in enumerate(lengths):
        f, l = rpg_segments(dist, L, tolerance * L)
        F.append(f)
        Lst.append(l)
        W.append(np.full(len(f), k))
    f, l, w = np.concatenate(F), np.concatenate(Lst), np.concatenate(W)
    if len(f) == 0:
        raise MetricError(f"no sub-trajectory of any length {list(lengths)} m within {tolerance:g} L on the "
                          f"reference {ref.name!r} path of {path:.4g} m")
    Rg, pg = ref.rotation_matrices(), ref.positions
    Rp, pp = est.rotation_matrices(), est.positions
    Rdg, tdg = _relative(Rg, pg, f, l)
    Rdp, tdp = _relative(Rp, pp, f, l)
    # T_err = inv(dG) dP, then in the world frame: R_c2 T_err R_c2^T (R_c2 = est rotation at l)
    Rerr = np.einsum("kji,kjl->kil", Rdg, Rdp)
    terr = np.einsum("kji,kj->ki", Rdg, tdp - tdg)
    Rc2 = Rp[l]
    Rw = Rc2 @ Rerr @ np.swapaxes(Rc2, 1, 2)
    trans = np.sqrt(np.sum(terr * terr, axis=1))     # rotation by R_c2 keeps the norm
    tr = Rw[:, 0, 0] + Rw[:, 1, 1] + Rw[:, 2, 2]
    rot = np.arccos(np.clip((tr - 1.0) / 2.0, -1.0, 1.0))
    perm = up_permutation(axis)
    yaw, pitch, roll = zyx_euler(Rw[:, perm][:, :, perm])
    return SegmentDrift(
        method="rpg", lengths=lengths, first=f, last=l, length=np.asarray(lengths, np.float64)[w],
        trans_m=trans, rot_rad=rot, yaw_rad=np.abs(yaw), gravity_rad=np.sqrt(pitch ** 2 + roll ** 2),
        info={"tolerance": tolerance, "dtype": "float64", "path_length_m": path, "ref_name": ref.name,
              "est_name": est.name, "gravity_axis": axis, "gravity_axis_source": axis_why})
