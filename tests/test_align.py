"""xrlab.core.align: exact recovery of known transforms, degeneracy, gravity axes, mirror refusal."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from xrlab.core.align import METHODS, REFUSED_VERDICTS, AlignmentResult, align, check_mirror, umeyama_yaw
from xrlab.errors import AlignmentError
from xrlab.core.trajectory import Trajectory

M_Z = np.diag([1.0, 1.0, -1.0])  # the Unity -> ARKit mirror


# ------------------------------------------------------------------------------ synthetic data
def random_traj(seed, n=200, frame="unknown"):
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.01, 0.02, n))
    p = np.cumsum(rng.normal(scale=0.05, size=(n, 3)), axis=0) + rng.normal(size=3)
    q = Rotation.random(n, random_state=seed).as_quat()
    return Trajectory(t, p, q, name=f"rand{seed}", frame=frame)


def head_traj(seed, n=1500, rate=60.0, planar=False, pure_yaw=False, frame="unknown"):
    """A head-like motion, y up: walking about a room (+-1 m), head height +-5 cm, yaw +-45 deg,
    pitch +-10 deg, roll +-5 deg (planar: constant height; pure_yaw: no pitch or roll)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / rate

    def smooth(k, amp):
        f = rng.uniform(0.02, 0.3, k)
        ph = rng.uniform(0, 2 * np.pi, k)
        a = rng.normal(size=k) * amp
        return (a * np.sin(2 * np.pi * f * t[:, None] + ph)).sum(axis=1)

    p = np.column_stack([smooth(4, 0.8), 1.6 + smooth(3, 0.05), smooth(4, 0.8)])
    if planar:
        p[:, 1] = 1.6
    yaw = smooth(4, 0.8)
    pitch = np.zeros(n) if pure_yaw else smooth(3, 0.2)
    roll = np.zeros(n) if pure_yaw else smooth(3, 0.08)
    q = Rotation.from_euler("YXZ", np.column_stack([yaw, pitch, roll])).as_quat()
    return Trajectory(t, p, q, name="head", frame=frame)


def noisy_copy(tr, seed, pos_sigma, rot_sigma):
    """tr with noise, moved into an arbitrary world frame at an arbitrary scale."""
    rng = np.random.default_rng(seed + 1000)
    n = len(tr)
    p = tr.positions + rng.normal(scale=pos_sigma, size=(n, 3))
    q = (Rotation.from_rotvec(rng.normal(scale=rot_sigma, size=(n, 3))) * Rotation.from_quat(tr.q)).as_quat()
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=seed).as_matrix()
    T[:3, 3] = rng.normal(size=3)
    return tr.replace(positions=p, orientations=q).transform(T, scale=rng.uniform(0.5, 2.0))


def mirrored(tr, W=M_Z):
    """The mirror image: positions W p, rotations W R W (body axes mirrored too)."""
    R = np.einsum("ij,njk,kl->nil", W, tr.rotation_matrices(), W)
    return tr.replace(positions=tr.positions @ W.T, orientations=Rotation.from_matrix(R).as_quat())


def similarity(seed, scale=1.0):
    rng = np.random.default_rng(seed)
    R = Rotation.random(random_state=seed + 7).as_matrix()
    return R, rng.normal(scale=3.0, size=3), scale


def inverse_moved(ref, R, t, c):
    """est such that c R est + t == ref (positions) and R R_est == R_ref."""
    p = (ref.positions - t) @ R / c
    Rk = np.einsum("ji,njk->nik", R, ref.rotation_matrices())
    return ref.replace(positions=p, orientations=Rotation.from_matrix(Rk).as_quat(), name="est")


def rot_err(a, b):
    """Largest angle (rad) between the orientations of two trajectories."""
    d = np.abs(np.einsum("ij,ij->i", a.orientations, b.orientations))
    return float(np.max(2 * np.arccos(np.clip(d, -1, 1)))) if len(a) else 0.0


def quat_close(a, b, tol):
    return np.max(np.minimum(np.abs(a - b), np.abs(a + b)).max(axis=1)) <= tol


def yaw_matrix(axis, theta):
    return Rotation.from_rotvec(theta * np.eye(3)["xyz".index(axis)]).as_matrix()


# ------------------------------------------------------------------------------ exact recovery
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_se3_recovers_known_transform_exactly(seed):
    ref = random_traj(seed)
    R, t, _ = similarity(seed)
    est = inverse_moved(ref, R, t, 1.0)
    out, res = align(ref, est, method="se3")
    assert isinstance(res, AlignmentResult)
    np.testing.assert_allclose(res.rotation, R, atol=1e-12)
    np.testing.assert_allclose(res.translation, t, atol=1e-12)
    assert res.scale == 1.0 and res.n_used == len(ref) and res.method == "se3"
    np.testing.assert_allclose(out.positions, ref.positions, atol=1e-12)
    assert quat_close(out.orientations, ref.orientations, 1e-12)
    assert res.rmse < 1e-12
    np.testing.assert_array_equal(out.timestamps, est.timestamps)


@pytest.mark.parametrize("seed,c", [(3, 0.37), (4, 2.5), (5, 1.0)])
def test_sim3_recovers_known_similarity_exactly(seed, c):
    ref = random_traj(seed)
    R, t, _ = similarity(seed)
    est = inverse_moved(ref, R, t, c)
    out, res = align(ref, est, method="sim3")
    np.testing.assert_allclose(res.rotation, R, atol=1e-12)
    np.testing.assert_allclose(res.translation, t, atol=1e-12)
    assert abs(res.scale - c) < 1e-12
    np.testing.assert_allclose(out.positions, ref.positions, atol=1e-12)
    assert quat_close(out.orientations, ref.orientations, 1e-12)
    # the 4x4 matrix acts on homogeneous positions
    ph = np.column_stack([est.positions, np.ones(len(est))]) @ res.matrix.T
    np.testing.assert_allclose(ph[:, :3], out.positions, atol=1e-12)


def test_scale_only_multiplies_positions_and_keeps_orientations_bitwise():
    ref = random_traj(6)
    est = ref.replace(positions=ref.positions / 3.2)
    out, res = align(ref, est, method="scale")
    assert abs(res.scale - 3.2) < 1e-12
    np.testing.assert_array_equal(res.rotation, np.eye(3))
    np.testing.assert_array_equal(res.translation, np.zeros(3))
    np.testing.assert_allclose(out.positions, ref.positions, atol=1e-12)
    np.testing.assert_array_equal(out.orientations, est.orientations)


def test_scale_uses_the_scale_of_the_full_sim3_fit():
    ref = random_traj(7)
    R, t, _ = similarity(7)
    est = inverse_moved(ref, R, t, 0.5)  # rotated and shifted too
    _, res_scale = align(ref, est, method="scale")
    _, res_sim3 = align(ref, est, method="sim3")
    assert abs(res_scale.scale - res_sim3.scale) < 1e-12
    assert abs(res_scale.scale - 0.5) < 1e-12


def test_origin_maps_first_pose_onto_reference_first_pose():
    ref = random_traj(8)
    R, t, _ = similarity(8)
    est = inverse_moved(ref, R, t, 1.0)
    out, res = align(ref, est, method="origin")
    assert res.n_used == 1
    np.testing.assert_allclose(res.matrix, ref.poses()[0] @ np.linalg.inv(est.poses()[0]), atol=1e-12)
    # the relation is rigid, so every pose lands on the reference
    np.testing.assert_allclose(out.positions, ref.positions, atol=1e-12)
    assert quat_close(out.orientations, ref.orientations, 1e-12)


def test_origin_works_with_one_pose():
    ref = random_traj(9, n=1)
    est = random_traj(10, n=1)
    out, _ = align(ref, est, method="origin")
    np.testing.assert_allclose(out.poses(), ref.poses(), atol=1e-12)


def test_none_is_identity_and_reports_raw_rmse():
    ref = random_traj(11)
    est = ref.replace(positions=ref.positions + [0.0, 0.3, 0.4])
    out, res = align(ref, est, method="none")
    np.testing.assert_array_equal(out.positions, est.positions)
    np.testing.assert_array_equal(out.orientations, est.orientations)
    assert res.n_used == 0 and abs(res.rmse - 0.5) < 1e-12


@pytest.mark.parametrize("axis", ["x", "y", "z"])
def test_yaw_recovers_pure_yaw_and_translation_exactly(axis):
    ref = random_traj(12)
    R = yaw_matrix(axis, 2.1)
    t = np.array([0.4, -1.2, 3.0])
    est = inverse_moved(ref, R, t, 1.0)
    out, res = align(ref, est, method="yaw", gravity_axis=axis)
    np.testing.assert_allclose(res.rotation, R, atol=1e-12)
    np.testing.assert_allclose(res.translation, t, atol=1e-12)
    np.testing.assert_allclose(out.positions, ref.positions, atol=1e-12)
    assert quat_close(out.orientations, ref.orientations, 1e-12)
    # the same data under the 6-DoF fit: the same answer
    _, res6 = align(ref, est, method="se3")
    np.testing.assert_allclose(res6.rotation, R, atol=1e-12)


def test_yaw_fit_is_a_rotation_about_gravity_and_the_least_squares_optimum():
    ref = random_traj(13)
    # a roll/pitch-contaminated relation: the yaw fit must stay about the gravity axis
    R_true = Rotation.from_euler("zyx", [0.7, 0.05, -0.04]).as_matrix()
    est = inverse_moved(ref, R_true, np.array([1.0, 2.0, 0.5]), 1.0)
    R, t = umeyama_yaw(est.positions, ref.positions, axis="z")
    np.testing.assert_allclose(R[2], [0, 0, 1], atol=1e-15)
    np.testing.assert_allclose(R[:, 2], [0, 0, 1], atol=1e-15)
    assert abs(np.linalg.det(R) - 1) < 1e-12

    def sse(theta):
        Rt = yaw_matrix("z", theta)
        tt = ref.positions.mean(0) - Rt @ est.positions.mean(0)
        return np.sum((est.positions @ Rt.T + tt - ref.positions) ** 2)

    theta = np.arctan2(R[1, 0], R[0, 0])
    assert sse(theta) < sse(theta + 1e-4) and sse(theta) < sse(theta - 1e-4)
    grid = np.linspace(-np.pi, np.pi, 3601)
    assert sse(theta) <= min(sse(g) for g in grid) + 1e-12
    assert abs(theta - 0.7) < 0.1


def test_yaw_is_invariant_to_a_shift_along_gravity_and_to_vertical_offsets():
    ref = random_traj(14)
    est = inverse_moved(ref, yaw_matrix("y", -0.9), np.array([0.3, 0.1, -0.2]), 1.0)
    _, r1 = align(ref, est, method="yaw", gravity_axis="y")
    _, r2 = align(ref, est.replace(positions=est.positions + [0, 5.0, 0]), method="yaw", gravity_axis="y")
    np.testing.assert_allclose(r1.rotation, r2.rotation, atol=1e-12)
    np.testing.assert_allclose(r2.translation - r1.translation, [0, -5.0, 0], atol=1e-12)
    # the yaw ignores vertical components entirely: scrambling them leaves it unchanged
    rng = np.random.default_rng(0)
    p = est.positions.copy()
    p[:, 1] = rng.normal(size=len(p))
    R3, _ = umeyama_yaw(p, ref.positions, axis="y")
    np.testing.assert_allclose(R3, r1.rotation, atol=1e-12)


def test_n_to_align_fits_only_the_first_poses():
    ref = random_traj(15, n=300)
    R, t, _ = similarity(15)
    est = inverse_moved(ref, R, t, 1.0)
    p = est.positions.copy()
    p[100:] += np.linspace(0, 3, 200)[:, None]  # drift after pose 100
    est = est.replace(positions=p)
    out, res = align(ref, est, method="se3", n_to_align=100)
    np.testing.assert_allclose(res.rotation, R, atol=1e-12)
    assert res.n_used == 100 and res.rmse < 1e-12
    np.testing.assert_allclose(out.positions[:100], ref.positions[:100], atol=1e-12)
    _, res_all = align(ref, est, method="se3")
    assert not np.allclose(res_all.rotation, R, atol=1e-6)
    _, res_big = align(ref, est, method="se3", n_to_align=10_000)  # like evo's slice: capped at N
    assert res_big.n_used == 300


def test_apply_reproduces_the_alignment_on_another_trajectory():
    ref = random_traj(16)
    est = inverse_moved(ref, *similarity(16, scale=1.7))
    for method in ("se3", "sim3", "scale", "origin"):
        out, res = align(ref, est, method=method)
        again = res.apply(est)
        np.testing.assert_allclose(again.positions, out.positions, atol=1e-15)
        np.testing.assert_allclose(again.orientations, out.orientations, atol=1e-15)


def test_rmse_is_the_fit_residual():
    ref = random_traj(17)
    rng = np.random.default_rng(1)
    est = ref.replace(positions=ref.positions + rng.normal(scale=0.01, size=(len(ref), 3)))
    out, res = align(ref, est, method="se3")
    d = np.linalg.norm(out.positions - ref.positions, axis=1)
    assert abs(res.rmse - np.sqrt(np.mean(d**2))) < 1e-15
    assert 0.005 < res.rmse < 0.02


def test_inputs_are_not_modified():
    ref = random_traj(18)
    est = inverse_moved(ref, *similarity(18, scale=2.0))
    before = est.positions.copy(), est.orientations.copy()
    align(ref, est, method="sim3")
    np.testing.assert_array_equal(est.positions, before[0])
    np.testing.assert_array_equal(est.orientations, before[1])


# ------------------------------------------------------------------------------ bad input
def test_unequal_lengths_and_bad_arguments_are_refused():
    ref = random_traj(19)
    with pytest.raises(AlignmentError, match="equal length"):
        align(ref[:11], ref[:10])
    with pytest.raises(AlignmentError, match="unknown alignment method"):
        align(ref, ref, method="umeyama")
    for bad in (0, -1, 2.5, True):
        with pytest.raises(AlignmentError, match="n_to_align"):
            align(ref, ref, n_to_align=bad)
    with pytest.raises(AlignmentError, match="Trajectory"):
        align(ref, ref.positions)
    with pytest.raises(AlignmentError, match="empty"):
        align(ref[:0], ref[:0])
    # every listed method is accepted, labels its result, and leaves a trajectory aligned onto itself in place
    for m in METHODS:
        moved, res = align(ref, ref, method=m, gravity_axis="z")
        assert res.method == m and res.rmse < 1e-12, m
        np.testing.assert_allclose(moved.positions, ref.positions, atol=1e-12, err_msg=m)


@pytest.mark.parametrize("method", ["se3", "sim3", "scale"])
def test_static_and_collinear_input_is_refused_with_reason(method):
    n = 50
    t = np.arange(n) * 0.1
    q = np.tile([0, 0, 0, 1.0], (n, 1))
    static = Trajectory(t, np.tile([1.0, 2.0, 3.0], (n, 1)), q)
    line = Trajectory(t, np.outer(np.arange(n), [1.0, 2.0, 0.5]), q)
    with pytest.raises(AlignmentError, match="static"):
        align(static, static, method=method)
    with pytest.raises(AlignmentError, match="collinear"):
        align(line, line, method=method)
    plane = Trajectory(t, np.column_stack([np.cos(t), np.sin(t), np.zeros(n)]), q)
    align(plane, plane, method=method)  # planar motion is fine


def test_yaw_degeneracy_static_or_vertical_only():
    n = 30
    t = np.arange(n) * 0.1
    q = np.tile([0, 0, 0, 1.0], (n, 1))
    static = Trajectory(t, np.tile([1.0, 2.0, 3.0], (n, 1)), q)
    vertical = Trajectory(t, np.column_stack([np.ones(n), np.full(n, 2.0), np.arange(n) * 0.1]), q)
    with pytest.raises(AlignmentError, match="static"):
        align(static, static, method="yaw", gravity_axis="z")
    with pytest.raises(AlignmentError, match="gravity axis 'z'"):
        align(vertical, vertical, method="yaw", gravity_axis="z")
    # the same vertical line is horizontal motion for a y-up frame: fine
    align(vertical, vertical, method="yaw", gravity_axis="y")
    with pytest.raises(AlignmentError, match="at least 2"):
        umeyama_yaw(static.positions[:1], static.positions[:1], axis="z")


def test_gravity_axis_defaults_from_frames():
    ref = random_traj(20, frame="vicon")
    est = inverse_moved(ref, yaw_matrix("z", 0.4), np.zeros(3), 1.0)
    _, res = align(ref, est, method="yaw")  # vicon: z up
    np.testing.assert_allclose(res.rotation, yaw_matrix("z", 0.4), atol=1e-12)
    ref_y = ref.replace(frame="arkit")
    est_y = inverse_moved(ref_y, yaw_matrix("y", 0.4), np.zeros(3), 1.0)
    _, res = align(ref_y, est_y, method="yaw")
    np.testing.assert_allclose(res.rotation, yaw_matrix("y", 0.4), atol=1e-12)
    _, res = align(ref_y, est_y.replace(frame="unknown"), method="yaw")  # from ref
    np.testing.assert_allclose(res.rotation, yaw_matrix("y", 0.4), atol=1e-12)
    _, res = align(ref_y.replace(frame="unknown"), est_y, method="yaw")  # from est
    np.testing.assert_allclose(res.rotation, yaw_matrix("y", 0.4), atol=1e-12)
    u = ref.replace(frame="unknown")
    with pytest.raises(AlignmentError, match="gravity_axis"):
        align(u, u, method="yaw")
    rs = ref.replace(frame="realsense")
    with pytest.raises(AlignmentError, match="gravity_axis"):
        align(rs, rs, method="yaw")
    with pytest.raises(AlignmentError, match="'x', 'y' or 'z'"):
        align(u, u, method="yaw", gravity_axis="up")
    # y-up est against z-up ref: the conversion is named
    with pytest.raises(AlignmentError, match=r"in_frame\('vicon'\)"):
        align(ref, ref.replace(frame="arkit"), method="yaw")
    # an explicit axis overrides the frames
    _, res = align(ref.replace(frame="unknown"), est.replace(frame="unknown"), method="yaw", gravity_axis="z")
    np.testing.assert_allclose(res.rotation, yaw_matrix("z", 0.4), atol=1e-12)


# ------------------------------------------------------------------------------ mirrors
def test_frames_of_opposite_handedness_are_refused_naming_the_conversion():
    ref = head_traj(0, frame="arkit")
    est = mirrored(ref).replace(frame="unity")
    for method in ("se3", "sim3", "yaw", "origin", "none"):
        with pytest.raises(AlignmentError, match=r"est\.in_frame\('arkit'\)") as ei:
            align(ref, est, method=method)
        msg = str(ei.value)
        assert "(x, y, z) -> (x, y, -z)" in msg
        assert "'unity' convention (left-handed)" in msg and "'arkit' (right-handed)" in msg
    # converting first fixes it, exactly
    out, res = align(ref, est.in_frame("arkit"), method="se3")
    assert res.rmse < 1e-12 and res.mirror_check.verdict == "proper"
    np.testing.assert_allclose(out.positions, ref.positions, atol=1e-12)
    # the other direction names the other conversion
    with pytest.raises(AlignmentError, match=r"est\.in_frame\('unity'\)"):
        align(est, ref, method="se3")


def test_vicon_against_arkit_is_not_a_mirror():
    ref = head_traj(1, frame="arkit")
    est = ref.in_frame("vicon")  # both right-handed: a rotation aligns them
    _, res = align(ref, est, method="se3")
    assert res.rmse < 1e-12


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_unknown_frames_mirrored_head_trajectory_is_refused(seed):
    ref = head_traj(seed)
    est = mirrored(noisy_copy(ref, seed, 0.005, 0.005))
    mc = check_mirror(ref, est)
    assert mc.verdict == "mirrored" and mc.used_orientations
    for method in ("se3", "sim3", "scale", "origin"):
        with pytest.raises(AlignmentError, match="MIRRORED") as ei:
            align(ref, est, method=method)
        msg = str(ei.value)
        assert "(x, y, z) -> (x, y, -z)" in msg and "(-qx, -qy, qz, qw)" in msg
        assert "check_handedness=False" in msg
    # evo's behaviour on request: a "fit" with a large residual instead of an error
    _, res = align(ref, est, method="se3", check_handedness=False)
    assert res.mirror_check is None and res.rmse > 0.05
    # after the named conversion it aligns
    fixed = est.replace(frame="unity").in_frame("arkit").replace(frame="unknown")
    _, res = align(ref, fixed, method="sim3")
    assert res.mirror_check.verdict == "proper" and res.rmse < 0.02


def test_mirrored_planar_trajectory_with_head_rotations_is_refused():
    # positions alone cannot tell (a planar mirror image is a rotated copy); orientations can
    ref = head_traj(5, planar=True)
    est = mirrored(noisy_copy(ref, 5, 0.005, 0.005))
    assert check_mirror(ref, est).verdict == "mirrored"
    with pytest.raises(AlignmentError, match="MIRRORED"):
        align(ref, est, method="se3")


def test_mirror_found_from_positions_alone_when_orientations_are_constant():
    ref = head_traj(6)
    ref = ref.replace(positions=ref.positions * [1, 4, 1])  # +-20 cm height
    est = mirrored(ref).replace(orientations=np.tile([0, 0, 0, 1.0], (len(ref), 1)))
    ref = ref.replace(orientations=est.orientations)
    mc = check_mirror(ref, est)
    assert mc.verdict == "mirrored" and not mc.used_orientations


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("kind", ["3d", "planar", "planar_pure_yaw"])
def test_no_false_alarm_on_noisy_proper_trajectories(seed, kind):
    ref = head_traj(seed, n=600, planar=kind != "3d", pure_yaw=kind == "planar_pure_yaw")
    for pos_sigma, rot_sigma in ((0.002, 0.002), (0.05, 0.05), (0.3, 0.2)):
        est = noisy_copy(ref, seed, pos_sigma, rot_sigma)
        mc = check_mirror(ref, est)
        assert mc.verdict != "mirrored", mc.reason
        if kind == "planar_pure_yaw":  # genuinely ambiguous: never decided
            assert mc.verdict == "inconclusive"
        # no false alarm, and the fit is the right one: whatever the frame and scale, the
        # residual is at most that of the true transform (the noise, sqrt(3) sigma per pose in
        # the reference's units) and not much less (the fitted scale absorbs some of large noise)
        _, res = align(ref, est, method="sim3")
        assert 0.7 * np.sqrt(3) * pos_sigma < res.rmse < 1.1 * np.sqrt(3) * pos_sigma
        if kind != "3d":
            # the yaw fit (about y, plus translation) is at least as good as its yaw = 0 member
            _, res = align(ref, est, method="yaw", gravity_axis="y")
            d = (ref.positions - ref.positions.mean(0)) - (est.positions - est.positions.mean(0))
            assert res.rmse <= np.sqrt(np.mean(np.sum(d**2, axis=1))) + 1e-12
            np.testing.assert_allclose(res.rotation[1], [0, 1, 0], atol=1e-12)


def test_mirror_check_is_decisive_on_clean_3d_data_both_ways():
    ref = head_traj(7)
    est = noisy_copy(ref, 7, 0.002, 0.002)
    assert check_mirror(ref, est).verdict == "proper"
    assert check_mirror(ref, mirrored(est)).verdict == "mirrored"
    # a mirror about another axis, and with a scale change, is a mirror too
    assert check_mirror(ref, mirrored(est, np.diag([-1.0, 1, 1]))).verdict == "mirrored"


def test_inconsistent_orientations_do_not_raise_a_false_alarm():
    ref = head_traj(8)
    est = noisy_copy(ref, 8, 0.01, 0.01)
    inverted = est.replace(orientations=est.orientations * [-1, -1, -1, 1])  # world->body by mistake
    assert check_mirror(ref, inverted).verdict != "mirrored"


def test_mirror_check_is_inconclusive_without_evidence():
    ref = random_traj(21, n=3)
    assert check_mirror(ref, ref).verdict == "inconclusive"
    n = 20
    still = Trajectory(np.arange(n) * 0.1, np.ones((n, 3)), np.tile([0, 0, 0, 1.0], (n, 1)))
    assert check_mirror(still, still).verdict == "inconclusive"


@pytest.mark.real
def test_real_quest_head_trajectory_mirrored_is_refused(real_dir):
    d = real_dir / "quest_head_trajectory/data/experiments/linked_tum_paper_manual/traj1_cut"
    est_a = np.loadtxt(d / "traj1_quest2_to_tool1_cut.txt", comments="#")
    ref_a = np.loadtxt(d / "traj1_tool1_gt_cut.txt", comments="#")
    # nearest-time association (the files are already time-synchronised)
    j = np.clip(np.searchsorted(ref_a[:, 0], est_a[:, 0]), 1, len(ref_a) - 1)
    j -= (est_a[:, 0] - ref_a[j - 1, 0]) < (ref_a[j, 0] - est_a[:, 0])
    keep = (np.abs(ref_a[j, 0] - est_a[:, 0]) < 0.02) & np.r_[True, np.diff(j) > 0]
    est = Trajectory(est_a[keep, 0], est_a[keep, 1:4], est_a[keep, 4:8], name="quest2")
    ref = Trajectory(ref_a[j[keep], 0], ref_a[j[keep], 1:4], ref_a[j[keep], 4:8], name="tool1")
    assert len(est) > 1000
    _, res = align(ref, est, method="se3")
    assert res.mirror_check.verdict == "proper" and res.rmse < 0.05
    with pytest.raises(AlignmentError, match="MIRRORED"):
        align(ref, mirrored(est), method="se3")


# ------------------------------------------------------------------------------ handedness mismatch
def half_mirrored(tr, W, part):
    """Only the positions (part='positions') or only the orientations ('orientations') mirrored by W."""
    m = mirrored(tr, W)
    return tr.replace(positions=m.positions) if part == "positions" else tr.replace(orientations=m.orientations)


AXIS_MIRRORS = {a: np.diag([-1.0 if i == k else 1.0 for i in range(3)]) for k, a in enumerate("xyz")}


@pytest.mark.parametrize("part", ["positions", "orientations"])
@pytest.mark.parametrize("axis", "xyz")
def test_positions_and_orientations_of_opposite_handedness_are_refused(axis, part):
    # y is the head's up axis, +-5 cm: mirroring only the positions there scores a plausible APE
    ref = head_traj(11)
    est = half_mirrored(noisy_copy(ref, 11, 0.005, 0.005), AXIS_MIRRORS[axis], part)
    mc = check_mirror(ref, est)
    assert mc.verdict == "mismatched", mc.reason
    assert mc.used_orientations and mc.residual_separate < 0.01
    with pytest.raises(AlignmentError, match="OPPOSITE HANDEDNESS") as ei:
        align(ref, est, method="se3")
    msg = str(ei.value)
    assert "in_frame('arkit')" in msg and "(-qx, -qy, qz, qw)" in msg and "check_handedness=False" in msg
    # without the noisy world change the est axis is the mirrored one, and the message names it
    mc = check_mirror(ref, half_mirrored(ref, AXIS_MIRRORS[axis], part))
    assert mc.verdict == "mismatched"
    np.testing.assert_allclose(np.abs(mc.mirror_axis), np.abs(np.diag(AXIS_MIRRORS[axis]) - 1) / 2, atol=0.01)
    with pytest.raises(AlignmentError, match=f"along est's {axis} axis"):
        align(ref, half_mirrored(ref, AXIS_MIRRORS[axis], part), method="sim3")


@pytest.mark.parametrize("part", ["positions", "orientations"])
@pytest.mark.parametrize("seed", [3, 11])
def test_negated_head_height_is_refused(seed, part):
    # the head's up axis (y) moves +-5 cm against +-1 m horizontally: with only the positions'
    # height negated, the positions alone look proper and se3 scores a plausible APE of a few cm
    ref = head_traj(seed)
    est = noisy_copy(half_mirrored(ref, AXIS_MIRRORS["y"], part), seed, 0.002, 0.002)
    if part == "positions":
        _, res = align(ref, est, method="sim3", check_handedness=False)
        assert 0.02 < res.rmse < 0.12
    mc = check_mirror(ref, est)
    assert mc.verdict == "mismatched", mc.reason
    with pytest.raises(AlignmentError, match="OPPOSITE HANDEDNESS"):
        align(ref, est, method="se3")


@pytest.mark.parametrize("axis", "xyz")
def test_mirrored_positions_and_orientations_together_stay_a_mirror(axis):
    ref = head_traj(12)
    mc = check_mirror(ref, mirrored(noisy_copy(ref, 12, 0.005, 0.005), AXIS_MIRRORS[axis]))
    assert mc.verdict == "mirrored", mc.reason


def test_no_mismatch_on_noisy_proper_trajectories():
    for seed in range(4):
        ref = head_traj(seed, n=600)
        for pos_sigma, rot_sigma in ((0.002, 0.002), (0.05, 0.05), (0.3, 0.2)):
            mc = check_mirror(ref, noisy_copy(ref, seed, pos_sigma, rot_sigma))
            assert mc.verdict not in ("mirrored", "mismatched"), mc.reason


@pytest.mark.real
@pytest.mark.parametrize("part", ["positions", "orientations"])
def test_real_quest_half_mirrored_is_refused(real_dir, part):
    from xrlab import io
    from xrlab.core.associate import associate_with_report

    d = real_dir / "quest_head_trajectory/data/experiments/linked_tum_paper_manual/traj1_cut"
    ref, est, _ = associate_with_report(io.read(d / "traj1_tool1_gt_cut.txt"),
                                        io.read(d / "traj1_quest2_to_tool1_cut.txt"), max_diff=0.01, offset=0.0)
    assert check_mirror(ref, est).verdict == "proper"
    for axis, W in AXIS_MIRRORS.items():
        bad = half_mirrored(est, W, part).replace(frame="unknown")
        with pytest.raises(AlignmentError, match="OPPOSITE HANDEDNESS"):
            align(ref.replace(frame="unknown"), bad, method="se3")


def test_simulated_devices_pass_and_their_half_mirrors_are_refused(tiny_dataset):
    # every device of the simulated testbed against its marker (raw files: lever arm, own clock
    # synchronised, Unity logs converted): never mirrored/mismatched; negating one horizontal axis
    # of only the positions, or only the orientations, is refused in nearly every recording (mostly
    # as "mismatched"; where the motion is nearly planar the data may call it "mirrored")
    from xrlab import io
    from xrlab.analysis.study import read_device
    from xrlab.core.associate import associate

    n, caught, tried = 0, 0, 0
    for rec in io.discover(tiny_dataset):
        for dev in rec.device_files:
            gt, est = read_device(rec, dev)
            r, e = associate(gt, est, max_diff=0.05)
            mc = check_mirror(r, e)
            assert mc.verdict in ("proper", "inconclusive"), f"{rec.name} {dev}: {mc.reason}"
            n += 1
            if dev != "ORB3":  # ORB-SLAM3 loses tracking: its pairs are left to the piecewise alignment
                for part in ("positions", "orientations"):
                    tried += 1
                    caught += check_mirror(r, half_mirrored(e, AXIS_MIRRORS["x"], part)).verdict in REFUSED_VERDICTS
    assert n >= 20
    # not every 15 s recording has the motion to tell (measured: 72 of 74 refused)
    assert caught >= 0.9 * tried, f"{caught} of {tried} half mirrors refused"
