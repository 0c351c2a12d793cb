"""Ground-truth hygiene: find the rows of a motion-capture trajectory that no body produced.

A motion-capture logger writes three kinds of rows while a rigid body is not really tracked:

``zero``
    the position all zero (with or without an identity orientation): what a logger writes while
    the markers are occluded;
``frozen``
    the last pose repeated, exactly, on several consecutive samples while the body moves: a
    logger holding its last value;
``jump``
    poses a head cannot reach in the time given: a step faster than a running head, a turn
    faster than a head can turn, or an acceleration beyond what a head does without an impact
    (a marker swapped or mislabelled for some samples).

:func:`find_dropouts` finds them, in that order (zero rows first, then held copies among the
rest, then jumps among what is left), and returns a :class:`Dropouts`: the rows to drop, the
count per kind, the share of the recording's time they cover and the trajectory without them.
Nothing here reads a file: the caller names the file when it reports.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from xrlab.core import checks
from xrlab.core.rotations import quat_angle_between
from xrlab.errors import ArgumentError

__all__ = ["Dropouts", "DropoutLimits", "find_dropouts", "DROPOUT_KINDS"]

#: the kinds of dropout, in the order they are looked for
DROPOUT_KINDS = ("zero", "frozen", "jump")

#: at most this many earlier segments are tried as the predecessor of a segment (bounds the work
#: on a trajectory broken into very many pieces; a glitch longer than this many breaks is not bridged)
_MAX_PREDECESSORS = 256


@dataclass(frozen=True)
class DropoutLimits:
    """What a head can do: the limits :func:`find_dropouts` tests the rows against.

    Attributes
    ----------
    max_speed_m_s : float
        Fastest credible step, m/s (default 5: a running head; the testbed's fastest motion,
        the simulated side-steps, peaks at 1.9 m/s and patrol at 1.4 m/s, a walking head at
        about 2). A 30-row zero dropout implies 100-200 m/s.
    max_angular_speed_deg_s : float
        Fastest credible turn, degrees per second (default 1000; fast voluntary head turns peak
        at several hundred deg/s, the simulated patrol at 241).
    max_accel_m_s2 : float
        Largest credible acceleration, m/s^2 (default 100, about 10 g: voluntary head motion
        stays within 2-3 g, an impact such as heading a ball reaches 10-20 g). Measured between
        consecutive steps as the change of velocity over the time between their midpoints.
    min_deviation_m : float
        A velocity change is an acceleration jump only when it also moves the pose this far from
        where the previous velocity would have taken it, metres (default 0.01). Motion-capture
        noise (0.1-0.5 mm) makes sample-to-sample accelerations large at high rates (hundreds of
        m/s^2 at 500 Hz); this floor keeps them from counting. At 100 Hz the acceleration limit
        and the floor agree (100 m/s^2 x (0.01 s)^2 = 1 cm). The EuRoC MH_01 ground truth (200 Hz)
        has five steps of 5-9 mm in its first 5 s; they pass at 1 cm and would drop 1 % of the
        file at 5 mm.
    zero_tol_m : float
        A position whose every coordinate is within this of 0 is a zero row, metres (default
        1e-9: a logger writes literal zeros; no tracked body sits on the origin to a nanometre).
    repeat_tol : float
        Two consecutive poses are the same (a held value) when every position coordinate (m) and
        quaternion component differ by at most this (default 1e-12: a logger repeats the bytes).
    min_frozen_samples : int
        A held value counts once it is on at least this many consecutive samples (default 3).
    frozen_min_speed_m_s, frozen_min_rate_deg_s : float
        ... and the body moves around it: over ``frozen_window_s`` before the held run (up to
        its first row, the last real value) or after it (from the next real pose) the body
        moved at least this fast, displacement over time (defaults 0.05 m/s and 5 deg/s: a
        still body in a file rounded to the millimetre moves 0.01 m/s by this measure, a slowly
        turning head several times the limit). A still body logged with few decimals repeats
        its pose and is left alone.
    frozen_window_s : float
        The window of that test, seconds (default 0.1).
    """

    max_speed_m_s: float = 5.0
    max_angular_speed_deg_s: float = 1000.0
    max_accel_m_s2: float = 100.0
    min_deviation_m: float = 0.01
    zero_tol_m: float = 1e-9
    repeat_tol: float = 1e-12
    min_frozen_samples: int = 3
    frozen_min_speed_m_s: float = 0.05
    frozen_min_rate_deg_s: float = 5.0
    frozen_window_s: float = 0.1

    def __post_init__(self):
        for name in ("max_speed_m_s", "max_angular_speed_deg_s", "max_accel_m_s2", "frozen_min_speed_m_s",
                     "frozen_min_rate_deg_s", "frozen_window_s"):
            checks.number(getattr(self, name), name, low=0, low_open=True)
        for name in ("min_deviation_m", "zero_tol_m", "repeat_tol"):
            checks.number(getattr(self, name), name, low=0)
        checks.integer(self.min_frozen_samples, "min_frozen_samples", low=2)


@dataclass(frozen=True)
class Dropouts:
    """What :func:`find_dropouts` found in one trajectory.

    Attributes
    ----------
    dropped : ndarray of bool (N,)
        True for every row to drop.
    kinds : ndarray of str (N,)
        ``"zero"``, ``"frozen"``, ``"jump"`` for a dropped row, ``""`` for a kept one.
    counts : dict[str, int]
        Rows dropped per kind (every kind of :data:`DROPOUT_KINDS`, zeros included).
    share_of_time : float
        The share of the recording's time covered by the dropped rows, 0..1: each row stands
        for half the interval to each neighbour (the first and last for their half-step only),
        summed over the dropped rows and divided by the recording's duration.
    trajectory : Trajectory
        The input without the dropped rows (the input itself when nothing was dropped).
    """

    dropped: np.ndarray
    kinds: np.ndarray
    counts: dict = field(default_factory=dict)
    share_of_time: float = 0.0
    trajectory: object = None

    @property
    def n_dropped(self):
        """Rows dropped, all kinds."""
        return int(self.dropped.sum())

    def summary(self):
        """``"30 rows (zero 30), 1.6 % of the time"``: the counts in words (kinds with rows only)."""
        parts = ", ".join(f"{k} {n}" for k, n in self.counts.items() if n)
        return f"{self.n_dropped} rows ({parts or 'none'}), {100.0 * self.share_of_time:.1f} % of the time"


def find_dropouts(ref, *, limits=None):
    """The rows of a reference (motion-capture) trajectory that no body produced, and the
    trajectory without them.

    Parameters
    ----------
    ref : Trajectory
        Timestamps in seconds (strictly increasing), positions in metres, unit quaternions.
        Meant for a tracked rigid body in a room (a head, a headset's markers): the limits are a
        head's. A trajectory expressed relative to its first pose (KITTI-style) starts at the
        origin: its first row is then a zero row.
    limits : DropoutLimits, optional
        The thresholds (default :class:`DropoutLimits` ``()``: 5 m/s, 1000 deg/s, 100 m/s^2 with a
        1 cm floor; held runs of 3 samples while moving at 0.05 m/s or 5 deg/s).

    Returns
    -------
    Dropouts

    Notes
    -----
    In order:

    1. **zero**: every row whose position is within ``zero_tol_m`` of the origin.
    2. **frozen**: among the rest, runs of at least ``min_frozen_samples`` consecutive rows with
       the same pose (to ``repeat_tol``) where the body moved at least ``frozen_min_speed_m_s``
       or ``frozen_min_rate_deg_s`` over ``frozen_window_s`` before or after the run; the first row of the run (the last real value) is kept, the
       copies dropped.
    3. **jump**: among the rest, a step between consecutive rows is broken when it is faster than
       ``max_speed_m_s`` or ``max_angular_speed_deg_s``, or when its velocity differs from the
       velocities of both neighbouring steps by more than ``max_accel_m_s2`` (over the time
       between the steps' midpoints) and by more than ``min_deviation_m`` (over the step's own
       duration). The broken steps cut the rows into segments; the kept rows are the chain of
       segments, in time order, with the most rows in which each segment follows the previous
       one by a step that is not broken (checked the same way). So an isolated spike or a
       few glitched samples are dropped, a lasting step (the rest of the file moved) keeps the
       longer side, and a slow true motion across a tracking gap is kept.

    Examples
    --------
    >>> found = find_dropouts(ref)                     # doctest: +SKIP
    >>> found.counts, found.share_of_time              # doctest: +SKIP
    ({'zero': 30, 'frozen': 0, 'jump': 0}, 0.016)
    >>> clean = found.trajectory                       # doctest: +SKIP
    """
    checks.trajectory(ref, "ref")
    limits = DropoutLimits() if limits is None else limits
    if not isinstance(limits, DropoutLimits):
        raise ArgumentError("limits", f"must be a DropoutLimits, got {type(limits).__name__}")
    t, p, q = (np.asarray(a, dtype=np.float64) for a in (ref.timestamps, ref.positions, ref.orientations))
    n = len(t)
    kinds = np.full(n, "", dtype="<U6")
    kinds[np.all(np.abs(p) <= limits.zero_tol_m, axis=1)] = "zero"
    rest = np.flatnonzero(kinds == "")
    kinds[rest[_held_copies(t[rest], p[rest], q[rest], limits)]] = "frozen"
    rest = np.flatnonzero(kinds == "")
    kinds[rest[~_consistent_chain(t[rest], p[rest], q[rest], limits)]] = "jump"
    dropped = kinds != ""
    counts = {k: int((kinds == k).sum()) for k in DROPOUT_KINDS}
    traj = ref if not dropped.any() else ref[~dropped]
    return Dropouts(dropped, kinds, counts, _share_of_time(t, dropped), traj)


def _share_of_time(t, dropped):
    """Share of ``t[-1] - t[0]`` covered by the dropped rows, each row owning half of each
    neighbouring interval."""
    if len(t) < 2 or not dropped.any():
        return 0.0
    half = np.diff(t) / 2.0
    cell = np.zeros(len(t))
    cell[:-1] += half
    cell[1:] += half
    return float(cell[dropped].sum() / (t[-1] - t[0]))


def _held_copies(t, p, q, limits):
    """Boolean mask of the repeated copies of a held pose (runs of identical poses while moving)."""
    n = len(t)
    out = np.zeros(n, dtype=bool)
    if n < limits.min_frozen_samples:
        return out
    same = (np.abs(np.diff(p, axis=0)) <= limits.repeat_tol).all(axis=1) & \
        (np.abs(np.diff(q, axis=0)) <= limits.repeat_tol).all(axis=1)
    # runs of True in `same`: rows start..end (inclusive) share one pose
    edges = np.diff(np.concatenate([[0], same.astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)  # stop: index of the run's last row
    min_rate = np.radians(limits.frozen_min_rate_deg_s)
    w = limits.frozen_window_s
    for a, b in zip(starts, stops):
        if b - a + 1 < limits.min_frozen_samples:
            continue
        # the body's motion over a window before the hold (ending at its first row, the last
        # real value) and after it (from the next real pose): displacement over time, so that
        # a still body's rounding or noise does not add up to a speed
        i = max(0, int(np.searchsorted(t, t[a] - w, side="right")) - 1)
        moving = i < a and _rates_exceed(p[i], p[a], q[i], q[a], t[a] - t[i], limits.frozen_min_speed_m_s, min_rate)
        j = b + 1
        if j < n:
            k = min(n - 1, int(np.searchsorted(t, t[j] + w, side="left")))
            moving |= k > j and _rates_exceed(p[j], p[k], q[j], q[k], t[k] - t[j], limits.frozen_min_speed_m_s,
                                              min_rate)
        if moving:
            out[a + 1:b + 1] = True
    return out


def _rates_exceed(p0, p1, q0, q1, dt, speed, rate):
    """Whether the step p0,q0 -> p1,q1 over dt seconds is at least ``speed`` m/s or ``rate`` rad/s."""
    d = float(np.linalg.norm(p1 - p0))
    ang = float(quat_angle_between(q0[None], q1[None])[0])
    return d >= speed * dt or ang >= rate * dt


def _step_velocities(t, p):
    dt = np.diff(t)
    return dt, np.diff(p, axis=0) / dt[:, None]


def _breaks_with(v_a, v_b, t_mid_a, t_mid_b, dt_b, limits):
    """Whether the velocity change from step a to step b is an acceleration no head makes
    (arrays broadcast): above ``max_accel_m_s2`` over the time between the step midpoints and
    above ``min_deviation_m`` over step b's duration."""
    dv = np.linalg.norm(v_b - v_a, axis=-1)
    return (dv > limits.max_accel_m_s2 * np.abs(t_mid_b - t_mid_a)) & (dv * dt_b > limits.min_deviation_m)


def _too_fast(t0, t1, p0, p1, q0, q1, limits):
    """Whether the steps (arrays of rows) are faster than a head moves or turns."""
    dt = t1 - t0
    speed = np.linalg.norm(p1 - p0, axis=-1) / dt
    rate = quat_angle_between(q0, q1) / dt
    return (speed > limits.max_speed_m_s) | (rate > np.radians(limits.max_angular_speed_deg_s))


def _consistent_chain(t, p, q, limits):
    """Boolean mask of the rows kept: the longest chain of segments joined by unbroken steps."""
    n = len(t)
    if n < 2:
        return np.ones(n, dtype=bool)
    dt, v = _step_velocities(t, p)
    mid = (t[:-1] + t[1:]) / 2.0
    broken = _too_fast(t[:-1], t[1:], p[:-1], p[1:], q[:-1], q[1:], limits)
    if n >= 4:
        # a step whose velocity differs from both neighbouring steps' velocities; the first and
        # the last step have one neighbour, which cannot say which of the two is wrong: speed only
        prev = np.zeros(n - 1, dtype=bool)
        nxt = np.zeros(n - 1, dtype=bool)
        prev[1:] = _breaks_with(v[:-1], v[1:], mid[:-1], mid[1:], dt[1:], limits)
        nxt[:-1] = _breaks_with(v[1:], v[:-1], mid[1:], mid[:-1], dt[:-1], limits)
        broken |= prev & nxt
    if not broken.any():
        return np.ones(n, dtype=bool)
    cut = np.flatnonzero(broken) + 1
    starts = np.concatenate([[0], cut])
    ends = np.concatenate([cut, [n]]) - 1  # inclusive
    return _best_chain(t, p, q, starts, ends, broken, limits)


def _joins(t, p, q, a_start, a_end, b_start, b_end, broken, limits):
    """Whether segment ``b_start..b_end`` may follow each segment ``a_start..a_end`` (arrays).

    Next to each other (no row between them): when the step between them is not broken.
    Otherwise the bridging step over the rows left out must not be too fast, and its velocity
    must agree with the last step inside segment a and the first step inside segment b (where a
    segment has more than one row)."""
    adjacent = a_end + 1 == b_start
    ok = ~_too_fast(t[a_end], t[b_start], p[a_end], p[b_start], q[a_end], q[b_start], limits)
    dt_j = t[b_start] - t[a_end]
    v_j = (p[b_start] - p[a_end]) / dt_j[:, None]
    mid_j = (t[b_start] + t[a_end]) / 2.0
    inside = a_end > a_start
    i = np.where(inside, a_end - 1, a_end)
    dt_a = np.where(inside, t[a_end] - t[i], 1.0)
    v_a = (p[a_end] - p[i]) / dt_a[:, None]
    ok &= ~(inside & _breaks_with(v_a, v_j, (t[a_end] + t[i]) / 2.0, mid_j, dt_j, limits))
    if b_end > b_start:
        dt_b = t[b_start + 1] - t[b_start]
        v_b = (p[b_start + 1] - p[b_start]) / dt_b
        ok &= ~_breaks_with(v_j, v_b[None, :], mid_j, (t[b_start + 1] + t[b_start]) / 2.0, dt_b, limits)
    return np.where(adjacent, ~broken[np.minimum(a_end, len(broken) - 1)], ok)


def _best_chain(t, p, q, starts, ends, broken, limits):
    """Rows of the time-ordered chain of segments with the most rows, and of those the one with
    the fewest rows left out between its segments (dynamic programming over segments; each
    segment may follow any of the previous ``_MAX_PREDECESSORS`` it joins)."""
    m = len(starts)
    size = (ends - starts + 1).astype(np.int64)
    weight = len(t) + 1  # score = rows * weight - bridges: more rows first, then fewer bridges
    best = size * weight   # best score of a chain ending with segment k
    back = np.full(m, -1)
    for k in range(1, m):
        cand = np.arange(max(0, k - _MAX_PREDECESSORS), k)
        ok = _joins(t, p, q, starts[cand], ends[cand], starts[k], ends[k], broken, limits)
        if ok.any():
            c = cand[ok]
            score = best[c] + size[k] * weight - (ends[c] + 1 < starts[k])
            i = int(np.argmax(score))  # the first of equal chains: the earlier one
            best[k] = score[i]
            back[k] = c[i]
    keep = np.zeros(len(t), dtype=bool)
    k = int(np.argmax(best))
    while k >= 0:
        keep[starts[k]:ends[k] + 1] = True
        k = int(back[k])
    return keep
