"""Extrinsic calibration on simulated runs with known truth (xrlab.core.calib)."""

import json

import numpy as np
import pytest

from xrlab.sim.calibration import MQ3_LEVER_ARM_M, rigid, simulate_calibration_run
from xrlab.core.calib import CalibrationOptions, calibrate, calibrate_devices, grid_search_lever_arm
from xrlab.core.calib.closed_form import hand_eye_rotation, rotvec_from_matrix
from xrlab.core.calib.solve import _Problem, _std_errors
from xrlab.errors import CalibrationError, FrameError, XrlabError
from xrlab.core.rotations import rotation_angle
from xrlab.core.trajectory import Trajectory


def _rot_err_deg(A, B):
    return float(np.degrees(rotation_angle(A[:3, :3].T @ B[:3, :3])))


@pytest.fixture(scope="module")
def run_offset():
    """60 s head motion, mocap 100 Hz / 0.3 mm, device 72 Hz, 14 deg extrinsic, 2.0373 s clock offset."""
    X = rigid((4.0, -12.0, 6.0), MQ3_LEVER_ARM_M)
    return simulate_calibration_run(duration_s=60, dev_rate_hz=72, extrinsic=X, time_offset_s=2.0373, seed=11)


@pytest.fixture(scope="module")
def run_norot():
    """Rotation-free extrinsic (the authors' model holds exactly), clocks synchronised."""
    return simulate_calibration_run(duration_s=40, dev_rate_hz=72, extrinsic=rigid((0, 0, 0), MQ3_LEVER_ARM_M), seed=5)


# ----------------------------------------------------------------------------- accuracy
@pytest.mark.timeout(60)
def test_full_model_recovers_truth_with_estimated_offset(run_offset):
    run = run_offset
    cal = calibrate(run.reference, run.device, time_offset="estimate")
    assert np.abs(cal.lever_arm_m - run.lever_arm_m).max() < 5e-4
    assert _rot_err_deg(cal.extrinsic, run.extrinsic) < 0.1
    assert abs(cal.time_offset_s - run.time_offset_s) < 2e-3
    assert _rot_err_deg(cal.world, run.world) < 0.1
    assert np.abs(cal.world[:3, 3] - run.world[:3, 3]).max() < 2e-3
    # residuals at the noise level: sqrt(3 (0.3^2 + 0.5^2)) mm ~ 1.0 mm
    assert 0.7e-3 < cal.residual_rmse_m < 1.3e-3
    assert cal.rotation_estimated and cal.time_offset_estimated
    assert cal.n_pairs > 0.95 * cal.n_device
    # the standard errors are honest to within the AR(1) inflation (residuals are white here)
    err = np.abs(cal.lever_arm_m - run.lever_arm_m)
    assert np.all(err < 6 * cal.std_errors["lever_arm_m"] * cal.residual_stats["std_error_inflation_ar1"])
    assert cal.std_errors["time_offset_s"] > 0


@pytest.mark.timeout(60)
@pytest.mark.parametrize("seed,rate,angle", [(1, 90.0, (0.0, 20.0, 0.0)), (2, 72.0, (2.0, 1.0, -1.5))])
def test_full_model_rates_and_rotations(seed, rate, angle):
    X = rigid(angle, MQ3_LEVER_ARM_M)
    Y = rigid((-5.0, -120.0, 2.0), (-0.3, 2.0, 0.5))
    run = simulate_calibration_run(duration_s=45, dev_rate_hz=rate, extrinsic=X, world=Y, time_offset_s=-0.0123,
                                   seed=seed)
    cal = calibrate(run.reference, run.device, time_offset=0.0, refine_time_offset=True)
    assert np.abs(cal.lever_arm_m - run.lever_arm_m).max() < 5e-4
    assert _rot_err_deg(cal.extrinsic, X) < 0.1
    assert abs(cal.time_offset_s - run.time_offset_s) < 2e-3


def test_known_offset_is_held_fixed(run_offset):
    run = run_offset
    cal = calibrate(run.reference, run.device, time_offset=run.time_offset_s)
    assert cal.time_offset_s == run.time_offset_s and not cal.time_offset_estimated
    assert cal.std_errors["time_offset_s"] is None
    assert np.abs(cal.lever_arm_m - run.lever_arm_m).max() < 5e-4


def test_wrong_fixed_offset_shows_in_residuals(run_offset):
    run = run_offset
    good = calibrate(run.reference, run.device, time_offset=run.time_offset_s)
    bad = calibrate(run.reference, run.device, time_offset=run.time_offset_s + 0.05)
    assert bad.residual_rmse_m > 3 * good.residual_rmse_m


def test_robust_loss_resists_outliers():
    run = simulate_calibration_run(duration_s=40, seed=7)
    rng = np.random.default_rng(0)
    p = run.device.positions.copy()
    k = rng.choice(len(p), size=len(p) // 50, replace=False)  # 2 % glitches of 5-10 cm
    p[k] += rng.choice([-1, 1], (len(k), 3)) * rng.uniform(0.05, 0.10, (len(k), 3))
    dev = run.device.replace(positions=p)
    huber = calibrate(run.reference, dev)
    assert np.abs(huber.lever_arm_m - run.lever_arm_m).max() < 5e-4
    assert huber.residual_stats["n_downweighted"] >= 3 * len(k) * 0.8
    linear = calibrate(run.reference, dev, options=CalibrationOptions(robust_loss="linear"))
    assert np.abs(linear.lever_arm_m - run.lever_arm_m).max() > np.abs(huber.lever_arm_m - run.lever_arm_m).max()


# ----------------------------------------------------------------------------- translation-only vs the grid
@pytest.mark.timeout(60)
def test_translation_only_matches_grid_search(run_norot):
    run = run_norot
    cal = calibrate(run.reference, run.device, rotation=False)
    assert cal.rotation_deg == 0.0 and not cal.rotation_estimated
    assert np.abs(cal.lever_arm_m - run.lever_arm_m).max() < 5e-4
    assert cal.std_errors["rotation_deg"] is None
    # the authors' grid (11^3 over their kind of ranges, 2/2/3 mm steps) lands on the node nearest the optimum
    coarse = grid_search_lever_arm(run.reference, run.device, ranges=((0.014, 0.034), (0.064, 0.084), (-0.145, -0.115)),
                                   method="vectorised")
    assert not coarse.on_edge
    assert np.all(np.abs(coarse.lever_arm_m - cal.lever_arm_m) <= np.array([1.0, 1.0, 1.5]) * 1e-3 + 1e-9)
    # a fine grid around it agrees to its step (0.1 mm)
    c = cal.lever_arm_m
    fine = grid_search_lever_arm(run.reference, run.device, ranges=[(v - 1e-3, v + 1e-3) for v in c], steps=21,
                                 method="vectorised")
    assert np.abs(fine.lever_arm_m - c).max() <= 2e-4
    # the least-squares point scores at least as well on the grid's own objective as the coarse grid's best
    at_lsq = grid_search_lever_arm(run.reference, run.device, ranges=[(v, v) for v in c], steps=1, method="vectorised")
    assert at_lsq.rmse_m <= coarse.rmse_m


@pytest.mark.timeout(60)
def test_grid_loop_equals_vectorised(run_norot):
    run = run_norot
    ref, dev = run.reference.crop(None, run.reference.timestamps[0] + 15), run.device.crop(None, run.device.timestamps[0] + 14)
    rng = ((0.02, 0.03), (0.07, 0.08), (-0.135, -0.125))
    loop = grid_search_lever_arm(ref, dev, ranges=rng, steps=3, method="loop")
    vec = grid_search_lever_arm(ref, dev, ranges=rng, steps=3, method="vectorised")
    np.testing.assert_allclose(loop.rmse_grid_m, vec.rmse_grid_m, rtol=1e-9, atol=1e-12)
    assert np.array_equal(loop.lever_arm_m, vec.lever_arm_m)
    d = json.loads(json.dumps(loop.to_dict()))  # JSON-ready, and it round-trips the result
    assert d["lever_arm_m"] == loop.lever_arm_m.tolist() and d["rmse_m"] == loop.rmse_m
    np.testing.assert_array_equal(d["rmse_grid_m"], loop.rmse_grid_m)
    assert d["method"] == "loop" and [len(a) for a in d["axes_m"]] == [3, 3, 3]
    # several runs: the N-weighted objective sum(RMSE_k N_k) / sum(N_k), as the authors'; runs of
    # different lengths (and different RMSE grids), so an unweighted mean would not pass
    ref2, dev2 = run.reference.crop(run.reference.timestamps[0] + 20, None), run.device.crop(run.device.timestamps[0] + 20, None)
    second = grid_search_lever_arm(ref2, dev2, ranges=rng, steps=3, method="vectorised")
    (n1,), (n2,) = vec.n_pairs, second.n_pairs
    assert n1 != n2
    expected = (n1 * vec.rmse_grid_m + n2 * second.rmse_grid_m) / (n1 + n2)
    for method in ("vectorised", "loop"):
        two = grid_search_lever_arm([ref, ref2], [dev, dev2], ranges=rng, steps=3, method=method)
        assert two.n_pairs == [n1, n2]
        np.testing.assert_allclose(two.rmse_grid_m, expected, rtol=1e-9)
    assert not np.allclose(expected, (vec.rmse_grid_m + second.rmse_grid_m) / 2, rtol=1e-6)


def test_grid_search_bad_ranges(run_norot):
    with pytest.raises(CalibrationError):
        grid_search_lever_arm(run_norot.reference, run_norot.device, ranges=((0.1, 0.0), (0, 1), (0, 1)))
    with pytest.raises(XrlabError):
        grid_search_lever_arm(run_norot.reference, [run_norot.device], ranges=((0, 1), (0, 1), (0, 1)))


# ----------------------------------------------------------------------------- refusals
@pytest.mark.parametrize("rotation", [True, False])
def test_pure_translation_is_refused(rotation):
    run = simulate_calibration_run(duration_s=20, motion="translation", seed=3)
    with pytest.raises(CalibrationError) as e:
        calibrate(run.reference, run.device, rotation=rotation)
    msg = str(e.value)
    assert "barely rotates" in msg and "yaw" in msg and "pitch" in msg
    if not rotation:
        assert "needs SOME rotation" in msg


def test_single_axis_rotation_is_refused():
    run = simulate_calibration_run(duration_s=20, motion="yaw", seed=3)
    with pytest.raises(CalibrationError) as e:
        calibrate(run.reference, run.device)
    msg = str(e.value)
    assert "one axis only" in msg and "second axis" in msg
    # the axis named is the marker's y (yaw), up to sign
    axis = np.array([float(v) for v in msg.split("one axis only, (")[1].split(")")[0].split(",")])
    assert abs(abs(axis[1]) - 1.0) < 0.05
    # the authors' model: the lever arm along the yaw axis is not observable either
    with pytest.raises(CalibrationError, match="lever arm along .* not observable.*needs SOME rotation"):
        calibrate(run.reference, run.device, rotation=False)


def test_left_handed_device_is_refused(run_norot):
    run = run_norot
    with pytest.raises(FrameError, match="in_frame"):
        calibrate(run.reference.replace(frame="arkit"), run.device.replace(frame="unity"))
    # an unlabelled mirror (z flipped, as a Unity log read without its convention)
    W = np.diag([1.0, 1.0, -1.0])
    p = run.device.positions @ W
    R = np.einsum("ij,njk,kl->nil", W, run.device.rotation_matrices(), W)
    mirrored = Trajectory.from_poses(run.device.timestamps, np.block([[R, p[:, :, None]], [np.zeros((len(p), 1, 3)), np.ones((len(p), 1, 1))]]))
    with pytest.raises(FrameError, match="reflection"):
        calibrate(run.reference, mirrored)
    # once labelled and converted, it calibrates
    fixed = mirrored.replace(frame="unity").in_frame("arkit")
    cal = calibrate(run.reference, fixed)
    assert cal.residual_rmse_m < 2e-3


def test_no_overlap_is_refused(run_norot):
    with pytest.raises(CalibrationError, match="time offset"):
        calibrate(run_norot.reference, run_norot.device.shifted(1000.0))


def test_bad_arguments(run_norot):
    r, d = run_norot.reference, run_norot.device
    with pytest.raises(XrlabError):
        calibrate(r, d, options=CalibrationOptions(robust_loss="l2"))
    with pytest.raises(XrlabError):
        calibrate(r, d, time_offset="auto")
    with pytest.raises(XrlabError):
        calibrate(r.positions, d)


# ----------------------------------------------------------------------------- result object
def test_apply_and_to_dict(run_offset):
    run = run_offset
    cal = calibrate(run.reference, run.device, time_offset=run.time_offset_s)
    gt = cal.apply_to_reference(run.reference)
    assert gt.name == "mocap@device"
    np.testing.assert_allclose(gt.poses(), run.reference.poses() @ cal.extrinsic, atol=1e-12)
    # the device-centred ground truth and the device in the reference world agree at the noise level
    dev_w = cal.apply_to_device(run.device)  # on the reference clock
    m = gt.interpolation_mask(dev_w.timestamps)
    g = gt.interpolate(dev_w.timestamps[m])
    d = np.linalg.norm(g.positions - dev_w.positions[m], axis=1)
    assert np.sqrt(np.mean(d ** 2)) < 1.5e-3
    on_dev_clock = cal.apply_to_reference(run.reference, to_device_clock=True)
    np.testing.assert_allclose(on_dev_clock.timestamps, gt.timestamps - run.time_offset_s)
    dct = json.loads(json.dumps(cal.to_dict()))
    for key in ("time_offset_s", "lever_arm_m", "extrinsic", "world", "residual_rmse_m", "n_pairs", "std_errors"):
        assert key in dct
    assert len(dct["lever_arm_m"]) == 3 and np.array(dct["extrinsic"]).shape == (4, 4)
    assert dct["std_errors"]["time_offset_s"] is None
    assert "lever arm" in cal.summary()
    assert cal.position_residuals_m.shape == (cal.n_pairs, 3) and cal.rotation_residuals_deg.shape == (cal.n_pairs,)


def test_calibrate_devices():
    """Two devices on one rig, each in its own world: X = T_AB = X_A^-1 X_B."""
    XA, XB = rigid((0, 5, 0), (0.06, 0.07, -0.13)), rigid((-10, 0, 8), (0.054, 0.02, -0.12))
    a = simulate_calibration_run(duration_s=40, extrinsic=XA, world=rigid((0, 30, 0), (1, 0, 0)), seed=9)
    b = simulate_calibration_run(duration_s=40, extrinsic=XB, world=rigid((0, -50, 3), (0, 2, 0)), seed=9)
    cal = calibrate_devices(a.device, b.device)
    T_ab = np.linalg.inv(XA) @ XB
    assert np.abs(cal.lever_arm_m - T_ab[:3, 3]).max() < 5e-4
    assert _rot_err_deg(cal.extrinsic, T_ab) < 0.1
    assert any("device-to-device" in n for n in cal.notes)


# ----------------------------------------------------------------------------- internals
def test_jacobian_matches_finite_differences(run_offset):
    run = run_offset
    ref, dev = run.reference, run.device.crop(None, run.device.timestamps[0] + 10)
    for rotation in (True, False):
        prob = _Problem(ref, dev.timestamps, dev.positions, dev.rotation_matrices(), rotation=rotation,
                        refine_time=True, delta_fixed=0.0, rot_w=0.1, max_gap=0.1, delta_bounds=(1.9, 2.2))
        prob.set_centre(run.extrinsic[:3, :3] if rotation else np.eye(3), run.lever_arm_m + 0.01,
                        run.world[:3, :3], run.world[:3, 3], 2.03)
        x = prob.x0()
        J = prob.jac(x)
        h = 1e-6
        Jn = np.empty_like(J)
        for k in range(len(x)):
            e = np.zeros_like(x)
            e[k] = h
            Jn[:, k] = (prob.fun(x + e) - prob.fun(x - e)) / (2 * h)
        # exact for all but the offset column, whose analytic form uses the segment rate (piecewise constant)
        np.testing.assert_allclose(J[:, :-1], Jn[:, :-1], atol=2e-3 * np.abs(J[:, :-1]).max())
        assert np.corrcoef(J[:, -1], Jn[:, -1])[0, 1] > 0.99


def test_hand_eye_rotation_exact_on_noise_free_pairs():
    rng = np.random.default_rng(0)
    R = rigid((10, -20, 30))[:3, :3]
    beta = rng.normal(size=(50, 3)) * 0.5
    R_est, rms = hand_eye_rotation(beta @ R.T, beta)
    np.testing.assert_allclose(R_est, R, atol=1e-12)
    assert rms < 1e-12


def test_rotvec_from_matrix_matches_scipy():
    from scipy.spatial.transform import Rotation

    r = Rotation.random(2000, random_state=3)
    np.testing.assert_allclose(rotvec_from_matrix(r.as_matrix()), r.as_rotvec(), atol=1e-12)
    small = Rotation.from_rotvec(np.full((3, 3), 1e-10))
    np.testing.assert_allclose(rotvec_from_matrix(small.as_matrix()), small.as_rotvec(), atol=1e-18)


def test_std_errors_of_undetermined_parameters_are_nan_not_zero():
    """A singular J^T J: parameters along its null space get NaN (pinv would say +- 0), the others
    keep the ordinary sandwich value, and the names are returned for Calibration.notes."""
    rng = np.random.default_rng(0)
    n, k = 40, 12 + 1                              # full model with time offset: 3 + 9 + 1 parameters
    J = rng.normal(size=(6 * n, k))
    r = rng.normal(size=6 * n)
    full, none, _ = _std_errors(J, r, n, rotation=True, refine=True)
    assert none == [] and np.all(np.isfinite(full["lever_arm_m"]))
    J[:, 4] = 0.0                                  # lever_arm_m[y] has no effect on the residuals
    se, undetermined, _ = _std_errors(J, r, n, rotation=True, refine=True)
    assert undetermined == ["lever_arm_m[y]"]
    assert np.isnan(se["lever_arm_m"][1])
    assert np.all(np.isfinite(se["lever_arm_m"][[0, 2]])) and np.all(se["lever_arm_m"][[0, 2]] > 0)
    assert np.all(np.isfinite(se["rotation_deg"])) and np.isfinite(se["time_offset_s"])
    # translation-only model, fixed offset: the names follow the parameter layout
    J9 = rng.normal(size=(3 * n, 9))
    J9[:, 6] = 0.0
    se9, und9, _ = _std_errors(J9, rng.normal(size=3 * n), n, rotation=False, refine=False)
    assert und9 == ["world_translation_m[x]"]
    assert se9["rotation_deg"] is None and se9["time_offset_s"] is None
    assert np.isnan(se9["world_translation_m"][0]) and np.all(np.isfinite(se9["world_translation_m"][1:]))


def test_orb_body_rotation_reports_the_recordings_it_skips(tmp_path):
    from xrlab.analysis.extrinsics import orb_body_rotation

    run = simulate_calibration_run(duration_s=20, seed=4)
    ref = run.reference
    X = rigid((10.0, -20.0, 5.0))                      # the body rotation to recover
    dev = ref.transform(rigid((0.0, 0.0, 0.0), (1.0, 2.0, 0.0))).transform(X, right=True)

    def tum(path, tr):
        np.savetxt(path, np.column_stack([tr.timestamps, tr.positions, tr.orientations]), fmt="%.9f")
        return path

    good = (tum(tmp_path / "gt.txt", ref), tum(tmp_path / "orb.txt", dev))
    late = (good[0], tum(tmp_path / "orb_late.txt", dev.shifted(1000.0)))  # no common time: not associable
    R_hat, info = orb_body_rotation([good, late])
    assert np.degrees(rotation_angle(R_hat.T @ X[:3, :3])) < 0.1
    assert info["recordings"] == 1
    assert [p for p, _ in info["skipped"]] == [str(late[1])] and info["skipped"][0][1]
    with pytest.raises(XrlabError, match="orb_late.txt"):
        orb_body_rotation([late])
