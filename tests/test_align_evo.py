"""xrlab.core.align against the pinned evo 1.38.1 (test-only dependency): same aligned poses to 1e-9."""

import copy

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from evo.core import geometry as evo_geometry
from evo.core import trajectory as evo_trajectory

from xrlab.core.align import align
from xrlab.core.rotations import umeyama
from xrlab.core.trajectory import Trajectory

# evo is imported, not importorskip'ed: a missing evo is an error, and tests/conftest.py fails
# every evo-marked test when the installed evo is not the pinned version

pytestmark = pytest.mark.evo

TOL = 1e-9
EUROC_EST = "euroc_vio/results/euroc_mono_stereo/laptop/vio_mono/laptop_vio_mono_MH_01/stamped_traj_estimate.txt"
EUROC_GT = "euroc_vio/groundtruth/MH_01_easy.txt"


def to_xrlab(evo_traj, name):
    return Trajectory(evo_traj.timestamps.copy(), evo_traj.positions_xyz.copy(),
                      np.roll(evo_traj.orientations_quat_wxyz, -1, axis=1), name=name)


def evo_aligned(evo_est, evo_ref, method, n):
    e = copy.deepcopy(evo_est)
    if method == "se3":
        e.align(evo_ref, correct_scale=False, n=n)
    elif method == "sim3":
        e.align(evo_ref, correct_scale=True, n=n)
    elif method == "scale":
        e.align(evo_ref, correct_only_scale=True, n=n)
    elif method == "origin":
        e.align_origin(evo_ref)
    return e


def max_diffs(ours, theirs):
    dp = np.max(np.abs(ours.positions - theirs.positions_xyz))
    q = np.roll(theirs.orientations_quat_wxyz, -1, axis=1)
    # evo's scale-only mode keeps the file's quaternions as read (norms off by up to 1e-8 here);
    # xrlab normalises them on construction: the same rotations, so compare normalised
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    dq = np.max(np.minimum(np.abs(ours.orientations - q), np.abs(ours.orientations + q)))
    return dp, dq


CASES = [("se3", -1), ("sim3", -1), ("scale", -1), ("origin", -1), ("se3", 200), ("sim3", 200), ("scale", 200)]


@pytest.fixture(scope="module")
def euroc_pair(real_dir):
    from evo.core import sync
    from evo.tools import file_interface

    ref = file_interface.read_tum_trajectory_file(str(real_dir / EUROC_GT))
    est = file_interface.read_tum_trajectory_file(str(real_dir / EUROC_EST))
    ref, est = sync.associate_trajectories(ref, est)
    return est, ref


@pytest.mark.real
@pytest.mark.parametrize("method,n", CASES)
def test_equals_evo_on_real_euroc_vio(euroc_pair, method, n):
    evo_est, evo_ref = euroc_pair
    est, ref = to_xrlab(evo_est, "vio"), to_xrlab(evo_ref, "gt")
    assert len(est) > 3000
    ours, res = align(ref, est, method=method, n_to_align=None if n == -1 else n)
    theirs = evo_aligned(evo_est, evo_ref, method, n)
    dp, dq = max_diffs(ours, theirs)
    assert dp < TOL and dq < TOL, (dp, dq)
    if method in ("se3", "sim3", "scale"):
        r, t, c = evo_geometry.umeyama_alignment(
            evo_est.positions_xyz[: (None if n == -1 else n)].T, evo_ref.positions_xyz[: (None if n == -1 else n)].T,
            method != "se3")
        assert abs(res.scale - c) < 1e-12
        if method != "scale":
            np.testing.assert_allclose(res.rotation, r, atol=1e-12)
            np.testing.assert_allclose(res.translation, t, atol=1e-9)
    if method == "sim3" and n == -1:
        # a monocular VIO: the scale is close to but not exactly 1, and the fit is cm-level
        assert 0.9 < res.scale < 1.1 and res.rmse < 0.5


def random_evo_pair(seed, n=300):
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.005, 0.02, n))
    p_ref = np.cumsum(rng.normal(scale=0.1, size=(n, 3)), axis=0)
    q_ref = Rotation.random(n, random_state=seed)
    R = Rotation.random(random_state=seed + 1)
    c = rng.uniform(0.3, 3.0)
    p_est = c * R.apply(p_ref) + rng.normal(scale=2.0, size=3) + rng.normal(scale=0.05, size=(n, 3))
    q_est = (R * q_ref * Rotation.from_rotvec(rng.normal(scale=0.02, size=(n, 3)))).as_quat()
    wxyz = lambda q: np.roll(q, 1, axis=1)  # noqa: E731
    ref = evo_trajectory.PoseTrajectory3D(positions_xyz=p_ref, orientations_quat_wxyz=wxyz(q_ref.as_quat()),
                                          timestamps=t)
    est = evo_trajectory.PoseTrajectory3D(positions_xyz=p_est, orientations_quat_wxyz=wxyz(q_est), timestamps=t)
    return est, ref


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4])
@pytest.mark.parametrize("method,n", CASES + [("sim3", 3), ("se3", 10)])
def test_equals_evo_on_randomised_data(seed, method, n):
    evo_est, evo_ref = random_evo_pair(seed)
    est, ref = to_xrlab(evo_est, "est"), to_xrlab(evo_ref, "ref")
    ours, _ = align(ref, est, method=method, n_to_align=None if n == -1 else n, check_handedness=False)
    theirs = evo_aligned(evo_est, evo_ref, method, n)
    dp, dq = max_diffs(ours, theirs)
    assert dp < TOL and dq < TOL, (dp, dq)


@pytest.mark.parametrize("seed", range(5))
def test_umeyama_equals_evo(seed):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(50, 3))
    y = 1.7 * x @ Rotation.random(random_state=seed).as_matrix().T + rng.normal(size=3) + rng.normal(scale=0.1, size=(50, 3))
    for with_scale in (False, True):
        R, t, c = umeyama(x, y, with_scale=with_scale)
        r_e, t_e, c_e = evo_geometry.umeyama_alignment(x.T, y.T, with_scale)
        np.testing.assert_allclose(R, r_e, atol=1e-13)
        np.testing.assert_allclose(t, t_e, atol=1e-12)
        assert abs(c - c_e) < 1e-13


def test_umeyama_refuses_collinear_input_including_what_evo_lets_through():
    from xrlab.errors import AlignmentError

    rng = np.random.default_rng(0)
    x = np.outer(rng.normal(size=50), rng.normal(size=3)) + rng.normal(size=3)  # collinear
    with pytest.raises(evo_geometry.GeometryException):
        evo_geometry.umeyama_alignment(x.T, x.T)
    with pytest.raises(AlignmentError, match="collinear"):
        umeyama(x, x)
    # exactly collinear, but rounding leaves a second singular value of ~1e-14 > eps: evo
    # returns a rotation about the line made of rounding noise; xrlab refuses (relative test)
    x = np.outer(np.arange(10.0), [1.0, 2.0, 3.0])
    evo_geometry.umeyama_alignment(x.T, x.T)
    with pytest.raises(AlignmentError, match="collinear"):
        umeyama(x, x)
