"""Timestamp association (xrlab.core.associate) -- behaviour tests without evo.

The evo-equality tests are in test_associate_evo.py.
"""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from xrlab.errors import AssociationError
from xrlab.core.associate import (
    REPEATED_TIMESTAMPS_KEY,
    associate,
    associate_by_index,
    associate_with_report,
    matching_indices,
    nearest_indices,
)
from xrlab.core.trajectory import Trajectory

ID = np.array([0.0, 0.0, 0.0, 1.0])


def traj(t, name="", p=None):
    t = np.asarray(t, dtype=float)
    if p is None:
        p = np.column_stack([t, 2 * t, np.zeros_like(t)])
    return Trajectory(t, p, np.tile(ID, (len(t), 1)), name=name)


def brute_force(t_short, t_long, max_diff):
    """The <=1.36 rule (argmin over all, first minimum, <= max_diff): equal to 1.38's binary
    search whenever t_long has no repeated values."""
    si, li = [], []
    for k, s in enumerate(t_short):
        d = np.abs(t_long - s)
        j = int(np.argmin(d))
        if d[j] <= max_diff:
            si.append(k)
            li.append(j)
    return np.array(si, int), np.array(li, int)


# ------------------------------------------------------------------ the rule
def test_midway_tie_goes_to_lower_index():
    # dyadic stamps: 0.25 is exactly midway between 0 and 0.5
    si, li = nearest_indices([0.25], [0.0, 0.5], max_diff=0.25)
    assert si.tolist() == [0] and li.tolist() == [0]


def test_max_diff_is_inclusive():
    si, li = nearest_indices([0.0078125], [0.0], max_diff=0.0078125)  # 2**-7 exactly
    assert li.tolist() == [0]
    si, li = nearest_indices([0.0078125], [0.0], max_diff=np.nextafter(0.0078125, 0))
    assert len(si) == 0


def test_shorter_trajectory_drives_and_tie_lets_estimate_drive():
    ref = traj([0.0, 0.1, 0.2, 0.3])
    est = traj([0.004, 0.095, 0.3])
    r, e = associate(ref, est, max_diff=0.01)
    assert e.timestamps.tolist() == [0.004, 0.095, 0.3]
    assert r.timestamps.tolist() == [0.0, 0.1, 0.3]
    # equal lengths: the estimate drives (evo's tie rule), which changes the pairs here
    ref_idx, est_idx = matching_indices([0.0, 0.02], [0.011, 0.012], max_diff=0.015)
    assert ref_idx.tolist() == [1, 1] and est_idx.tolist() == [0, 1]
    # had the reference driven, ref[0] would have kept est[0]
    ref_idx, est_idx = matching_indices([0.0, 0.02], [0.011, 0.012, 0.5], max_diff=0.015)
    assert ref_idx.tolist() == [0, 1] and est_idx.tolist() == [0, 1]
    # a stamp exactly midway (dyadic) goes to the lower index
    ref_idx, est_idx = matching_indices([0.0, 0.0625, 0.5], [0.03125], max_diff=0.04)
    assert ref_idx.tolist() == [0] and est_idx.tolist() == [0]


def test_offset_is_used_for_matching_only():
    ref = traj(np.arange(5) * 0.1 + 100.0)
    est = traj(np.arange(5) * 0.1)
    r, e = associate(ref, est, max_diff=0.01, offset=100.0)
    assert len(r) == 5
    np.testing.assert_array_equal(e.timestamps, est.timestamps)
    np.testing.assert_array_equal(r.timestamps, ref.timestamps)
    assert r.meta["association"].offset == 100.0


def test_not_one_to_one_repeats_a_pose_and_says_so():
    # reference has a gap; the shorter estimate has two stamps near the same reference pose
    ref = traj([0.0, 0.1, 0.2, 0.5, 0.6])
    est = traj([0.095, 0.105, 0.5])
    r, e, rep = associate_with_report(ref, est, max_diff=0.01)
    assert r.timestamps.tolist() == [0.1, 0.1, 0.5]
    assert r.meta[REPEATED_TIMESTAMPS_KEY] is True
    assert rep.n_repeated == 1 and rep.n_matched == 3 and rep.driver == "est"
    assert rep.n_dropped_ref == 3 and rep.n_dropped_est == 0
    assert REPEATED_TIMESTAMPS_KEY not in e.meta


def test_no_match_names_ranges_and_needed_offset():
    ref = traj(1.7e9 + np.arange(10) * 0.1, name="vicon")
    est = traj(np.arange(10) * 0.1, name="MQ3")
    with pytest.raises(AssociationError) as ei:
        associate(ref, est)
    msg = str(ei.value)
    assert "'vicon'" in msg and "'MQ3'" in msg and "do not overlap" in msg
    assert "+1700000000.000000" in msg
    with pytest.raises(AssociationError, match="further apart than max_diff"):
        associate(traj([0.0, 1.0]), traj([0.5, 1.5]), max_diff=0.1)


def test_bad_arguments():
    with pytest.raises(AssociationError):
        associate(traj([0.0]), traj([0.0]), method="spline")
    with pytest.raises(AssociationError):
        associate(traj([]), traj([0.0]))
    with pytest.raises(AssociationError):
        matching_indices([0.0], [0.0], max_diff=-1)


@settings(derandomize=True, max_examples=60, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(1, 60), st.integers(1, 60),
       st.sampled_from([0.001, 0.01, 0.05]), st.sampled_from([0.0, 0.003, -0.02]))
def test_matching_equals_brute_force(seed, n_ref, n_est, max_diff, offset):
    rng = np.random.default_rng(seed)
    # quantised stamps create exact ties and exact midpoints
    t_ref = np.unique(np.round(np.cumsum(rng.uniform(0, 0.03, n_ref)) * 256) / 256 + rng.integers(0, 3) / 64)
    t_est = np.unique(np.round(np.cumsum(rng.uniform(0, 0.03, n_est)) * 256) / 256)
    ref_idx, est_idx = matching_indices(t_ref, t_est, max_diff=max_diff, offset=offset)
    if len(t_est) > len(t_ref):
        ri, ei = brute_force(t_ref, t_est + offset, max_diff)
    else:
        ei, ri = brute_force(t_est, t_ref + (-offset), max_diff)
    np.testing.assert_array_equal(ref_idx, ri)
    np.testing.assert_array_equal(est_idx, ei)
    # both index arrays are non-decreasing and the driver's strictly increasing
    assert np.all(np.diff(ref_idx) >= 0) and np.all(np.diff(est_idx) >= 0)


# ------------------------------------------------------------------ interpolation
def test_interpolate_resamples_the_longer_side_without_extrapolating():
    ref = traj(np.arange(0, 1.0001, 0.01))                      # long, 101 poses
    est = traj([-0.005, 0.105, 0.4321, 0.999, 1.004])          # short; first and last outside
    r, e, rep = associate_with_report(ref, est, max_diff=0.01, method="interpolate")
    assert rep.interpolated == "ref" and rep.n_outside_range == 2 and rep.n_in_gap == 0
    np.testing.assert_array_equal(e.timestamps, [0.105, 0.4321, 0.999])
    np.testing.assert_array_equal(r.timestamps, e.timestamps)    # ref sampled at est's times
    np.testing.assert_allclose(r.positions[:, 0], e.timestamps, atol=1e-12)  # p = (t, 2t, 0)
    assert rep.n_matched == 3 and rep.n_dropped_est == 2 and rep.n_dropped_ref == 0


def test_interpolate_with_offset_and_max_gap():
    t = np.concatenate([np.arange(0, 0.5, 0.01), np.arange(0.8, 1.0, 0.01)])
    est = traj(t + 10.0)                                          # long side, device clock
    ref = traj([0.1, 0.49, 0.5, 0.805, 0.9])                      # short side, reference clock
    r, e, rep = associate_with_report(ref, est, max_diff=0.02, offset=-10.0, method="interpolate",
                                      max_gap=0.05)
    # ref 0.5 matches est 0.49 (+10) within 0.02 but lies in the 0.49..0.8 gap: refused
    assert rep.n_in_gap == 1 and rep.n_outside_range == 0
    np.testing.assert_array_equal(r.timestamps, [0.1, 0.49, 0.805, 0.9])
    np.testing.assert_allclose(e.timestamps, r.timestamps + 10.0)
    assert rep.interpolated == "est"


def test_interpolate_refusing_everything_raises():
    ref = traj(np.arange(0, 1, 0.1))
    est = traj([1.0, 1.005])
    with pytest.raises(AssociationError, match="refused all"):
        associate(ref, est, max_diff=0.1, method="interpolate")


# ------------------------------------------------------------------ by index
def test_associate_by_index():
    a, b = traj([0.0, 1.0, 2.0]), traj([5.0, 6.0, 7.0])
    r, e = associate_by_index(a, b)
    assert r.meta["association"].method == "index" and len(e) == 3
    with pytest.raises(AssociationError, match="equal pose counts"):
        associate_by_index(a, b[:2])
