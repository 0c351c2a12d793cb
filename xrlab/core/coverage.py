"""How much of a recording was tracked, and tracked well: completion and recall.

APE and RPE only see the poses that exist: a run that lost tracking for most of a sequence gets
a *lower* APE than one that tracked throughout with a little more error (evo issue #673).
These two measures count what is missing.

:func:`completion` -- the share of the reference's duration ``[t_ref_0, t_ref_end]`` at which the
estimate has a pose. Monado's SLAM metrics (``completion.py`` of the xrtslam-metrics tools,
``CompletionStats.tracking_completion``) divide the estimate's span by the ground truth's,
``(t_est_end - t_est_0) / (t_gt_end - t_gt_0)``, which does not see a loss in the middle. xrlab
counts every gap: the estimate (its stamps shifted by ``offset``, ``t_ref = t_est + offset``)
covers each of its poses to within ``max_diff`` (the association tolerance) on both sides, and
every step between consecutive poses that is not a gap; a gap is a step longer than
``max(2 max_diff, gap_factor x the median step)`` (the gap rule of ``xrlab traj``, default
factor 3). So a device sampling more slowly than ``2 max_diff`` is not counted lost between its
samples, and a loss of tracking that stops the poses is. The uncovered parts of the reference
span are the lost intervals.

:func:`recall` -- LaMAR's localisation recall (Sarlin et al., ECCV 2022; ``lamar/tasks/
pose_estimation.py``, ``evaluate``, and ``lamar/utils/localization.py``,
``compute_pose_errors``): over a set of queries, the share whose estimate has a translation
error ``< t_m`` **and** a rotation error ``< r_deg`` (strictly), a query without an estimate
counting as a failure (error ``inf``). The errors are LaMAR's: ``|t_true - t_est|`` (m) and the
angle of ``R_est^T R_true`` (deg), i.e. the magnitude of ``T_est^-1 T_true``. LaMAR's default
thresholds are (10 cm, 1 deg) and (1 m, 5 deg). For a trajectory the queries are the
reference's poses, all of them: the estimate at a query time is the estimate interpolated there
(lerp, slerp; its own pose at a sample time) when the time lies within a step that is not a gap,
else its nearest pose within ``max_diff``, else missing. The estimate must already be in the
reference's world (aligned, e.g. :meth:`xrlab.core.align.AlignmentResult.apply`).

Units: seconds, metres, degrees. Pure numpy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from xrlab.core import checks
from xrlab.core.rotations import quat_angle_between, quat_slerp
from xrlab.errors import MeasureError

__all__ = ["Completion", "completion", "Recall", "recall", "LAMAR_THRESHOLDS", "parse_thresholds"]

#: LaMAR's (translation m, rotation deg) thresholds (``Rt_thresholds``: (1 deg, 0.1 m), (5 deg, 1 m))
LAMAR_THRESHOLDS = ((0.1, 1.0), (1.0, 5.0))


def _stamps(est, offset, valid, what):
    """The estimate's distinct stamps on the reference clock, sorted, with the index of each
    into ``est`` (the first of repeated stamps)."""
    t = np.asarray(est.timestamps, dtype=np.float64) + offset
    idx = np.arange(len(t))
    if valid is not None:
        m = np.asarray(valid, bool).reshape(-1)
        if len(m) != len(t):
            raise MeasureError(f"{what}: valid has {len(m)} entries for {len(t)} poses of {est.name!r}")
        t, idx = t[m], idx[m]
    order = np.argsort(t, kind="stable")
    t, idx = t[order], idx[order]
    keep = np.ones(len(t), bool)
    keep[1:] = t[1:] > t[:-1]
    return t[keep], idx[keep]


def _gap_s(s, max_diff, gap_factor):
    """The step (s) beyond which two consecutive estimate poses leave a gap between them."""
    dt = np.diff(s)
    med = float(np.median(dt)) if len(dt) else 0.0
    return max(2.0 * max_diff, gap_factor * med)


def _runs(s, gap):
    """``(starts, ends)`` indices into ``s`` of the runs of poses whose steps are <= ``gap``."""
    if not len(s):
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    brk = np.flatnonzero(np.diff(s) > gap)
    return np.concatenate([[0], brk + 1]), np.concatenate([brk, [len(s) - 1]])


def _check(ref, est, max_diff, offset, gap_factor, what):
    checks.trajectory(ref, "ref", error=MeasureError)
    checks.trajectory(est, "est", error=MeasureError)
    max_diff = checks.number(max_diff, "max_diff", low=0.0, error=MeasureError)
    offset = checks.number(offset, "offset", error=MeasureError)
    gap_factor = checks.number(gap_factor, "gap_factor", low=1.0, error=MeasureError)
    if len(ref) < 2 or not ref.duration > 0:
        raise MeasureError(f"{what}: the reference {ref.name!r} has {len(ref)} poses and a duration of "
                           f"{ref.duration:g} s; it needs two poses and a positive duration")
    return max_diff, offset, gap_factor


@dataclass(frozen=True, eq=False)
class Completion:
    """Share of the reference duration with an estimate (:func:`completion`).

    Attributes
    ----------
    completion : float
        ``tracked_s / duration_s``, in [0, 1].
    duration_s, tracked_s : float
        The reference span and the part of it covered by the estimate, seconds.
    lost : ndarray (K, 2)
        Start and end (s, reference clock) of each lost interval, in time order.
    max_diff_s, gap_s : float
        The tolerance and the gap threshold used, seconds.
    """

    completion: float
    duration_s: float
    tracked_s: float
    lost: np.ndarray
    max_diff_s: float
    gap_s: float
    info: dict = field(default_factory=dict)

    @property
    def lost_s(self):
        """Seconds of the reference span without an estimate."""
        return float(self.duration_s - self.tracked_s)

    @property
    def stats(self):
        """A JSON-ready dict: ``completion``, ``duration_s``, ``tracked_s``, ``lost_s``,
        ``n_lost_intervals``, ``longest_lost_s`` (0 without a loss), ``lost`` (the intervals)."""
        d = self.lost[:, 1] - self.lost[:, 0] if len(self.lost) else np.zeros(0)
        return {"completion": self.completion, "duration_s": self.duration_s, "tracked_s": self.tracked_s,
                "lost_s": self.lost_s, "n_lost_intervals": int(len(self.lost)),
                "longest_lost_s": float(d.max()) if len(d) else 0.0, "lost": self.lost.tolist()}


def completion(ref, est, *, max_diff=0.01, offset=0.0, gap_factor=3.0, valid=None):
    """Share of the reference duration at which ``est`` has a pose (module doc for the rule).

    Parameters
    ----------
    ref, est : Trajectory
        Not associated: the whole reference (its first to last stamp is the duration scored) and
        the whole estimate.
    max_diff : float
        Association tolerance, seconds: each estimate pose covers this much time on each side.
    offset : float
        Seconds added to the estimate's stamps, ``t_ref = t_est + offset``.
    gap_factor : float
        A step longer than ``max(2 max_diff, gap_factor x median step)`` is a gap (>= 1).
    valid : array_like of bool (len(est),), optional
        Estimate poses to count (e.g. not the frozen poses :func:`xrlab.core.align.segment_tracking`
        flags lost); default all.

    Returns
    -------
    Completion

    Examples
    --------
    >>> import numpy as np
    >>> from xrlab.core.trajectory import Trajectory
    >>> t = np.arange(0, 10.0, 0.01)
    >>> q = np.tile([0, 0, 0, 1.0], (len(t), 1))
    >>> ref = Trajectory(t, np.zeros((len(t), 3)), q)
    >>> keep = (t < 3) | (t >= 6)                      # 3 s lost in the middle
    >>> est = Trajectory(t[keep], np.zeros((keep.sum(), 3)), q[keep])
    >>> round(completion(ref, est, max_diff=0.01).completion, 3)
    0.701
    """
    max_diff, offset, gap_factor = _check(ref, est, max_diff, offset, gap_factor, "completion")
    r0, r1 = float(ref.timestamps.min()), float(ref.timestamps.max())
    s, _ = _stamps(est, offset, valid, "completion")
    gap = _gap_s(s, max_diff, gap_factor)
    a, b = _runs(s, gap)
    lo = np.clip(s[a] - max_diff, r0, r1) if len(s) else np.zeros(0)
    hi = np.clip(s[b] + max_diff, r0, r1) if len(s) else np.zeros(0)
    covered = np.column_stack([lo, hi])[hi > lo]
    tracked = float(np.sum(covered[:, 1] - covered[:, 0])) if len(covered) else 0.0
    edges = np.concatenate([[r0], covered.reshape(-1), [r1]]).reshape(-1, 2)
    lost = edges[edges[:, 1] > edges[:, 0]]
    dur = r1 - r0
    return Completion(min(1.0, tracked / dur), dur, tracked, lost, max_diff, gap,
                      info={"ref_name": ref.name, "est_name": est.name, "offset_s": offset, "n_est": int(len(s))})


def parse_thresholds(thresholds):
    """``((t_m, r_deg), ...)`` as a tuple of float pairs, each positive and finite (or
    :class:`~xrlab.errors.MeasureError`)."""
    try:
        pairs = [tuple(float(x) for x in pair) for pair in thresholds]
    except (TypeError, ValueError):
        raise MeasureError(f"thresholds must be (translation m, rotation deg) pairs, got {thresholds!r}") from None
    if not pairs or any(len(p) != 2 or not all(math.isfinite(x) and x > 0 for x in p) for p in pairs):
        raise MeasureError(f"thresholds must be one or more (translation m, rotation deg) pairs of positive finite "
                           f"numbers, e.g. ((0.05, 5),), got {thresholds!r}")
    return tuple(pairs)


@dataclass(frozen=True, eq=False)
class Recall:
    """LaMAR-style recall over the reference's poses (:func:`recall`).

    Attributes
    ----------
    thresholds : tuple of (float, float)
        ``(translation m, rotation deg)`` pairs.
    recall : tuple of float
        Per pair, the share of reference poses with both errors below it (missing = failure).
    t_err_m, r_err_deg : ndarray (N,)
        Per reference pose; ``inf`` where the estimate has no pose.
    timestamps : ndarray (N,)
        The reference stamps (s).
    """

    thresholds: tuple
    recall: tuple
    t_err_m: np.ndarray
    r_err_deg: np.ndarray
    timestamps: np.ndarray
    info: dict = field(default_factory=dict)

    @property
    def n(self):
        """Number of queries (reference poses)."""
        return int(len(self.t_err_m))

    @property
    def n_missing(self):
        """Queries without an estimate."""
        return int(np.isinf(self.t_err_m).sum())

    @property
    def stats(self):
        """A JSON-ready dict: ``n``, ``n_missing`` and per threshold ``{"t_m", "r_deg", "recall"}``."""
        return {"n": self.n, "n_missing": self.n_missing,
                "thresholds": [{"t_m": t, "r_deg": r, "recall": v} for (t, r), v in zip(self.thresholds, self.recall)]}


def recall(ref, est, *, thresholds=((0.05, 5.0),), max_diff=0.01, offset=0.0, gap_factor=3.0, valid=None):
    """Share of the reference's poses that ``est`` gets within each (translation, rotation)
    threshold, a missing estimate counting as a failure (LaMAR's recall; module doc).

    Parameters
    ----------
    ref : Trajectory
        The whole reference: every pose is a query.
    est : Trajectory
        The whole estimate, **in the reference's world** (aligned).
    thresholds : sequence of (float, float)
        ``(translation m, rotation deg)`` pairs; a pose counts when both errors are strictly below.
    max_diff, offset, gap_factor, valid
        As :func:`completion` (which poses of the estimate exist at a query time).

    Returns
    -------
    Recall
    """
    max_diff, offset, gap_factor = _check(ref, est, max_diff, offset, gap_factor, "recall")
    pairs = parse_thresholds(thresholds)
    s, idx = _stamps(est, offset, valid, "recall")
    q_t = np.asarray(ref.timestamps, dtype=np.float64)
    n = len(q_t)
    t_err = np.full(n, np.inf)
    r_err = np.full(n, np.inf)
    if len(s):
        gap = _gap_s(s, max_diff, gap_factor)
        P, Q = est.positions[idx], est.orientations[idx]
        k = np.searchsorted(s, q_t, side="right")  # s[k-1] <= q < s[k]
        inside = (k >= 1) & (k < len(s))
        j = np.clip(k, 1, max(len(s) - 1, 1))
        i = j - 1
        interp = inside & (s[np.minimum(j, len(s) - 1)] - s[i] <= gap) if len(s) > 1 else np.zeros(n, bool)
        near = np.clip(np.searchsorted(s, q_t), 0, len(s) - 1)
        left = np.clip(near - 1, 0, len(s) - 1)
        near = np.where(np.abs(s[left] - q_t) < np.abs(s[near] - q_t), left, near)
        close = ~interp & (np.abs(s[near] - q_t) <= max_diff)
        p_est = np.full((n, 3), np.nan)
        q_est = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
        if interp.any():
            a, b = i[interp], j[interp]
            frac = (q_t[interp] - s[a]) / (s[b] - s[a])
            p_est[interp] = P[a] + frac[:, None] * (P[b] - P[a])
            q_est[interp] = quat_slerp(Q[a], Q[b], frac)
            exact = frac == 0.0  # a sample time: the sample itself, bit for bit
            p_est[np.flatnonzero(interp)[exact]] = P[a[exact]]
            q_est[np.flatnonzero(interp)[exact]] = Q[a[exact]]
        p_est[close], q_est[close] = P[near[close]], Q[near[close]]
        has = interp | close
        t_err[has] = np.linalg.norm(ref.positions[has] - p_est[has], axis=1)
        r_err[has] = np.degrees(quat_angle_between(q_est[has], ref.orientations[has]))
    values = tuple(float(np.mean((t_err < tm) & (r_err < rd))) for tm, rd in pairs)
    return Recall(pairs, values, t_err, r_err, q_t.copy(),
                  info={"ref_name": ref.name, "est_name": est.name, "max_diff_s": max_diff, "offset_s": offset})
