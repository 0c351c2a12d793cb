"""xrlab.core.rotations: against scipy, round trips, tiny and near-pi angles, slerp, umeyama."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from xrlab.errors import AlignmentError
from xrlab.core.rotations import (
    invert_poses,
    matrix_from_quat,
    nearest_rotation,
    poses_from_pq,
    pq_from_poses,
    quat_conjugate,
    quat_from_matrix,
    quat_multiply,
    quat_slerp,
    rotation_angle,
    umeyama,
)

Q = Rotation.random(500, random_state=0).as_quat()


def same_quat(a, b, tol):
    return np.max(np.minimum(np.abs(a - b), np.abs(a + b))) <= tol


def test_matrix_from_quat_matches_scipy_and_normalises():
    np.testing.assert_allclose(matrix_from_quat(Q), Rotation.from_quat(Q).as_matrix(), atol=5e-16)
    scaled = Q * np.random.default_rng(1).uniform(0.1, 10, (len(Q), 1))
    R = matrix_from_quat(scaled)
    np.testing.assert_allclose(R, Rotation.from_quat(Q).as_matrix(), atol=2e-15)
    np.testing.assert_allclose(np.einsum("nji,njk->nik", R, R), np.broadcast_to(np.eye(3), R.shape), atol=2e-15)
    assert matrix_from_quat(Q[0]).shape == (3, 3)
    # like evo's quaternion_matrix, a zero quaternion gives the identity (the Trajectory refuses it)
    np.testing.assert_array_equal(matrix_from_quat([0, 0, 0, 0.0]), np.eye(3))


def test_quat_from_matrix_round_trip_with_nonnegative_w():
    q = quat_from_matrix(matrix_from_quat(Q))
    assert np.all(q[:, 3] >= 0)
    assert same_quat(q, Q, 1e-15)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1, atol=1e-15)
    assert quat_from_matrix(np.eye(3)).shape == (4,)
    np.testing.assert_allclose(quat_from_matrix(np.eye(3)), [0, 0, 0, 1])
    # rotations by pi (w = 0) survive the round trip
    for axis in np.eye(3):
        Rpi = Rotation.from_rotvec(np.pi * axis).as_matrix()
        np.testing.assert_allclose(matrix_from_quat(quat_from_matrix(Rpi)), Rpi, atol=1e-15)


def test_quat_multiply_and_conjugate_match_scipy_composition():
    a, b = Q[:250], Q[250:]
    ref = (Rotation.from_quat(a) * Rotation.from_quat(b)).as_quat()
    assert same_quat(quat_multiply(a, b), ref, 1e-15)
    assert same_quat(quat_multiply(a[0], b[0]), ref[0], 1e-15)  # 1-D inputs
    a_copy = a.copy()
    ident = quat_multiply(a, quat_conjugate(a))
    np.testing.assert_allclose(ident, np.tile([0, 0, 0, 1.0], (len(a), 1)), atol=1e-15)
    np.testing.assert_array_equal(a, a_copy)  # conjugate does not modify its input
    np.testing.assert_allclose(matrix_from_quat(quat_conjugate(a)), np.swapaxes(matrix_from_quat(a), 1, 2), atol=1e-15)


@pytest.mark.parametrize("theta", [1e-15, 1e-12, 1e-9, 1e-7, 1e-5, 1e-3, 0.3, 1.0, 2.5])
def test_rotation_angle_is_accurate_for_small_and_moderate_angles(theta):
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    R = Rotation.from_rotvec(theta * axis).as_matrix()
    # reference: the angle of the stored float64 matrix, from its antisymmetric part, computed
    # with correctly rounded sums (math.fsum) -- the skew part is exact to a few ulp of theta
    vee = [R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]
    s = 0.5 * math.sqrt(math.fsum(v * v for v in vee))
    c = 0.5 * (math.fsum([R[0, 0], R[1, 1], R[2, 2]]) - 1.0)
    ref = math.atan2(s, c)
    got = float(rotation_angle(R))
    assert abs(got - ref) <= 4 * np.finfo(float).eps * ref
    assert abs(got - theta) <= 1e-14 * theta + 1e-300
    if 1e-12 <= theta <= 1e-7:
        # the naive arccos form loses (nearly) all digits here; the stable form must not
        naive = float(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1)))
        assert abs(naive - theta) > 1e3 * abs(got - theta)


@pytest.mark.parametrize("delta", [0.0, 1e-12, 1e-9, 1e-6, 1e-3])
def test_rotation_angle_near_pi(delta):
    axis = np.array([1.0, 2.0, -2.0]) / 3.0
    R = Rotation.from_rotvec((np.pi - delta) * axis).as_matrix()
    assert abs(float(rotation_angle(R)) - (np.pi - delta)) < 1e-14
    assert float(rotation_angle(np.diag([1.0, -1.0, -1.0]))) == pytest.approx(np.pi, abs=0)


def test_rotation_angle_batches_and_identity():
    R = Rotation.from_quat(Q).as_matrix()
    np.testing.assert_allclose(rotation_angle(R), Rotation.from_quat(Q).magnitude(), atol=1e-14)
    assert rotation_angle(R).shape == (len(Q),)
    assert abs(rotation_angle(np.eye(3))) <= 1e-12


def test_slerp_endpoints_midpoint_and_short_way():
    q0, q1 = Q[:100], Q[100:200]
    assert same_quat(quat_slerp(q0, q1, 0.0), q0, 1e-15)
    assert same_quat(quat_slerp(q0, q1, 1.0), q1, 1e-15)
    mid = quat_slerp(q0, q1, 0.5)
    for k in range(100):
        ref = Slerp([0, 1], Rotation.from_quat([q0[k], q1[k]]))([0.5]).as_quat()[0]
        assert same_quat(mid[k], ref, 1e-14)
    # the midpoint halves the angle, and -q1 (the same rotation) gives the same path
    ang = Rotation.from_quat(q0).inv() * Rotation.from_quat(q1)
    half = Rotation.from_quat(q0).inv() * Rotation.from_quat(mid)
    np.testing.assert_allclose(half.magnitude(), ang.magnitude() / 2, atol=1e-13)
    assert same_quat(quat_slerp(q0, -q1, 0.5), mid, 1e-15)
    fr = np.linspace(0, 1, 100)
    np.testing.assert_allclose(np.linalg.norm(quat_slerp(q0, q1, fr), axis=1), 1, atol=1e-15)


def test_slerp_of_nearly_identical_rotations_is_finite():
    q0 = Q[:5]
    q1 = (Rotation.from_rotvec(np.full((5, 3), 1e-12)) * Rotation.from_quat(q0)).as_quat()
    out = quat_slerp(q0, q1, 0.3)
    assert np.isfinite(out).all() and same_quat(out, q0, 1e-11)
    assert same_quat(quat_slerp(q0, q0, 0.7), q0, 1e-15)


def test_poses_round_trip_and_inverse():
    rng = np.random.default_rng(2)
    p = rng.normal(size=(len(Q), 3))
    T = poses_from_pq(p, Q)
    assert T.shape == (len(Q), 4, 4) and np.all(T[:, 3] == [0, 0, 0, 1])
    p2, q2 = pq_from_poses(T)
    np.testing.assert_array_equal(p2, p)
    assert same_quat(q2, Q, 1e-15)
    Ti = invert_poses(T)
    np.testing.assert_allclose(T @ Ti, np.broadcast_to(np.eye(4), T.shape), atol=1e-14)
    np.testing.assert_allclose(Ti, np.linalg.inv(T), atol=1e-13)
    np.testing.assert_allclose(invert_poses(T[0]), np.linalg.inv(T[0]), atol=1e-13)  # single (4, 4)


def test_umeyama_recovers_a_similarity():
    rng = np.random.default_rng(3)
    x = rng.normal(size=(40, 3))
    R = Rotation.random(random_state=4).as_matrix()
    t = np.array([1.0, -2.0, 0.5])
    y = 2.5 * x @ R.T + t
    R2, t2, c2 = umeyama(x, y, with_scale=True)
    np.testing.assert_allclose(R2, R, atol=1e-14)
    np.testing.assert_allclose(t2, t, atol=1e-13)
    assert abs(c2 - 2.5) < 1e-13
    R3, _, c3 = umeyama(x, x @ R.T + t)
    np.testing.assert_allclose(R3, R, atol=1e-14)
    assert c3 == 1.0
    # planar points are enough; a reflection is never returned
    xp = x * [1, 1, 0]
    Rm, _, _ = umeyama(xp, xp * [1, 1, -1])
    assert abs(np.linalg.det(Rm) - 1) < 1e-12


def test_umeyama_degeneracy_errors():
    with pytest.raises(AlignmentError, match="static"):
        umeyama(np.ones((10, 3)), np.zeros((10, 3)))
    line = np.outer(np.linspace(0, 1, 10), [1.0, 1.0, 0.0])
    with pytest.raises(AlignmentError, match="collinear"):
        umeyama(line, line + 1.0)
    with pytest.raises(AlignmentError, match="at least 3"):
        umeyama(np.eye(3)[:2], np.eye(3)[:2])
    with pytest.raises(AlignmentError, match="equal shape"):
        umeyama(np.zeros((5, 3)), np.zeros((6, 3)))
    with pytest.raises(AlignmentError, match="equal shape"):
        umeyama(np.zeros((5, 2)), np.zeros((5, 2)))


def test_nearest_rotation_projects_onto_proper_rotations():
    R = Rotation.random(random_state=5).as_matrix()
    np.testing.assert_allclose(nearest_rotation(R), R, atol=1e-14)
    # a noisy rotation comes back orthonormal with det +1, closer to R than the noisy matrix
    M = R + 0.05 * np.random.default_rng(6).normal(size=(3, 3))
    P = nearest_rotation(M)
    np.testing.assert_allclose(P @ P.T, np.eye(3), atol=1e-14)
    assert abs(np.linalg.det(P) - 1.0) < 1e-14
    assert np.linalg.norm(P - M) <= np.linalg.norm(R - M)
    # a reflection is never returned: the nearest proper rotation to diag(1, 1, -1) flips one axis
    F = nearest_rotation(np.diag([1.0, 2.0, -3.0]))
    assert abs(np.linalg.det(F) - 1.0) < 1e-14
    np.testing.assert_allclose(np.abs(np.diag(F)), 1.0, atol=1e-14)
