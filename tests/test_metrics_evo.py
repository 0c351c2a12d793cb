"""APE / RPE equal evo 1.38.1's: identical pair lists, errors and statistics within 1e-9.

Each case runs the same pipeline twice from the same arrays -- evo (associate_trajectories,
PosePath3D.align, metrics.APE/RPE) and xrlab (sync.associate, align.align, metrics) -- and
compares the association, the RPE index pairs (exactly) and the per-pose errors and every
statistic (relative 1e-9; an absolute floor of 1e-14 covers errors that are exactly zero on one
side and ~1e-17 on the other, and the alignments' ~1e-15 m rounding in tiny errors). Every comparison also bounds the largest relative difference
(values >= ``SMALL``) by ``RTOL`` and the largest absolute one (values < ``SMALL``) by ``ATOL``.
"""

import copy
import glob
import os

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.spatial.transform import Rotation

# a missing evo is an import error (not a skip); tests/conftest.py checks the pinned version
from evo.core import filters as evo_filters  # noqa: E402
from evo.core import metrics as evo_metrics  # noqa: E402
from evo.core import sync as evo_sync  # noqa: E402
from evo.core.metrics import PoseRelation, Unit  # noqa: E402
from evo.core.trajectory import PoseTrajectory3D  # noqa: E402
from evo.tools import file_interface  # noqa: E402

from xrlab.core import metrics as xm  # noqa: E402
from xrlab.errors import MetricError  # noqa: E402
from xrlab.core.align import align  # noqa: E402
from xrlab.core.associate import REPEATED_TIMESTAMPS_KEY, associate  # noqa: E402
from xrlab.core.trajectory import Trajectory  # noqa: E402

pytestmark = pytest.mark.evo

RTOL = 1e-9
#: absolute, for errors below SMALL: a few ulps of the metre-scale coordinates they are
#: differences of (xrlab's and evo's alignments round differently by ~1e-15 m; 1e-15 itself
#: failed on euroc2-sim3's point-distance RPE: 3.9e-7 m values 1.39e-15 m apart)
ATOL = 1e-14

QUEST = "quest_head_trajectory/data/experiments/linked_tum_paper_manual"
EVO_REL = {"trans": PoseRelation.translation_part, "angle_deg": PoseRelation.rotation_angle_deg,
           "angle_rad": PoseRelation.rotation_angle_rad, "full": PoseRelation.full_transformation,
           "point_distance": PoseRelation.point_distance, "rot": PoseRelation.rotation_part}
EVO_UNIT = {"f": Unit.frames, "m": Unit.meters, "deg": Unit.degrees, "rad": Unit.radians}


def to_xrlab(tr, name="", repeats=False):
    """An xrlab Trajectory from the same arrays (``repeats``: an associated evo trajectory may
    hold one pose twice)."""
    meta = {REPEATED_TIMESTAMPS_KEY: True} if repeats else {}
    return Trajectory(tr.timestamps, tr.positions_xyz, np.roll(tr.orientations_quat_wxyz, -1, axis=1),
                      name=name, meta=meta)


def to_evo(tr):
    return PoseTrajectory3D(np.array(tr.positions), np.roll(tr.orientations, 1, axis=1), np.array(tr.timestamps))


#: below this magnitude (m, deg, rad) an error is dominated by cancellation (e.g. a point-distance
#: RPE of 1e-7 m is the difference of two 0.1 m lengths), so it is judged by ATOL, not RTOL
SMALL = 1e-6


def rel_diff(a, b):
    """Largest |a - b| / |b| over the values with |b| >= SMALL."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    m = np.abs(b) >= SMALL
    return float((np.abs(a - b)[m] / np.abs(b[m])).max()) if m.any() else 0.0


def abs_diff_small(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    m = np.abs(b) < SMALL
    return float(np.abs(a - b)[m].max()) if m.any() else 0.0


def compare(key, evo_metric, result):
    assert len(evo_metric.error) == len(result.errors), key
    np.testing.assert_allclose(result.errors, evo_metric.error, rtol=RTOL, atol=ATOL, err_msg=key)
    assert rel_diff(result.errors, evo_metric.error) <= RTOL, key
    assert abs_diff_small(result.errors, evo_metric.error) <= ATOL, key
    st_evo = evo_metric.get_all_statistics()
    assert set(st_evo) | {"n"} == set(result.stats)
    assert result.stats["n"] == len(evo_metric.error)
    for k, v in st_evo.items():
        np.testing.assert_allclose(result.stats[k], v, rtol=RTOL, atol=ATOL, err_msg=f"{key} {k}")
        assert rel_diff([result.stats[k]], [v]) <= RTOL, f"{key} {k}"
        assert abs_diff_small([result.stats[k]], [v]) <= ATOL, f"{key} {k}"


def pipeline(ref_evo, est_evo, max_diff, alignment):
    """Associate and align with both tools; return (evo ref, evo est, xrlab ref, xrlab est)."""
    a, b = evo_sync.associate_trajectories(ref_evo, est_evo, max_diff=max_diff)
    r, e = associate(to_xrlab(ref_evo, "ref"), to_xrlab(est_evo, "est"), max_diff=max_diff)
    np.testing.assert_array_equal(r.timestamps, a.timestamps)
    np.testing.assert_array_equal(e.timestamps, b.timestamps)
    if alignment in ("se3", "sim3"):
        b = copy.deepcopy(b)
        b.align(a, correct_scale=alignment == "sim3")
        e, _ = align(r, e, method=alignment, check_handedness=False)
        assert rel_diff(e.positions, b.positions_xyz) <= RTOL, f"aligned positions ({alignment})"
    return a, b, r, e


def check_ape(tag, a, b, r, e, relations=("trans", "angle_deg")):
    for rel in relations:
        m = evo_metrics.APE(EVO_REL[rel])
        m.process_data((a, b))
        compare(f"APE {rel} {tag}", m, xm.ape(r, e, relation=rel))


def check_rpe(tag, a, b, r, e, delta, unit, all_pairs, rel="trans", pairs_from_reference=False):
    setting = f"RPE {rel} {delta}{unit}{' all' if all_pairs else ''}"
    key = f"{setting} {tag}"
    try:
        evo_pairs = evo_metrics.id_pairs_from_delta(
            (a if pairs_from_reference else b).poses_se3, delta, EVO_UNIT[unit], 0.1, all_pairs=all_pairs)
    except evo_filters.FilterException:  # no pair at all: xrlab must refuse it as well
        with pytest.raises(MetricError, match="no pose pairs"):
            xm.rpe(r, e, delta=delta, delta_unit=unit, all_pairs=all_pairs, relation=rel,
                   pairs_from_reference=pairs_from_reference)
        return 0
    res = xm.rpe(r, e, delta=delta, delta_unit=unit, all_pairs=all_pairs, relation=rel,
                 pairs_from_reference=pairs_from_reference)
    np.testing.assert_array_equal(res.pairs, np.array(evo_pairs, dtype=np.int64).reshape(-1, 2), err_msg=key)
    m = evo_metrics.RPE(EVO_REL[rel], delta, EVO_UNIT[unit], 0.1, all_pairs, pairs_from_reference)
    m.process_data((a, b))
    compare(key, m, res)
    # the same metric on evo's own aligned arrays: separates the metric from alignment rounding
    same = xm.rpe(to_xrlab(a, repeats=True), to_xrlab(b, repeats=True), delta=delta, delta_unit=unit, all_pairs=all_pairs,
                  relation=rel, pairs_from_reference=pairs_from_reference)
    np.testing.assert_array_equal(same.pairs, res.pairs, err_msg=key)
    compare(f"{setting} (evo's aligned input) {tag}", m, same)
    np.testing.assert_array_equal(res.timestamps_est, e.timestamps[res.pairs[:, 1]])
    return len(res.pairs)


# ------------------------------------------------------------------ real pairs
def quest_pairs(real_dir):
    out = []
    for d in sorted(glob.glob(os.path.join(real_dir, QUEST, "traj*"))):
        gt = glob.glob(os.path.join(d, "*tool1_gt_cut.txt"))[0]
        for dev in ("quest2", "quest_pro"):
            out.append((glob.glob(os.path.join(d, f"*_{dev}_to_tool1_cut.txt"))[0], gt))
    return out


def euroc_pairs(real_dir):
    eu = os.path.join(real_dir, "euroc_vio")
    gt = os.path.join(eu, "groundtruth", "MH_01_easy.txt")
    ests = sorted(glob.glob(os.path.join(eu, "results/euroc_mono_stereo/laptop/*/*MH_01/stamped_traj_estimate.txt")))
    rp = os.path.join(eu, "results/euroc_vislam_mono/laptop/vislam_rp/laptop_vislam_rp_MH_04")
    return [(e, gt) for e in ests] + [(os.path.join(rp, "stamped_traj_estimate0.txt"),
                                        os.path.join(rp, "stamped_groundtruth.txt"))]


CASES = [(s, k, al) for s, n in (("quest", 4), ("euroc", 3)) for k in range(n) for al in ("se3", "sim3")]


def subsample(a, b, r, e, n=250):
    step = max(1, len(a.timestamps) // n)
    sub = np.arange(0, len(a.timestamps), step)[:n]
    a2, b2 = copy.deepcopy(a), copy.deepcopy(b)
    a2.reduce_to_ids(sub)
    b2.reduce_to_ids(sub)
    return a2, b2, r[sub], e[sub]


@pytest.mark.timeout(180)
@pytest.mark.parametrize("source,k,alignment", CASES, ids=[f"{s}{k}-{al}" for s, k, al in CASES])
def test_real_pair(real_dir, source, k, alignment):
    est_path, gt_path = (quest_pairs if source == "quest" else euroc_pairs)(real_dir)[k]
    ge = file_interface.read_tum_trajectory_file(gt_path)
    ee = file_interface.read_tum_trajectory_file(est_path)
    tag = f"{source}{k} {alignment}"
    a, b, r, e = pipeline(ge, ee, 0.01, alignment)
    check_ape(tag, a, b, r, e)
    check_rpe(tag, a, b, r, e, 1, "f", False)
    assert check_rpe(tag, a, b, r, e, 0.1, "m", True) > 100
    check_rpe(tag, a, b, r, e, 1.0, "m", True)
    check_rpe(tag, a, b, r, e, 0.1, "m", True, rel="point_distance")
    check_rpe(tag, a, b, r, e, 0.5, "m", False)  # consecutive: the 1.38 rule starting at 0
    # evo evaluates angles with scipy one pose at a time (slow): the remaining relations and the
    # O(N^2) 10 deg all-pairs search run on a subsample of ~250 poses
    a2, b2, r2, e2 = subsample(a, b, r, e)
    tag += " sub"
    assert check_rpe(tag, a2, b2, r2, e2, 10.0, "deg", True) > 0
    check_rpe(tag, a2, b2, r2, e2, 10.0, "deg", False, rel="angle_deg")
    if alignment == "se3":
        check_ape(tag, a2, b2, r2, e2, relations=("angle_rad", "full", "rot"))
        check_rpe(tag, a2, b2, r2, e2, 0.1, "m", True, rel="angle_deg", pairs_from_reference=True)
        check_rpe(tag, a2, b2, r2, e2, 5, "f", True, rel="full")


# ------------------------------------------------------------------ randomised
def random_pair(rng, n_ref, rate_ref, rate_est, stationary, gaps, midway):
    """A smooth head-like reference and a noisy, differently sampled estimate."""
    dur = n_ref / rate_ref
    t_ref = np.cumsum(rng.uniform(0.7, 1.3, n_ref)) / rate_ref
    n_est = int(dur * rate_est)
    t_est = np.cumsum(rng.uniform(0.7, 1.3, n_est)) / rate_est + rng.uniform(-0.01, 0.01)
    if gaps:
        cut = rng.uniform(0, dur, 3)
        for c in cut:
            t_ref = t_ref[(t_ref < c) | (t_ref > c + rng.uniform(0.05, 0.3))]
    if midway:
        q = 1 / 1024
        t_ref = np.unique(np.round(t_ref / q) * q)
        mid = (t_ref[:-1] + t_ref[1:]) / 2
        t_est = np.unique(np.concatenate([np.round(t_est / q) * q, mid[rng.random(len(mid)) < 0.2]]))

    def motion(t):
        w = rng.uniform(0.2, 2.0, (3, 3))
        p = 0.3 * np.sin(np.outer(t, w[0]) + w[1]) + 0.05 * t[:, None]
        rv = 0.6 * np.sin(np.outer(t, w[2]) + w[1])
        return p, rv

    p_all, rv_all = motion(np.concatenate([t_ref, t_est]))
    p_ref, rv_ref = p_all[:len(t_ref)], rv_all[:len(t_ref)]
    p_est = p_all[len(t_ref):] + rng.normal(0, 0.003, (len(t_est), 3))
    rv_est = rv_all[len(t_ref):] + rng.normal(0, 0.005, (len(t_est), 3))
    if stationary:
        for arr_p, arr_r in ((p_ref, rv_ref), (p_est, rv_est)):
            a = rng.integers(0, len(arr_p) // 2)
            b = a + len(arr_p) // 5
            arr_p[a:b] = arr_p[a]
            arr_r[a:b] = arr_r[a]
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(rng.normal(0, 1, 3)).as_matrix()
    T[:3, 3] = rng.normal(0, 2, 3)
    ref = Trajectory(t_ref, p_ref, Rotation.from_rotvec(rv_ref).as_quat())
    est = Trajectory(t_est, p_est, Rotation.from_rotvec(rv_est).as_quat()).transform(T, scale=rng.uniform(0.8, 1.2))
    return to_evo(ref), to_evo(est)


@pytest.mark.timeout(300)
@settings(derandomize=True, max_examples=12, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n_ref=st.integers(150, 900),
       rate_ref=st.sampled_from([30.0, 100.0, 200.0]), rate_est=st.sampled_from([20.0, 72.0, 96.0]),
       stationary=st.booleans(), gaps=st.booleans(), midway=st.booleans(),
       alignment=st.sampled_from(["se3", "sim3"]))
def test_random_pairs(seed, n_ref, rate_ref, rate_est, stationary, gaps, midway, alignment):
    rng = np.random.default_rng(seed)
    ge, ee = random_pair(rng, n_ref, rate_ref, rate_est, stationary, gaps, midway)
    a, b, r, e = pipeline(ge, ee, 0.01 if rate_est > 30 else 0.02, alignment)
    tag = "random"
    check_ape(tag, a, b, r, e, relations=("trans", "angle_deg", "full"))
    check_rpe(tag, a, b, r, e, 1, "f", False)
    for delta in (0.1, 1.0):
        check_rpe(tag, a, b, r, e, delta, "m", True)
        check_rpe(tag, a, b, r, e, delta, "m", True, rel="point_distance")
        check_rpe(tag, a, b, r, e, delta, "m", False)
    a2, b2, r2, e2 = subsample(a, b, r, e, 250)
    for delta in (10.0, 30.0):
        check_rpe(tag + " sub", a2, b2, r2, e2, delta, "deg", True)
