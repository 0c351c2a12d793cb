"""APE / RPE (xrlab.core.metrics) -- definitions, pair rules against brute force, edge cases.

The pair finders are checked against literal O(N^2) transcriptions of the rules in
docs/prior-art.md sec. 2.6; equality with evo itself is in test_metrics_evo.py.
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.spatial.transform import Rotation

from xrlab.core import metrics as xm
from xrlab.core.metrics import ape, pairs_by_angle, pairs_by_path, pairs_by_time, rpe, statistics
from xrlab.core.trajectory import Trajectory
from xrlab.errors import MetricError


def make(n=300, seed=0, stationary=True, noise=0.0, rot_step=0.03):
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.005, 0.015, n))
    p = np.cumsum(rng.normal(0, 0.01, (n, 3)), axis=0)
    rv = np.cumsum(rng.normal(0, rot_step, (n, 3)), axis=0)
    if stationary:  # exactly repeated poses
        a, b = n // 4, n // 4 + n // 6
        p[a:b] = p[a]
        rv[a:b] = rv[a]
    q = Rotation.from_rotvec(rv).as_quat()
    if noise:
        p = p + rng.normal(0, noise, p.shape)
    return Trajectory(t, p, q, name=f"s{seed}")


# ------------------------------------------------------------------ brute-force rules
def bf_path_all(P, delta, tol):
    return bf_nearest_all(np.concatenate(([0.0], np.cumsum(np.linalg.norm(P[:-1] - P[1:], axis=1)))), delta, tol)


def bf_nearest_all(D, delta, tol):
    """evo's all-pairs rule on a non-decreasing array (cumulative path or time), one start at a time."""
    out = []
    for i in range(len(D) - 1):
        d = D[i + 1:] - D[i]
        c = int(np.argmin(np.abs(d - delta)))
        if not np.abs(d[c] - delta) > tol:
            out.append((i, i + 1 + c))
    return np.array(out, int).reshape(-1, 2)


def bf_path_consecutive(P, delta):
    ids, acc = [0], 0.0
    for i in range(1, len(P)):
        acc += float(np.linalg.norm(P[i] - P[i - 1]))
        if acc >= delta:
            ids.append(i)
            acc = 0.0
    return np.array(list(zip(ids, ids[1:])), int).reshape(-1, 2)


def bf_angle_all(R, delta, tol):
    rot = Rotation.from_matrix(R)
    out = []
    for i in range(len(R) - 1):
        j = np.arange(i + 1, len(R))
        a = np.linalg.norm((rot[[i] * len(j)].inv() * rot[j]).as_rotvec(), axis=1)
        out += [(i, int(k)) for k in j[(delta - tol <= a) & (a <= delta + tol)]]
    return np.array(out, int).reshape(-1, 2)


def bf_angle_consecutive(R, delta):
    rot = Rotation.from_matrix(R)
    th = np.linalg.norm((rot[:-1].inv() * rot[1:]).as_rotvec(), axis=1)
    out, acc, s = [], 0.0, 0
    for k, x in enumerate(th):
        acc += x
        if acc >= delta:
            out.append((s, k + 1))
            acc, s = 0.0, k + 1
    return np.array(out, int).reshape(-1, 2)


# ------------------------------------------------------------------ statistics and APE
def test_statistics_keys_and_population_std():
    s = statistics([1.0, 2.0, 3.0, 4.0])
    assert tuple(s) == xm.STAT_KEYS
    assert s["n"] == 4 and s["std"] == pytest.approx(np.std([1, 2, 3, 4], ddof=0))
    assert s["rmse"] == pytest.approx(math.sqrt(7.5)) and s["sse"] == pytest.approx(30.0, rel=1e-12)
    assert s["median"] == pytest.approx(2.5, rel=1e-12)
    with pytest.raises(MetricError):
        statistics([])


def test_ape_definitions():
    ref = make(50, seed=1)
    # est = ref moved by a body-frame offset: rotation 0.2 rad about z, translation (0.01, 0, 0)
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec([0, 0, 0.2]).as_matrix()
    T[:3, 3] = [0.01, 0, 0]
    est = ref.transform(T, right=True)
    r = ape(ref, est, relation="trans")
    np.testing.assert_allclose(r.errors, 0.01, rtol=1e-12)
    # point_distance = |p_est - p_ref| per pose (evo's translation part, which "trans" computes too)
    np.testing.assert_allclose(ape(ref, est, relation="point_distance").errors,
                               np.linalg.norm(est.positions - ref.positions, axis=1), rtol=1e-12)
    np.testing.assert_allclose(ape(ref, est, relation="angle_rad").errors, 0.2, rtol=1e-12)
    np.testing.assert_allclose(ape(ref, est, relation="angle_deg").errors, np.rad2deg(0.2), rtol=1e-12)
    # E = est^-1 ref = T^-1: |E - I|_F
    Ti = np.linalg.inv(T)
    np.testing.assert_allclose(ape(ref, est, relation="full").errors, np.linalg.norm(Ti - np.eye(4)), rtol=1e-12)
    np.testing.assert_allclose(ape(ref, est, relation="rot").errors, np.linalg.norm(Ti[:3, :3] - np.eye(3)), rtol=1e-12)
    assert r.pairs.tolist() == list(range(50)) and r.info["unit"] == "m"
    df = r.to_frame()
    assert list(df.columns) == ["t_ref", "t_est", "i", "j", "error"] and len(df) == 50
    assert (df["i"] == df["j"]).all() and df.attrs["kind"] == "ape"
    assert r.to_series().equals(df)
    assert "rmse" in r.table() and "APE" in repr(r)


def test_ape_refuses_unassociated_input():
    a, b = make(30), make(31)
    with pytest.raises(MetricError, match="equal length"):
        ape(a, b)
    with pytest.raises(MetricError, match="unknown pose relation"):
        ape(a, a, relation="bogus")


# ------------------------------------------------------------------ RPE
def test_rpe_definitions_and_invariances():
    ref = make(200, seed=2)
    est = make(200, seed=3).replace(timestamps=ref.timestamps)
    r = rpe(ref, est, delta=1, delta_unit="f")
    # trans = |t(E)| with E = (Q_i^-1 Q_j)^-1 (P_i^-1 P_j), computed here with 4x4 matrices
    Q, P = ref.poses(), est.poses()
    E = [np.linalg.inv(np.linalg.inv(Q[i]) @ Q[i + 1]) @ (np.linalg.inv(P[i]) @ P[i + 1]) for i in range(199)]
    np.testing.assert_allclose(r.errors, [np.linalg.norm(e[:3, 3]) for e in E], rtol=1e-9, atol=1e-15)
    ang = rpe(ref, est, delta=1, delta_unit="f", relation="angle_rad").errors
    np.testing.assert_allclose(ang, [Rotation.from_matrix(e[:3, :3]).magnitude() for e in E], rtol=1e-9, atol=1e-15)
    full = rpe(ref, est, delta=1, delta_unit="f", relation="full").errors
    np.testing.assert_allclose(full, [np.linalg.norm(e - np.eye(4)) for e in E], rtol=1e-9, atol=1e-15)
    # invariant to a rigid change of either world frame
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec([0.3, -1.0, 2.0]).as_matrix()
    T[:3, 3] = [5, -2, 1]
    np.testing.assert_allclose(rpe(ref, est.transform(T), delta=1, delta_unit="f").errors, r.errors, rtol=1e-9, atol=1e-14)
    # point_distance: | |dp_ref| - |dp_est| |
    pd = rpe(ref, est, delta=5, delta_unit="f", all_pairs=True, relation="point_distance")
    i, j = pd.pairs.T
    np.testing.assert_allclose(pd.errors, np.abs(np.linalg.norm(ref.p[i] - ref.p[j], axis=1)
                                                 - np.linalg.norm(est.p[i] - est.p[j], axis=1)))
    # timestamps belong to the end pose j
    np.testing.assert_array_equal(pd.timestamps_ref, ref.timestamps[j])
    df = pd.to_frame()
    assert (df["j"] - df["i"] == 5).all() and len(df) == 195


def test_frame_pairs():
    ref = make(10)
    assert rpe(ref, ref, delta=3, delta_unit="f").pairs.tolist() == [[0, 3], [3, 6], [6, 9]]
    assert rpe(ref, ref, delta=4, delta_unit="f", all_pairs=True).pairs[:, 0].tolist() == list(range(6))
    with pytest.raises(MetricError, match="integer"):
        rpe(ref, ref, delta=1.5, delta_unit="f")
    with pytest.raises(MetricError, match="no pose pairs"):
        rpe(ref, ref, delta=20, delta_unit="f")


def test_pairs_from_reference_and_errors():
    ref = make(200, seed=4)
    est = ref.replace(positions=ref.positions * 2.0)  # twice the path length
    a = rpe(ref, est, delta=0.1, delta_unit="m", pairs_from_reference=True).pairs
    b = rpe(ref, est, delta=0.2, delta_unit="m").pairs
    np.testing.assert_array_equal(a, b)
    with pytest.raises(MetricError):
        rpe(ref, est, delta=190, delta_unit="deg")
    with pytest.raises(MetricError):
        rpe(ref, est, delta=-1, delta_unit="m")
    with pytest.raises(MetricError, match="unknown delta unit"):
        rpe(ref, est, delta=1, delta_unit="furlong")


@settings(derandomize=True, max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(2, 250), delta=st.sampled_from([0.0, 0.01, 0.05, 0.1, 0.5]),
       quantise=st.booleans(), stationary=st.booleans())
def test_path_pairs_equal_brute_force(seed, n, delta, quantise, stationary):
    rng = np.random.default_rng(seed)
    P = np.cumsum(rng.normal(0, 0.01, (n, 3)), axis=0)
    if quantise:  # exactly equal steps: runs of equal cumulative distances and exact ties
        P = np.round(P * 64) / 64
    if stationary and n > 10:
        P[n // 3: n // 2] = P[n // 3]
    tol = delta * 0.1
    np.testing.assert_array_equal(pairs_by_path(P, delta, tol=tol, all_pairs=True), bf_path_all(P, delta, tol))
    if delta > 0:
        np.testing.assert_array_equal(pairs_by_path(P, delta), bf_path_consecutive(P, delta))


def test_path_pairs_exact_ties_and_runs():
    # steps of exactly 1/8 m: d - delta hits ties (|d - delta| equal on both sides)
    P = np.zeros((40, 3))
    P[:, 0] = np.concatenate([np.arange(10) / 8, np.full(10, 9 / 8), 9 / 8 + np.arange(1, 21) / 8])
    for delta in (0.25, 0.1875, 1.0, 1.0625, 3.0):
        for tol in (0.0, 0.0625, 0.5):
            np.testing.assert_array_equal(pairs_by_path(P, delta, tol=tol, all_pairs=True), bf_path_all(P, delta, tol))
        np.testing.assert_array_equal(pairs_by_path(P, delta), bf_path_consecutive(P, delta))


@settings(derandomize=True, max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(2, 160), delta_deg=st.sampled_from([1.0, 5.0, 10.0, 45.0, 170.0, 180.0]),
       stationary=st.booleans(), rot_step=st.sampled_from([0.01, 0.05, 0.3]))
def test_angle_pairs_equal_brute_force(seed, n, delta_deg, stationary, rot_step):
    R = make(n, seed=seed, stationary=stationary, rot_step=rot_step).rotation_matrices()
    d, tol = np.deg2rad(delta_deg), np.deg2rad(delta_deg * 0.1)
    np.testing.assert_array_equal(pairs_by_angle(R, d, tol=tol, all_pairs=True, chunk=37), bf_angle_all(R, d, tol))
    np.testing.assert_array_equal(pairs_by_angle(R, d), bf_angle_consecutive(R, d))


def test_angle_pairs_exact_window_edges():
    # rotations about one axis by multiples of exactly 1/64 rad: many angles sit on the window edges
    ang = np.arange(60) / 64
    R = Rotation.from_rotvec(np.column_stack([np.zeros(60), np.zeros(60), ang])).as_matrix()
    for delta, tol in ((0.25, 0.0), (0.25, 1 / 64), (0.5, 0.125)):
        np.testing.assert_array_equal(pairs_by_angle(R, delta, tol=tol, all_pairs=True), bf_angle_all(R, delta, tol))


def test_time_pairs():
    t = np.array([0.0, 0.25, 0.5, 0.625, 1.0, 1.5])
    # consecutive: first j with t_j - t_s >= delta
    assert pairs_by_time(t, 0.5).tolist() == [[0, 2], [2, 4], [4, 5]]
    # all pairs: nearest to delta within tol, first minimum on ties
    assert pairs_by_time(t, 0.5, tol=0.1, all_pairs=True).tolist() == [[0, 2], [2, 4], [4, 5]]
    got = pairs_by_time(t, 0.5, tol=0.125, all_pairs=True).tolist()  # |d - delta| <= tol inclusive
    assert got == [[0, 2], [1, 3], [2, 4], [3, 4], [4, 5]]
    ref = Trajectory(t, np.zeros((6, 3)), np.tile([0, 0, 0, 1.0], (6, 1)))
    r = rpe(ref, ref, delta=0.5, delta_unit="s")
    assert r.pairs.tolist() == [[0, 2], [2, 4], [4, 5]] and r.info["delta_unit"] == "s"


def test_chain_near_rounding_boundaries():
    # step lengths whose global cumulative sum differs from the per-segment sum in the last bit
    rng = np.random.default_rng(7)
    P = np.zeros((3000, 3))
    P[:, 0] = np.cumsum(rng.choice([0.1, 0.2, 0.3, 0.7], 3000))
    for delta in (0.3, 0.6, 0.9, 1.0):
        np.testing.assert_array_equal(pairs_by_path(P, delta), bf_path_consecutive(P, delta))


def test_blocked_computation_equals_unblocked(monkeypatch):
    """Pair search and errors are computed in blocks of start indices / pairs: block edges
    must not change anything."""
    ref = make(400, seed=11)
    est = make(400, seed=12, noise=0.001).replace(timestamps=ref.timestamps)
    cases = [dict(delta=0.05, delta_unit="m", all_pairs=True, relation=rel)
             for rel in ("point_distance", "trans", "angle_deg", "full")]
    cases += [dict(delta=3, delta_unit="f", all_pairs=True), dict(delta=0.05, delta_unit="s", all_pairs=True)]
    full = [rpe(ref, est, **kw) for kw in cases]
    full_ape = [ape(ref, est, relation=rel) for rel in ("angle_rad", "full")]
    monkeypatch.setattr(xm, "_CHUNK", 7)
    for kw, r in zip(cases, full):
        b = rpe(ref, est, **kw)
        np.testing.assert_array_equal(b.pairs, r.pairs)  # integer indices: exactly the same pairs
        # the errors to a few ulps: a product over blocks of another size may take another BLAS path
        np.testing.assert_allclose(b.errors, r.errors, rtol=1e-14, atol=1e-16)
    P = ref.positions
    np.testing.assert_array_equal(pairs_by_path(P, 0.05, tol=0.005, all_pairs=True), bf_path_all(P, 0.05, 0.005))
    for rel, r in zip(("angle_rad", "full"), full_ape):
        np.testing.assert_allclose(ape(ref, est, relation=rel).errors, r.errors, rtol=1e-14, atol=1e-16)


def bf_time_consecutive(t, delta):
    out, s = [], 0
    while True:
        later = np.flatnonzero(t[s + 1:] - t[s] - delta >= 0)
        if not len(later):
            return np.array(out, int).reshape(-1, 2)
        out.append((s, s + 1 + int(later[0])))
        s = out[-1][1]


@settings(derandomize=True, max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(2, 300), t0=st.sampled_from([0.0, -50.0, 1.7e9]),
       delta=st.sampled_from([0.0, 0.005, 0.01, 0.02, 0.25]), repeats=st.booleans())
def test_time_pairs_equal_brute_force_on_unix_scale_stamps(seed, n, t0, delta, repeats):
    # quantised steps: differences of large stamps land exactly on (or an ulp from) delta, where the
    # bracketing searches of _first_reaching must defer to the exact predicate
    rng = np.random.default_rng(seed)
    steps = rng.choice([0.0, 0.005, 0.01] if repeats else [0.005, 0.01, 0.015], n)
    t = t0 + np.cumsum(steps)
    for tol in (0.0, delta * 0.1):
        np.testing.assert_array_equal(pairs_by_time(t, delta, tol=tol, all_pairs=True), bf_nearest_all(t, delta, tol))
    np.testing.assert_array_equal(pairs_by_time(t, delta), bf_time_consecutive(t, delta))
