"""xrlab.core.trajectory.Trajectory: construction checks, slicing, interpolation, transforms, frames."""

import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation, Slerp

from xrlab.errors import FrameError, XrlabError
from xrlab.core.trajectory import QUAT_NORM_TOLERANCE, Trajectory


def make(n=20, seed=0, **kw):
    rng = np.random.default_rng(seed)
    t = 10.0 + np.cumsum(rng.uniform(0.01, 0.02, n))
    p = rng.normal(size=(n, 3))
    q = Rotation.random(n, random_state=seed).as_quat()
    return Trajectory(t, p, q, **kw)


def same_quat(a, b, tol):
    return np.max(np.minimum(np.abs(a - b), np.abs(a + b))) <= tol


# ------------------------------------------------------------------------------ construction
def test_shapes_are_checked():
    t = np.arange(3.0)
    q = np.tile([0, 0, 0, 1.0], (3, 1))
    with pytest.raises(XrlabError, match=r"positions must be \(3, 3\)"):
        Trajectory(t, np.zeros((3, 2)), q)
    with pytest.raises(XrlabError, match="orientations must be"):
        Trajectory(t, np.zeros((3, 3)), q[:, :3])
    with pytest.raises(XrlabError, match="positions must be"):
        Trajectory(t, np.zeros((4, 3)), q)


@pytest.mark.parametrize("field,index", [("timestamps", 2), ("positions", 4), ("orientations", 7)])
def test_non_finite_values_are_refused_with_their_index(field, index):
    tr = make()
    arrays = {"timestamps": tr.t.copy(), "positions": tr.p.copy(), "orientations": tr.q.copy()}
    a = arrays[field]
    if a.ndim == 1:
        a[index] = np.nan
    else:
        a[index, 1] = np.inf
    with pytest.raises(XrlabError, match=rf"1 non-finite {field} \(first at index {index}\)"):
        Trajectory(**arrays)


def test_timestamps_must_strictly_increase():
    tr = make()
    t = tr.t.copy()
    t[5], t[6] = t[6], t[5]
    with pytest.raises(XrlabError, match=r"strictly increasing; t\[5\]"):
        tr.replace(timestamps=t)
    t = tr.t.copy()
    t[8] = t[7]
    with pytest.raises(XrlabError, match="strictly increasing"):
        tr.replace(timestamps=t)
    # the association's escape hatch: repeats allowed only when meta says so, never decreases
    ok = tr.replace(timestamps=t, meta={"allow_repeated_timestamps": True})
    assert ok.t[8] == ok.t[7]
    t[9] = t[7] - 1.0
    with pytest.raises(XrlabError, match="strictly increasing"):
        tr.replace(timestamps=t, meta={"allow_repeated_timestamps": True})


def test_quaternions_renormalised_within_tolerance_refused_beyond():
    tr = make()
    q = tr.q.copy()
    q[3] *= 1.0 + 0.5 * QUAT_NORM_TOLERANCE
    q[4] *= 1.0 - 0.5 * QUAT_NORM_TOLERANCE
    fixed = tr.replace(orientations=q)
    np.testing.assert_allclose(np.linalg.norm(fixed.q, axis=1), 1.0, atol=1e-15)
    np.testing.assert_allclose(fixed.q[3], tr.q[3], atol=1e-15)
    q[3] = tr.q[3] * (1.0 + 2 * QUAT_NORM_TOLERANCE)
    with pytest.raises(XrlabError, match="quaternion 3 has norm"):
        tr.replace(orientations=q)
    q[3] = 0.0
    with pytest.raises(XrlabError, match="quaternion 3 has norm 0"):
        tr.replace(orientations=q)


def test_unit_quaternions_survive_replace_bit_for_bit():
    tr = make()
    again = tr.replace().replace(name="x")[::1]
    np.testing.assert_array_equal(again.q, tr.q)


def test_arrays_are_read_only_private_copies():
    t = np.arange(5.0)
    p = np.zeros((5, 3))
    q = np.tile([0, 0, 0, 1.0], (5, 1))
    tr = Trajectory(t, p, q)
    assert p.flags.writeable and t.flags.writeable  # the caller's arrays are left alone
    t[1] = 99.0
    p[0, 0] = 5.0
    assert tr.t[1] == 1.0 and tr.p[0, 0] == 0.0  # and not aliased
    with pytest.raises(ValueError):
        tr.positions[0, 0] = 1.0
    with pytest.raises(ValueError):
        tr.timestamps[0] = 1.0


def test_frame_name_is_validated_and_meta_copied():
    meta = {"source": "a.csv"}
    tr = make(meta=meta, frame="vicon", name="gt")
    meta["source"] = "changed"
    assert tr.meta["source"] == "a.csv"
    with pytest.raises(FrameError):
        make(frame="left")
    assert tr.duration == pytest.approx(tr.t[-1] - tr.t[0])
    assert make(n=1).duration == 0.0
    assert "gt" in repr(tr) and "vicon" in repr(tr)
    empty = make()[:0]
    assert len(empty) == 0 and "empty" in repr(empty)


# ------------------------------------------------------------------------------ slicing
def test_slicing_masks_index_arrays_and_ints():
    tr = make(name="dev", frame="arkit", meta={"k": 1})
    s = tr[2:8:2]
    np.testing.assert_array_equal(s.t, tr.t[2:8:2])
    np.testing.assert_array_equal(s.q, tr.q[2:8:2])
    assert (s.name, s.frame, s.meta) == ("dev", "arkit", {"k": 1})
    m = tr.t > tr.t[10]
    np.testing.assert_array_equal(tr[m].p, tr.p[m])
    np.testing.assert_array_equal(tr[np.array([0, 3, 4])].p, tr.p[[0, 3, 4]])
    for k in (0, 5, -1, -3):
        one = tr[k]
        assert len(one) == 1 and one.t[0] == tr.t[k]
    with pytest.raises(XrlabError, match="strictly increasing"):
        tr[np.array([3, 1])]


def test_crop_is_inclusive_and_shifted_moves_time():
    tr = make()
    c = tr.crop(tr.t[3], tr.t[7])
    np.testing.assert_array_equal(c.t, tr.t[3:8])
    assert len(tr.crop(None, tr.t[2])) == 3 and len(tr.crop(tr.t[-2])) == 2
    np.testing.assert_array_equal(tr.shifted(-10.0).t, tr.t - 10.0)


# ------------------------------------------------------------------------------ interpolation
def test_interpolation_exact_at_samples():
    tr = make(n=50)
    it = tr.interpolate(tr.t)
    np.testing.assert_array_equal(it.p, tr.p)
    np.testing.assert_array_equal(it.q, tr.q)


def test_interpolation_midpoints_lerp_and_slerp():
    tr = make(n=30)
    mid = 0.5 * (tr.t[:-1] + tr.t[1:])
    it = tr.interpolate(mid)
    np.testing.assert_allclose(it.p, 0.5 * (tr.p[:-1] + tr.p[1:]), atol=1e-15)
    ref = Slerp(tr.t, Rotation.from_quat(tr.q))(mid).as_quat()
    assert same_quat(it.q, ref, 1e-14)
    frac = tr.t[4] + 0.25 * (tr.t[5] - tr.t[4])
    np.testing.assert_allclose(tr.interpolate([frac]).p[0], 0.75 * tr.p[4] + 0.25 * tr.p[5], atol=1e-14)


def test_interpolation_refuses_outside_range_and_across_gaps():
    tr = make(n=10)
    with pytest.raises(XrlabError, match="cannot interpolate"):
        tr.interpolate([tr.t[0] - 1e-6])
    with pytest.raises(XrlabError, match="cannot interpolate"):
        tr.interpolate([tr.t[-1] + 1e-6])
    t = tr.t.copy()
    t[5:] += 1.0  # a 1 s gap between samples 4 and 5
    g = tr.replace(timestamps=t)
    inside_gap = 0.5 * (t[4] + t[5])
    assert len(g.interpolate([inside_gap])) == 1  # no max_gap: allowed
    with pytest.raises(XrlabError, match="max_gap=0.5"):
        g.interpolate([inside_gap], max_gap=0.5)
    # samples at the gap's ends are still fine, and the mask tells which times are valid
    times = np.array([t[0] - 1, t[4], inside_gap, t[5], t[6] - 0.001, t[-1] + 1])
    np.testing.assert_array_equal(g.interpolation_mask(times, max_gap=0.5), [False, True, False, True, True, False])
    assert len(g.interpolate(t[[4, 5]], max_gap=0.5)) == 2


def test_interpolation_of_a_single_pose():
    tr = make(n=1)
    out = tr.interpolate([tr.t[0]])
    np.testing.assert_array_equal(out.p, tr.p)
    with pytest.raises(XrlabError):
        tr.interpolate([tr.t[0] + 1.0])


# ------------------------------------------------------------------------------ transforms
def random_T(seed):
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=seed).as_matrix()
    T[:3, 3] = np.random.default_rng(seed).normal(size=3)
    return T


def test_transform_left_right_and_scale():
    tr = make()
    T = random_T(1)
    left = tr.transform(T)
    np.testing.assert_allclose(left.poses(), T @ tr.poses(), atol=1e-14)
    right = tr.transform(T, right=True)
    np.testing.assert_allclose(right.poses(), tr.poses() @ T, atol=1e-14)
    sc = tr.transform(T, scale=2.5)
    np.testing.assert_allclose(sc.p, 2.5 * tr.p @ T[:3, :3].T + T[:3, 3], atol=1e-14)
    np.testing.assert_allclose(sc.rotation_matrices(), left.rotation_matrices(), atol=1e-15)
    with pytest.raises(XrlabError, match="scale"):
        tr.transform(T, right=True, scale=2.0)
    back = left.transform(np.linalg.inv(T))
    np.testing.assert_allclose(back.p, tr.p, atol=1e-14)
    assert same_quat(back.q, tr.q, 1e-14)


def test_from_poses_and_dataframe_round_trips():
    tr = make(frame="vicon")
    again = Trajectory.from_poses(tr.t, tr.poses(), frame="vicon")
    np.testing.assert_allclose(again.p, tr.p, atol=0)
    assert same_quat(again.q, tr.q, 1e-15)
    df = tr.to_dataframe()
    assert list(df.columns) == ["t", "x", "y", "z", "qx", "qy", "qz", "qw"]
    back = Trajectory.from_dataframe(df, name="b", frame="vicon")
    np.testing.assert_array_equal(back.t, tr.t)
    np.testing.assert_array_equal(back.p, tr.p)
    np.testing.assert_array_equal(back.q, tr.q)
    with pytest.raises(XrlabError, match="lacks columns"):
        Trajectory.from_dataframe(pd.DataFrame({"t": [0.0]}))


@pytest.mark.parametrize("a,b", [("unity", "arkit"), ("arkit", "vicon"), ("vicon", "realsense"), ("unity", "openxr")])
def test_in_frame_round_trips(a, b):
    tr = make(frame=a)
    there = tr.in_frame(b)
    assert there.frame == b
    back = there.in_frame(a)
    np.testing.assert_allclose(back.p, tr.p, atol=1e-15)
    assert same_quat(back.q, tr.q, 1e-15)
    # distances and rotation rates do not depend on the convention
    np.testing.assert_allclose(there.step_lengths(), tr.step_lengths(), atol=1e-14)
    np.testing.assert_allclose(there.angular_speeds(), tr.angular_speeds(), rtol=1e-10)


def test_unity_to_arkit_is_the_standard_mirror():
    tr = make(frame="unity")
    ar = tr.in_frame("arkit")
    np.testing.assert_array_equal(ar.p, tr.p * [1, 1, -1])
    assert same_quat(ar.q, tr.q * [-1, -1, 1, 1], 1e-15)
    with pytest.raises(FrameError):
        make().in_frame("arkit")  # unknown -> known


# ------------------------------------------------------------------------------ geometry
def test_path_length_speeds_and_angular_speeds():
    # a 1 m square at 0.5 s per side, turning 90 degrees about z per side
    t = np.arange(5) * 0.5
    p = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 0.0]])
    q = Rotation.from_euler("z", np.arange(5.0)[:, None] * 90, degrees=True).as_quat()
    tr = Trajectory(t, p, q)
    np.testing.assert_allclose(tr.step_lengths(), 1.0)
    np.testing.assert_allclose(tr.distances(), [0, 1, 2, 3, 4])
    assert tr.path_length() == pytest.approx(4.0)
    np.testing.assert_allclose(tr.speeds(), 2.0)
    np.testing.assert_allclose(tr.angular_speeds(), np.pi, rtol=1e-14)  # 90 deg per 0.5 s
    one = tr[:1]
    assert one.path_length() == 0.0 and len(one.speeds()) == 0 and list(one.distances()) == [0.0]


def test_angular_speed_takes_the_short_way():
    t = np.array([0.0, 1.0])
    q = Rotation.from_euler("x", [[0.0], [10.0]], degrees=True).as_quat()
    q[1] *= -1  # same rotation, opposite hemisphere
    tr = Trajectory(t, np.zeros((2, 3)), q)
    np.testing.assert_allclose(tr.angular_speeds(), np.deg2rad(10), rtol=1e-12)


def test_take_repeats_and_goes_back_only_as_meta_allows():
    from xrlab.errors import ArgumentError
    from xrlab.core.trajectory import FILE_ORDER_KEY, REPEATED_TIMESTAMPS_KEY

    tr = make(name="dev", frame="arkit", meta={"k": 1})
    idx = np.array([0, 2, 2, 5])
    got = tr.take(idx, meta={REPEATED_TIMESTAMPS_KEY: True})
    np.testing.assert_array_equal(got.t, tr.t[idx])
    np.testing.assert_array_equal(got.p, tr.p[idx])
    np.testing.assert_array_equal(got.q, tr.q[idx])
    assert (got.name, got.frame, got.meta) == ("dev", "arkit", {REPEATED_TIMESTAMPS_KEY: True})
    assert not got.p.flags.writeable and not np.shares_memory(got.p, tr.p)
    assert tr.take(np.array([1, 3])).meta == {"k": 1}
    with pytest.raises(XrlabError, match="strictly increasing"):
        tr.take(idx)  # a repeat without the meta flag
    with pytest.raises(XrlabError, match="strictly increasing"):
        tr.take(np.array([4, 1]), meta={REPEATED_TIMESTAMPS_KEY: True})
    back = tr.take(np.array([4, 1, -1]), meta={FILE_ORDER_KEY: True})
    np.testing.assert_array_equal(back.t, tr.t[[4, 1, -1]])
    for bad in (np.array([0.5, 1.0]), np.array([[0, 1]]), np.array([0, 99])):
        with pytest.raises(ArgumentError):
            tr.take(bad)


def test_replace_shares_unchanged_arrays_and_copies_new_ones():
    tr = make()
    renamed = tr.replace(name="x", meta={"a": 1})
    assert renamed.positions is tr.positions and renamed.orientations is tr.orientations
    p = tr.positions + 1.0
    moved = tr.replace(positions=p)
    assert moved.timestamps is tr.timestamps and not np.shares_memory(moved.positions, p)
    p[0, 0] = 99.0
    assert moved.positions[0, 0] != 99.0 and not moved.positions.flags.writeable
    with pytest.raises(XrlabError, match="strictly increasing"):
        tr.take(np.array([1, 1]), meta={"allow_repeated_timestamps": True}).replace(meta={})
    with pytest.raises(TypeError):
        tr.replace(colour="red")
    tiny = tr[2:4]  # a slice is copied: it does not keep the whole array alive
    assert tiny.positions.base is None or tiny.positions.base.size == tiny.positions.size


def test_take_of_a_long_contiguous_run_shares_the_rows():
    tr = make(20)
    run = tr.take(np.arange(3, 18))
    assert np.shares_memory(run.positions, tr.positions) and not run.positions.flags.writeable
    np.testing.assert_array_equal(run.q, tr.q[3:18])
    assert not np.shares_memory(tr.take(np.arange(3, 6)).positions, tr.positions)  # short: copied
    assert len(tr.take(np.arange(0))) == 0
