"""Segment drift per metre and per second (SDM, SDS): Monado's re-anchored segment measure.

Defined by Monado's SLAM evaluation tools (Mateo de Mayo's ``xrtslam-metrics``, ``tracking.py``,
metric ``seg``; the tables of Monado's SLAM datasets report "Segment drift per meter error (SDM
0.01m) [m/m]"), for XR: how far can the headset go before its pose is off by more than a
tolerance, if it were corrected every time it is?

1. The estimate is anchored on the reference at the first pose: the whole estimate is moved by
   ``T = G_a P_a^-1`` (``G`` reference, ``P`` estimate poses, 4x4), so that pose ``a`` coincides.
2. Walking forward, the error of pose ``i`` is the position distance ``|t(T P_i) - t(G_i)|``.
   At the first pose whose error exceeds ``tolerance_m`` (strictly, as Monado's ``e >
   ERROR_TOLERANCE_PER_SEGMENT_M``, 1 cm by default), the segment ``a .. i`` ends (pose ``i``
   included) and the estimate is re-anchored at ``i``: ``a = i``.
3. Per segment ``k``: its length ``L_k`` (m) and duration ``D_k`` (s).
   ``SDM = mean_k(tolerance / L_k)`` (m/m), ``SDS = mean_k(tolerance / D_k)`` (m/s), each with
   its standard deviation (population, ``np.std``, as Monado), and the segments per metre and per
   second of the whole recording.

Where xrlab differs from Monado's script (both said in :class:`SDMResult`):

- **segment length on the reference path** (the ground truth's distance travelled); Monado
  sums the (re-anchored) estimate's steps, which equals it to within the drift;
- **the unfinished last segment** (the recording ended before its error reached the tolerance)
  is left out by default (``unfinished="drop"``): its length is censored, and keeping it
  (Monado's script appends it when it has two poses or more) biases SDM up, by ``1/K`` of its
  ``tolerance / L`` share for ``K`` segments; ``unfinished="keep"`` gives Monado's numbers.

With a constant drift rate ``d`` (m of error per m of path) every segment is
``tolerance / d`` long and ``SDM = d``: the measure is a drift rate, read as "the error grows
``SDM`` m per metre walked after a correction". Inputs are *associated* trajectories of equal
length (pose k of ``ref`` belongs with pose k of ``est``), as for APE; the estimate need not be
aligned (the anchoring aligns it locally).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from xrlab.core import checks
from xrlab.core.metrics import MetricResult, statistics
from xrlab.core.rotations import matrix_from_quat
from xrlab.errors import MetricError

__all__ = ["SDMResult", "segment_drift_per_metre", "SDM_TOLERANCE_M", "UNFINISHED"]

#: Monado's ``ERROR_TOLERANCE_PER_SEGMENT_M``: 1 cm
SDM_TOLERANCE_M = 0.01
#: what to do with the last segment when the recording ends before its error passes the tolerance
UNFINISHED = ("drop", "keep")


@dataclass(frozen=True, eq=False)
class SDMResult:
    """Re-anchored segments of :func:`segment_drift_per_metre`.

    Attributes
    ----------
    first, last : ndarray (K,) int
        Start and end pose index of each segment (``last`` of one is ``first`` of the next).
    length_m, duration_s : ndarray (K,)
        Reference path length and duration of each segment.
    max_error_m : ndarray (K,)
        The error at the segment's end pose (> tolerance, except for an unfinished segment).
    tolerance_m : float
    unfinished : ndarray (K,) bool
        True for the last segment when it never reached the tolerance (only with ``"keep"``).
    info : dict
        ``path_length_m`` and ``duration_s`` of the whole recording, ``unfinished_policy``,
        ``n_unfinished_dropped``, ``ref_name``, ``est_name``.
    """

    first: np.ndarray
    last: np.ndarray
    length_m: np.ndarray
    duration_s: np.ndarray
    max_error_m: np.ndarray
    tolerance_m: float
    unfinished: np.ndarray
    info: dict = field(default_factory=dict)

    def __len__(self):
        return len(self.first)

    @property
    def stats(self):
        """A JSON-ready dict: ``n`` segments; ``sdm_m_per_m`` and ``sdm_sd`` (``mean`` and
        population sd of ``tolerance / L_k``), ``sds_m_per_s`` and ``sds_sd`` (of ``tolerance /
        D_k``); ``mean_length_m``, ``median_length_m``, ``mean_duration_s``,
        ``segments_per_m``, ``segments_per_s`` (over the whole recording), ``tolerance_m``;
        ``None`` where there is no segment (or a zero length / duration)."""
        L, D = np.asarray(self.length_m), np.asarray(self.duration_s)
        n = int(len(L))
        ok_l, ok_d = L > 0, D > 0

        def mean_sd(v):
            return (float(np.mean(v)), float(np.std(v))) if len(v) else (None, None)

        sdm, sdm_sd = mean_sd(self.tolerance_m / L[ok_l])
        sds, sds_sd = mean_sd(self.tolerance_m / D[ok_d])
        path, dur = self.info.get("path_length_m", 0.0), self.info.get("duration_s", 0.0)
        return {"n": n, "tolerance_m": self.tolerance_m, "sdm_m_per_m": sdm, "sdm_sd": sdm_sd,
                "sds_m_per_s": sds, "sds_sd": sds_sd,
                "mean_length_m": float(L.mean()) if n else None, "median_length_m": float(np.median(L)) if n else None,
                "mean_duration_s": float(D.mean()) if n else None,
                "segments_per_m": n / path if path > 0 else None, "segments_per_s": n / dur if dur > 0 else None,
                "n_unfinished_dropped": int(self.info.get("n_unfinished_dropped", 0))}

    def to_frame(self):
        """One row per segment: ``first, last, length_m, duration_s, max_error_m, unfinished``."""
        import pandas as pd  # local import: the core runs on numpy/scipy; only this table needs pandas

        df = pd.DataFrame({"first": self.first, "last": self.last, "length_m": self.length_m,
                           "duration_s": self.duration_s, "max_error_m": self.max_error_m,
                           "unfinished": self.unfinished})
        df.attrs.update({"tolerance_m": self.tolerance_m, **self.info})
        return df

    def to_metric_result(self, ref, est):
        """Per segment ``tolerance / L_k`` (m/m) as a :class:`~xrlab.core.metrics.MetricResult` (what
        ``xrlab drift --method sdm --save-results`` / ``--save-plot`` write): ``timestamps_*`` the
        segments' end stamps, ``pairs`` their ``(first, last)`` pose indices."""
        ok = np.asarray(self.length_m) > 0
        err = self.tolerance_m / np.asarray(self.length_m)[ok]
        first, last = np.asarray(self.first)[ok], np.asarray(self.last)[ok]
        info = {"relation": "sdm", "unit": "m/m", "ref_name": ref.name, "est_name": est.name, "method": "sdm",
                "tolerance_m": self.tolerance_m}
        return MetricResult("drift", err, statistics(err), ref.timestamps[last], est.timestamps[last],
                            np.column_stack([first, last]), info)

    def __repr__(self):
        s = self.stats
        sdm = "n/a" if s["sdm_m_per_m"] is None else f"{s['sdm_m_per_m']:.4g} m/m"
        return f"SDMResult(n={s['n']}, tolerance={self.tolerance_m:g} m, SDM={sdm})"


def _first_over(p_est, p_ref, R, t, start, tol):
    """Index of the first pose ``i > start`` with ``|R p_est[i] + t - p_ref[i]| > tol``, or None.
    Searched in blocks of doubling size (segments are short at 1 kHz and long at 10 Hz)."""
    n = len(p_est)
    i, block = start + 1, 64
    while i < n:
        j = min(n, i + block)
        e = np.linalg.norm(p_est[i:j] @ R.T + t - p_ref[i:j], axis=1)
        over = np.flatnonzero(e > tol)
        if len(over):
            return i + int(over[0]), float(e[over[0]])
        i, block = j, min(block * 2, 1 << 16)
    return None, None


def segment_drift_per_metre(ref, est, *, tolerance_m=SDM_TOLERANCE_M, unfinished="drop"):
    """Monado's segment drift per metre (SDM) and per second (SDS); see the module doc.

    Parameters
    ----------
    ref, est : Trajectory
        Associated, equal length (``xrlab.associate``); ``est`` in any world frame.
    tolerance_m : float
        Position error that ends a segment, metres (> 0; Monado: 0.01).
    unfinished : {"drop", "keep"}
        The last segment when the recording ends first: left out (default) or kept (Monado).

    Returns
    -------
    SDMResult

    Raises
    ------
    MetricError
        Unequal lengths, fewer than 2 poses, a bad tolerance or policy.

    Examples
    --------
    >>> import numpy as np
    >>> from xrlab.core.trajectory import Trajectory
    >>> t = np.arange(0, 20.0, 0.01)
    >>> ref = Trajectory(t, np.column_stack([t, 0 * t, 0 * t]), np.tile([0, 0, 0, 1.0], (len(t), 1)))
    >>> est = ref.replace(positions=ref.positions + np.column_stack([0 * t, 0.002 * t, 0 * t]))  # 2 mm/m
    >>> round(segment_drift_per_metre(ref, est).stats["sdm_m_per_m"], 4)   # 1 cm / 5 m segments
    0.002
    """
    checks.trajectory(ref, "ref", error=MetricError)
    checks.trajectory(est, "est", error=MetricError)
    tol = checks.number(tolerance_m, "tolerance_m", low=0.0, low_open=True, error=MetricError)
    checks.choice(unfinished, "unfinished", UNFINISHED, error=MetricError)
    if len(ref) != len(est):
        raise MetricError(f"SDM needs associated trajectories of equal length: {ref.name!r} has {len(ref)} poses, "
                          f"{est.name!r} {len(est)}; run xrlab.associate(ref, est) first")
    n = len(ref)
    if n < 2:
        raise MetricError(f"SDM: {n} poses, at least 2 are needed")
    Rg, Rp = matrix_from_quat(ref.orientations), matrix_from_quat(est.orientations)
    pg, pp = ref.positions, est.positions
    dist = ref.distances()
    tt = ref.timestamps
    rows, a, done = [], 0, False
    while not done:
        R = Rg[a] @ Rp[a].T          # T = G_a P_a^-1: p -> R p + t
        t = pg[a] - R @ pp[a]
        i, e = _first_over(pp, pg, R, t, a, tol)
        if i is None:
            i = n - 1
            e = float(np.linalg.norm(R @ pp[i] + t - pg[i]))
            done = True
            if i == a:
                break
        rows.append((a, i, float(dist[i] - dist[a]), float(tt[i] - tt[a]), e, done))
        a = i
        if a >= n - 1:
            break
    dropped = 0
    if rows and rows[-1][5] and unfinished == "drop":
        rows.pop()
        dropped = 1
    arr = np.array([r[:5] for r in rows], dtype=np.float64).reshape(-1, 5)
    fin = np.array([r[5] for r in rows], dtype=bool)
    return SDMResult(arr[:, 0].astype(np.int64), arr[:, 1].astype(np.int64), arr[:, 2], arr[:, 3], arr[:, 4], tol,
                     fin, info={"path_length_m": float(dist[-1]), "duration_s": float(tt[-1] - tt[0]),
                                "unfinished_policy": unfinished, "n_unfinished_dropped": dropped,
                                "ref_name": ref.name, "est_name": est.name, "definition": "monado-sdm",
                                "length_on": "reference path"})

