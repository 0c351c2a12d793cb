"""The authors' brute-force lever-arm grid search, kept as a baseline for :func:`~xrlab.core.calib.calibrate`.

``software/calibration/ExtrincsCalibration.ipynb`` (reference-testbed.md 3.6): the extrinsic is
``T_VH = [I | t]`` (rotation fixed to identity), right-multiplied onto every ground-truth pose
(``T_W,dev = T_W,marker T_VH``). For each ``t`` on an 11 x 11 x 11 grid over hand-picked
ranges: associate (nearest, ``max_diff`` 0.05 s, offset 0), SE(3)-Umeyama-align the device
onto the transformed ground truth, take the APE RMSE; the objective over several calibration
pairs is ``sum(RMSE_k N_k) / sum(N_k)``; the best grid point wins.

:func:`grid_search_authors` is the whole notebook: their cleaning (``prepare_traj_pair``:
non-increasing stamps and ground-truth steps of 2.75 m/s or more deleted,
:mod:`xrlab.core.authors`), one association and SE(3) alignment, then this grid; the ranges
of a device other than the AVP, which they picked by hand, are centred on a guess
(:func:`ranges_around`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from xrlab.core import authors as _authors
from xrlab.core.align import align
from xrlab.core.associate import associate
from xrlab.core.calib.closed_form import lever_arm_cross_covariance
from xrlab.core.metrics import ape
from xrlab.core.rotations import pose_matrix, proper_trace
from xrlab.core.trajectory import Trajectory
from xrlab.errors import CalibrationError, XrlabError

__all__ = ["GridSearchResult", "grid_search_lever_arm", "grid_search_authors", "ranges_around", "AVP_RANGES_M"]

#: the authors' ranges for the Apple Vision Pro (m, marker frame; 2/2/3 mm steps)
AVP_RANGES_M = ((0.05, 0.07), (0.06, 0.08), (-0.15, -0.12))


@dataclass(frozen=True, eq=False)
class GridSearchResult:
    """Result of :func:`grid_search_lever_arm`.

    Attributes
    ----------
    lever_arm_m : ndarray (3,)
        The best grid point ``t`` (m, marker frame).
    rmse_m : float
        Its objective: the APE RMSE after SE(3) alignment (N-weighted over runs), metres.
    axes : tuple of three ndarrays
        The grid values along x, y, z (m).
    rmse_grid_m : ndarray (steps, steps, steps)
        The objective at every grid point, indexed ``[ix, iy, iz]``.
    n_pairs : list of int
        Associated pairs per calibration run.
    on_edge : bool
        The best point lies on the boundary of the ranges (the optimum may be outside them).
    method : str
        ``"loop"`` (the authors' pipeline per point) or ``"vectorised"`` (closed form per point).
    """

    lever_arm_m: np.ndarray
    rmse_m: float
    axes: tuple
    rmse_grid_m: np.ndarray
    n_pairs: list
    on_edge: bool
    method: str
    notes: list = field(default_factory=list)

    @property
    def extrinsic(self):
        """``[I | t]`` as a 4x4 matrix (the authors' ``T_VH``)."""
        return pose_matrix(t=self.lever_arm_m)

    def to_dict(self):
        """JSON-ready summary (the full grid as nested lists)."""
        return {
            "lever_arm_m": [float(v) for v in self.lever_arm_m],
            "rmse_m": float(self.rmse_m),
            "axes_m": [a.tolist() for a in self.axes],
            "rmse_grid_m": self.rmse_grid_m.tolist(),
            "n_pairs": [int(n) for n in self.n_pairs],
            "on_edge": bool(self.on_edge),
            "method": self.method,
            "notes": list(self.notes),
        }


def _as_runs(ref, dev):
    if isinstance(ref, Trajectory) and isinstance(dev, Trajectory):
        return [ref], [dev]
    if isinstance(ref, Trajectory) or isinstance(dev, Trajectory):
        raise XrlabError("grid_search_lever_arm takes two Trajectory objects or two equal-length lists of them, "
                         "not one of each")
    refs, devs = list(ref), list(dev)
    if len(refs) != len(devs) or not refs or not all(isinstance(x, Trajectory) for x in refs + devs):
        raise XrlabError("grid_search_lever_arm takes two Trajectory objects or two equal-length lists of them")
    return refs, devs


def _rmse_loop(pairs, grid, progress):
    out = np.empty(len(grid))
    T = np.eye(4)
    for g, t in enumerate(grid if progress is None else progress(grid)):
        T[:3, 3] = t
        num = den = 0.0
        for r, d in pairs:
            gt = r.transform(T, right=True)
            aligned, _ = align(gt, d, method="se3", check_handedness=False)
            num += ape(gt, aligned).stats["rmse"] * len(gt)
            den += len(gt)
        out[g] = num / den
    return out


def _rmse_vectorised(pairs, grid):
    """The same objective in closed form for all grid points at once (batched 3x3 SVDs).

    For ``y(t) = p + R t`` (transformed reference) and device positions ``x``, Umeyama's
    residual is ``mean|y_c|^2 + mean|x_c|^2 - 2 tr(D S)``, with ``Sigma(t) = mean y_c x_c^T``
    affine in ``t``; so each point costs one 3x3 SVD instead of a pass over the poses.
    """
    num = np.zeros(len(grid))
    den = 0.0
    for r, d in pairs:
        p, R, x = r.positions, r.rotation_matrices(), d.positions
        n = len(p)
        pc, Rc, xc = p - p.mean(0), R - R.mean(0), x - x.mean(0)
        sx = np.einsum("ij,ij->", xc, xc) / n
        C0, Ck = lever_arm_cross_covariance(pc, Rc, xc)      # Sigma(t) = C0 + t_k Ck[k]
        sy0 = np.einsum("ij,ij->", pc, pc) / n
        sy1 = 2.0 * np.einsum("ni,nik->k", pc, Rc) / n        # linear term of mean |y_c|^2
        sy2 = np.einsum("nik,nil->kl", Rc, Rc) / n            # quadratic term
        S = C0 + np.einsum("gk,kij->gij", grid, Ck)
        sy = sy0 + grid @ sy1 + np.einsum("gk,kl,gl->g", grid, sy2, grid)
        mse = np.clip(sy + sx - 2.0 * proper_trace(S), 0.0, None)
        num += np.sqrt(mse) * n
        den += n
    return num / den


def grid_search_lever_arm(ref, dev, *, ranges=AVP_RANGES_M, steps=11, max_diff=0.05, offset=0.0,
                          method="loop", progress=None):
    """The authors' translation-only calibration: brute force over a grid of lever arms.

    Parameters
    ----------
    ref : Trajectory or list of Trajectory
        Ground-truth marker poses ``T_W,marker`` (one or several calibration runs).
    dev : Trajectory or list of Trajectory
        Device poses of the same runs (right-handed).
    ranges : ((x0, x1), (y0, y1), (z0, z1))
        Inclusive search ranges, metres, marker frame. Default: the authors' AVP ranges.
    steps : int
        Grid points per axis (the authors: 11, so 1331 evaluations).
    max_diff : float
        Association tolerance, seconds (nearest time, as evo; the authors: 0.05).
    offset : float
        Added to the device stamps for matching (``t_reference = t_device + offset``); the
        authors used 0 (clocks synchronised at recording).
    method : {"loop", "vectorised"}
        ``"loop"``: per grid point, ``ref.transform([I|t], right=True)``, SE(3)
        :func:`~xrlab.core.align.align` and :func:`~xrlab.core.metrics.ape` -- the authors' pipeline (the
        association, which depends on timestamps only, is done once). ``"vectorised"``: the same
        numbers from a closed form per grid point (see :func:`_rmse_vectorised`).
    progress : callable, optional
        Wraps the iterable of grid points (loop method), e.g. ``tqdm.tqdm`` for a progress bar;
        it must yield the same items.

    Returns
    -------
    GridSearchResult

    Raises
    ------
    CalibrationError
        Bad ranges or steps. Association and alignment errors propagate.
    """
    refs, devs = _as_runs(ref, dev)
    ranges = np.asarray(ranges, dtype=float)
    if ranges.shape != (3, 2) or not np.all(ranges[:, 1] >= ranges[:, 0]):
        raise CalibrationError(f"ranges must be ((x0, x1), (y0, y1), (z0, z1)) with x0 <= x1, got {ranges.tolist()}")
    steps = int(steps)
    if steps < 1:
        raise CalibrationError(f"steps must be >= 1, got {steps}")
    if method not in ("loop", "vectorised"):
        raise XrlabError(f"method must be 'loop' or 'vectorised', got {method!r}")
    axes = tuple(np.linspace(lo, hi, steps) for lo, hi in ranges)
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)

    pairs = []
    for r, d in zip(refs, devs):
        ra, da = associate(r, d, max_diff=max_diff, offset=offset, method="nearest")
        pairs.append((ra, da))
    rmse = _rmse_loop(pairs, grid, progress) if method == "loop" else _rmse_vectorised(pairs, grid)
    best = int(np.argmin(rmse))  # first minimum in C order, like a sequential scan
    idx = np.unravel_index(best, (steps, steps, steps))
    on_edge = bool(steps > 1 and any(i in (0, steps - 1) for i in idx))
    notes = ["best point on the edge of the ranges: the optimum may lie outside; widen them"] if on_edge else []
    return GridSearchResult(grid[best].copy(), float(rmse[best]), axes, rmse.reshape(steps, steps, steps),
                            [len(p[0]) for p in pairs], on_edge, method, notes)


def ranges_around(guess_m, *, widths_m=None, decimals=2):
    """Grid ranges of the AVP's widths (2, 2 and 3 cm: :data:`AVP_RANGES_M`) centred on a guess
    rounded to ``decimals`` places of a metre (the centimetre): how the authors' hand-picked
    ranges for the other devices are stood in for.

    Parameters
    ----------
    guess_m : array_like (3,)
        A rough lever arm, metres, marker frame (e.g. xrlab's translation-only least squares).
    widths_m : array_like (3,), optional
        Full widths per axis, metres (default the AVP's).
    decimals : int

    Returns
    -------
    ndarray (3, 2)
    """
    g = np.round(np.asarray(guess_m, dtype=float).reshape(3), decimals)
    w = np.diff(np.asarray(AVP_RANGES_M, dtype=float), axis=1)[:, 0] if widths_m is None else np.asarray(widths_m, float)
    if g.shape != (3,) or not np.isfinite(g).all() or w.shape != (3,) or not (w >= 0).all():
        raise CalibrationError(f"ranges_around needs a finite 3-vector guess and 3 widths >= 0, got {guess_m!r}, {widths_m!r}")
    return np.stack([g - w / 2, g + w / 2], axis=1)


def grid_search_authors(ref, dev, *, ranges=AVP_RANGES_M, steps=11, speed_threshold=_authors.CALIBRATION_SPEED_MPS,
                        method="vectorised", progress=None):
    """The authors' calibration notebook (``ExtrincsCalibration.ipynb``) on one calibration run.

    ``prepare_traj_pair``: :func:`xrlab.core.authors.drop_non_increasing` on both,
    :func:`xrlab.core.authors.drop_fast_steps` at ``speed_threshold`` on the ground truth,
    association within 0.05 s at offset 0 and one SE(3) fit of the device onto the ground truth
    (which does not change the objective, only where the device starts from); then the 11^3 grid
    of :func:`grid_search_lever_arm` and its objective (each point associates again, as theirs
    does: the same pairs).

    Parameters
    ----------
    ref, dev : Trajectory
        Marker poses and the right-handed device log of one ``Calib_<Device>`` run, as read.
    ranges, steps, method, progress
        As for :func:`grid_search_lever_arm` (``"vectorised"`` gives the loop's numbers, fast).
    speed_threshold : float
        m/s (theirs: 2.75).

    Returns
    -------
    GridSearchResult
        Its ``notes`` name the rows the cleaning deleted.
    """
    ref, n_ref_order = _authors.drop_non_increasing(ref)
    ref, n_flagged, n_fast = _authors.drop_fast_steps(ref, speed_threshold)
    dev, n_dev_order = _authors.drop_non_increasing(dev)
    r, d = associate(ref, dev, max_diff=0.05, offset=0.0, method="nearest")
    d, _ = align(r, d, method="se3", check_handedness=False)
    res = grid_search_lever_arm(r, d, ranges=ranges, steps=steps, max_diff=0.05, offset=0.0, method=method,
                                progress=progress)
    notes = [f"authors' cleaning: {n_ref_order} ground-truth and {n_dev_order} device rows with non-increasing time "
             f"deleted, {n_fast} ground-truth poses around {n_flagged} steps >= {speed_threshold:g} m/s"]
    return GridSearchResult(res.lever_arm_m, res.rmse_m, res.axes, res.rmse_grid_m, res.n_pairs, res.on_edge,
                            res.method, res.notes + notes)
