"""Direct unit tests of the simulator's building blocks on small inputs with known answers
(xrlab.sim.tracking, orb, mocap, scene, writer), which the dataset tests reach only through
whole-recording generation."""

import json
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from xrlab import io
from xrlab.sim import mocap, orb, scene, tracking, writer
from xrlab.sim.motion import Kinematics
from xrlab.sim.profiles import load_profiles
from xrlab.core.trajectory import Trajectory

NO_ERRORS = dict(drift=0.0, yaw_drift=0.0, scale_sd=0.0, jitter=0.0, reloc_rate=0.0, reloc_sd=0.0,
                 loss_rate=0.0, rot_jitter=0.0, map_scale_sd=0.0)


def profile(device="ORB3", **changes):
    p = load_profiles()[device]
    p.update(NO_ERRORS)
    p.update(changes)
    return p


def line_kinematics(n=600, rate=30.0, speed=0.5, R=None):
    """A straight walk along x at ``speed`` m/s, constant orientation ``R``."""
    t = 10.0 + np.arange(n) / rate
    p = np.column_stack([speed * (t - t[0]), np.full(n, 0.1), np.full(n, 1.6)])
    R = np.tile(np.eye(3) if R is None else R, (n, 1, 1))
    z = np.zeros((n, 3))
    return Kinematics(t, p, R, np.tile([speed, 0.0, 0.0], (n, 1)), z, z, z)


# ----------------------------------------------------------------------------- tracking
def test_feature_penalty_known_values():
    np.testing.assert_allclose(tracking.feature_penalty(np.array([1.0, 0.5, 0.25, 0.01]), 2.0, 0.2),
                               [1.0, 3.0, 7.0, 9.0])  # 1 + 2 (1/q - 1), q clipped at 0.2


def test_smooth_walk_is_linear_in_the_rate_and_has_the_two_stage_variance():
    dt, tau, n, r = 0.01, 0.1, 200_000, 0.3
    x = tracking.smooth_walk(np.full(n, r), dt, tau, np.random.default_rng(0), dims=2)
    x2 = tracking.smooth_walk(np.full(n, 2 * r), dt, tau, np.random.default_rng(0), dims=2)
    np.testing.assert_allclose(x2, 2 * x, rtol=1e-12, atol=1e-15)
    assert not tracking.smooth_walk(np.zeros(100), dt, tau, np.random.default_rng(0)).any()
    # w ~ N(0, r^2 dt) through 1/(1 - a z^-1) then (1 - a)/(1 - a z^-1):
    # var = r^2 dt (1 - a)^2 sum_k (k + 1)^2 a^2k = r^2 dt (1 - a)^2 (1 + a^2) / (1 - a^2)^3
    a = np.exp(-dt / tau)
    sd = r * np.sqrt(dt * (1 - a) ** 2 * (1 + a ** 2) / (1 - a ** 2) ** 3)
    np.testing.assert_allclose(x[1000:].std(axis=0), sd, rtol=0.06)


def test_tracking_without_error_terms_is_the_truth():
    kin = line_kinematics()
    est = tracking.simulate_tracking(kin, np.ones(len(kin.t)), profile(), np.random.default_rng(1))
    np.testing.assert_allclose(est.p, kin.p, atol=1e-12)
    np.testing.assert_allclose(est.R, kin.R, atol=1e-15)
    assert not est.lost.any() and est.events["reloc_times"] == [] and est.events["loss_intervals"] == []


def test_tracking_scale_error_stretches_the_integrated_path():
    kin = line_kinematics()
    est = tracking.simulate_tracking(kin, np.ones(len(kin.t)), profile(scale_sd=0.05), np.random.default_rng(2))
    s = est.events["scale_error"]
    assert abs(s) > 1e-3
    np.testing.assert_allclose(est.p - kin.p[0], (1 + s) * (kin.p - kin.p[0]), atol=1e-12)


def test_tracking_jitter_size_follows_speed_and_features():
    kin = line_kinematics(n=30_000)
    prof = profile(jitter=0.01, j_v=0.4, j_w=1.5, j_a=0.2, beta=0.5, kappa_jitter=0.6)
    full = tracking.simulate_tracking(kin, np.ones(len(kin.t)), prof, np.random.default_rng(3))
    half = tracking.simulate_tracking(kin, np.full(len(kin.t), 0.5), prof, np.random.default_rng(3))
    sd_full = (full.p - kin.p).std(axis=0)
    # jitter * (1 + j_v |v|) at full features; (1 + beta (1/q - 1))^kappa_jitter times it at q = 1/2
    np.testing.assert_allclose(sd_full, 0.01 * (1 + 0.4 * 0.5), rtol=0.08)
    np.testing.assert_allclose((half.p - kin.p).std(axis=0) / sd_full, 1.5 ** 0.6, rtol=1e-9)


def test_tracking_loss_marks_exactly_its_intervals():
    kin = line_kinematics(n=1800)
    prof = profile(loss_rate=1.0, loss_g=0.0, loss_s=1.0, loss_acc=0.5)
    est = tracking.simulate_tracking(kin, np.ones(len(kin.t)), prof, np.random.default_rng(4))
    iv = est.events["loss_intervals"]
    assert len(iv) >= 5
    want = np.zeros(len(kin.t), bool)
    for ts, te in iv:
        want |= (kin.t >= ts) & (kin.t < te)
        assert 0.5 <= te - ts <= 1.5  # uniform(0.5, 1.5) x loss_s
    np.testing.assert_array_equal(est.lost, want)
    for (_, te), (ts2, _) in zip(iv, iv[1:]):
        assert ts2 >= te + 1.0  # at least 1 s of tracking between losses


# ----------------------------------------------------------------------------- orb
def test_runs():
    assert orb._runs(np.array([0, 1, 1, 0, 1], bool)) == [(1, 2), (4, 4)]
    assert orb._runs(np.zeros(3, bool)) == []


def _heading_R(deg):
    """Body axes whose z (RealSense forward) points at ``deg`` of yaw in the horizontal plane."""
    return Rotation.from_euler("ZY", [deg, 90], degrees=True).as_matrix()  # Rz(deg) Ry(90): z -> heading


def test_orb_tracks_after_initialising_in_a_gravity_aligned_map():
    kin = line_kinematics(R=_heading_R(30.0))
    out = orb.simulate_orb(kin, np.full(len(kin.t), 1000.0), profile(), np.random.default_rng(5))
    k = np.searchsorted(kin.t, kin.t[0] + 0.3)
    assert (out["state"][:k] == orb.TRACK_NOT_INITIALIZED).all() and (out["state"][k:] == orb.TRACK_OK).all()
    assert not out["map_id"].any() and len(out["truth"]["maps"]) == 1
    # the map's x axis is the initial heading: positions rotated by -30 deg about z, from the start
    Rw = orb._yaw(np.radians(-30.0))
    np.testing.assert_allclose(out["p"][k:], (kin.p[k:] - kin.p[0]) @ Rw.T, atol=1e-12)
    np.testing.assert_allclose(out["p"][:k], np.tile(out["p"][k], (k, 1)))  # frozen until initialised


def test_orb_short_feature_loss_is_recently_lost_then_the_same_map():
    kin = line_kinematics()
    kp = np.full(len(kin.t), 1000.0)
    kp[100:130] = 5  # 1 s below kp_lost
    out = orb.simulate_orb(kin, kp, profile(), np.random.default_rng(6))
    st = out["state"]
    assert (st[100:102] == orb.TRACK_OK).all()  # lost from the third frame in a row
    assert (st[102:130] == orb.TRACK_RECENTLY_LOST).all() and (st[130:] == orb.TRACK_OK).all()
    assert not out["map_id"].any()


def test_orb_long_feature_loss_resets_the_map():
    kin = line_kinematics(n=900)
    kp = np.full(len(kin.t), 1000.0)
    kp[100:400] = 5  # 10 s > recently_lost_s = 5 s
    out = orb.simulate_orb(kin, kp, profile(), np.random.default_rng(7))
    st, t = out["state"], kin.t
    k_lost = np.searchsorted(t, t[102] + 5.0)
    assert (st[102:k_lost] == orb.TRACK_RECENTLY_LOST).all() and (st[k_lost:400] == orb.TRACK_LOST).all()
    k_init = int(np.argmax(out["map_id"] == 1))
    assert 400 + 9 <= k_init <= 400 + 18  # 0.3-0.6 s of NOT_INITIALIZED at 30 fps
    assert (st[400:k_init] == orb.TRACK_NOT_INITIALIZED).all() and (st[k_init:] == orb.TRACK_OK).all()
    assert (out["map_id"][k_init:] == 1).all() and len(out["truth"]["maps"]) == 2
    np.testing.assert_allclose(out["p"][k_init], 0.0, atol=1e-12)  # the new map starts at the body
    np.testing.assert_allclose(out["p"][k_lost:k_init], np.tile(out["p"][k_lost - 1], (k_init - k_lost, 1)))


# ----------------------------------------------------------------------------- mocap
class StillHead:
    """A head pivot at rest at ``p`` with rotation ``R`` (the HeadMotion.pose interface)."""

    def __init__(self, p, R):
        self.p, self.R = np.asarray(p, float), np.asarray(R, float)

    def pose(self, t):
        return np.tile(self.p, (len(t), 1)), np.tile(self.R, (len(t), 1, 1))


def test_mocap_times_are_100hz_inclusive():
    t = mocap.mocap_times(10.0, 11.0)
    assert len(t) == 101 and t[0] == 10.0 and t[-1] == pytest.approx(11.0, abs=1e-12)
    np.testing.assert_allclose(np.diff(t), 0.01, atol=1e-12)


def test_sample_body_places_the_marker_body_on_the_head():
    R_head = Rotation.from_euler("z", 90, degrees=True).as_matrix()
    T_HM = np.eye(4)
    T_HM[:3, :3] = Rotation.from_euler("x", 30, degrees=True).as_matrix()
    T_HM[:3, 3] = [0.1, 0.0, 0.05]
    t = mocap.mocap_times(0.0, 2.0)
    traj, n_missing = mocap.sample_body(StillHead([1.0, 2.0, 1.6], R_head), T_HM, t, np.random.default_rng(0),
                                        epoch=1.7e9, name="AppleVisionPro", pos_sd=0.0, rot_sd_deg=0.0,
                                        gap_rate=0.0)
    assert n_missing == 0 and len(traj) == 201 and traj.frame == "vicon" and traj.name == "AppleVisionPro"
    np.testing.assert_allclose(traj.timestamps, 1.7e9 + t)
    np.testing.assert_allclose(traj.positions, np.tile([1.0, 2.1, 1.65], (201, 1)), atol=1e-12)  # R_head x
    np.testing.assert_allclose(traj.rotation_matrices(), np.tile(R_head @ T_HM[:3, :3], (201, 1, 1)), atol=1e-12)


def test_sample_body_noise_and_occlusion_gaps():
    t = mocap.mocap_times(0.0, 300.0)
    traj, n_missing = mocap.sample_body(StillHead([0, 0, 1.5], np.eye(3)), np.eye(4), t, np.random.default_rng(1),
                                        epoch=0.0, name="x", pos_sd=0.001, rot_sd_deg=0.0, gap_rate=0.2)
    assert n_missing == len(t) - len(traj) > 0
    np.testing.assert_allclose(traj.positions.std(axis=0), 0.001, rtol=0.05)
    # gaps are whole missing frames of 3-25 (overlapping ones merge), never in the first 5 frames
    k = np.round(traj.timestamps * 100).astype(int)
    gaps = np.diff(k)[np.diff(k) > 1] - 1
    assert k[0] == 0 and (k[:5] == np.arange(5)).all()
    assert gaps.min() >= 3 and len(gaps) > 0.5 * 0.2 * 300


# ----------------------------------------------------------------------------- scene
def test_room_layout_and_conditions():
    rich, plain = scene.room("featurerich"), scene.room("featureless")
    kinds_rich = {q.name: q.kind for q in rich}
    kinds_plain = {q.name: q.kind for q in plain}
    assert kinds_rich["wall_xp"] == "brick" and kinds_plain["wall_xp"] == "wall"
    assert kinds_rich["whiteboard"] == "whiteboard_drawn" and kinds_plain["whiteboard"] == "whiteboard_blank"
    assert any(n.startswith("machine") for n in kinds_rich) and not any(n.startswith("machine") for n in kinds_plain)
    assert kinds_rich["floor"] == kinds_plain["floor"] == "floor"
    centre = np.array([0.0, 0.0, scene.ROOM_HEIGHT / 2])
    for q in rich:
        if q.name.startswith(("wall", "floor", "ceiling")):  # seen from inside the room
            assert q.normal @ (centre - q.corners.mean(axis=0)) > 0, q.name
            assert q.size[0] * q.size[1] == pytest.approx(6 * (2.7 if q.name.startswith("wall") else 6.0))
    with pytest.raises(ValueError, match="unknown environment"):
        scene.room("dark")


def test_quad_geometry():
    q = scene.Quad("q", (1, 0, 0), (0, 2, 0), (0, 0, 3), "wall")
    np.testing.assert_array_equal(q.corners, [[1, 0, 0], [1, 2, 0], [1, 2, 3], [1, 0, 3]])
    np.testing.assert_array_equal(q.normal, [1, 0, 0])
    assert q.size == (2.0, 3.0)


@pytest.mark.parametrize("env", scene.ENVIRONMENTS)
def test_feature_points_weights_sum_to_the_room_features(env):
    pts, w, nrm = scene.feature_points(env)
    want = sum(scene.FEATURE_DENSITY[q.kind] * q.size[0] * q.size[1] + scene.EDGE_DENSITY * 2 * sum(q.size)
               for q in scene.room(env))
    assert w.sum() == pytest.approx(want, rel=1e-12)
    h = scene.ROOM_HALF + 1e-9
    assert (np.abs(pts[:, :2]) <= h).all() and (pts[:, 2] >= -1e-9).all() and (pts[:, 2] <= scene.ROOM_HEIGHT + 1e-9).all()
    np.testing.assert_allclose(np.linalg.norm(nrm, axis=1), 1.0)
    rich_total = scene.feature_points("featurerich")[1].sum()
    assert rich_total >= w.sum()


def test_feature_rich_room_has_several_times_the_features():
    assert scene.feature_points("featurerich")[1].sum() > 3 * scene.feature_points("featureless")[1].sum()


def test_texture_size_range_and_determinism():
    img = scene.texture("brick", 1.0, 0.5)
    assert img.shape == (80, 160) and img.dtype == np.float32 and not img.flags.writeable
    assert 0.0 <= img.min() and img.max() <= 1.0
    fresh = scene.texture.__wrapped__("brick", 1.0, 0.5)  # recomputed, not the cached array
    np.testing.assert_array_equal(img, fresh)
    assert not np.array_equal(img, scene.texture("brick", 1.0, 0.5, seed=1))
    # mortar lines at 0.35 of the brick brightness, bricks around it
    assert np.isclose(img, 0.35 * scene.BRIGHTNESS["brick"], atol=0.03).mean() > 0.05
    plain = scene.texture("wall", 1.0, 1.0)
    assert plain.mean() == pytest.approx(scene.BRIGHTNESS["wall"], abs=0.01) and plain.std() < 0.02
    assert scene.texture("brick", 1.0, 1.0).std() > 5 * plain.std()  # texture where features are


# ----------------------------------------------------------------------------- writer
def _traj(n, name, frame, seed):
    rng = np.random.default_rng(seed)
    q = Rotation.from_rotvec(rng.normal(0, 0.3, (n, 3))).as_quat()
    return Trajectory(1706706430.0 + np.arange(n) / 50.0, rng.normal(0, 1, (n, 3)), q, name=name, frame=frame)


def test_write_recording_layout_names_and_round_trip(tmp_path):
    spec = SimpleNamespace(name="S1_Rotation_Featurerich_50", epoch=1706706430.0)  # 2024-01-31 13:07:10 UTC
    gt = {"AVP": _traj(40, "AppleVisionPro", "vicon", 0)}
    xr = {"AVP": _traj(40, "AppleVisionPro", "arkit", 1), "MQ3": _traj(30, "MetaQuest3", "unity", 2)}
    truth = {"duration_s": 10.0, "n": np.int64(3), "x": np.float64(0.5), "ok": np.bool_(True),
             "v": np.arange(3), (1, 2): "tuple key", "devices": {"AVP": {"lever_arm_m": np.array([0.06, 0.07, -0.13])}}}
    rec = SimpleNamespace(spec=spec, gt=gt, xr=xr, sensors=None, truth=truth)
    trial = writer.write_recording(rec, tmp_path)
    assert trial == tmp_path / spec.name / "data0"
    doc = json.loads((trial / "truth.json").read_text())
    # file names: the Vicon logger's start; the AVP upload 17 s after the end; Unity's minute
    assert doc["files"] == {"gt:AVP": "gt/AppleVisionPro_2024-01-31_13-07-10.csv",
                            "xr:AVP": "xr/AppleVisionPro_2024_01_31_13_07_37.csv",
                            "xr:MQ3": "xr/MetaQuest3_2024_01_31_13_07.csv"}
    assert doc["n"] == 3 and doc["x"] == 0.5 and doc["ok"] is True and doc["v"] == [0, 1, 2]
    assert doc["(1, 2)"] == "tuple key" and doc["devices"]["AVP"]["lever_arm_m"] == [0.06, 0.07, -0.13]
    for key, traj in (("gt:AVP", gt["AVP"]), ("xr:AVP", xr["AVP"]), ("xr:MQ3", xr["MQ3"])):
        back = io.read(trial / doc["files"][key])
        assert back.frame == traj.frame and len(back) == len(traj), key
        np.testing.assert_allclose(back.timestamps, traj.timestamps, atol=1e-5, err_msg=key)
        np.testing.assert_allclose(back.positions, traj.positions, atol=1e-5, err_msg=key)
    assert not (trial / "sensor").exists()  # no sensor streams without rec.sensors
