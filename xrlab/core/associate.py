"""Timestamp association: pair the poses of a reference and an estimate that belong together.

Three ways to pair two trajectories:

- :func:`associate` with ``method="nearest"`` (default): nearest timestamp within ``max_diff``,
  exactly the rule of evo 1.38.1 (``sync.associate_trajectories``), so scores computed with
  xrlab and with evo on the same files pair the same poses;
- :func:`associate` with ``method="interpolate"``: the same choice of which poses survive, then
  the *longer* trajectory (the one with more poses, as evo 1.38) is resampled at the matched
  times of the shorter one by linear interpolation and slerp -- but, unlike evo, never
  extrapolated or bridged across gaps longer than ``max_gap``; those poses are dropped and
  counted;
- :func:`associate_by_index` for files without timestamps (KITTI): by frame number (the line
  a pose came from), so a frame refused in one file never shifts the later pairs.

Clock convention: ``offset`` (s) is added to the estimate's timestamps for matching only,
``t_reference = t_estimate + offset``. Each returned trajectory keeps its own timestamps.

The counts of what was matched and what was dropped are in an :class:`Association`, stored in
``meta["association"]`` of both returned trajectories (and returned by
:func:`associate_with_report`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from xrlab.core import checks
from xrlab.errors import AssociationError
from xrlab.core.trajectory import FILE_ORDER_KEY, REPEATED_TIMESTAMPS_KEY

__all__ = [
    "Association",
    "associate",
    "associate_with_report",
    "associate_by_index",
    "matching_indices",
    "nearest_indices",
    "REPEATED_TIMESTAMPS_KEY",
]

_METHODS = ("nearest", "interpolate")
_BLOCK = 1 << 16  # query stamps per block in nearest_indices (bounds its temporaries)


@dataclass(frozen=True)
class Association:
    """What an association kept and dropped. Every count refers to poses.

    Attributes
    ----------
    method : str
        ``"nearest"``, ``"interpolate"`` or ``"index"``.
    n_ref, n_est : int
        Poses in the inputs.
    n_matched : int
        Pairs returned (the length of both returned trajectories).
    n_dropped_ref, n_dropped_est : int
        Input poses of each side that appear in no pair. For the longer side of a nearest-time
        association this counts poses never chosen, so ``n_matched + n_dropped`` exceeds the
        input count by ``n_repeated`` when poses were used twice. The side resampled by
        ``method="interpolate"`` reports 0 (its poses are used as interpolation support).
    n_repeated : int
        Pairs that reuse a pose of the longer trajectory already used by the previous pair
        (the matching is not one-to-one; 0 for the interpolated and index methods).
    n_unmatched : int
        Poses of the driving (shorter) trajectory without a partner within ``max_diff``.
    n_outside_range : int
        ``method="interpolate"`` only: matched times outside the longer trajectory's time range,
        which would need extrapolation (evo clamps them to the end pose); dropped.
    n_in_gap : int
        ``method="interpolate"`` only: matched times inside a gap longer than ``max_gap``; dropped.
    driver : str
        ``"ref"`` or ``"est"``: the trajectory with fewer poses, whose poses are searched for
        partners (on a tie the estimate drives, as in evo).
    interpolated : str or None
        Which side was resampled (``"ref"``/``"est"``) with ``method="interpolate"``.
    max_diff, offset : float
        Seconds; ``t_reference = t_estimate + offset``.
    max_gap : float or None
        Seconds, for ``method="interpolate"``.
    """

    method: str
    n_ref: int
    n_est: int
    n_matched: int
    n_dropped_ref: int
    n_dropped_est: int
    n_repeated: int
    n_unmatched: int
    n_outside_range: int
    n_in_gap: int
    driver: str
    interpolated: str | None
    max_diff: float
    offset: float
    max_gap: float | None

    def to_dict(self):
        """A plain dict (JSON-ready)."""
        return asdict(self)

    def summary(self):
        """One line for logs and CLI output."""
        s = (f"{self.n_matched} pairs ({self.method}) from {self.n_ref} reference and {self.n_est} "
             f"estimate poses; dropped {self.n_dropped_ref} ref, {self.n_dropped_est} est")
        if self.n_unmatched:
            s += f"; {self.n_unmatched} {self.driver} poses had no partner within {self.max_diff} s"
        if self.n_repeated:
            s += f"; {self.n_repeated} pairs reuse a pose"
        if self.n_outside_range or self.n_in_gap:
            s += (f"; interpolation refused {self.n_outside_range} outside the range and "
                  f"{self.n_in_gap} in gaps > {self.max_gap} s")
        if self.offset:
            s += f"; offset {self.offset:+.6f} s"
        return s


# --------------------------------------------------------------------------- index level
def nearest_indices(t_short, t_long, *, max_diff):
    """For each time in ``t_short``, the index of the nearest time in the sorted ``t_long``.

    The rule (evo 1.38.1 ``matching_time_indices`` on sorted input, vectorised): times outside
    ``[t_long[0] - max_diff, t_long[-1] + max_diff]`` are skipped; otherwise
    ``j = searchsorted(t_long, s, "right")`` clamped to ``n - 1``, ``ub = t_long[j] - s``,
    ``lb = s - t_long[j-1]`` (infinite for ``j = 0``); ``j`` is taken if ``ub <= max_diff`` and
    ``ub < lb``, else ``j - 1`` if ``lb <= max_diff`` and ``lb <= ub`` (ties go to the lower
    index), else ``s`` has no partner. Cost ``O(S log L)``.

    When ``t_long`` is not sorted (a file kept in file order, ``time_order="file"``) the rule is
    evo's fallback, its linear search: the first minimum of ``|t_long - s|`` in array order,
    taken if it is ``<= max_diff``. It is computed in ``O((S + L) log L)`` on a stable sort of
    ``t_long`` (among equal stamps the first in array order), which gives the same index as
    the linear search unless two *different* stamps lie at exactly the same rounded distance
    from ``s``, impossible for stamps within a factor 2 of ``s`` (exact subtraction).

    Parameters
    ----------
    t_short : array_like (S,)
        Query times, seconds (any order).
    t_long : array_like (L,)
        Times, seconds, already shifted onto the clock of ``t_short``; non-decreasing for the
        binary-search rule, any order for the linear-search fallback.
    max_diff : float
        Largest accepted ``|t_long[j] - s|``, seconds, inclusive.

    Returns
    -------
    short_idx, long_idx : ndarray of int64
        Matching index pairs, in the order of ``t_short``.

    Examples
    --------
    >>> nearest_indices([0.0, 0.5, 1.0], [0.0, 0.25, 0.75, 1.0], 0.3)
    (array([0, 1, 2]), array([0, 1, 3]))
    """
    s = np.asarray(t_short, dtype=np.float64).reshape(-1)
    L = np.asarray(t_long, dtype=np.float64).reshape(-1)
    if len(L) == 0 or len(s) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    if len(L) > 1 and not (L[1:] >= L[:-1]).all():
        return _first_nearest_unsorted(s, L, max_diff)
    lo, hi, last = L[0] - max_diff, L[-1] + max_diff, len(L) - 1
    # filled block by block (bounded temporaries); the returned arrays are views of these
    short_idx = np.empty(len(s), np.int64)
    long_idx = np.empty(len(s), np.int64)
    n = 0
    for b in range(0, len(s), _BLOCK):
        sb = s[b:b + _BLOCK]
        j = np.searchsorted(L, sb, side="right")
        np.minimum(j, last, out=j)
        ub = L[j] - sb
        lb = np.where(j > 0, sb - L[np.maximum(j - 1, 0)], np.inf)
        take_ub = (ub <= max_diff) & (ub < lb)
        keep = take_ub | ((lb <= max_diff) & (lb <= ub))
        keep &= (sb >= lo) & (sb <= hi)
        k = np.flatnonzero(keep)
        short_idx[n:n + len(k)] = k + b
        long_idx[n:n + len(k)] = j[k] - ~take_ub[k]  # j, or j - 1 when the lower neighbour wins
        n += len(k)
    return short_idx[:n], long_idx[:n]


def _first_nearest_unsorted(s, L, max_diff):
    """evo's linear search for unsorted ``L`` (see :func:`nearest_indices`), vectorised."""
    order = np.argsort(L, kind="stable")
    Ls = L[order]
    n = len(Ls)
    k = np.searchsorted(Ls, s, side="left")  # Ls[k-1] < s <= Ls[k]
    has_lo, has_hi = k > 0, k < n
    lo = Ls[np.maximum(k - 1, 0)]
    hi = Ls[np.minimum(k, n - 1)]
    d_lo = np.where(has_lo, s - lo, np.inf)  # = |lo - s| exactly (IEEE subtraction is sign-symmetric)
    d_hi = np.where(has_hi, hi - s, np.inf)
    d = np.minimum(d_lo, d_hi)
    # the first in array order among the equal stamps of each side: the head of its run in the stable sort
    i_lo = order[np.searchsorted(Ls, lo, side="left")]
    i_hi = order[np.minimum(k, n - 1)]
    big = np.iinfo(np.int64).max
    best = np.minimum(np.where(d_lo == d, i_lo, big), np.where(d_hi == d, i_hi, big))
    keep = d <= max_diff
    return np.flatnonzero(keep).astype(np.int64), best[keep].astype(np.int64)


def matching_indices(t_ref, t_est, *, max_diff=0.01, offset=0.0):
    """Index pairs of the nearest-time association of evo 1.38.1.

    The array with fewer stamps drives (on equal length the estimate drives); ``offset`` (s) is
    applied to a copy of the *other* array's stamps so that, in effect, estimate stamps are
    matched as ``t_est + offset`` (``t_reference = t_estimate + offset``). Matching is not
    one-to-one: several driving stamps may pick the same partner.

    Parameters
    ----------
    t_ref, t_est : array_like
        Timestamps, seconds, in the trajectories' order (sorted, or file order: see
        :func:`nearest_indices`).
    max_diff : float
        Seconds, inclusive.
    offset : float
        Seconds added to the estimate's stamps for matching.

    Returns
    -------
    ref_idx, est_idx : ndarray of int64
        Equal-length index arrays, in time order.
    """
    t_ref = np.asarray(t_ref, dtype=np.float64).reshape(-1)
    t_est = np.asarray(t_est, dtype=np.float64).reshape(-1)
    max_diff = float(max_diff)
    offset = float(offset)
    if not max_diff >= 0:
        raise AssociationError(f"max_diff must be >= 0 seconds, got {max_diff}")
    est_longer = len(t_est) > len(t_ref)
    # (no shifted copy for a zero offset: t + 0.0 equals t in every comparison and difference)
    if est_longer:
        # the estimate is searched: shift it onto the reference clock
        ref_idx, est_idx = nearest_indices(t_ref, t_est + offset if offset else t_est, max_diff=max_diff)
    else:
        # the estimate drives: shift the reference onto the estimate clock
        est_idx, ref_idx = nearest_indices(t_est, t_ref + (-offset) if offset else t_ref, max_diff=max_diff)
    return ref_idx, est_idx


# --------------------------------------------------------------------------- trajectories
def _label(traj, default):
    return repr(traj.name) if traj.name else default


def _range(t):
    return f"{float(t[0])!r}..{float(t[-1])!r} s" if len(t) else "empty"


def _no_match_error(ref, est, max_diff, offset):
    tr, te = ref.timestamps, est.timestamps
    msg = (f"no matching timestamps between reference {_label(ref, '(unnamed)')} ({_range(tr)}, "
           f"{len(tr)} poses) and estimate {_label(est, '(unnamed)')} ({_range(te)} + offset "
           f"{offset} s, {len(te)} poses) within max_diff={max_diff} s")
    if len(tr) and len(te):
        lo, hi = te[0] + offset, te[-1] + offset
        if hi < tr[0] - max_diff or lo > tr[-1] + max_diff:
            need = tr[0] - te[0]
            msg += (f"; the time ranges do not overlap: an offset of about {need:+.6f} s "
                    f"(t_reference = t_estimate + offset) would align their starts -- are the "
                    f"clocks different (device vs Unix time)?")
        else:
            msg += ("; the ranges overlap, so the stamps are further apart than max_diff: "
                    "raise max_diff or use method='interpolate'")
    return AssociationError(msg)


def _with_meta(traj, report, *, repeated=False, file_order=False):
    meta = dict(traj.meta)
    meta["association"] = report
    if repeated:
        meta[REPEATED_TIMESTAMPS_KEY] = True
    if file_order:
        meta[FILE_ORDER_KEY] = True
    return meta


def _take(traj, idx, report):
    # the order is checked once the flags are known (replace() shares the arrays)
    out = traj.take(idx, meta={FILE_ORDER_KEY: True})
    t = out.timestamps
    # the pairs follow the driving trajectory; when that one is in file order (evo semantics on
    # an unsorted file) the other side's picks go back in time too
    return out.replace(meta=_with_meta(traj, report, repeated=bool((t[1:] == t[:-1]).any()),
                                       file_order=bool((t[1:] < t[:-1]).any())))


def _n_unused(n, idx):
    """How many of ``n`` poses no index in ``idx`` refers to (O(n), any order and repeats)."""
    used = np.zeros(n, bool)
    used[idx] = True
    return n - int(np.count_nonzero(used))


def associate_with_report(ref, est, *, max_diff=0.01, offset=0.0, method="nearest", max_gap=None):
    """Like :func:`associate`, and also return the :class:`Association` report.

    Returns
    -------
    ref_matched, est_matched : Trajectory
    report : Association
    """
    checks.trajectory(ref, "ref", error=AssociationError)
    checks.trajectory(est, "est", error=AssociationError)
    if method not in _METHODS:
        raise AssociationError(f"unknown association method {method!r}; use one of {_METHODS}")
    max_gap = checks.number(max_gap, "max_gap (seconds)", none=True, error=AssociationError)
    if max_gap is not None and not max_gap > 0:
        raise AssociationError(f"max_gap must be a positive number of seconds or None, got {max_gap}")
    max_diff = checks.number(max_diff, "max_diff (seconds)", error=AssociationError)
    offset = checks.number(offset, "offset (seconds, t_ref = t_est + offset)", error=AssociationError)
    if len(ref) == 0 or len(est) == 0:
        raise AssociationError(f"cannot associate an empty trajectory (reference {len(ref)} poses, "
                               f"estimate {len(est)} poses)")
    ref_idx, est_idx = matching_indices(ref.timestamps, est.timestamps, max_diff=max_diff, offset=offset)
    if len(ref_idx) == 0:
        raise _no_match_error(ref, est, max_diff, offset)
    est_longer = len(est) > len(ref)
    driver = "ref" if est_longer else "est"
    n_driver = len(ref) if est_longer else len(est)
    long_idx = est_idx if est_longer else ref_idx
    n_unmatched = n_driver - len(ref_idx)

    if method == "nearest":
        n_repeated = int(np.count_nonzero(long_idx[1:] == long_idx[:-1]))
        report = Association(
            method="nearest", n_ref=len(ref), n_est=len(est), n_matched=len(ref_idx),
            n_dropped_ref=_n_unused(len(ref), ref_idx), n_dropped_est=_n_unused(len(est), est_idx),
            n_repeated=n_repeated, n_unmatched=n_unmatched, n_outside_range=0, n_in_gap=0,
            driver=driver, interpolated=None, max_diff=max_diff, offset=offset, max_gap=None)
        return _take(ref, ref_idx, report), _take(est, est_idx, report), report

    # interpolate the longer side at the matched times of the driver, on the longer side's clock
    if est_longer:
        short, short_idx, long = ref, ref_idx, est
        times = ref.timestamps[ref_idx] + (-offset)
    else:
        short, short_idx, long = est, est_idx, ref
        times = est.timestamps[est_idx] + offset
    if len(long) < 2:
        raise AssociationError(f"cannot interpolate {_label(long, 'the longer trajectory')}: it has "
                               f"{len(long)} pose")
    t = long.timestamps
    in_range = (times >= t[0]) & (times <= t[-1])
    ok = long.interpolation_mask(times, max_gap=max_gap)
    n_outside = int(np.count_nonzero(~in_range))
    n_gap = int(np.count_nonzero(in_range & ~ok))
    if not ok.any():
        raise AssociationError(
            f"interpolation refused all {len(times)} matched times: {n_outside} lie outside "
            f"{_label(long, 'the longer trajectory')}'s range {_range(t)} and {n_gap} fall in gaps "
            f"longer than max_gap={max_gap} s")
    keep_idx = short_idx[ok]
    n = len(keep_idx)
    report = Association(
        method="interpolate", n_ref=len(ref), n_est=len(est), n_matched=n,
        n_dropped_ref=0 if not est_longer else len(ref) - n,
        n_dropped_est=0 if est_longer else len(est) - n,
        n_repeated=0, n_unmatched=n_unmatched, n_outside_range=n_outside, n_in_gap=n_gap,
        driver=driver, interpolated="est" if est_longer else "ref", max_diff=max_diff,
        offset=offset, max_gap=None if max_gap is None else float(max_gap))
    short_m = _take(short, keep_idx, report)
    long_m = long.interpolate(times[ok], max_gap=max_gap).replace(meta=_with_meta(long, report))
    if est_longer:
        return short_m, long_m, report
    return long_m, short_m, report


def associate(ref, est, *, max_diff=0.01, offset=0.0, method="nearest", max_gap=None):
    """Pair the poses of ``ref`` and ``est`` by timestamp.

    ``method="nearest"`` reproduces evo 1.38.1's ``associate_trajectories`` (nearest time):
    the trajectory with fewer poses drives (on a tie, the estimate); for each of its stamps the
    nearest stamp of the other within ``max_diff`` (inclusive) is chosen, ties going to the
    earlier pose; driving poses without a partner are dropped. The matching is not
    one-to-one: when the shorter trajectory is locally denser (e.g. across a gap of the other),
    two pairs may share a pose of the longer one; the returned trajectory then holds that pose
    twice (``meta["allow_repeated_timestamps"]``) and ``Association.n_repeated`` counts it.

    ``method="interpolate"`` keeps the same driving poses and resamples the *longer* trajectory
    (as evo 1.38 does) at their times, converted to its clock: positions by linear
    interpolation, orientations by slerp (:meth:`Trajectory.interpolate`). It never
    extrapolates (evo clamps to the end pose) and, with ``max_gap``, refuses times in gaps
    longer than ``max_gap`` seconds; the refused pairs are dropped and counted.

    Parameters
    ----------
    ref, est : Trajectory
        Reference (e.g. motion capture) and estimate (e.g. the headset).
    max_diff : float
        Largest accepted time difference, seconds (evo's default 0.01).
    offset : float
        Seconds added to the estimate's stamps for matching only
        (``t_reference = t_estimate + offset``); both outputs keep their own timestamps.
    method : {"nearest", "interpolate"}
    max_gap : float, optional
        For ``method="interpolate"``: longest gap (s) between two samples that may be
        interpolated across. None (default) accepts any gap inside the time range.

    Returns
    -------
    ref_matched, est_matched : Trajectory
        Equal lengths; pair k is ``(ref_matched[k], est_matched[k])``. Both carry the
        :class:`Association` report in ``meta["association"]``.

    Raises
    ------
    AssociationError
        No pair at all (the message gives both time ranges and, if they do not overlap, the
        offset that would align them), an empty input, or an unknown method.

    Examples
    --------
    >>> import numpy as np
    >>> from xrlab.core.trajectory import Trajectory
    >>> q = np.tile([0, 0, 0, 1.0], (4, 1))
    >>> ref = Trajectory(np.array([0.0, 0.1, 0.2, 0.3]), np.zeros((4, 3)), q, name="mocap")
    >>> est = Trajectory(np.array([0.004, 0.2, 0.295]), np.zeros((3, 3)), q[:3], name="hmd")
    >>> r, e = associate(ref, est, max_diff=0.01)
    >>> r.timestamps.tolist(), e.timestamps.tolist()
    ([0.0, 0.2, 0.3], [0.004, 0.2, 0.295])
    >>> e.meta["association"].n_matched
    3
    """
    r, e, _ = associate_with_report(ref, est, max_diff=max_diff, offset=offset, method=method, max_gap=max_gap)
    return r, e


def _frame_numbers(traj):
    """The frame number of each pose of a KITTI-style trajectory read without a rate
    (``meta["time_is_index"]``: its timestamps are the line's frame index), else None."""
    if not traj.meta.get("time_is_index"):
        return None
    return np.asarray(traj.timestamps).astype(np.int64)


def _lost_rows(traj):
    """Data rows the reader refused or moved (from ``meta["load_report"]``), 0 if unknown."""
    rep = traj.meta.get("load_report")
    if rep is None:
        return 0
    return int(rep.refused_total + rep.repaired.get("unsorted", 0))


def associate_by_index(ref, est):
    """Pair the poses of files without timestamps (KITTI) by frame.

    A KITTI reader keeps each pose's frame number (the data line it came from, refused lines
    included: ``meta["time_is_index"]``, and the file's frame count ``meta["n_frames"]``), so
    when both sides have frame numbers and the same frame count, pose pairs are the frames
    present in both: a frame refused in one file drops that frame only (counted
    in ``n_dropped_ref``/``n_dropped_est``) and every later pair keeps its identity. Otherwise
    pose k pairs with pose k, which is only meaningful when neither file lost a row.

    Raises
    ------
    AssociationError
        Different pose (or frame) counts, a side without frame numbers that lost
        rows in reading (pairing by position would shift every later pair), or no common frame.
    """
    if len(ref) == 0 or len(est) == 0:
        raise AssociationError("cannot associate empty trajectories")
    fr, fe = _frame_numbers(ref), _frame_numbers(est)
    if fr is not None and fe is not None:
        nr, ne = ref.meta.get("n_frames", len(ref)), est.meta.get("n_frames", len(est))
        if nr != ne:
            raise AssociationError(
                f"index association needs equal pose counts: reference {_label(ref, '(unnamed)')} has "
                f"{nr} frames, estimate {_label(est, '(unnamed)')} has {ne}; KITTI-style files have no "
                "timestamps, so cut both to the same frames")
        common, ri, ei = np.intersect1d(fr, fe, assume_unique=True, return_indices=True)
        if len(common) == 0:
            raise AssociationError(f"reference {_label(ref, '(unnamed)')} and estimate {_label(est, '(unnamed)')} "
                                   "share no frame number")
    else:
        for side, f, other in ((ref, fr, est), (est, fe, ref)):
            lost = (f is not None and not np.array_equal(f, np.arange(len(f)))) or \
                (f is None and _lost_rows(side) > 0)
            if lost:
                raise AssociationError(
                    f"index association: {_label(side, 'one side')} lost rows in reading (see its load "
                    f"report) and {_label(other, 'the other')} has no frame numbers, so pairing pose k "
                    "with pose k would shift every later pair; fix the file or give both sides timestamps")
        if len(ref) != len(est):
            raise AssociationError(
                f"index association needs equal pose counts: reference {_label(ref, '(unnamed)')} has "
                f"{len(ref)}, estimate {_label(est, '(unnamed)')} has {len(est)}; KITTI-style files have "
                f"no timestamps, so cut both to the same frames")
        ri = ei = np.arange(len(ref))
    n = len(ri)
    report = Association(
        method="index", n_ref=len(ref), n_est=len(est), n_matched=n, n_dropped_ref=len(ref) - n,
        n_dropped_est=len(est) - n, n_repeated=0, n_unmatched=0, n_outside_range=0, n_in_gap=0,
        driver="est", interpolated=None, max_diff=0.0, offset=0.0, max_gap=None)
    if n == len(ref) == len(est):
        return ref.replace(meta=_with_meta(ref, report)), est.replace(meta=_with_meta(est, report))
    return _take(ref, ri, report), _take(est, ei, report)
