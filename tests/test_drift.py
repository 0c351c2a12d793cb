"""Segment drift (xrlab.core.drift) against the KITTI devkit's loop and rpg's loop, written out as
straightforward oracles; and the APE decomposition columns (xrlab.core.metrics.ape_components)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import xrlab
from xrlab.core.drift import KITTI_LENGTHS_M, ROOM_LENGTHS_M, segment_drift, subtrajectory_drift
from xrlab.core.metrics import ape, ape_components
from xrlab.errors import MetricError
from xrlab.core.associate import associate_by_index
from xrlab.core.trajectory import Trajectory

ALL_LENGTHS = ROOM_LENGTHS_M + KITTI_LENGTHS_M


# ----------------------------------------------------------------------------- test pairs
def _drive(n, speed, seed):
    """A smooth drive (speed m/s, 10 Hz) and a drifting estimate of it: positions, rotations."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.1
    yaw = np.cumsum(rng.normal(0, 0.02, n))
    v = speed * (1 + 0.3 * np.sin(0.05 * t))
    p = np.cumsum(np.column_stack([v * np.cos(yaw), v * np.sin(yaw), 0.05 * speed * np.sin(0.1 * t)]) * 0.1, 0)
    R = Rotation.from_euler("ZYX", np.column_stack([yaw, 0.02 * np.sin(t), 0.01 * np.cos(t)]))
    pe = p + np.cumsum(rng.normal(0, 0.002 * speed, (n, 3)), 0)
    Re = Rotation.from_rotvec(np.cumsum(rng.normal(0, 0.0005, (n, 3)), 0)) * R
    return (p, R.as_matrix()), (pe, Re.as_matrix())


def _write_kitti(path, p, R):
    M = np.concatenate([R, p[:, :, None]], axis=2).reshape(len(p), 12)
    np.savetxt(path, M, fmt="%.12e")


@pytest.fixture(params=[("car", 10.0, 900), ("room", 0.4, 900)], ids=["car", "room"])
def kitti_pair(request, tmp_path):
    name, speed, n = request.param
    (p, R), (pe, Re) = _drive(n, speed, seed=len(name))
    fg, fe = tmp_path / f"{name}_gt.txt", tmp_path / f"{name}_est.txt"
    _write_kitti(fg, p, R)
    _write_kitti(fe, pe, Re)
    return fg, fe


# ----------------------------------------------------------------------------- KITTI oracle
def _kitti_devkit(gt_file, est_file, lengths, step_size=10):
    """evaluate_odometry.cpp's calcSequenceErrors, line by line (poses in double as %lf,
    distances and error formulas in float32). Returns (first, r_err/len, t_err/len, len) rows."""
    f32 = np.float32
    G = [np.vstack([r.reshape(3, 4), [0, 0, 0, 1]]) for r in np.loadtxt(gt_file)]
    P = [np.vstack([r.reshape(3, 4), [0, 0, 0, 1]]) for r in np.loadtxt(est_file)]
    # trajectoryDistances
    dist = [f32(0)]
    for i in range(1, len(G)):
        dx = f32(G[i - 1][0, 3] - G[i][0, 3])
        dy = f32(G[i - 1][1, 3] - G[i][1, 3])
        dz = f32(G[i - 1][2, 3] - G[i][2, 3])
        dist.append(f32(dist[i - 1] + f32(np.sqrt(f32(f32(dx * dx) + f32(dy * dy)) + f32(dz * dz)))))
    dist = np.array(dist, dtype=np.float32)

    def last_frame(first, length):  # lastFrameFromSegmentLength
        target = f32(dist[first] + length)
        for i in range(first, len(dist)):
            if dist[i] > target:
                return i
        return -1

    rows = []
    for first in range(0, len(G), step_size):
        for length in lengths:
            length = f32(length)
            last = last_frame(first, length)
            if last == -1:
                continue
            dg = np.linalg.inv(G[first]) @ G[last]
            dp = np.linalg.inv(P[first]) @ P[last]
            E = np.linalg.inv(dp) @ dg
            a, b, c = f32(E[0, 0]), f32(E[1, 1]), f32(E[2, 2])
            d = f32(0.5 * (float(f32(f32(a + b) + c)) - 1.0))
            r_err = f32(np.arccos(max(min(d, f32(1.0)), f32(-1.0))))
            tx, ty, tz = f32(E[0, 3]), f32(E[1, 3]), f32(E[2, 3])
            t_err = f32(np.sqrt(f32(f32(f32(tx * tx) + f32(ty * ty)) + f32(tz * tz))))
            rows.append((first, float(f32(r_err / length)), float(f32(t_err / length)), float(length)))
    return np.array(rows)


def _read_pair(fg, fe):
    return associate_by_index(xrlab.read(fg, "kitti"), xrlab.read(fe, "kitti"))


def test_float32_equals_the_devkit(kitti_pair):
    fg, fe = kitti_pair
    oracle = _kitti_devkit(fg, fe, ALL_LENGTHS)
    res = segment_drift(*_read_pair(fg, fe), lengths=ALL_LENGTHS, dtype="float32")
    assert len(res) == len(oracle) > 50
    np.testing.assert_array_equal(res.first, oracle[:, 0].astype(int))
    np.testing.assert_array_equal(res.length, oracle[:, 3])
    np.testing.assert_allclose(res.r_err, oracle[:, 1], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(res.t_err, oracle[:, 2], rtol=1e-6, atol=1e-9)
    # the devkit's stats.txt: mean over all segments, here in % and deg/m
    s = res.stats
    assert s["n"] == len(oracle)
    assert s["t_err_pct"] == pytest.approx(100 * oracle[:, 2].mean(), rel=1e-5)
    assert s["r_err_deg_per_m"] == pytest.approx(math.degrees(oracle[:, 1].mean()), rel=1e-5)


def test_float64_within_1e3_of_the_devkit(kitti_pair):
    """Double precision everywhere: the same segments (but where float32 path sums land on the
    other side of dist[f] + L) and errors within 1e-3 (m/m, rad/m); float32's acos has a
    resolution of ~3.5e-4 rad, which is what separates the two on short segments."""
    fg, fe = kitti_pair
    oracle = _kitti_devkit(fg, fe, ALL_LENGTHS)
    res = segment_drift(*_read_pair(fg, fe), lengths=ALL_LENGTHS)
    assert len(res) == len(oracle)
    assert np.array_equal(res.first, oracle[:, 0].astype(int))
    np.testing.assert_allclose(res.r_err, oracle[:, 1], atol=1e-3)
    np.testing.assert_allclose(res.t_err, oracle[:, 2], atol=1e-3)
    assert res.stats["t_err_pct"] == pytest.approx(100 * oracle[:, 2].mean(), abs=1e-3 * 100)


def test_summary_layout_and_labels(kitti_pair):
    fg, fe = kitti_pair
    res = segment_drift(*_read_pair(fg, fe), lengths=(0.5, 1, 2))
    s = res.summary(labels=["0.50", "1", "2.0"])
    assert list(s) == ["n", "t_err_pct", "r_err_deg_per_m", "lengths"]
    assert list(s["lengths"]) == ["0.50", "1", "2.0"]
    assert sum(v["n"] for v in s["lengths"].values()) == s["n"]
    for lab, L in zip(["0.50", "1", "2.0"], (0.5, 1, 2)):
        m = res.length == L
        assert s["lengths"][lab]["t_err_pct"] == pytest.approx(100 * res.t_err[m].mean())
    assert list(res.stats["lengths"]) == ["0.5", "1", "2"]


def test_exact_scale_error_and_no_rotation():
    t = np.arange(201) * 0.1
    q = np.tile([0, 0, 0, 1.0], (201, 1))
    ref = Trajectory(t, np.column_stack([t, 0 * t, 0 * t]), q)
    est = Trajectory(t, np.column_stack([1.02 * t, 0 * t, 0 * t]), q)
    s = segment_drift(ref, est, lengths=[1, 5], step_frames=1).stats
    # the last frame is past L (dist > L): the error is 2 % of the true segment, /L
    assert s["lengths"]["1"]["n"] > 0 and abs(s["r_err_deg_per_m"]) <= 1e-12
    res = segment_drift(ref, est, lengths=[1, 5], step_frames=1)
    seg_len = t[res.last] - t[res.first]
    np.testing.assert_allclose(res.trans_m, 0.02 * seg_len, rtol=1e-9)


def test_bad_options_and_too_short():
    t = np.arange(20) * 0.1
    q = np.tile([0, 0, 0, 1.0], (20, 1))
    ref = Trajectory(t, np.column_stack([t, 0 * t, 0 * t]), q, name="short")
    for bad in ([], [0], [-1], [float("nan")], [1, 1]):
        with pytest.raises(MetricError):
            segment_drift(ref, ref, lengths=bad)
    for bad in (0, -3, 2.5, True):
        with pytest.raises(MetricError, match="step_frames"):
            segment_drift(ref, ref, step_frames=bad)
    with pytest.raises(MetricError, match="1.9 m"):
        segment_drift(ref, ref, lengths=[5])
    with pytest.raises(MetricError, match="equal length"):
        segment_drift(ref, ref[:10], lengths=[1])


# ----------------------------------------------------------------------------- rpg oracle
def _rpg_loop(p_es, R_es, p_gt, R_gt, dist, max_dist_diff):
    """rpg_trajectory_evaluation's compute_comparison_indices_length + compute_relative_error,
    as written (including its use of the list position as the start index), with rpg's
    Gohlke 'rzyx' Euler angles written out. Returns (start, end, trans, rot_deg, yaw_deg, grav_deg)."""
    acc = np.concatenate(([0], np.cumsum(np.sqrt(np.sum(np.diff(p_gt, axis=0) ** 2, 1)))))
    comparisons = []
    for idx, d in enumerate(acc):
        best_idx, error = -1, max_dist_diff
        for i in range(idx, len(acc)):
            if abs(acc[i] - (d + dist)) < error:
                best_idx, error = i, abs(acc[i] - (d + dist))
        if best_idx != -1:
            comparisons.append(best_idx)

    def T(R, p):
        M = np.eye(4)
        M[:3, :3], M[:3, 3] = R, p
        return M

    out = []
    for idx, c in enumerate(comparisons):
        Tc1, Tc2 = T(R_es[idx], p_es[idx]), T(R_es[c], p_es[c])
        Tc12 = np.linalg.inv(Tc1) @ Tc2
        Tm12 = np.linalg.inv(T(R_gt[idx], p_gt[idx])) @ T(R_gt[c], p_gt[c])
        E = np.linalg.inv(Tm12) @ Tc12
        Rc2 = np.eye(4)
        Rc2[:3, :3] = Tc2[:3, :3]
        Ew = Rc2 @ E @ np.linalg.inv(Rc2)
        M = Ew[:3, :3]
        cy = math.sqrt(M[0, 0] ** 2 + M[1, 0] ** 2)
        yaw, pitch, roll = math.atan2(M[1, 0], M[0, 0]), math.atan2(-M[2, 0], cy), math.atan2(M[2, 1], M[2, 2])
        rot = math.degrees(math.acos(min(1, max(-1, (np.trace(M) - 1) / 2))))
        out.append((idx, c, np.linalg.norm(Ew[:3, 3]), rot, abs(math.degrees(yaw)),
                    math.degrees(math.sqrt(pitch ** 2 + roll ** 2))))
    return np.array(out)


def test_rpg_subtrajectories_equal_rpgs_loop():
    (p, R), (pe, Re) = _drive(400, 0.5, seed=11)
    t = np.arange(400) * 0.1
    ref = Trajectory(t, p, Rotation.from_matrix(R).as_quat(), frame="vicon")
    est = Trajectory(t, pe, Rotation.from_matrix(Re).as_quat(), frame="vicon")
    res = subtrajectory_drift(ref, est)
    path = float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))
    assert res.lengths == tuple(math.trunc(f * path * 100) / 100 for f in (0.1, 0.2, 0.3, 0.4, 0.5))
    Rq, Rqe = ref.rotation_matrices(), est.rotation_matrices()
    for L in res.lengths[:3]:  # the O(N^2) oracle is slow: three lengths suffice
        o = _rpg_loop(pe, Rqe, p, Rq, L, 0.2 * L)
        m = res.length == L
        assert m.sum() == len(o) > 100
        np.testing.assert_array_equal(res.first[m], o[:, 0].astype(int))
        np.testing.assert_array_equal(res.last[m], o[:, 1].astype(int))
        np.testing.assert_allclose(res.trans_m[m], o[:, 2], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(np.rad2deg(res.rot_rad[m]), o[:, 3], atol=1e-7)
        np.testing.assert_allclose(np.rad2deg(res.yaw_rad[m]), o[:, 4], atol=1e-9)
        np.testing.assert_allclose(np.rad2deg(res.gravity_rad[m]), o[:, 5], atol=1e-9)
        np.testing.assert_allclose(100 * res.t_err[m], o[:, 2] / L * 100, rtol=1e-9)


def test_rpg_pairs_keep_their_start_across_a_gap():
    """rpg shifts every later pair after a start with no end; xrlab keeps each pair's start, so
    every pair's reference path is within the tolerance of L."""
    t = np.arange(300) * 0.1
    x = np.where(t < 15, 0.1 * t, 0.1 * t + 3.0)      # a 3 m jump in the reference at 15 s
    ref = Trajectory(t, np.column_stack([x, 0 * t, 0 * t]), np.tile([0, 0, 0, 1.0], (300, 1)))
    res = subtrajectory_drift(ref, ref, lengths=[1.0], gravity_axis="z")
    D = ref.distances()
    span = D[res.last] - D[res.first]
    assert len(res) > 100 and np.all(np.abs(span - 1.0) < 0.2)
    assert (res.first < 150).any() and (res.first >= 150).any()


def test_kitti_and_rpg_agree_on_the_same_pair():
    """For one and the same (i, j) the two error poses are inverse-conjugate: same norm, same angle."""
    (p, R), (pe, Re) = _drive(300, 0.5, seed=4)
    t = np.arange(300) * 0.1
    ref = Trajectory(t, p, Rotation.from_matrix(R).as_quat())
    est = Trajectory(t, pe, Rotation.from_matrix(Re).as_quat())
    k = segment_drift(ref, est, lengths=[2.0], step_frames=1)
    r = subtrajectory_drift(ref, est, lengths=[2.0], gravity_axis="z")
    common = {(a, b): i for i, (a, b) in enumerate(zip(r.first, r.last))}
    hits = [(i, common[(a, b)]) for i, (a, b) in enumerate(zip(k.first, k.last)) if (a, b) in common]
    assert len(hits) > 50
    ki, ri = np.array(hits).T
    np.testing.assert_allclose(k.trans_m[ki], r.trans_m[ri], rtol=1e-9)
    np.testing.assert_allclose(k.rot_rad[ki], r.rot_rad[ri], atol=1e-7)


# ----------------------------------------------------------------------------- decomposition
def _walk(frame, up):
    t = np.arange(300) * 0.01
    p = np.zeros((300, 3))
    fwd = [i for i in range(3) if i != up][0]
    p[:, fwd] = 0.5 * t                                # walking at 0.5 m/s along one horizontal axis
    p[:150, fwd] = 0.0                                  # ... after standing still for 1.5 s
    p[150:, fwd] -= p[150, fwd]
    q = np.tile([0, 0, 0, 1.0], (300, 1))
    return Trajectory(t, p, q, frame=frame), fwd


@pytest.mark.parametrize("frame,up", [("vicon", 2), ("arkit", 1), ("unity", 1)])
def test_decomposition_axes(frame, up):
    ref, fwd = _walk(frame, up)
    side = 3 - up - fwd
    off = np.zeros(3)
    off[fwd], off[side], off[up] = 0.01, 0.02, 0.03
    tilt = Rotation.from_rotvec(np.deg2rad(1.5) * np.eye(3)[fwd])
    yaw = Rotation.from_rotvec(np.deg2rad(2.0) * np.eye(3)[up])
    q = (yaw * tilt).as_quat()
    est = Trajectory(ref.timestamps, ref.positions + off, np.tile(q, (300, 1)), frame=frame)
    c = ape_components(ref, est)
    assert np.isnan(c["along"][:100]).all() and np.isnan(c["cross"][:100]).all()   # standing: undefined
    mv = slice(170, 290)
    np.testing.assert_allclose(c["along"][mv], 0.01, atol=1e-12)
    left = np.cross(np.eye(3)[up], np.eye(3)[fwd]) @ np.eye(3)[side]    # +1 if `side` is left (right-handed)
    if frame == "unity":
        left = -left
    np.testing.assert_allclose(c["cross"][mv], 0.02 * left, atol=1e-12)
    np.testing.assert_allclose(c["vertical"], 0.03, atol=1e-12)
    np.testing.assert_allclose(c["e" + "xyz"[up]], 0.03, atol=1e-12)
    np.testing.assert_allclose(c["yaw_deg"], 2.0, atol=1e-9)
    np.testing.assert_allclose(c["tilt_deg"], 1.5, atol=1e-9)
    np.testing.assert_allclose(np.hypot(c["roll_deg"], c["pitch_deg"]), 1.5, atol=1e-3)
    a = ape(ref, est, decompose=True)
    df = a.to_frame()
    assert list(df.columns)[:5] == ["t_ref", "t_est", "i", "j", "error"] and "tilt_deg" in df
    assert a.column_stats()["along"]["n"] == int(np.isfinite(c["along"]).sum())
    assert ape(ref, est).stats == a.stats and ape(ref, est).columns == {}


def test_decomposition_needs_an_up_axis():
    t = np.arange(10) * 0.1
    tr = Trajectory(t, np.zeros((10, 3)), np.tile([0, 0, 0, 1.0], (10, 1)))
    with pytest.raises(MetricError, match="gravity_axis"):
        ape_components(tr, tr)
    assert np.all(ape_components(tr, tr, gravity_axis="z")["tilt_deg"] == 0)
