"""Consistency of an estimator's stated uncertainty: NEES of position and orientation.

The normalised estimation error squared of pose ``i`` is ``e_i^T P_i^-1 e_i``, with ``e_i`` the
error of the estimate and ``P_i`` the covariance the estimator states for it. When the errors
are zero-mean Gaussian with that covariance, each NEES is chi-square with ``k = 3`` degrees of
freedom (for position and for orientation separately) and their mean over ``N`` independent
poses is ``chi2(3N) / N``; its two-sided band at confidence ``1 - alpha`` is
``[chi2.ppf(alpha/2, 3N), chi2.ppf(1 - alpha/2, 3N)] / N`` (Bar-Shalom, Li, Kirubarajan,
*Estimation with Applications to Tracking and Navigation*, 2001, §5.4.2, the time-average NEES
test). A mean above the band means the estimator is over-confident (its covariance too small),
below it under-confident. Per pose, the band ``[chi2.ppf(alpha/2, 3), chi2.ppf(1 - alpha/2, 3)]``
should hold a share ``1 - alpha`` of the NEES values. Caveat: a real filter's errors are
correlated over time, so the ``N`` poses are not independent and the band of the mean is then
too narrow; the per-pose share is the more robust reading.

Definitions follow OpenVINS' ov_eval (``ov_eval/src/calc/ResultTrajectory.cpp``,
``calculate_nees``), the tool whose format (:mod:`xrlab.io.ov_eval`) carries the covariance:

- **the reference is aligned onto the estimate** (ov_eval's ``gt_poses_aignedtoEST``: a second
  Umeyama fit, ground truth onto estimate), not the estimate onto the reference, so the
  covariance stays in the frame it was stated in (moving the estimate would need its covariance
  propagated; the point of aau-cns/vins_eval issue #1);
- position error ``e_p = p_ref' - p_est`` in the estimate's world frame, against the position
  block ``P[0:3, 0:3]``;
- orientation error in the **body frame** (``orientation_error="body"``, the default and
  ov_eval's): ``e_R = Log(R_est^T R_ref')``, i.e. ``R_true = R_est Exp(e_R)``, the local error
  state of OpenVINS' filter (ov_eval writes ``-Log(R_gt R_est^T)`` with JPL quaternions, which is
  this in xrlab's Hamilton body-to-world rotations). ``orientation_error="world"`` takes the
  global error ``e_R = Log(R_ref' R_est^T)`` (``R_true = Exp(e_R) R_est``), which is what a filter
  with a global orientation error state (and the cnspy evaluation tools that vins_eval #1
  discusses) states. The two agree only where ``R_est`` is the identity or the covariance is
  isotropic: a body-frame covariance scored with the world convention gives a wrong NEES
  (``tests/test_consistency.py`` shows it); the orientation block is ``P[3:6, 3:6]``.

The covariance is the estimate's per-pose column ``covariance`` ``(N, 6, 6)`` (order x y z rx ry
rz, m² and rad²; :data:`~xrlab.core.trajectory.COVARIANCE_COLUMN`), as read from ov_eval files and
ROS ``PoseWithCovarianceStamped`` / ``Odometry`` bags, or passed as ``covariance=``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from xrlab.core import checks
from xrlab.core.align import align
from xrlab.core.rotations import matrix_from_quat
from xrlab.core.trajectory import COVARIANCE_COLUMN
from xrlab.errors import MeasureError

__all__ = ["NEESResult", "nees", "chi2_band", "ORIENTATION_ERRORS"]

#: the frames an orientation error can be taken in (module doc)
ORIENTATION_ERRORS = ("body", "world")


def chi2_band(dof, n=1, *, confidence=0.95):
    """Two-sided band ``(low, high)`` of the mean of ``n`` independent chi-square(``dof``) values
    at ``confidence``: ``chi2.ppf((1 -+ confidence) / 2, dof n) / n``."""
    from scipy.stats import chi2  # local import: keeps scipy.stats (~0.3 s) out of `import xrlab`

    a = 1.0 - confidence
    return float(chi2.ppf(a / 2, dof * n) / n), float(chi2.ppf(1 - a / 2, dof * n) / n)


@dataclass(frozen=True, eq=False)
class NEESResult:
    """Per-pose NEES of position and orientation with their chi-square bands (:func:`nees`).

    Attributes
    ----------
    timestamps : ndarray (N,)
        The estimate's stamps of the poses scored (s).
    position, orientation : ndarray (N,)
        NEES per pose (3 degrees of freedom each).
    band_mean : (float, float)
        Band of the mean NEES over the N poses (see the module doc).
    band_pose : (float, float)
        Band of one pose's NEES.
    confidence : float
    n_skipped : int
        Poses whose covariance block was not finite or not positive definite (left out, as
        ov_eval skips a NaN NEES).
    orientation_error : str
        ``"body"`` or ``"world"``.
    """

    timestamps: np.ndarray
    position: np.ndarray
    orientation: np.ndarray
    band_mean: tuple
    band_pose: tuple
    confidence: float
    n_skipped: int
    orientation_error: str
    info: dict = field(default_factory=dict)

    def _one(self, v):
        lo, hi = self.band_mean
        plo, phi = self.band_pose
        m = float(np.mean(v)) if len(v) else None
        return {"mean": m, "inside_band": None if m is None else bool(lo <= m <= hi),
                "share_poses_in_band": float(np.mean((v >= plo) & (v <= phi))) if len(v) else None}

    @property
    def stats(self):
        """A JSON-ready dict: ``n``, ``n_skipped``, ``confidence``, ``band_mean``, ``band_pose``,
        ``orientation_error`` and for ``position`` and ``orientation``: ``mean``, ``inside_band``
        (the mean within ``band_mean``), ``share_poses_in_band``."""
        return {"n": int(len(self.position)), "n_skipped": self.n_skipped, "confidence": self.confidence,
                "band_mean": list(self.band_mean), "band_pose": list(self.band_pose),
                "orientation_error": self.orientation_error,
                "position": self._one(self.position), "orientation": self._one(self.orientation)}


def _log_so3(R):
    from scipy.spatial.transform import Rotation  # local import: keeps scipy (~0.4 s) out of `import xrlab`

    return Rotation.from_matrix(R).as_rotvec()


def _quadratic(e, P):
    """``e_i^T P_i^-1 e_i`` per row and the mask of rows whose ``P_i`` is finite and positive
    definite (Cholesky), NaN elsewhere."""
    out = np.full(len(e), np.nan)
    ok = np.isfinite(P).all(axis=(1, 2))
    if ok.any():
        Ps = 0.5 * (P[ok] + np.swapaxes(P[ok], 1, 2))
        try:
            L = np.linalg.cholesky(Ps)
            good = np.ones(len(Ps), bool)
        except np.linalg.LinAlgError:
            good = np.array([np.all(np.linalg.eigvalsh(m) > 0) for m in Ps])
            L = np.zeros_like(Ps)
            if good.any():
                L[good] = np.linalg.cholesky(Ps[good])
        z = np.full((len(Ps), 3), np.nan)
        if good.any():
            z[good] = np.linalg.solve(L[good], e[ok][good][:, :, None])[:, :, 0]
        vals = np.einsum("ij,ij->i", z, z)
        vals[~good] = np.nan
        out[ok] = vals
    return out, np.isfinite(out)


def nees(ref, est, *, covariance=None, align_method="se3", orientation_error="body", confidence=0.95):
    """NEES of the estimate's position and orientation against its own stated covariance.

    Parameters
    ----------
    ref, est : Trajectory
        Associated, equal length (``xrlab.associate``), each in its own world frame.
    covariance : array_like (N, 6, 6), optional
        Per-pose covariance (order x y z rx ry rz, m² / rad²); default
        ``est.columns["covariance"]``.
    align_method : str
        How ``ref`` is aligned onto ``est`` (:func:`xrlab.core.align.align` methods; ``"none"`` when
        both are in one frame). Default ``"se3"``, ov_eval's usual ``se3``/``posyaw`` choice.
    orientation_error : {"body", "world"}
        The frame of the orientation error the covariance describes (module doc; ov_eval: body).
    confidence : float
        Of the chi-square bands (0 < confidence < 1).

    Returns
    -------
    NEESResult

    Raises
    ------
    MeasureError
        No covariance, unequal lengths, fewer than 3 poses, or no pose with a usable covariance.
    """
    checks.trajectory(ref, "ref", error=MeasureError)
    checks.trajectory(est, "est", error=MeasureError)
    checks.choice(orientation_error, "orientation_error", ORIENTATION_ERRORS, error=MeasureError)
    confidence = checks.number(confidence, "confidence", low=0.0, high=1.0, low_open=True, high_open=True,
                               error=MeasureError)
    if len(ref) != len(est):
        raise MeasureError(f"NEES needs associated trajectories of equal length: {ref.name!r} has {len(ref)} poses, "
                           f"{est.name!r} {len(est)}; run xrlab.associate(ref, est) first")
    if len(est) < 3:
        raise MeasureError(f"NEES: {len(est)} poses, at least 3 are needed")
    P = est.columns.get(COVARIANCE_COLUMN) if covariance is None else covariance
    if P is None:
        raise MeasureError(f"NEES: the estimate {est.name!r} has no covariance (columns: {sorted(est.columns) or 'none'}); "
                           "read an ov_eval file or a PoseWithCovarianceStamped / Odometry bag, or pass covariance=")
    P = np.asarray(P, dtype=np.float64)
    if P.shape != (len(est), 6, 6):
        raise MeasureError(f"NEES: covariance must be ({len(est)}, 6, 6), got {P.shape}")
    ref_e = ref if align_method == "none" else align(est, ref, method=align_method)[0]  # ref onto est (ov_eval)
    e_p = ref_e.positions - est.positions
    Re, Rr = matrix_from_quat(est.orientations), matrix_from_quat(ref_e.orientations)
    if orientation_error == "body":
        e_r = _log_so3(np.einsum("nji,njk->nik", Re, Rr))     # Log(R_est^T R_ref)
    else:
        e_r = _log_so3(np.einsum("nij,nkj->nik", Rr, Re))     # Log(R_ref R_est^T)
    pos, ok_p = _quadratic(e_p, P[:, :3, :3])
    ori, ok_r = _quadratic(e_r, P[:, 3:, 3:])
    ok = ok_p & ok_r
    n = int(ok.sum())
    if n == 0:
        raise MeasureError(f"NEES: no pose of {est.name!r} has a finite, positive-definite covariance")
    return NEESResult(est.timestamps[ok].copy(), pos[ok], ori[ok], chi2_band(3, n, confidence=confidence),
                      chi2_band(3, 1, confidence=confidence), confidence, int(len(est) - n), orientation_error,
                      info={"align_method": align_method, "ref_name": ref.name, "est_name": est.name})
