"""Trajectory error metrics: absolute pose error (APE) and relative pose error (RPE).

Both take two *associated* trajectories of equal length (pose k of ``ref`` belongs with pose k
of ``est``; see :mod:`xrlab.core.associate`), already aligned if alignment is wanted (see
:mod:`xrlab.core.align`), and return a :class:`MetricResult`: per-pose (APE) or per-pair (RPE)
errors with their timestamps and the statistics ``n, rmse, mean, median, std, min, max, sse``.

The definitions, pair selection and statistics are those of evo 1.38.1 (``metrics.APE``,
``metrics.RPE``, ``filters.filter_pairs_by_*``), so the same poses give the same numbers (to
~1e-15 relative; the test-suite checks 1e-9 on real and randomised data), but every step is
vectorised and the all-pairs searches are not quadratic:

========================  ===========================  ===========================================
pair selection            evo 1.38.1                   here
========================  ===========================  ===========================================
frames                    O(N)                         O(N)
metres / seconds, consec  O(N) Python loop             O(N log N) numpy + a loop over *pairs*
metres / seconds, all     O(N^2) (argmin per start)    O(N log N): exact vectorised bisection
degrees / radians, consec O(N) scipy per pair          O(N log N) numpy + a loop over *pairs*
degrees / radians, all    O(N^2) scipy rotations       O(N log N + K_ball): k-d tree on
                                                       quaternions, see :func:`pairs_by_angle`
========================  ===========================  ===========================================

Conventions: metres, seconds, radians (``*_deg`` relations report degrees); quaternions
``x y z w``; ``E = est^-1 ref`` for APE and ``E = (Q_i^-1 Q_j)^-1 (P_i^-1 P_j)`` for RPE
(``Q`` = reference, ``P`` = estimate); standard deviation is the population one (ddof 0), as
in evo.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field

import numpy as np

from xrlab.core import checks
from xrlab.core.align import GRAVITY_AXES
from xrlab.core.frames import handedness, up_permutation
from xrlab.core.rotations import matrix_from_quat, rotation_angle, zyx_euler
from xrlab.errors import MetricError

__all__ = [
    "MetricResult",
    "check_associated",
    "gravity_axis_of",
    "ape",
    "ape_components",
    "APE_COMPONENTS",
    "rpe",
    "statistics",
    "rpe_pairs",
    "pairs_by_index",
    "pairs_by_path",
    "pairs_by_time",
    "pairs_by_angle",
    "APE_RELATIONS",
    "RPE_RELATIONS",
    "DELTA_UNITS",
    "STAT_KEYS",
]


#: statistic names, in the order of :attr:`MetricResult.stats`
STAT_KEYS = ("n", "rmse", "mean", "median", "std", "min", "max", "sse")

#: relation -> unit of the error values
_UNITS = {"trans": "m", "point_distance": "m", "angle_deg": "deg", "angle_rad": "rad",
          "full": "", "rot": ""}
APE_RELATIONS = ("trans", "angle_deg", "angle_rad", "full", "point_distance", "rot")
RPE_RELATIONS = APE_RELATIONS
_RELATION_ALIASES = {
    "translation_part": "trans", "translation": "trans", "t": "trans",
    "rotation_angle_deg": "angle_deg", "rotation_angle_rad": "angle_rad",
    "full_transformation": "full", "rotation_part": "rot",
}
#: delta units: frames, metres of path, seconds, degrees, radians
DELTA_UNITS = ("f", "m", "s", "deg", "rad")
_UNIT_ALIASES = {"frames": "f", "frame": "f", "meters": "m", "metres": "m", "meter": "m",
                 "metre": "m", "seconds": "s", "sec": "s", "degrees": "deg", "d": "deg",
                 "radians": "rad", "r": "rad"}

_CHUNK = 1 << 16  # pairs per block when computing RPE errors (bounds memory)


# --------------------------------------------------------------------------- result
@dataclass(frozen=True, eq=False)
class MetricResult:
    """Errors of one metric on one trajectory pair.

    Attributes
    ----------
    kind : str
        ``"ape"`` or ``"rpe"``.
    errors : ndarray (K,)
        Per pose (APE) or per pair (RPE), in ``info["unit"]``.
    stats : dict
        ``n, rmse, mean, median, std (population), min, max, sse`` (floats; ``n`` int).
    timestamps_ref, timestamps_est : ndarray (K,)
        Seconds, each on its own clock. For RPE, those of the pair's *end* pose ``j`` (as evo).
    pairs : ndarray
        APE: ``(K,)`` pose indices ``i``; RPE: ``(K, 2)`` index pairs ``(i, j)`` into the
        associated trajectories.
    info : dict
        ``relation``, ``unit``, ``ref_name``, ``est_name`` and for RPE ``delta``, ``delta_unit``,
        ``all_pairs``, ``pairs_from_reference``, ``rel_delta_tol``.
    """

    kind: str
    errors: np.ndarray
    stats: dict
    timestamps_ref: np.ndarray
    timestamps_est: np.ndarray
    pairs: np.ndarray
    info: dict = field(default_factory=dict)
    #: extra per-error columns (``(K,)`` arrays, e.g. :func:`ape_components`), added by
    #: :meth:`to_frame` after ``error``
    columns: dict = field(default_factory=dict)

    def __len__(self):
        return len(self.errors)

    @property
    def unit(self):
        """Unit of :attr:`errors` (``"m"``, ``"deg"``, ``"rad"`` or ``""``)."""
        return self.info.get("unit", "")

    @property
    def i(self):
        """Start index of each error (the pose index for APE)."""
        return self.pairs if self.pairs.ndim == 1 else self.pairs[:, 0]

    @property
    def j(self):
        """End index of each error (equal to :attr:`i` for APE)."""
        return self.pairs if self.pairs.ndim == 1 else self.pairs[:, 1]

    def to_frame(self):
        """A tidy DataFrame, one row per error: ``t_ref, t_est, i, j, error``.

        ``t_ref``/``t_est`` are seconds (the end pose for RPE), ``error`` in :attr:`unit`.
        The metric's description is in ``df.attrs`` (``kind`` plus :attr:`info`).
        """
        import pandas as pd  # local import: the core runs on numpy/scipy; only this table needs pandas

        df = pd.DataFrame({"t_ref": self.timestamps_ref, "t_est": self.timestamps_est,
                           "i": self.i.astype(np.int64), "j": self.j.astype(np.int64),
                           "error": self.errors, **self.columns})
        df.attrs.update({"kind": self.kind, **self.info})
        return df

    def column_stats(self):
        """:func:`statistics` of each extra column over its finite values (``{name: stats}``;
        a column with no finite value is left out)."""
        out = {}
        for k, v in self.columns.items():
            v = np.asarray(v, dtype=np.float64)
            v = v[np.isfinite(v)]
            if len(v):
                out[k] = statistics(v)
        return out

    def to_series(self):
        """The per-pose / per-pair error series as a DataFrame (same as :meth:`to_frame`)."""
        return self.to_frame()

    def table(self, digits=6):
        """The statistics as a small aligned text table."""
        lines = [self.title()]
        for k in STAT_KEYS:
            v = self.stats[k]
            if k == "n":
                lines.append(f"  {k:<7}{v:>{digits + 10}d}")
                continue
            unit = (f"{self.unit}^2" if k == "sse" else self.unit) if self.unit else ""
            lines.append(f"  {k:<7}{v:>{digits + 10}.{digits}g} {unit}".rstrip())
        return "\n".join(lines)

    def title(self):
        """One line naming the metric, e.g. ``RPE w.r.t. trans (m), delta 0.1 m (all pairs)``."""
        inf = self.info
        s = f"{self.kind.upper()} w.r.t. {inf.get('relation')}" + (f" ({self.unit})" if self.unit else "")
        if self.kind == "rpe":
            s += (f", delta {inf.get('delta')} {inf.get('delta_unit')}"
                  f" ({'all pairs' if inf.get('all_pairs') else 'consecutive pairs'})")
        return s

    def __repr__(self):
        st = self.stats
        return (f"MetricResult({self.title()!r}, n={st['n']}, rmse={st['rmse']:.6g}, "
                f"mean={st['mean']:.6g}, max={st['max']:.6g}{' ' + self.unit if self.unit else ''})")


def statistics(errors):
    """``n, rmse, mean, median, std, min, max, sse`` of an error array (evo's definitions).

    ``rmse = sqrt(mean(e^2))``, ``std`` is the population standard deviation (ddof 0) and
    ``sse = sum(e^2)``.

    Examples
    --------
    >>> statistics([3.0, 4.0])["rmse"] == (12.5) ** 0.5
    True
    """
    e = np.asarray(errors, dtype=np.float64).reshape(-1)
    if len(e) == 0:
        raise MetricError("no error values: statistics need at least one")
    sq = np.power(e, 2)
    return {"n": int(len(e)), "rmse": math.sqrt(np.mean(sq)), "mean": float(np.mean(e)),
            "median": float(np.median(e)), "std": float(np.std(e)), "min": float(np.min(e)),
            "max": float(np.max(e)), "sse": float(np.sum(sq))}


# --------------------------------------------------------------------------- checks
def _relation(relation):
    r = _RELATION_ALIASES.get(str(relation), str(relation))
    if r not in _UNITS:
        raise MetricError(f"unknown pose relation {relation!r}; use one of {APE_RELATIONS}")
    return r


def _delta_unit(unit):
    u = _UNIT_ALIASES.get(str(unit), str(unit))
    if u not in DELTA_UNITS:
        raise MetricError(f"unknown delta unit {unit!r}; use one of {DELTA_UNITS}")
    return u


def check_associated(ref, est, what):
    """Refuse anything but two associated trajectories (equal length, not empty) for ``what``
    (a metric's name, used in the :class:`MetricError` message)."""
    checks.trajectory(ref, "ref", error=MetricError)
    checks.trajectory(est, "est", error=MetricError)
    if len(ref) != len(est):
        raise MetricError(
            f"{what} needs associated trajectories of equal length: reference {ref.name!r} has "
            f"{len(ref)} poses, estimate {est.name!r} has {len(est)}; run "
            "xrlab.core.associate.associate(ref, est) first")
    if len(ref) == 0:
        raise MetricError(f"{what}: the trajectories are empty")


def _errors_from_R_t(relation, R_E, t_norm):
    """Error values from the rotation part ``R_E (K,3,3)`` and ``|t_E| (K,)`` of ``E``."""
    if relation == "trans":
        return t_norm
    if relation in ("angle_rad", "angle_deg"):
        a = np.abs(rotation_angle(R_E))
        return np.rad2deg(a) if relation == "angle_deg" else a
    D = R_E - np.eye(3)
    rot2 = np.einsum("kij,kij->k", D, D)
    if relation == "rot":
        return np.sqrt(rot2)
    return np.sqrt(rot2 + t_norm * t_norm)  # full: |E - I|_F of the 4x4 matrix


# --------------------------------------------------------------------------- decomposition
#: the columns :func:`ape_components` returns, in order, with their units
APE_COMPONENTS = (("ex", "m"), ("ey", "m"), ("ez", "m"), ("along", "m"), ("cross", "m"),
                  ("vertical", "m"), ("roll_deg", "deg"), ("pitch_deg", "deg"), ("yaw_deg", "deg"),
                  ("tilt_deg", "deg"))

_AXES = {"x": 0, "y": 1, "z": 2}


def gravity_axis_of(ref, gravity_axis, *, default=None):
    """The gravity (up) axis for a decomposition of errors against ``ref``.

    Returns ``(axis, why)``, ``axis`` one of ``'x'``, ``'y'``, ``'z'``: ``gravity_axis`` when
    given, else the one of ``ref``'s frame convention (:data:`xrlab.core.align.GRAVITY_AXES`),
    else ``default``; ``why`` says which, in words. Raises :class:`MetricError` for a bad
    ``gravity_axis``, or when neither the frame nor ``default`` defines one.
    """
    if gravity_axis is not None:
        if gravity_axis not in _AXES:
            raise MetricError(f"gravity_axis must be 'x', 'y' or 'z', got {gravity_axis!r}")
        return gravity_axis, "given"
    g = GRAVITY_AXES.get(ref.frame)
    if g is not None:
        return g, f"from the {ref.frame!r} frame convention"
    if default is None:
        raise MetricError(
            f"the reference {ref.name!r} is in the {ref.frame!r} frame convention, which does not say which "
            "axis is up: pass gravity_axis='x', 'y' or 'z' (or read the file with frame=...)")
    return default, f"{default} (default: the frame convention {ref.frame!r} does not define one)"


def _velocity(t, p, window):
    """Central-difference velocity ``(N, 3)`` m/s over about ``window`` seconds (one-sided at the
    ends; a zero time step gives 0)."""
    n = len(t)
    if n < 2:
        return np.zeros_like(p)
    dt = np.diff(t)
    med = float(np.median(dt[dt > 0])) if (dt > 0).any() else 1.0
    m = max(1, int(round(0.5 * window / med)))
    k = np.arange(n)
    lo, hi = np.clip(k - m, 0, n - 1), np.clip(k + m, 0, n - 1)
    span = t[hi] - t[lo]
    v = np.zeros_like(p)
    ok = span > 0
    v[ok] = (p[hi[ok]] - p[lo[ok]]) / span[ok, None]
    return v


def ape_components(ref, est, *, gravity_axis=None, min_speed=0.05, velocity_window=0.2):
    """Decomposition of each pose's absolute error (the columns of ``ape(..., decompose=True)``).

    With ``e = p_est - p_ref`` (m, reference world coordinates; trajectopy and rpg report
    ``p_ref - p_est``, the opposite sign), ``u`` the unit *up* vector (the frame convention's
    gravity axis: +y for ``arkit``/``openxr``/``unity``, +z for ``vicon``) and
    ``R_d = R_est R_ref^T`` the world-frame rotation error (rpg's ``e_R``):

    - ``ex, ey, ez``: the components of ``e`` (m);
    - ``vertical = e . u`` (m, positive: the estimate is above the truth);
    - ``along = e . a`` and ``cross = e . c`` (m): ``a`` is the horizontal direction of the
      reference velocity (central difference over ``velocity_window`` s, its component along
      ``u`` removed), ``c = u x a`` (to the left of travel; the sign is flipped in left-handed
      conventions such as ``unity`` so that it still points left). Where the reference's
      horizontal speed is below ``min_speed`` m/s (standing, turning on the spot, moving only
      vertically) the direction of travel is undefined and ``along``/``cross`` are **NaN**
      (never carried over from another pose); ``vertical`` is always defined;
    - ``yaw_deg, pitch_deg, roll_deg``: intrinsic Euler angles of ``R_d`` about (up, then the
      two horizontal axes in cyclic order): for ``z`` up ``R_d = Rz(yaw) Ry(pitch) Rx(roll)``,
      rpg's ``euler_from_matrix(e_R, 'rzyx')``; for ``y`` up the same with axes
      ``(z, x, y) -> (x, y, z)``, i.e. yaw about y, pitch about z, roll about x;
    - ``tilt_deg``: the angle between the true and the estimated gravity direction in the
      body, ``angle(R_ref^T u, R_est^T u) = angle(u, R_d u)``: the error of the device's
      "down", independent of heading (rpg's ``gravity`` error is ``sqrt(pitch^2 + roll^2)``,
      equal to it to first order).

    Where they differ: trajectopy's along-track follows the 3-D reference polyline to the next
    point (here: the horizontal velocity, since for XR the split that matters is height vs
    heading vs lateral), its vertical cross-track is perpendicular to that line (here: along
    gravity), it assumes z up (here: the frame convention's axis) and, when orientations are
    present, it expresses the deviation in the reference *body* axes instead; its rotation
    deviation is ``R_ref R_est^T`` with extrinsic ``xyz`` Euler angles (here the inverse, with
    yaw about gravity first, as rpg).

    Parameters
    ----------
    ref, est : Trajectory
        Associated (equal length), ``est`` aligned into ``ref``'s world.
    gravity_axis : {"x", "y", "z"}, optional
        The up axis; default from ``ref.frame`` (a MetricError when that is ``unknown``).
    min_speed : float
        m/s, see above.
    velocity_window : float
        Seconds.

    Returns
    -------
    dict
        ``name -> (N,) float array`` in the order of :data:`APE_COMPONENTS`.
    """
    check_associated(ref, est, "APE decomposition")
    axis, _ = gravity_axis_of(ref, gravity_axis)
    u = np.zeros(3)
    u[_AXES[axis]] = 1.0
    e = est.positions - ref.positions
    out = {"ex": e[:, 0].copy(), "ey": e[:, 1].copy(), "ez": e[:, 2].copy()}
    v = _velocity(ref.timestamps, ref.positions, velocity_window)
    vh = v - np.outer(v @ u, u)
    sp = np.linalg.norm(vh, axis=1)
    moving = sp >= min_speed
    a = np.full_like(vh, np.nan)
    a[moving] = vh[moving] / sp[moving, None]
    sign = -1.0 if ref.frame != "unknown" and handedness(ref.frame) == "left" else 1.0
    c = sign * np.cross(u, a)
    out["along"] = np.einsum("ki,ki->k", e, a)
    out["cross"] = np.einsum("ki,ki->k", e, c)
    out["vertical"] = e @ u
    Rd = np.einsum("kij,klj->kil", est.rotation_matrices(), ref.rotation_matrices())   # R_est R_ref^T
    perm = up_permutation(axis)
    yaw, pitch, roll = zyx_euler(Rd[:, perm][:, :, perm])
    out["roll_deg"], out["pitch_deg"], out["yaw_deg"] = np.rad2deg(roll), np.rad2deg(pitch), np.rad2deg(yaw)
    Ru = Rd @ u
    out["tilt_deg"] = np.rad2deg(np.arctan2(np.linalg.norm(np.cross(u, Ru), axis=1), Ru @ u))
    return {k: out[k] for k, _ in APE_COMPONENTS}


# --------------------------------------------------------------------------- APE
def ape(ref, est, *, relation="trans", decompose=False, gravity_axis=None):
    """Absolute pose error of each associated pose pair.

    Parameters
    ----------
    ref, est : Trajectory
        Associated (equal length) and, if wanted, aligned: ``est`` in ``ref``'s world.
    relation : {"trans", "point_distance", "angle_deg", "angle_rad", "full", "rot"}
        ``trans`` and ``point_distance`` (identical): ``|p_est - p_ref|`` [m]. The others use
        ``E = est^-1 ref``: ``angle_*`` its rotation angle (stable ``atan2`` form), ``full``
        ``|E - I|_F`` of the 4x4 matrix (mixes metres and radians, as evo), ``rot`` the chordal
        ``|R_E - I|_F``.
    decompose : bool
        Also compute :func:`ape_components` (per-axis, along/cross/vertical, roll/pitch/yaw,
        gravity tilt) as extra columns of :meth:`MetricResult.to_frame` (the errors and
        statistics are unchanged).
    gravity_axis : {"x", "y", "z"}, optional
        Up axis for ``decompose`` (default: from ``ref.frame``).

    Returns
    -------
    MetricResult
        ``pairs`` holds the pose index ``i``; timestamps are the poses' own.

    Examples
    --------
    >>> import numpy as np
    >>> from xrlab.core.trajectory import Trajectory
    >>> q = np.tile([0, 0, 0, 1.0], (2, 1))
    >>> ref = Trajectory([0.0, 1.0], [[0, 0, 0], [1, 0, 0]], q)
    >>> est = Trajectory([0.0, 1.0], [[0, 0.03, 0], [1, 0, 0.04]], q)
    >>> ape(ref, est).stats["max"]
    0.04
    """
    relation = _relation(relation)
    check_associated(ref, est, "APE")
    n = len(ref)
    err = np.empty(n)
    if relation in ("trans", "point_distance"):
        for s in range(0, n, _CHUNK):  # row by row: blocks give the same values, with bounded temporaries
            sl = slice(s, s + _CHUNK)
            err[sl] = np.linalg.norm(est.positions[sl] - ref.positions[sl], axis=1)
    else:
        for s in range(0, n, _CHUNK):  # blocks bound the memory of the (K,3,3) temporaries
            sl = slice(s, s + _CHUNK)
            Re = matrix_from_quat(est.orientations[sl])
            Rr = matrix_from_quat(ref.orientations[sl])
            R_E = np.einsum("kji,kjl->kil", Re, Rr)  # R_est^T R_ref
            t_E = np.einsum("kji,kj->ki", Re, ref.positions[sl] - est.positions[sl])
            err[sl] = _errors_from_R_t(relation, R_E, np.linalg.norm(t_E, axis=1))
    return MetricResult(
        kind="ape", errors=err, stats=statistics(err), timestamps_ref=ref.timestamps,
        timestamps_est=est.timestamps, pairs=np.arange(n, dtype=np.int64),
        info={"relation": relation, "unit": _UNITS[relation], "ref_name": ref.name,
              "est_name": est.name},
        columns=ape_components(ref, est, gravity_axis=gravity_axis) if decompose else {})


# --------------------------------------------------------------------------- pair selection
def _as_pairs(i, j):
    return np.column_stack([np.asarray(i, np.int64), np.asarray(j, np.int64)]).reshape(-1, 2)


def pairs_by_index(n, delta, *, all_pairs=False):
    """Index pairs ``delta`` frames apart among ``n`` poses (evo ``filter_pairs_by_index``).

    Consecutive: ``(0, d), (d, 2d), ...``; all pairs: ``(i, i + d)`` for every ``i + d < n``.
    """
    d = int(delta)
    if d != delta or d < 1:
        raise MetricError(f"a delta in frames must be a positive integer, got {delta!r}")
    if d >= n:  # no pair (and no overflow in arange for a huge delta)
        return _as_pairs([], [])
    if all_pairs:
        i = np.arange(max(n - d, 0))
        return _as_pairs(i, i + d)
    ids = np.arange(0, n, d)
    return _as_pairs(ids[:-1], ids[1:])


def _bisect_first(lo, hi, pred):
    """For each entry: the first ``j`` in ``[lo, hi)`` where the monotone predicate holds, or
    ``hi`` (which must be a point where it holds, or the end). ``pred(j, sel)`` evaluates it at
    ``j`` for the entries ``sel``. Vectorised over the entries still open, in place on ``lo``."""
    open_ = np.flatnonzero(lo < hi)
    l, h = lo[open_], hi[open_]
    while len(open_):
        mid = (l + h) >> 1
        ok = pred(mid, open_)
        h = np.where(ok, mid, h)
        l = np.where(ok, l, mid + 1)
        lo[open_] = l
        still = l < h
        open_, l, h = open_[still], l[still], h[still]
    return lo


def _first_reaching(D, starts, delta):
    """For each ``i`` in ``starts``: the first ``j`` in ``[i + 1, N)`` with
    ``fl(D[j] - D[i]) - delta >= 0``, or ``N`` if none.

    Exact for any non-decreasing ``D`` (the predicate is monotone in ``j`` because floating
    point subtraction is monotone). Two searches of ``D[i] + delta -+ m`` bracket the answer:
    with ``m = 8 eps (|D[i]| + |delta|)``, larger than every rounding involved, each ``j`` with
    ``D[j]`` below the lower key fails the predicate and each at or above the upper key meets
    it; a vectorised bisection on the predicate itself decides the (usually empty) bracket.
    ``O(len(starts) log N)``, with the cache-friendly sorted searches of ``numpy.searchsorted``.
    """
    starts = np.asarray(starts, dtype=np.int64)
    if len(starts) == 0:
        return starts
    Di = D[starts]
    key = Di + delta
    m = 8.0 * np.finfo(float).eps * (np.abs(Di) + abs(delta)) + 1e-300
    lo_key, hi_key = key - m, key + m
    # both searches within the window of D that the keys span (a few cache-resident blocks)
    w0, w1 = (int(np.searchsorted(D, k, side="left")) for k in (lo_key.min(), hi_key.max()))
    lo = np.maximum(np.searchsorted(D[w0:w1], lo_key, side="left") + w0, starts + 1)
    hi = np.maximum(np.searchsorted(D[w0:w1], hi_key, side="left") + w0, lo)
    return _bisect_first(lo, hi, lambda j, sel: (D[j] - Di[sel]) - delta >= 0)


def _all_pairs_nearest(D, delta, tol):
    """evo's all-pairs rule on a non-decreasing array ``D`` (cumulative path or time).

    For every start ``i < N - 1``: ``d_j = D[j] - D[i]`` for ``j > i``, ``c = argmin |d_j - delta|``
    (the *first* minimum), kept if ``|d_c - delta| <= tol``. ``|d_j - delta|`` is non-increasing
    below the crossing ``j* = first j with d_j - delta >= 0`` and non-decreasing from it, so the
    minimum is either ``j*`` or the first index of the run of equal values ending at ``j* - 1``;
    both are found by exact bisections on the same floating-point expressions evo evaluates.
    """
    D = np.asarray(D, dtype=np.float64)
    N = len(D)
    if N < 2:
        return np.zeros((0, 2), np.int64)
    # blocks of start indices bound the temporaries (about 20 arrays of the block size); at most
    # one pair per start, so the pairs go straight into one array
    out = np.empty((N - 1, 2), np.int64)
    k = 0
    for s in range(0, N - 1, _CHUNK):
        block = _all_pairs_block(D, np.arange(s, min(s + _CHUNK, N - 1), dtype=np.int64), delta, tol)
        out[k:k + len(block)] = block
        k += len(block)
    return out[:k] if 2 * k >= len(out) else out[:k].copy()  # (a copy when most starts found no pair)


def _all_pairs_block(D, i, delta, tol):
    N = len(D)
    Di = D[i]
    js = _first_reaching(D, i, delta)                       # high-side candidate (or N)
    has_hi = js < N
    e_hi = np.where(has_hi, np.abs((D[np.minimum(js, N - 1)] - Di) - delta), np.inf)
    has_lo = js - 1 >= i + 1
    jl_last = np.maximum(js - 1, i + 1)
    a = np.where(has_lo, np.abs((D[np.minimum(jl_last, N - 1)] - Di) - delta), np.inf)
    # first j in [i+1, js-1] with |d_j - delta| <= a (the start of the run of the minimum)
    jl = jl_last.copy()
    if has_lo.any():
        k = np.flatnonzero(has_lo)
        lo, hi = i[k] + 1, jl_last[k].copy()
        Dk, ak = Di[k], a[k]
        # usually the run is one pose long: if jl_last - 1 is worse, jl_last is the answer
        prev = np.maximum(hi - 1, lo)
        run = (hi > lo) & (np.abs((D[prev] - Dk) - delta) <= ak)
        hi[run] = prev[run]
        lo[~run] = hi[~run]
        jl[k] = _bisect_first(lo, hi, lambda j, sel: np.abs((D[j] - Dk[sel]) - delta) <= ak[sel])
    use_lo = has_lo & (a <= e_hi)
    c = np.where(use_lo, jl, js)
    e = np.where(use_lo, a, e_hi)
    keep = (has_lo | has_hi) & ~(e > tol)
    return _as_pairs(i[keep], c[keep])


def _chain(steps, delta):
    """evo's consecutive accumulate-and-reset walk over ``steps`` (``steps[k]`` = increment from
    pose k to k+1, >= 0): starting at ``s = 0`` with a sum of 0.0, add steps until the sum is
    ``>= delta`` at pose ``e``; emit ``(s, e)``, restart from ``s = e``; overshoot is dropped.

    The next ``e`` is found for every start at once from the global cumulative sum; only where
    that float sum lies within a rigorous rounding bound of ``delta`` is the segment summed
    again sequentially (exactly as evo's ``+=``). The remaining loop runs once per *pair*.
    """
    steps = np.asarray(steps, dtype=np.float64)
    N = len(steps) + 1
    C = np.zeros(N)
    np.cumsum(steps, out=C[1:])
    eps = np.finfo(float).eps
    bound = 4.0 * (N + 1) * eps * max(float(C[-1]), float(delta)) + 1e-300
    e_lo = np.searchsorted(C, C + (delta - bound), side="left")   # first e that may satisfy
    e_hi = np.searchsorted(C, C + (delta + bound), side="left")   # first e that surely does
    e_lo = np.maximum(e_lo, np.arange(N) + 1)
    e_hi = np.maximum(e_hi, e_lo)
    e_lo_l, e_hi_l = e_lo.tolist(), e_hi.tolist()
    out_i, out_j = [], []
    s = 0
    while s < N - 1:
        lo, hi = e_lo_l[s], e_hi_l[s]
        if lo == hi and lo < N:
            e = lo
        else:  # ambiguous (or near the end): sum this segment sequentially, as evo does
            stop = min(hi, N - 1)
            local = np.cumsum(steps[s:stop])
            k = int(np.searchsorted(local >= delta, True)) if len(local) else 0
            if len(local) and k < len(local) and local[k] >= delta:
                e = s + k + 1
            else:
                break
        out_i.append(s)
        out_j.append(e)
        s = e
    return _as_pairs(out_i, out_j)


def _path_steps(positions):
    """``|p_k - p_{k+1}|`` (m) for consecutive positions, in blocks of rows (bounded temporaries)."""
    p = np.asarray(positions, dtype=np.float64)
    out = np.empty(max(len(p) - 1, 0))
    for s in range(0, len(out), _CHUNK):
        e = min(s + _CHUNK, len(out))
        out[s:e] = np.linalg.norm(p[s:e] - p[s + 1:e + 1], axis=1)
    return out


def pairs_by_path(positions, delta, *, tol=0.0, all_pairs=False):
    """Index pairs separated by ``delta`` metres of travelled path (evo ``filter_pairs_by_path``).

    Consecutive (evo 1.38 rule): ids start at 0; walk the poses summing step lengths, and when
    the sum reaches ``delta`` record the pose and reset the sum to 0 (overshoot is dropped);
    pairs are consecutive recorded ids. All pairs: ``D`` = cumulative path, and for every start
    ``i`` the single end ``j > i`` minimising ``|D[j] - D[i] - delta|`` (first minimum), kept if
    within ``tol`` metres: at most one pair per start.

    Cost ``O(N log N)`` (exact; evo's all-pairs search is ``O(N^2)``).
    """
    p = np.asarray(positions, dtype=np.float64)
    if len(p) < 2:
        return np.zeros((0, 2), np.int64)
    steps = _path_steps(p)
    if not all_pairs:
        return _chain(steps, float(delta))
    D = np.concatenate((np.array([0.0]), np.cumsum(steps)))
    return _all_pairs_nearest(D, float(delta), float(tol))


def pairs_by_time(timestamps, delta, *, tol=0.0, all_pairs=False):
    """Index pairs ``delta`` seconds apart (new in xrlab; evo refuses seconds).

    Defined like the metre rule with time in place of path length: consecutive pairs start at
    0 and the next pose is the first ``j`` with ``t_j - t_s >= delta`` (a direct difference,
    not a sum of steps); all pairs: for each start ``i`` the single ``j > i`` minimising
    ``|t_j - t_i - delta|`` (first minimum), kept if within ``tol`` seconds. Uses the
    timestamps of the trajectory the pairs are taken from. ``O(N log N)``.
    """
    t = np.asarray(timestamps, dtype=np.float64)
    N = len(t)
    if N < 2:
        return np.zeros((0, 2), np.int64)
    delta = float(delta)
    if all_pairs:
        return _all_pairs_nearest(t, delta, float(tol))
    nxt = _first_reaching(t, np.arange(N, dtype=np.int64), delta).tolist()
    out_i, out_j = [], []
    s = 0
    while s < N - 1 and nxt[s] < N:
        out_i.append(s)
        out_j.append(nxt[s])
        s = nxt[s]
    return _as_pairs(out_i, out_j)


def _scipy_rotations(R):
    from scipy.spatial.transform import Rotation  # local import: keeps scipy (~0.4 s) out of `import xrlab`

    return Rotation.from_matrix(R)


def _relative_angles(rot, i, j):
    """``|rotvec(rot[i]^-1 rot[j])|`` in radians, as evo evaluates it (scipy rotations)."""
    return np.linalg.norm((rot[i].inv() * rot[j]).as_rotvec(), axis=1)


def pairs_by_angle(rotations, delta, *, tol=0.0, all_pairs=False, chunk=1024):
    """Index pairs separated by a rotation of ``delta`` radians (evo ``filter_pairs_by_angle``).

    Consecutive: sum the angles between consecutive poses from the start (0); when the sum
    reaches ``delta`` emit ``(start, k)`` and restart at ``k`` (overshoot dropped). All pairs:
    **every** ``j > i`` whose direct relative angle ``angle(R_i^-1 R_j)`` lies in
    ``[delta - tol, delta + tol]`` (not one per start, unlike metres).

    Parameters
    ----------
    rotations : ndarray (N, 3, 3)
        Body-to-world rotation matrices.
    delta, tol : float
        Radians.
    all_pairs : bool
    chunk : int
        Start poses handled per block in the all-pairs search (bounds memory).

    Returns
    -------
    ndarray (K, 2) of int64, sorted by ``(i, j)``.

    Notes
    -----
    The all-pairs search is exact without testing all ``N^2`` pairs: with unit quaternions
    ``q``, ``angle(R_i^-1 R_j) = 4 arcsin(c / 2)`` where ``c = min(|q_i - q_j|, |q_i + q_j|)``
    is the chordal distance on the double cover, which is monotone in the angle. So every pair
    with angle ``<= delta + tol`` is a fixed-radius neighbour of ``q_i`` among
    ``{q_j} U {-q_j}`` within ``c_max = 2 sin((delta + tol + margin) / 4)``; a k-d tree
    (scipy ``cKDTree``) returns exactly those candidates (a ``1e-9`` rad margin absorbs
    rounding). Each candidate's angle follows from its chord to ~1e-15 rad; candidates within
    the margin of a window edge are re-evaluated the way evo computes the angle (scipy
    ``Rotation``: ``|rotvec(r_i^-1 r_j)|``) and tested against ``[delta - tol, delta + tol]``,
    both ends inclusive.
    Cost: ``O(N log N + K_ball)`` where ``K_ball`` is the number of pairs with angle
    ``<= delta + tol`` -- output-sensitive. It is not sub-quadratic in the worst case: when the
    output itself has ``~N^2`` pairs (a trajectory that keeps returning to the same
    orientations, or a wide window), no method can be; for XR head motion with a 10 deg window
    it is typically far below ``N^2`` (measured in ``benchmarks/bench_vs_evo.py``).
    """
    from scipy.spatial import cKDTree  # local import: keeps scipy (~0.4 s) out of `import xrlab`

    R = np.asarray(rotations, dtype=np.float64)
    N = len(R)
    if N < 2:
        return np.zeros((0, 2), np.int64)
    delta = float(delta)
    tol = float(tol)
    rot = _scipy_rotations(R)
    if not all_pairs:
        steps = _relative_angles(rot, np.arange(N - 1), np.arange(1, N))
        return _chain(steps, delta)
    upper = delta + tol
    lower = delta - tol
    if upper < 0:
        return np.zeros((0, 2), np.int64)
    q = rot.as_quat()
    margin = 1e-9 * (1.0 + abs(upper))
    theta = min(upper + margin, math.pi)
    radius = 2.0 * math.sin(theta / 4.0) * (1.0 + 1e-12) + 1e-12
    if theta >= math.pi:
        radius = 2.0  # every pair is a candidate
    tree_all = cKDTree(np.vstack([q, -q]))
    out = []
    for s in range(0, N - 1, chunk):
        e = min(s + chunk, N)
        res = cKDTree(q[s:e]).sparse_distance_matrix(tree_all, radius, output_type="ndarray")
        gi = res["i"].astype(np.int64) + s
        gj = res["j"].astype(np.int64) % N
        m = gj > gi
        gi, gj, chord = gi[m], gj[m], res["v"][m]
        del res, m
        if len(gi) == 0:
            continue
        # the angle from the chord, accurate to ~1e-15 rad: decides every candidate except those
        # within the margin of a window edge, which get evo's own (scipy) evaluation
        approx = 4.0 * np.arcsin(np.minimum(chord * 0.5, 1.0))
        keep = (approx >= lower + margin) & (approx <= upper - margin)
        edge = np.flatnonzero(~keep & (approx >= lower - margin) & (approx <= upper + margin))
        if len(edge):
            ang = _relative_angles(rot, gi[edge], gj[edge])
            keep[edge] = (lower <= ang) & (ang <= upper)
        key = gi[keep] * N + gj[keep]
        # sorted by (i, j); for a window reaching pi both q_j and -q_j can be neighbours: dedupe
        key = np.unique(key) if theta >= math.pi else np.sort(key)
        out.append(_as_pairs(key // N, key % N))
    if not out:
        return np.zeros((0, 2), np.int64)
    return np.concatenate(out)


def rpe_pairs(traj, delta, *, delta_unit="f", all_pairs=False, rel_delta_tol=0.1):
    """The RPE index pairs chosen on one trajectory (evo ``id_pairs_from_delta``).

    ``tol = delta * rel_delta_tol`` (used in all-pairs modes only). For ``deg``/``rad`` the
    delta must lie in ``[0, 180]`` deg / ``[0, pi]`` rad.

    Returns
    -------
    ndarray (K, 2) of int64
    """
    unit = _delta_unit(delta_unit)
    delta = delta if isinstance(delta, numbers.Integral) and not isinstance(delta, bool) else \
        checks.number(delta, "delta", low=0, error=MetricError)
    if delta < 0:
        raise MetricError(f"delta must be a non-negative number, got {delta!r}")
    rel_delta_tol = checks.number(rel_delta_tol, "rel_delta_tol", low=0, error=MetricError)
    if unit == "f":
        return pairs_by_index(len(traj), delta, all_pairs=all_pairs)
    tol = delta * rel_delta_tol
    if unit == "m":
        return pairs_by_path(traj.positions, delta, tol=tol, all_pairs=all_pairs)
    if unit == "s":
        return pairs_by_time(traj.timestamps, delta, tol=tol, all_pairs=all_pairs)
    hi = 180.0 if unit == "deg" else math.pi
    if delta > hi:
        raise MetricError(f"an angle delta must be within [0, {hi}] {unit}, got {delta}")
    d, t = (np.deg2rad(delta), np.deg2rad(tol)) if unit == "deg" else (delta, tol)
    return pairs_by_angle(traj.rotation_matrices(), float(d), tol=float(t), all_pairs=all_pairs)


# --------------------------------------------------------------------------- RPE
def _rpe_errors(ref, est, pairs, relation):
    i, j = pairs[:, 0], pairs[:, 1]
    K = len(pairs)
    err = np.empty(K)
    Pq, Pp = ref.positions, est.positions
    if relation == "point_distance":
        for s in range(0, K, _CHUNK):
            ii, jj = i[s:s + _CHUNK], j[s:s + _CHUNK]
            err[s:s + _CHUNK] = np.abs(np.linalg.norm(Pq[ii] - Pq[jj], axis=1)
                                       - np.linalg.norm(Pp[ii] - Pp[jj], axis=1))
        return err
    Qq, Qp = ref.orientations, est.orientations
    for s in range(0, K, _CHUNK):
        ii, jj = i[s:s + _CHUNK], j[s:s + _CHUNK]
        Rqi = matrix_from_quat(Qq[ii])
        Rpi = matrix_from_quat(Qp[ii])
        t_q = np.einsum("kji,kj->ki", Rqi, Pq[jj] - Pq[ii])   # Q_i^-1 Q_j translation
        t_p = np.einsum("kji,kj->ki", Rpi, Pp[jj] - Pp[ii])   # P_i^-1 P_j translation
        # t(E) = R_qrel^T (t_p - t_q); its norm is |t_p - t_q|
        t_norm = np.linalg.norm(t_p - t_q, axis=1)
        if relation == "trans":
            err[s:s + _CHUNK] = t_norm
            continue
        R_q = np.einsum("kji,kjl->kil", Rqi, matrix_from_quat(Qq[jj]))
        R_p = np.einsum("kji,kjl->kil", Rpi, matrix_from_quat(Qp[jj]))
        R_E = np.einsum("kji,kjl->kil", R_q, R_p)
        err[s:s + _CHUNK] = _errors_from_R_t(relation, R_E, t_norm)
    return err


def rpe(ref, est, *, delta=1, delta_unit="f", all_pairs=False, relation="trans",
        pairs_from_reference=False, rel_delta_tol=0.1):
    """Relative pose error over pose pairs ``delta`` apart (evo 1.38.1 ``metrics.RPE``).

    Parameters
    ----------
    ref, est : Trajectory
        Associated (equal length); aligned if wanted (RPE ignores a rigid alignment but a
        Sim(3) scale changes metre-based pairs and errors).
    delta : float
        Pair spacing in ``delta_unit``.
    delta_unit : {"f", "m", "s", "deg", "rad"}
        Frames (integer), metres of travelled path, seconds, degrees, radians.
    all_pairs : bool
        Consecutive pairs (default) or all pairs (see :func:`rpe_pairs` and the
        ``pairs_by_*`` functions for each unit's exact rule).
    relation : {"trans", "angle_deg", "angle_rad", "full", "point_distance", "rot"}
        ``E = (Q_i^-1 Q_j)^-1 (P_i^-1 P_j)``: ``trans`` = ``|t(E)|`` [m], ``angle_*`` its angle,
        ``full`` = ``|E - I|_F``, ``rot`` = ``|R_E - I|_F``; ``point_distance`` =
        ``| |p_ref,i - p_ref,j| - |p_est,i - p_est,j| |`` [m] (the paper's setting with 0.1 m,
        all pairs).
    pairs_from_reference : bool
        Choose pairs on the reference instead of the estimate (evo's default: estimate).
    rel_delta_tol : float
        All-pairs tolerance as a fraction of ``delta`` (``tol = delta * rel_delta_tol``).

    Returns
    -------
    MetricResult
        ``pairs`` is ``(K, 2)``; timestamps are those of the end pose ``j``.

    Raises
    ------
    MetricError
        Unequal lengths, a bad delta, or no pair at all.
    """
    relation = _relation(relation)
    unit = _delta_unit(delta_unit)
    check_associated(ref, est, "RPE")
    pairs = rpe_pairs(ref if pairs_from_reference else est, delta, delta_unit=unit, all_pairs=all_pairs, rel_delta_tol=rel_delta_tol)
    if len(pairs) == 0:
        raise MetricError(
            f"delta = {delta} ({unit}) produced no pose pairs among {len(ref)} poses - try a "
            f"smaller delta or a larger rel_delta_tol")
    err = _rpe_errors(ref, est, pairs, relation)
    j = pairs[:, 1]
    return MetricResult(
        kind="rpe", errors=err, stats=statistics(err), timestamps_ref=ref.timestamps[j],
        timestamps_est=est.timestamps[j], pairs=pairs,
        info={"relation": relation, "unit": _UNITS[relation], "delta": delta, "delta_unit": unit,
              "all_pairs": bool(all_pairs), "pairs_from_reference": bool(pairs_from_reference),
              "rel_delta_tol": rel_delta_tol, "ref_name": ref.name, "est_name": est.name})
