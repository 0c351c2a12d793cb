"""xrlab.core.align.segment_tracking / align_piecewise: tracking loss, relocalisation jumps, failures."""

import warnings

import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation

from xrlab.core.align import align_piecewise, segment_tracking
from xrlab.errors import AlignmentError
from xrlab.core.trajectory import Trajectory

COLUMNS = ["segment", "start_idx", "end_idx", "t_start", "t_end", "n_poses", "kind", "status", "reason",
           "scale", "rmse_m"]


def smooth_ref(n=600, rate=20.0, seed=0):
    """A 3-D reference at <= ~1 m/s, never exactly still."""
    rng = np.random.default_rng(seed)
    t = 100.0 + np.arange(n) / rate
    f = rng.uniform(0.02, 0.1, (3, 3))
    ph = rng.uniform(0, 2 * np.pi, (3, 3))
    p = np.stack([(np.sin(2 * np.pi * f[k] * t[:, None] + ph[k]) * [1.0, 0.6, 0.3]).sum(1) for k in range(3)], 1)
    p[:, 2] *= 0.5
    rv = np.column_stack([0.8 * np.sin(0.3 * t), 0.2 * np.sin(0.7 * t + 1), 0.1 * np.cos(0.5 * t)])
    return Trajectory(t, p, Rotation.from_rotvec(rv).as_quat(), name="gt")


def moved(ref, seed, c):
    """Poses of ref seen in another world frame at scale 1/c (so sim3 maps them back)."""
    rng = np.random.default_rng(seed)
    R = Rotation.random(random_state=seed).as_matrix()
    t = rng.normal(scale=5.0, size=3)
    p = (ref.positions - t) @ R / c
    Rk = np.einsum("ji,njk->nik", R, ref.rotation_matrices())
    return p, Rotation.from_matrix(Rk).as_quat()


def tracker_output(ref, with_final_lost=True):
    """An ORB-like estimate: segments in different frames, a frozen lost run, relocalisation jumps,
    a 5-pose fragment, and (optionally) a final lost run."""
    n = len(ref)
    p = np.zeros((n, 3))
    q = np.zeros((n, 4))
    for (s, e), seed, c in (((0, 200), 1, 0.8), ((215, 400), 2, 1.3), ((400, 405), 3, 1.0), ((405, 580), 4, 0.6)):
        p[s:e], q[s:e] = moved(ref[s:e], seed, c)
    p[200:215], q[200:215] = p[199], q[199]  # tracking lost: the last pose repeated
    p[580:], q[580:] = p[579], q[579]
    est = Trajectory(ref.timestamps, p, q, name="orb3")
    return est if with_final_lost else est[:580]


EXPECTED = [  # start, end, kind, status
    (0, 199, "tracking", "aligned"),
    (200, 214, "lost", "lost"),
    (215, 399, "jump", "aligned"),
    (400, 404, "jump", "failed"),
    (405, 579, "jump", "aligned"),
    (580, 599, "lost", "lost"),
]


def test_segments_of_a_tracker_with_loss_and_jumps():
    ref = smooth_ref()
    est = tracker_output(ref)
    seg = segment_tracking(est)
    assert list(seg["segment"]) == list(range(6))
    got = list(zip(seg["start_idx"], seg["end_idx"], seg["kind"]))
    assert got == [(s, e, k) for s, e, k, _ in EXPECTED]
    assert (seg["n_poses"] == seg["end_idx"] - seg["start_idx"] + 1).all()
    assert seg["n_poses"].sum() == len(est)  # every pose in exactly one row
    np.testing.assert_array_equal(seg["t_start"], est.timestamps[seg["start_idx"]])
    np.testing.assert_array_equal(seg["t_end"], est.timestamps[seg["end_idx"]])
    assert "frozen for 15 poses" in seg["reason"][1] and "jump" in seg["reason"][2]


def test_piecewise_alignment_keeps_last_segment_and_reports_failures():
    ref = smooth_ref()
    est = tracker_output(ref)
    before = est.positions.copy(), ref.positions.copy()
    out, seg = align_piecewise(ref, est, method="sim3")
    assert list(seg.columns) == COLUMNS
    assert list(zip(seg["start_idx"], seg["end_idx"], seg["kind"], seg["status"])) == EXPECTED
    # the failed fragment says why; lost rows carry no fit numbers
    assert "too short" in seg["reason"][3]
    assert seg.loc[seg.status != "aligned", ["scale", "rmse_m"]].isna().all().all()
    np.testing.assert_allclose(seg.loc[seg.status == "aligned", "scale"], [0.8, 1.3, 0.6], atol=1e-12)
    assert (seg.loc[seg.status == "aligned", "rmse_m"] < 1e-9).all()
    # output: only the aligned poses (the last segment included), exactly on the reference
    idx = np.r_[0:200, 215:400, 405:580]
    np.testing.assert_array_equal(out.meta["aligned_index"], idx)
    np.testing.assert_array_equal(out.meta["segment"], np.r_[np.zeros(200), np.full(185, 2), np.full(175, 4)])
    np.testing.assert_array_equal(out.timestamps, est.timestamps[idx])
    np.testing.assert_allclose(out.positions, ref.positions[idx], atol=1e-9)  # boundaries too
    d = np.abs(np.einsum("ij,ij->i", out.orientations, ref.orientations[idx]))
    assert np.all(d > 1 - 1e-12)
    # nothing replaced by the reference, nothing mutated
    assert not np.isin(np.arange(400, 405), out.meta["aligned_index"]).any()
    np.testing.assert_array_equal(est.positions, before[0])
    np.testing.assert_array_equal(ref.positions, before[1])


def test_last_segment_kept_without_final_lost_run():
    ref = smooth_ref()[:580]
    est = tracker_output(smooth_ref(), with_final_lost=False)
    out, seg = align_piecewise(ref, est, method="se3")
    assert seg.iloc[-1]["end_idx"] == 579 and seg.iloc[-1]["kind"] == "jump"
    assert out.meta["aligned_index"][-1] == 579
    # SE(3) cannot absorb the scale, so the segments have residuals but are aligned
    assert (seg.loc[seg.status == "aligned", "scale"] == 1.0).all()


def test_degenerate_segment_is_failed_with_reason():
    ref = smooth_ref()
    est = tracker_output(ref)
    p = est.positions.copy()
    p[215:400] = p[215] + np.outer(np.linspace(0, 3, 185), [1.0, 0.5, 0.2])  # a straight line
    est = est.replace(positions=p)
    out, seg = align_piecewise(ref, est, method="sim3")
    row = seg.iloc[2]
    assert row["status"] == "failed" and "collinear" in row["reason"]
    assert not np.isin(np.arange(215, 400), out.meta["aligned_index"]).any()
    assert list(seg["status"]) == ["aligned", "lost", "failed", "failed", "aligned", "lost"]


def test_min_lost_steps_and_lost_run_at_the_start():
    ref = smooth_ref(n=100)
    p, q = moved(ref, 5, 1.0)
    p[40:42] = p[39]  # two zero steps: not a tracking loss
    p[:6] = p[5]  # the tracker repeated its first pose: steps 0..4 are zero
    est = Trajectory(ref.timestamps, p, q)
    seg = segment_tracking(est)
    assert list(zip(seg["start_idx"], seg["end_idx"], seg["kind"])) == [(0, 5, "lost"), (6, 99, "tracking")]
    seg1 = segment_tracking(est, min_lost_steps=1)
    assert (40, 41, "lost") in list(zip(seg1["start_idx"], seg1["end_idx"], seg1["kind"]))


def test_jump_threshold_and_disabling_jumps():
    ref = smooth_ref()
    est = tracker_output(ref)
    seg = segment_tracking(est, jump_speed=None)
    assert list(seg["kind"]) == ["tracking", "lost", "tracking", "lost"]
    # a very high threshold finds no jump either
    assert list(segment_tracking(est, jump_speed=1e9)["kind"]) == list(seg["kind"])


def test_external_tracking_state_defines_segments():
    ref = smooth_ref()
    est = tracker_output(ref)
    ok = np.ones(len(est), bool)
    ok[200:215] = False
    ok[580:] = False
    seg = segment_tracking(est, tracking=ok)
    assert list(zip(seg["start_idx"], seg["end_idx"], seg["kind"])) == [(s, e, k) for s, e, k, _ in EXPECTED]
    # ORB-SLAM3 eTrackingState codes: OK=2, OK_KLT=5 track; RECENTLY_LOST=3, LOST=4 do not
    codes = np.where(ok, 2, 4)
    codes[200] = 3
    codes[10:20] = 5
    seg2 = segment_tracking(est, tracking=codes, ok_states=(2, 5))
    pd.testing.assert_frame_equal(seg.drop(columns="reason"), seg2.drop(columns="reason"))
    out, seg3 = align_piecewise(ref, est, tracking=codes, ok_states=(2, 5))
    assert list(seg3["status"]) == [s for *_, s in EXPECTED]
    with pytest.raises(AlignmentError, match="ok_states"):
        segment_tracking(est, tracking=codes)
    with pytest.raises(AlignmentError, match="entries"):
        segment_tracking(est, tracking=ok[:-1])


def test_supplied_segments_table_and_argument_checks():
    ref = smooth_ref()
    est = tracker_output(ref)
    seg = segment_tracking(est)
    seg.loc[3, "kind"] = "lost"  # the user marks the fragment as lost
    before = seg.copy()
    out, res = align_piecewise(ref, est, segments=seg)
    assert res.loc[3, "status"] == "lost"
    with pytest.raises(AlignmentError, match="either segments"):
        align_piecewise(ref, est, segments=seg, jump_speed=5.0)
    with pytest.raises(AlignmentError, match="equal length"):
        align_piecewise(ref, est[:-1])
    with pytest.raises(AlignmentError, match="min_poses"):
        align_piecewise(ref, est, min_poses=2)
    pd.testing.assert_frame_equal(seg, before)  # the input table is not modified


def test_all_segments_failed_gives_empty_output_and_a_full_table():
    ref = smooth_ref()
    est = tracker_output(ref)
    out, seg = align_piecewise(ref, est, min_poses=1000)
    assert len(out) == 0 and len(out.meta["aligned_index"]) == 0
    assert set(seg["status"]) == {"failed", "lost"}


def test_mirrored_segment_and_mirrored_frames_are_refused():
    ref = smooth_ref()
    est = tracker_output(ref)
    W = np.diag([1.0, 1.0, -1.0])
    R = np.einsum("ij,njk,kl->nil", W, est.rotation_matrices(), W)
    mir = est.replace(positions=est.positions @ W, orientations=Rotation.from_matrix(R).as_quat())
    with pytest.raises(AlignmentError, match="MIRRORED"):
        align_piecewise(ref, mir)
    # without the check the mirror image is aligned segment by segment, and its residual shows
    # what the check prevents: centimetres where the proper estimate fits to rounding
    _, seg_mir = align_piecewise(ref, mir, check_handedness=False)
    _, seg_ok = align_piecewise(ref, est)
    assert list(seg_mir["status"]) == list(seg_ok["status"]) == [s for *_, s in EXPECTED]
    aligned = seg_ok["status"] == "aligned"
    assert (seg_mir.loc[aligned, "rmse_m"] > 0.01).all() and (seg_ok.loc[aligned, "rmse_m"] < 1e-9).all()
    with pytest.raises(AlignmentError, match="in_frame"):
        align_piecewise(ref.replace(frame="arkit"), est.replace(frame="unity"))


def test_repeated_timestamps_do_not_divide_by_zero():
    ref = smooth_ref(n=50)
    p, q = moved(ref, 6, 1.0)
    t = ref.timestamps.copy()
    t[21] = t[20]
    p[21], q[21] = p[20], q[20]  # one pose matched twice by a nearest-time association
    est = Trajectory(t, p, q, meta={"allow_repeated_timestamps": True})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        seg = segment_tracking(est)
    assert list(seg["kind"]) == ["tracking"]
