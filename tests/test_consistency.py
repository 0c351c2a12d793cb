"""NEES (xrlab.core.consistency) on estimates drawn from their own stated covariance, and which frame
the orientation error is taken in (aau-cns/vins_eval #1)."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from xrlab.core.consistency import chi2_band, nees
from xrlab.core.trajectory import Trajectory
from xrlab.errors import MeasureError

N = 3000
SP = np.diag([0.01, 0.02, 0.05]) ** 2      # m^2, in the estimate's world
SR = np.diag([0.005, 0.01, 0.08]) ** 2     # rad^2, of a body-frame orientation error


def _case(seed=0, frame="body"):
    """A reference, and an estimate whose errors are drawn from its stated covariance, expressed in
    a world frame rotated and shifted from the reference's (covariance stated in that frame)."""
    rng = np.random.default_rng(seed)
    t = np.arange(N) * 0.05
    p = np.cumsum(rng.normal(scale=0.05, size=(N, 3)), axis=0)
    Rr = Rotation.random(N, random_state=seed + 1)
    W = Rotation.from_rotvec([0.2, -0.5, 1.1])           # est world <- ref world
    shift = np.array([2.0, -1.0, 0.3])
    ep = rng.multivariate_normal(np.zeros(3), SP, N)     # p_true = p_est + ep (est world)
    er = rng.multivariate_normal(np.zeros(3), SR, N)
    R_true = W * Rr                                        # true orientation in the est world
    Re = R_true * Rotation.from_rotvec(-er) if frame == "body" else Rotation.from_rotvec(-er) * R_true
    p_est = W.apply(p) + shift - ep
    cov = np.zeros((N, 6, 6))
    cov[:, :3, :3], cov[:, 3:, 3:] = SP, SR
    ref = Trajectory(t, p, Rr.as_quat(), name="ref")
    est = Trajectory(t, p_est, Re.as_quat(), name="est", columns={"covariance": cov})
    return ref, est, cov


def test_drawn_from_the_stated_covariance_is_inside_the_band():
    ref, est, _ = _case()
    r = nees(ref, est)
    lo, hi = r.band_mean
    assert lo < 3 < hi and r.n_skipped == 0
    for part in ("position", "orientation"):
        s = r.stats[part]
        assert s["inside_band"], (part, s["mean"], r.band_mean)
        assert s["share_poses_in_band"] == pytest.approx(0.95, abs=0.015)


@pytest.mark.parametrize("factor", [4.0, 0.25])
def test_a_covariance_scaled_by_4_is_outside_the_band(factor):
    ref, est, cov = _case()
    r = nees(ref, est, covariance=factor * cov)
    for part in ("position", "orientation"):
        assert not r.stats[part]["inside_band"]
        assert r.stats[part]["mean"] == pytest.approx(3 / factor, rel=0.08)


def test_the_orientation_error_frame_matters():
    """A body-frame covariance scored as a world-frame error (or the reverse) is inconsistent;
    scored in its own frame it is consistent."""
    ref, est_body, _ = _case(frame="body")
    _, est_world, _ = _case(frame="world")
    assert nees(ref, est_body, orientation_error="body").stats["orientation"]["inside_band"]
    assert nees(ref, est_world, orientation_error="world").stats["orientation"]["inside_band"]
    assert nees(ref, est_body, orientation_error="world").stats["orientation"]["mean"] > 10
    assert nees(ref, est_world, orientation_error="body").stats["orientation"]["mean"] > 10
    # the position NEES does not depend on it
    a, b = nees(ref, est_body, orientation_error="body"), nees(ref, est_body, orientation_error="world")
    np.testing.assert_allclose(a.position, b.position)


def test_the_reference_is_aligned_onto_the_estimate():
    """Without alignment the frames differ (a shift of metres): far outside."""
    ref, est, _ = _case()
    assert nees(ref, est, align_method="none").stats["position"]["mean"] > 1e3


def test_bands():
    lo, hi = chi2_band(3, 1)
    assert lo == pytest.approx(0.2158, abs=1e-4) and hi == pytest.approx(9.3484, abs=1e-4)
    lo, hi = chi2_band(3, 1000)
    assert lo < 3 < hi and hi - lo < 0.4


def test_refusals_and_skips():
    ref, est, cov = _case()
    bare = Trajectory(est.timestamps, est.positions, est.orientations)
    with pytest.raises(MeasureError, match="no covariance"):
        nees(ref, bare)
    with pytest.raises(MeasureError, match=r"\(3000, 6, 6\)"):
        nees(ref, est, covariance=cov[:10])
    with pytest.raises(MeasureError, match="equal length"):
        nees(ref[:10], est)
    with pytest.raises(MeasureError, match="orientation_error"):
        nees(ref, est, orientation_error="local")
    bad = cov.copy()
    bad[5, 0, 0] = -1.0          # not positive definite
    bad[7, 4, 4] = np.nan
    r = nees(ref, est, covariance=bad)
    assert r.n_skipped == 2 and len(r.position) == N - 2
