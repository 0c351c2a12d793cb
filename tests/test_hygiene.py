"""xrlab.core.hygiene.find_dropouts: clean head-like trajectories are left alone (any rate,
noise, gaps); zero rows, held values and jumps injected into them are found, counted by kind,
and their share of the time is the time they cover."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from xrlab import Trajectory
from xrlab.core.hygiene import DROPOUT_KINDS, DropoutLimits, find_dropouts
from xrlab.errors import ArgumentError


def _head(seed, *, rate_hz=100.0, duration_s=20.0, noise_m=3e-4, gap_share=0.02, peak_speed=1.5):
    """A head-like trajectory: a walk about a room (sums of sines, peak speed about
    ``peak_speed`` m/s, accelerations under 15 m/s^2), yaw up to +-90 deg with pitch and roll,
    sampled at ``rate_hz`` with 10 % stamp jitter, ``gap_share`` of the rows missing in runs
    (tracking gaps up to 0.25 s), position noise ``noise_m`` (m, per axis)."""
    rng = np.random.default_rng(seed)
    n = int(duration_s * rate_hz)
    dt = 1.0 / rate_hz
    t = np.arange(n) * dt + rng.uniform(-0.1, 0.1, n) * dt
    f = rng.uniform(0.05, 0.4, size=(3, 3))
    ph = rng.uniform(0, 2 * np.pi, size=(3, 3))
    amp = peak_speed / (2 * np.pi * f.sum(axis=1, keepdims=True)) * rng.uniform(0.5, 1.0, size=(3, 1))
    amp[1] *= 0.1  # height varies less
    p = (amp[:, :, None] * np.sin(2 * np.pi * f[:, :, None] * t + ph[:, :, None])).sum(axis=1).T
    p += [1.0, 1.6, -0.5] + rng.normal(scale=noise_m, size=p.shape)
    ang = np.column_stack([1.5 * np.sin(2 * np.pi * 0.1 * t + ph[0, 0]), 0.3 * np.sin(2 * np.pi * 0.3 * t),
                           0.1 * np.sin(2 * np.pi * 0.2 * t + 1.0)])
    q = Rotation.from_euler("YXZ", ang).as_quat()
    keep = np.ones(n, dtype=bool)
    n_gaps = int(gap_share * n / max(1, int(0.1 * rate_hz)))
    for start in rng.integers(1, n - 1, size=n_gaps):
        keep[start:start + rng.integers(1, max(2, int(0.25 * rate_hz)))] = False
    keep[[0, -1]] = True
    return Trajectory(t[keep], p[keep], q[keep], name="gt")


def _with(traj, rows, *, p=None, q=None):
    """``traj`` with the positions (and orientations) of ``rows`` replaced."""
    P, Q = traj.positions.copy(), traj.orientations.copy()
    if p is not None:
        P[rows] = p
    if q is not None:
        Q[rows] = q
    return Trajectory(traj.timestamps, P, Q, name=traj.name)


CLEAN = dict(seed=st.integers(0, 10_000), rate_hz=st.sampled_from([30.0, 60.0, 100.0, 120.0, 200.0, 500.0]),
             noise_m=st.sampled_from([0.0, 1e-4, 5e-4]))


@settings(max_examples=40)
@given(**CLEAN)
def test_clean_trajectories_are_left_alone(seed, rate_hz, noise_m):
    traj = _head(seed, rate_hz=rate_hz, noise_m=noise_m)
    found = find_dropouts(traj)
    assert found.n_dropped == 0, found.summary()
    assert found.trajectory is traj and found.share_of_time == 0.0
    assert found.counts == {k: 0 for k in DROPOUT_KINDS}


@settings(max_examples=30)
@given(seed=st.integers(0, 10_000), rate_hz=st.sampled_from([60.0, 100.0, 200.0]),
       length=st.integers(1, 60), identity=st.booleans(), where=st.floats(0.05, 0.9))
def test_zero_rows_are_found_whatever_their_orientation(seed, rate_hz, length, identity, where):
    traj = _head(seed, rate_hz=rate_hz)
    a = int(where * len(traj))
    rows = np.arange(a, a + length)
    dirty = _with(traj, rows, p=0.0, q=[0, 0, 0, 1] if identity else None)
    found = find_dropouts(dirty)
    assert np.array_equal(np.flatnonzero(found.dropped), rows), found.summary()
    assert found.counts == {"zero": length, "frozen": 0, "jump": 0}
    assert set(found.kinds[rows]) == {"zero"}
    assert len(found.trajectory) == len(traj) - length
    # the share of the time is what the rows cover: half the interval to each neighbour
    t = traj.timestamps
    covered = (t[min(a + length, len(t) - 1)] - t[max(a - 1, 0)]) / 2 + (t[a + length - 1] - t[a]) / 2
    assert found.share_of_time == pytest.approx(covered / traj.duration, rel=1e-9)


@settings(max_examples=30)
@given(seed=st.integers(0, 10_000), rate_hz=st.sampled_from([60.0, 100.0, 200.0]),
       copies=st.integers(2, 60), where=st.floats(0.05, 0.9))
def test_a_held_value_while_moving_is_found(seed, rate_hz, copies, where):
    traj = _head(seed, rate_hz=rate_hz, gap_share=0.0, peak_speed=2.0)
    a = int(where * len(traj))
    speed = traj.speeds()
    # a moving moment: the logger holds row a while the head moves at >= 0.2 m/s
    a = a + int(np.argmax(speed[a:] > 0.2))
    rows = np.arange(a + 1, min(a + 1 + copies, len(traj) - 1))
    dirty = _with(traj, rows, p=traj.positions[a], q=traj.orientations[a])
    found = find_dropouts(dirty)
    assert set(np.flatnonzero(found.kinds == "frozen")) == set(rows), found.summary()
    assert found.counts["zero"] == 0
    assert found.counts["jump"] <= 1, found.summary()  # at most the held row itself, seen as a step
    assert not found.dropped[a - 1]


def test_a_still_body_in_a_rounded_file_is_not_frozen():
    """A body at rest logged to the millimetre repeats its pose exactly: that is not a dropout."""
    t = np.arange(300) * 0.01
    rng = np.random.default_rng(1)
    p = np.round([0.5, 1.6, 0.2] + rng.normal(scale=2e-4, size=(300, 3)), 3)
    traj = Trajectory(t, p, np.tile([0, 0, 0, 1.0], (300, 1)))
    assert (np.abs(np.diff(p, axis=0)).max(axis=1) == 0).sum() > 50  # many repeats
    assert find_dropouts(traj).n_dropped == 0


@settings(max_examples=30)
@given(seed=st.integers(0, 10_000), rate_hz=st.sampled_from([30.0, 100.0, 200.0, 500.0]),
       length=st.integers(1, 40), where=st.floats(0.05, 0.9), offset=st.floats(0.3, 3.0),
       direction=st.sampled_from([(1, 0, 0), (0, 1, 0), (0, 0, -1), (0.6, 0, 0.8)]))
def test_a_glitch_no_head_makes_is_dropped(seed, rate_hz, length, where, offset, direction):
    """Some rows displaced by 0.3-3 m (a swapped marker) and back: those rows go, as jumps."""
    traj = _head(seed, rate_hz=rate_hz)
    a = int(where * len(traj))
    rows = np.arange(a, a + length)
    dirty = _with(traj, rows, p=traj.positions[rows] + offset * np.asarray(direction, float))
    found = find_dropouts(dirty)
    dropped = set(np.flatnonzero(found.dropped))
    assert set(rows) <= dropped, found.summary()
    assert len(dropped - set(rows)) <= 1, found.summary()  # at most one neighbour taken with them
    assert found.counts["jump"] == len(dropped) and found.counts["zero"] == found.counts["frozen"] == 0


@pytest.mark.parametrize("offset_m", [0.015, 0.02, 0.05])
def test_a_small_spike_is_an_acceleration_jump(offset_m):
    """At 100 Hz a 2 cm spike is 2 m/s (under the speed limit) but 400 m/s^2: that row goes."""
    traj = _head(3, rate_hz=100.0, gap_share=0.0)
    row = 1000
    dirty = _with(traj, [row], p=traj.positions[row] + [0, offset_m, 0])
    found = find_dropouts(dirty)
    assert list(np.flatnonzero(found.dropped)) == [row]
    assert found.counts["jump"] == 1
    if offset_m < 0.04:  # well under the speed limit: without the acceleration test it stays
        assert find_dropouts(dirty, limits=DropoutLimits(max_accel_m_s2=1e6)).n_dropped == 0


def test_a_spike_under_the_floor_stays():
    """5 mm at 200 Hz is 800 m/s^2 but under the 1 cm floor (noise-sized at high rates): kept."""
    traj = _head(3, rate_hz=200.0, gap_share=0.0, noise_m=1e-5)
    dirty = _with(traj, [2000], p=traj.positions[2000] + [0, 0.005, 0])
    assert find_dropouts(dirty).n_dropped == 0
    # the floor is what keeps it (on a trajectory this quiet a 2 mm floor is safe; at 0.3 mm of
    # noise it is not: the floor must stay well above the noise of the second differences)
    assert list(np.flatnonzero(find_dropouts(dirty, limits=DropoutLimits(min_deviation_m=0.002)).dropped)) == [2000]


def test_a_turn_no_head_makes_is_a_jump():
    traj = _head(4, rate_hz=100.0, gap_share=0.0)
    rows = np.arange(500, 505)
    flipped = (Rotation.from_quat(traj.orientations[rows]) * Rotation.from_euler("y", 120, degrees=True)).as_quat()
    found = find_dropouts(_with(traj, rows, q=flipped))
    assert set(np.flatnonzero(found.dropped)) == set(rows)


def test_a_lasting_step_keeps_the_longer_side():
    traj = _head(5, rate_hz=100.0, gap_share=0.0)
    rows = np.arange(1500, len(traj))
    found = find_dropouts(_with(traj, rows, p=traj.positions[rows] + [0.5, 0, 0]))
    assert set(np.flatnonzero(found.dropped)) == set(rows)
    assert found.share_of_time == pytest.approx(len(rows) / len(traj), abs=0.002)


def test_every_kind_at_once_is_counted_by_kind():
    traj = _head(6, rate_hz=100.0, gap_share=0.0, peak_speed=2.0)
    a = 300 + int(np.argmax(traj.speeds()[300:] > 0.3))
    dirty = _with(traj, np.arange(a + 1, a + 11), p=traj.positions[a], q=traj.orientations[a])
    dirty = _with(dirty, np.arange(900, 930), p=0.0, q=[0, 0, 0, 1])
    dirty = _with(dirty, [1400], p=dirty.positions[1400] + [1.0, 0, 0])
    found = find_dropouts(dirty)
    assert found.counts == {"zero": 30, "frozen": 10, "jump": 1}
    assert found.summary().startswith("41 rows (zero 30, frozen 10, jump 1), ")
    assert len(found.trajectory) == len(traj) - 41


@pytest.mark.parametrize("kw, name", [
    (dict(max_speed_m_s=0), "max_speed_m_s"), (dict(max_accel_m_s2=np.nan), "max_accel_m_s2"),
    (dict(min_frozen_samples=1), "min_frozen_samples"), (dict(zero_tol_m=-1), "zero_tol_m"),
    (dict(max_angular_speed_deg_s="fast"), "max_angular_speed_deg_s"),
])
def test_bad_limits_are_refused_naming_them(kw, name):
    with pytest.raises(ArgumentError, match=name):
        DropoutLimits(**kw)


def test_bad_arguments_are_refused():
    with pytest.raises(ArgumentError, match="ref"):
        find_dropouts("gt.csv")
    with pytest.raises(ArgumentError, match="limits"):
        find_dropouts(_head(0, duration_s=1.0), limits={"max_speed_m_s": 3})


def test_tiny_trajectories():
    one = Trajectory([0.0], [[0.0, 0.0, 0.0]], [[0, 0, 0, 1.0]])
    found = find_dropouts(one)
    assert found.counts["zero"] == 1 and found.share_of_time == 0.0 and len(found.trajectory) == 0
    two = Trajectory([0.0, 0.01], [[1.0, 0, 0], [1.0, 0.001, 0]], [[0, 0, 0, 1.0]] * 2)
    assert find_dropouts(two).n_dropped == 0
