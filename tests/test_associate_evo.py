"""The nearest-time association is identical to evo 1.38.1's (indices and returned stamps).

Real pairs are read with evo's own file_interface and turned into xrlab Trajectories from the
same arrays, so any difference is the association's.
"""

import glob
import os

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

# a missing evo is an import error (not a skip); tests/conftest.py checks the pinned version
from evo.core import sync as evo_sync  # noqa: E402
from evo.core.sync_method import SyncMethod  # noqa: E402
from evo.core.trajectory import PoseTrajectory3D  # noqa: E402
from evo.tools import file_interface  # noqa: E402

from xrlab.errors import AssociationError  # noqa: E402
from xrlab.core.associate import associate, associate_with_report, matching_indices  # noqa: E402
from xrlab.core.trajectory import Trajectory  # noqa: E402

pytestmark = pytest.mark.evo

QUEST = "quest_head_trajectory/data/experiments/linked_tum_paper_manual"


def to_xrlab(tr, name):
    return Trajectory(tr.timestamps, tr.positions_xyz, np.roll(tr.orientations_quat_wxyz, -1, axis=1),
                      name=name)


def to_evo(tr):
    return PoseTrajectory3D(np.array(tr.positions), np.roll(tr.orientations, 1, axis=1),
                            np.array(tr.timestamps))


def real_pairs(real_dir):
    """(label, gt path, est path) for the Quest and EuRoC pairs."""
    out = []
    for d in sorted(glob.glob(os.path.join(real_dir, QUEST, "traj*"))):
        gt = glob.glob(os.path.join(d, "*tool1_gt_cut.txt"))[0]
        for est in sorted(glob.glob(os.path.join(d, "*.txt"))):
            if est != gt:
                out.append((os.path.basename(est), gt, est))
    eu = os.path.join(real_dir, "euroc_vio")
    for seq in ("MH_01", "V2_01"):
        gt = glob.glob(os.path.join(eu, "groundtruth", f"{seq}*.txt"))[0]
        for est in sorted(glob.glob(os.path.join(eu, "results/euroc_mono_stereo/laptop/*", f"*{seq}",
                                                 "stamped_traj_estimate.txt"))):
            out.append((est.split(os.sep)[-2], gt, est))
    rp = os.path.join(eu, "results/euroc_vislam_mono/laptop/vislam_rp/laptop_vislam_rp_MH_04")
    for est in sorted(glob.glob(os.path.join(eu, "results/euroc_vislam_mono/laptop/vislam_*/*MH_04/stamped_*estimate*.txt"))):
        out.append((est.split(os.sep)[-2] + "/" + os.path.basename(est), os.path.join(rp, "stamped_groundtruth.txt"), est))
    return out


def check_same(evo_ref, evo_est, ref, est, max_diff, offset, method="nearest"):
    sync = SyncMethod.interpolation if method == "interpolate" else SyncMethod.nearest_time
    a, b = evo_sync.associate_trajectories(evo_ref, evo_est, sync_method=sync, max_diff=max_diff,
                                           offset_2=offset)
    r, e, rep = associate_with_report(ref, est, max_diff=max_diff, offset=offset, method=method)
    return a, b, r, e, rep


@pytest.mark.timeout(120)
def test_real_pairs_identical(real_dir):
    pairs = real_pairs(real_dir)
    assert len(pairs) >= 10
    n_checked = 0
    for label, gt_path, est_path in pairs:
        ge = file_interface.read_tum_trajectory_file(gt_path)
        ee = file_interface.read_tum_trajectory_file(est_path)
        g, e = to_xrlab(ge, "gt"), to_xrlab(ee, label)
        for max_diff in (0.01, 0.02, 0.05):
            for offset in (0.0, 0.004, -0.0123):
                try:
                    a, b = evo_sync.associate_trajectories(ge, ee, max_diff=max_diff, offset_2=offset)
                except evo_sync.SyncException:
                    with pytest.raises(AssociationError, match="no matching timestamps"):
                        associate(g, e, max_diff=max_diff, offset=offset)
                    continue
                r, x = associate(g, e, max_diff=max_diff, offset=offset)
                np.testing.assert_array_equal(r.timestamps, a.timestamps, err_msg=label)
                np.testing.assert_array_equal(x.timestamps, b.timestamps, err_msg=label)
                np.testing.assert_array_equal(r.positions, a.positions_xyz, err_msg=label)
                np.testing.assert_array_equal(x.positions, b.positions_xyz, err_msg=label)
                n_checked += 1
        # the index-level function against evo's, with the sides chosen as evo chooses them
        est_longer = len(ee.timestamps) > len(ge.timestamps)
        short, long_ = (ge, ee) if est_longer else (ee, ge)
        off = 0.004
        si, li = evo_sync.matching_time_indices(short.timestamps, long_.timestamps, 0.01,
                                                off if est_longer else -off)
        ri, ei = matching_indices(ge.timestamps, ee.timestamps, max_diff=0.01, offset=off)
        np.testing.assert_array_equal(ri, si if est_longer else li)
        np.testing.assert_array_equal(ei, li if est_longer else si)
    assert n_checked > 50


@pytest.mark.timeout(120)
def test_real_pairs_interpolation_matches_evo_where_evo_does_not_extrapolate(real_dir):
    for label, gt_path, est_path in real_pairs(real_dir)[:6]:
        ge = file_interface.read_tum_trajectory_file(gt_path)
        ee = file_interface.read_tum_trajectory_file(est_path)
        g, e = to_xrlab(ge, "gt"), to_xrlab(ee, label)
        a, b, r, x, rep = check_same(ge, ee, g, e, 0.02, 0.0, "interpolate")
        # evo clamps matched times outside the long side's range; xrlab drops them and says so
        assert rep.n_matched + rep.n_outside_range == a.num_poses
        keep = np.isin(a.timestamps, r.timestamps) & np.isin(b.timestamps, x.timestamps)
        assert keep.sum() == rep.n_matched
        np.testing.assert_array_equal(r.timestamps, a.timestamps[keep])
        np.testing.assert_array_equal(x.timestamps, b.timestamps[keep])
        np.testing.assert_allclose(r.positions, a.positions_xyz[keep], rtol=0, atol=1e-12)
        np.testing.assert_allclose(x.positions, b.positions_xyz[keep], rtol=0, atol=1e-12)
        qe = np.roll(b.orientations_quat_wxyz[keep], -1, axis=1)
        d = np.abs(np.einsum("ij,ij->i", qe, x.orientations))
        np.testing.assert_allclose(d, 1.0, atol=1e-12)


def random_stamps(rng, n, rate, *, gaps, quantum):
    dt = rng.uniform(0.5, 1.5, n) / rate
    if gaps:
        k = rng.integers(0, n, size=max(1, n // 20))
        dt[k] += rng.uniform(0.02, 0.3, len(k))
    t = np.cumsum(dt) + rng.uniform(0, 0.5)
    if quantum:
        t = np.round(t / quantum) * quantum      # exact ties and midpoints
    return np.unique(t)


def check_against_evo(ref, est, max_diff, offset):
    """Associate with evo and xrlab; assert identical pairs (or both refusing). Returns what
    happened: ``"none"`` (no pair: both raise), ``"repeated"`` (a pose used twice) or ``"matched"``."""
    er, ee = to_evo(ref), to_evo(est)
    try:
        a, b = evo_sync.associate_trajectories(er, ee, max_diff=max_diff, offset_2=offset)
    except evo_sync.SyncException:
        with pytest.raises(AssociationError, match="no matching timestamps"):
            associate(ref, est, max_diff=max_diff, offset=offset)
        return "none"
    r, e, rep = associate_with_report(ref, est, max_diff=max_diff, offset=offset)
    np.testing.assert_array_equal(r.timestamps, a.timestamps)
    np.testing.assert_array_equal(e.timestamps, b.timestamps)
    np.testing.assert_array_equal(r.positions, a.positions_xyz)
    np.testing.assert_array_equal(e.positions, b.positions_xyz)
    assert rep.n_matched == a.num_poses
    return "repeated" if rep.n_repeated > 0 else "matched"


def _traj(t, rng, name):
    return Trajectory(t, rng.normal(size=(len(t), 3)), np.tile([0, 0, 0, 1.0], (len(t), 1)), name=name)


@settings(derandomize=True, max_examples=80, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n_ref=st.integers(2, 400), n_est=st.integers(2, 400),
       rate_ref=st.sampled_from([30.0, 72.0, 100.0, 200.0]),
       rate_est=st.sampled_from([20.0, 60.0, 96.0, 100.0]),
       gaps=st.booleans(), quantum=st.sampled_from([0.0, 1 / 1024, 1 / 128]),
       max_diff=st.sampled_from([0.005, 0.01, 0.02, 0.05]),
       offset=st.sampled_from([0.0, 0.0078125, -0.013, 0.25]),
       equal=st.booleans())
def test_random_identical(seed, n_ref, n_est, rate_ref, rate_est, gaps, quantum, max_diff, offset, equal):
    rng = np.random.default_rng(seed)
    t_ref = random_stamps(rng, n_ref, rate_ref, gaps=gaps, quantum=quantum)
    t_est = random_stamps(rng, n_est, rate_est, gaps=gaps, quantum=quantum)
    if equal:  # the tie rule: equal lengths, the estimate drives
        n = min(len(t_ref), len(t_est))
        t_ref, t_est = t_ref[:n], t_est[:n]
    if quantum and rng.random() < 0.5:
        # stamps exactly midway between two reference stamps
        mid = (t_ref[:-1] + t_ref[1:]) / 2
        t_est = np.unique(np.concatenate([t_est, mid[rng.random(len(mid)) < 0.3]]))
    check_against_evo(_traj(t_ref, rng, "r"), _traj(t_est, rng, "e"), max_diff, offset)


def test_repeated_poses_ties_and_no_match_are_identical_to_evo():
    """The cases the random test may or may not draw, built on purpose: a pose of the longer
    trajectory used twice (the shorter is denser across the longer one's gap), exact midpoint
    ties, equal lengths (the estimate drives) and no pair at all."""
    rng = np.random.default_rng(0)
    t_ref = np.r_[np.arange(0, 41) * 0.01, np.arange(60, 101) * 0.01]  # 100 Hz with a 0.2 s gap
    t_est = np.arange(0, 31) / 30.0  # 30 Hz: fewer poses, so it drives; 2 stamps near 0.4 s
    assert check_against_evo(_traj(t_ref, rng, "r"), _traj(t_est, rng, "e"), 0.05, 0.0) == "repeated"
    # every estimate stamp exactly midway between two reference stamps: ties go to the earlier
    t_ref = np.arange(0, 20) * 0.125
    t_mid = t_ref[:-1] + 0.0625
    assert check_against_evo(_traj(t_ref, rng, "r"), _traj(t_mid, rng, "e"), 0.0625, 0.0) == "matched"
    r, e = associate(_traj(t_ref, rng, "r"), _traj(t_mid, rng, "e"), max_diff=0.0625)
    np.testing.assert_array_equal(r.timestamps, t_ref[:-1])
    # equal lengths, shifted by a quarter period, with an offset
    assert check_against_evo(_traj(t_ref, rng, "r"), _traj(t_ref + 0.03, rng, "e"), 0.01, -0.03) == "matched"
    # disjoint time ranges: both refuse
    assert check_against_evo(_traj(t_ref, rng, "r"), _traj(t_ref + 100.0, rng, "e"), 0.01, 0.0) == "none"
