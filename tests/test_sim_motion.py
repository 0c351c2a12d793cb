"""The simulated motions, rig, clocks, IMU and renderer (xrlab.sim, no files)."""

import numpy as np
import pytest

from xrlab.core.frames import conversion_matrix
from xrlab.sim.clocks import ONE_WAY_DELAY_S, simulate_sync
from xrlab.sim.imu import GRAVITY, simulate_imu
from xrlab.sim.motion import BEATS, INSPECT_TARGET, bar_seconds, make_motion
from xrlab.sim.rig import AVPGT_LEVER_ARM, LEVER_ARMS, ORB_LEVER_ARM, make_rig
from xrlab.sim.specs import all_specs, rng_for, select_specs


def _motion(kind, bpm=50, seed=0):
    return make_motion(kind, bpm, np.random.default_rng(seed))


def test_bar_lengths_are_the_papers():
    assert bar_seconds("rotate", 50) == pytest.approx(4.8)
    assert bar_seconds("shift", 75) == pytest.approx(3.2)
    assert bar_seconds("inspect", 50) == pytest.approx(7.2)
    assert bar_seconds("patrol", 75) == pytest.approx(4.8)
    assert BEATS["inspect"] == BEATS["patrol"] == 6


@pytest.mark.parametrize("kind", ["rotate", "shift", "inspect", "patrol", "calibrate"])
def test_motion_is_c2(kind):
    """Acceleration and angular velocity are continuous: their step-to-step change vanishes
    linearly with the sampling step (a jump would not)."""
    m = _motion(kind, 75)
    jumps = []
    for dt in (0.01, 0.005):
        t = np.arange(0, 20, dt)
        k = m.kinematics(t)
        jumps.append((np.abs(np.diff(k.a, axis=0)).max(), np.abs(np.diff(k.omega_world, axis=0)).max()))
    (a1, w1), (a2, w2) = jumps
    assert a2 < 0.7 * a1 and w2 < 0.7 * w1
    assert np.isfinite(a1) and a1 < 2.0  # m/s^2 per 10 ms: smooth


def test_rotate_sweeps_180_deg_in_place():
    m = _motion("rotate")
    t = np.arange(0, 30, 0.01)
    p, R = m.pose(t)
    yaw = np.degrees(np.arctan2(R[:, 1, 0], R[:, 0, 0]))
    assert 85 < yaw.max() < 97 and -97 < yaw.min() < -85
    assert np.ptp(p[:, 0]) < 0.1 and np.ptp(p[:, 1]) < 0.1  # the body stays put
    # one sweep per bar: the yaw period is two bars
    spec = np.abs(np.fft.rfft(yaw - yaw.mean()))
    f = np.fft.rfftfreq(len(yaw), 0.01)
    assert f[np.argmax(spec)] == pytest.approx(1 / (2 * bar_seconds("rotate", 50)), rel=0.1)


def test_shift_keeps_gaze_and_moves_sideways():
    m = _motion("shift", 75)
    p, R = m.pose(np.arange(0, 30, 0.01))
    assert 1.4 < np.ptp(p[:, 1]) < 1.9 and np.ptp(p[:, 0]) < 0.3
    fwd = R[:, :, 0]
    assert np.degrees(np.arccos(np.clip(fwd[:, 0], -1, 1))).max() < 15  # always facing +x


def test_inspect_gazes_at_the_target_on_a_semicircle():
    m = _motion("inspect")
    p, R = m.pose(np.arange(0, 30, 0.01))
    to_target = INSPECT_TARGET[:2] - p[:, :2]
    fwd = R[:, :2, 0]
    cosang = np.einsum("ij,ij->i", to_target, fwd) / np.linalg.norm(to_target, axis=1) / np.linalg.norm(fwd, axis=1)
    assert np.degrees(np.arccos(cosang)).max() < 12
    r = np.linalg.norm(to_target, axis=1)
    assert 1.1 < r.min() and r.max() < 1.5


def test_patrol_makes_u_turns_looking_along_the_walk():
    m = _motion("patrol", 75)
    k = m.kinematics(np.arange(0, 30, 0.01))
    fast = k.speed > 0.5
    heading = np.arctan2(k.v[:, 1], k.v[:, 0])
    yaw = np.arctan2(k.R[:, 1, 0], k.R[:, 0, 0])
    d = np.angle(np.exp(1j * (heading - yaw)))
    assert np.degrees(np.abs(d[fast])).max() < 25
    assert np.degrees(k.angular_speed).max() > 120  # abrupt U-turns
    assert 3.0 < np.ptp(k.p[:, 1]) < 4.0


def test_rig_places_devices_at_the_lever_arms():
    for kind in ("S1", "S2", "AVPGT"):
        rig = make_rig(kind)
        for dev, T_HM in rig.markers.items():
            T_MD = np.linalg.inv(T_HM) @ rig.devices[dev]
            np.testing.assert_allclose(T_MD[:3, 3], LEVER_ARMS[dev], atol=1e-12)
    rig = make_rig("S2")
    T_MB = np.linalg.inv(rig.markers["AVP"]) @ rig.realsense["body"]
    np.testing.assert_allclose(T_MB[:3, 3], ORB_LEVER_ARM, atol=1e-12)
    # case study: the XR2U at the authors' AVP -> XR2U offset, in the AVP's ARKit axes
    rig = make_rig("AVPGT")
    T_AX = np.linalg.inv(rig.devices["AVP"]) @ rig.devices["XR2U"]
    np.testing.assert_allclose(conversion_matrix("vicon", "arkit") @ T_AX[:3, 3], AVPGT_LEVER_ARM, atol=1e-12)
    # the stacked heads: S1 lower head MQ3, upper XR2U, both above the worn AVP
    rig = make_rig("S1")
    z = {d: rig.devices[d][2, 3] for d in rig.devices}
    assert z["AVP"] < z["MQ3"] < z["XR2U"]


@pytest.mark.parametrize("api", ["arkit", "unity"])
def test_sync_residual_is_a_few_ms(api):
    res = [simulate_sync(np.random.default_rng(s), api=api, t_sync=1.74e9).residual_at_sync for s in range(40)]
    res = np.array(res)
    # t_written - t_true: the one-way delay and the stale server clock make it negative
    if api == "arkit":
        assert -0.02 < res.mean() < -ONE_WAY_DELAY_S
    else:  # Unity reads the frame-start time: half a frame (~8 ms) later
        assert -0.012 < res.mean() < 0.004
    assert res.std() < 0.004


def test_imu_reads_gravity_and_rotation():
    m = _motion("rotate", 75)
    rig = make_rig("S2")
    kin_fn = lambda t: m.kinematics(t, rig.realsense["body"])  # noqa: E731
    t, gyro, acc, truth = simulate_imu(kin_fn, 0.0, 10.0, np.random.default_rng(0))
    assert np.median(np.diff(t)) == pytest.approx(0.005, abs=1e-5)
    # y down: a near-level camera reads about -g on y
    assert acc[:, 1].mean() == pytest.approx(-GRAVITY * np.cos(np.radians(9)), abs=0.4)
    k = kin_fn(t)
    yaw_rate = k.omega[:, 1]  # RealSense y (down) is the yaw axis
    assert np.corrcoef(yaw_rate, gyro[:, 1])[0, 1] > 0.95
    # white noise level from the authors' yaml: 1.688e-3 rad/s/sqrt(Hz) at 200 Hz
    resid = gyro - k.omega
    assert np.std(np.diff(resid[:, 0])) / np.sqrt(2) == pytest.approx(1.6881e-3 * np.sqrt(200), rel=0.15)


def test_seeds_depend_on_recording_and_component_only():
    a = rng_for(0, "S1_Rotation_Featurerich_50", "motion").normal(size=3)
    b = rng_for(0, "S1_Rotation_Featurerich_50", "motion").normal(size=3)
    c = rng_for(0, "S1_Rotation_Featurerich_50", "mocap:AVP").normal(size=3)
    d = rng_for(1, "S1_Rotation_Featurerich_50", "motion").normal(size=3)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c) and not np.allclose(a, d)


def test_specs_cover_the_authors_folders():
    names = [s.name for s in all_specs()]
    assert len(names) == 41 and len(set(names)) == 41
    assert "S1_Petrol_Featureless_75" in names and "S2_Side_Featurerich_50" in names
    assert "AVPGT_Inspect_Featurerich_50" in names and "Calib_Hololens2" in names
    sel = select_specs(scenarios=["rotate_fr_50", "S2_Petrol_Featureless_75"], groups=["S1"],
                       include_case_study=False, include_calibration=False)
    assert [s.name for s in sel] == ["S1_Rotation_Featurerich_50", "S2_Petrol_Featureless_75"]
    with pytest.raises(ValueError, match="unknown name"):
        select_specs(scenarios=["Walk_Featurerich_50"])


def test_renderer_sees_texture_only_when_featurerich():
    from xrlab.analysis.features.image import intensity_features
    from xrlab.sim.render import CameraState, Renderer

    m = _motion("shift")
    rig = make_rig("S1")
    k = m.kinematics(np.array([1.0]), rig.realsense["cam0"])
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = k.R[0], k.p[0]
    lap = {}
    for env in ("featurerich", "featureless"):
        r = Renderer(env, 0.5)
        st = CameraState()
        for _ in range(15):  # let auto-exposure settle
            img, info = r.expose(r.radiance(T), st, np.zeros(3), np.random.default_rng(0))
        assert img.shape == (240, 320) and img.dtype == np.uint8
        assert 60 < img.mean() < 170
        lap[env] = intensity_features(img)[3]
    assert lap["featurerich"] > 3 * lap["featureless"]
