"""``way="authors"`` is the authors' own code, bugs included (docs/reference-testbed.md §3.7).

Checked against ``tests/_authors_port.py``, a transcription of their ``poseEvaluation.py``,
``utils.py`` and calibration notebook onto evo 1.38.1 that shares no code with xrlab (its module
docstring lists the evo calls it adapts):

- end to end: every recording x device of a simulated dataset with tracking loss (the reduced
  test dataset, into which the test writes lost runs, a final lost run, a 7-pose and a 3-pose
  region into one ORB3 log and a glitch into one ground truth), the authors' way against the
  transcription, per recording and device, APE and RPE means;
- one test per rule, each written so that it fails when the rule is "fixed";
- the grid of their calibration notebook against a transcription of its objective.
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest

import _authors_port as port
from xrlab import io
from xrlab.analysis import extrinsics, study
from xrlab.core import authors
from xrlab.core.calib.grid import AVP_RANGES_M, grid_search_authors, ranges_around
from xrlab.core.metrics import ape
from xrlab.core.rotations import umeyama
from xrlab.core.trajectory import FILE_ORDER_KEY, Trajectory
from xrlab.errors import AlignmentError
from xrlab.testing import ensure_test_dataset

pytestmark = pytest.mark.evo

ID_Q = np.array([0.0, 0.0, 0.0, 1.0])
#: the promise: the authors' way equals their code to 1 % or better (measured: ~1e-14)
REL = 1e-6


def _evo(traj):
    """An xrlab Trajectory as evo's (quaternion w first)."""
    q = traj.orientations
    return port.PoseTrajectory3D(traj.positions, np.column_stack([q[:, 3], q[:, :3]]), traj.timestamps)


def _traj(t, p, meta=None):
    return Trajectory(np.asarray(t, float), np.asarray(p, float), np.tile(ID_Q, (len(t), 1)), meta=meta or {})


def _write_tum(path, a):
    np.savetxt(path, a, fmt="%.17g", delimiter=" ")


# ------------------------------------------------------------------------------------ end to end
ORB_REC, GLITCH_REC, GLITCH_DEV = "S2_Rotation_Featurerich_50", "S1_Rotation_Featurerich_50", "MQ3"


def _inject_tracking_loss(orb_file):
    """Lost runs, a 7-pose and a 3-pose region between relocalisation jumps, a final lost run."""
    a = np.loadtxt(orb_file)
    n = len(a)
    assert n > 300
    a[100:106, 1:] = a[99, 1:]          # 6 frozen poses: steps 99..104 at zero speed, a lost run
    a[160:162, 1:] = a[159, 1:]         # 2 frozen poses: two zero steps, not lost (end - start > 1 fails)
    a[200:207, 1:4] += [0.5, 0.0, 0.0]  # jumps at steps 199 and 206: a 7-pose region, fitted
    a[250:253, 1:4] += [0.0, 0.5, 0.0]  # jumps at steps 249 and 252: a 3-pose region, replaced by the truth
    a[n - 5:, 1:] = a[n - 6, 1:]        # a final lost run: never appended
    _write_tum(orb_file, a)


def _inject_glitch(gt_file, row=300):
    a = np.loadtxt(gt_file)
    a[row, 1:4] += [0.3, 0.0, 0.0]  # one marker glitch: 30 m/s out and back at 100 Hz
    _write_tum(gt_file, a)


@pytest.fixture(scope="module")
def lossy(tmp_path_factory):
    src = ensure_test_dataset()
    root = tmp_path_factory.mktemp("authors_way") / "data"
    for rec in sorted(src.iterdir()):
        if rec.is_dir() and rec.name.split("_")[0] in ("S1", "S2", "Calib"):
            shutil.copytree(rec, root / rec.name, ignore=shutil.ignore_patterns("sensor"))
    _inject_tracking_loss(root / ORB_REC / "data0" / "xr" / "ORB_traj.csv")
    recs = {r.name: r for r in io.discover(root)}
    _inject_glitch(recs[GLITCH_REC].gt_files[GLITCH_DEV])
    work = root.parent / "work"
    res = study.score_dataset(root, ways=("authors",), executor="serial", progress=False, work=work)
    ext, _ = extrinsics.ensure_calibration(root, work=work)
    return root, res, ext


def test_the_dataset_exercises_every_region_rule(lossy):
    root, res, _ = lossy
    rec = {r.name: r for r in io.discover(root)}[ORB_REC]
    est = io.read(rec.device_files["ORB3"], format="tum")
    found = authors.find_align_regions(est)
    sizes = {b - a for a, b in found.align_regions}
    assert found.lost_regions == [(99, 104)] and found.dropped_final_lost_run == (len(est) - 6, len(est) - 2)
    assert {7, 3} <= sizes
    log = res.log.set_index(["recording", "device"])
    assert log.loc[(ORB_REC, "ORB3"), "n_failed_segments"] >= 1
    assert "replaced by their ground truth" in log.loc[(ORB_REC, "ORB3"), "problem"]
    assert "2 ground-truth poses deleted around 2 steps >= 6 m/s" in log.loc[(GLITCH_REC, GLITCH_DEV), "problem"]


def test_authors_way_equals_their_code_per_recording_and_device(lossy):
    """Every recording x device of the dataset (both groups), APE and RPE means: the authors' way
    against the transcription of their code, within REL (measured: < 1e-13 everywhere)."""
    root, res, ext = lossy
    means = res.scores[res.scores["statistic"] == "mean"].set_index(["recording", "device", "metric"])["value_m"]
    checked, worst = 0, 0.0
    for rec in io.discover(root):
        if rec.kind != "scenario":
            continue
        for dev in sorted(rec.device_files):
            if dev == "ORB3":
                want_ape, want_rpe = port.orb_scores(rec.gt_files[dev], rec.device_files[dev])
            else:
                _, est = study.read_device(rec, dev)  # their log-to-TUM step is not published (port docstring)
                want_ape, want_rpe = port.headset_scores(rec.gt_files[dev], _evo(est), ext[dev].lever_arm_grid_m)
            for metric, want in (("APE", want_ape), ("RPE", want_rpe)):
                got = means[(rec.name, dev, metric)]
                assert got == pytest.approx(want, rel=REL), (rec.name, dev, metric)
                worst = max(worst, abs(got / want - 1))
                checked += 1
    assert checked == 2 * int(res.log["scored"].sum()) >= 2 * 8 * 3
    print(f"{checked} values, largest relative difference {worst:.2e}")


# ------------------------------------------------------------------------------------ rules, one by one
def test_rule_non_increasing_stamps_as_their_loop():
    """First pass deletes t[i] >= t[i+1] (the first of a repeat, the row before a step back); later
    passes test t[i] > t[i+1] only, so a repeat a deletion brings together stays."""
    t = [0.0, 1.0, 1.0, 2.0, 1.5, 3.0, 4.0, 6.0, 4.0, 5.0]
    traj = _traj(t, np.arange(len(t))[:, None] * [0.001, 0.0, 0.0], meta={FILE_ORDER_KEY: True})
    out, n = authors.drop_non_increasing(traj)
    theirs, n_theirs = port.check_monotionic_increaseing(_evo(traj))
    np.testing.assert_array_equal(out.timestamps, theirs.timestamps)
    assert n == n_theirs
    # rows 1 (first 1.0), 3 (2.0 before 1.5) and 7 (6.0) go; then 4.0, 4.0 meet and stay
    np.testing.assert_array_equal(out.timestamps, [0.0, 1.0, 1.5, 3.0, 4.0, 4.0, 5.0])
    np.testing.assert_array_equal(out.positions[:, 0], 0.001 * np.array([0, 2, 4, 5, 6, 8, 9]))


def test_rule_fast_steps_their_trimmed_union():
    t = np.arange(40) * 0.01
    p = np.zeros((40, 3))
    p[:, 0] = 0.001 * np.arange(40)
    p[10, 1] = 0.3           # a one-pose glitch: fast steps 9 and 10
    p[30:, 2] += 1.0         # a permanent jump at step 29
    traj = _traj(t, p)
    out, n_flagged, n_deleted = authors.drop_fast_steps(traj, 6.0)
    theirs, n_theirs = port.check_gt_abnormal_traj(_evo(traj), 6)
    np.testing.assert_array_equal(out.timestamps, theirs.timestamps)
    assert n_flagged == n_theirs
    gone = np.round(np.setdiff1d(t, out.timestamps) / 0.01).astype(int)
    # first pass: steps 9, 10 and 29 flagged; the union {8..11, 28..30} loses only its ends, so 11
    # and 28 go with 9, 10 and 29; then the jump eats the pose before it, pass after pass, until
    # the step across the gap is slower than 6 m/s (1 m over 0.17 s, from pose 13)
    np.testing.assert_array_equal(gone, [9, 10, 11, *range(14, 30)])
    assert n_deleted == len(gone) and n_flagged == 17
    one, _, _ = authors.drop_fast_steps(_traj(t[:25], p[:25]), 6.0)
    # a glitch alone: the good pose before it (9) goes with it (10)
    np.testing.assert_array_equal(np.round(np.setdiff1d(t[:25], one.timestamps) / 0.01), [9, 10])


def test_rule_lost_runs_need_three_zero_steps_and_the_last_is_dropped():
    n = 60
    p = np.zeros((n, 3))
    p[:, 0] = 0.01 * np.arange(n)
    p[11:13] = p[10]     # two zero steps (10, 11): not lost
    p[21:25] = p[20]     # four zero steps (20..23): lost
    p[n - 4:] = p[n - 5]  # four zero steps at the end: the run in progress, never appended
    found = authors.find_align_regions(_traj(np.arange(n) / 30.0, p))
    theirs = port.find_align_regions(_evo(_traj(np.arange(n) / 30.0, p)))
    assert found.lost_regions == [(20, 23)] == [tuple(map(int, r)) for r in theirs["lost_regions"]]
    assert found.dropped_final_lost_run == (n - 5, n - 2)
    assert found.align_regions == [tuple(map(int, r)) for r in theirs["align_regions"]]
    # regions [0, 20), [20, 23), [23, n - 1): the last pose is in none
    assert found.align_regions == [(0, 20), (20, 23), (23, n - 1)]


def test_rule_checkpoint_merging():
    """A lost run's last step followed by a jump: the region starts at the jump; two adjacent jumps
    make no region between them."""
    n = 50
    p = np.zeros((n, 3))
    p[:, 0] = 0.01 * np.arange(n)
    p[11:15] = p[10]                 # lost steps 10..13
    p[15:] += [0.0, 1.0, 0.0]        # jump at step 14 (right after the lost run's last step 13)
    p[31:] += [1.0, 0.0, 0.0]        # jumps at steps 30 and 31 (pose 31 out, then the rest further)
    p[32:] += [1.0, 0.0, 0.0]
    p[41:43] = p[40]                 # a later run of two zero steps, so that the lost run is appended
    t = np.arange(n) / 30.0
    found = authors.find_align_regions(_traj(t, p))
    theirs = port.find_align_regions(_evo(_traj(t, p)))
    assert found.align_regions == [tuple(map(int, r)) for r in theirs["align_regions"]]
    assert found.align_regions == [(0, 10), (10, 13), (14, 30), (30, 49)]


def _jumpy(n=120, jumps=()):
    """A curved estimate (the reference moved by a similarity) with position offsets after each jump."""
    t = np.arange(n) / 30.0
    ref = np.column_stack([np.sin(t), np.cos(0.7 * t), 0.2 * np.sin(1.3 * t)])
    est = 0.9 * ref @ np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]]).T + [1.0, 2.0, 0.5]
    for start, stop, off in jumps:
        est[start:stop] += off
    return _traj(t, ref), _traj(t, est)


def test_rule_boundary_copies_last_pose_dropped_and_reassociation():
    ref, est = _jumpy(jumps=[(60, 120, [3.0, 0.0, 0.0])])  # jump at step 59: regions [0, 59), [59, 119)
    r, e, regions = authors.align_regions_sim3(ref, est)
    assert regions[["start_idx", "stop_idx"]].values.tolist() == [[0, 59], [59, 119]]
    # the last pose (119) is in no region; a region's first and last poses are copies of their neighbours
    assert est.timestamps[-1] not in set(e.timestamps) and len(e) == len(est) - 1
    for a, b in ((0, 59), (59, 119)):
        np.testing.assert_allclose(e.positions[a], e.positions[a + 1], rtol=0, atol=1e-12)
        np.testing.assert_allclose(e.positions[b - 1], e.positions[b - 2], rtol=0, atol=1e-12)
    # pose 59 (before the jump) now carries pose 60's position, so it is scored without the jump
    assert ape(r, e, relation="point_distance").stats["max"] < 0.1
    theirs_ref, theirs_est, _ = _port_load(ref, est)
    np.testing.assert_allclose(e.positions, theirs_est.positions_xyz, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(r.timestamps, theirs_ref.timestamps)


def _port_load(ref, est):
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as d:
        fr, fe = Path(d) / "gt.csv", Path(d) / "est.csv"
        for path, tr in ((fr, ref), (fe, est)):
            _write_tum(path, np.column_stack([tr.timestamps, tr.positions, tr.orientations]))
        return port.load_trajectory(fr, fe)


def test_rule_short_regions_fitted_and_failed_ones_replaced_by_the_truth():
    # jumps at steps 39 and 46 (a 7-pose region, fitted) and 79 and 82 (a 3-pose region: after the
    # boundary copies one distinct point, the fit fails and the ground truth is scored instead)
    ref, est = _jumpy(jumps=[(40, 47, [2.0, 0, 0]), (80, 83, [0, 2.0, 0])])
    r, e, regions = authors.align_regions_sim3(ref, est)
    by_size = regions.set_index("n_poses")
    assert by_size.loc[7, "status"] == "aligned"                 # xrlab's fixed rule drops segments under 10
    assert by_size.loc[3, "status"] == "replaced_by_truth"      # xrlab's fixed rule leaves it out
    err = ape(r, e, relation="point_distance").errors
    replaced = np.isin(e.timestamps, ref.timestamps[79:82])
    assert replaced.sum() == 3 and np.all(err[replaced] == 0.0)
    _, theirs_est, n_failed = _port_load(ref, est)
    assert n_failed == int((regions["status"] == "replaced_by_truth").sum())
    np.testing.assert_allclose(e.positions, theirs_est.positions_xyz, rtol=0, atol=1e-9)


def test_rule_evo_rank_test_fits_what_the_strict_one_refuses():
    """Nearly collinear points (300 m along a line, one 1 micrometre off it): evo's test (two
    singular values above eps) passes them, xrlab's strict one (second below 1000 eps times the
    first) refuses; the authors' regions use evo's."""
    s = np.linspace(0.0, 1.0, 6)[:, None]
    x = 300.0 * s * np.array([[1.0, 2.0, 3.0]]) / np.sqrt(14.0) + 1.0
    x[2] += 1e-6 * np.array([2.0, -1.0, 0.0]) / np.sqrt(5.0)  # perpendicular to the line
    y = x @ np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]]).T
    with pytest.raises(AlignmentError, match="collinear"):
        umeyama(x, y, with_scale=True)
    D = np.linalg.svd((y - y.mean(0)).T @ (x - x.mean(0)) / len(x), compute_uv=False)
    assert np.count_nonzero(D > np.finfo(float).eps) >= 2  # what evo checks
    R, t, c = umeyama(x, y, with_scale=True, rank_test="evo")
    assert np.isfinite(R).all() and np.isfinite(c)


def test_orb3_ground_truth_is_not_cleaned_but_headsets_are(lossy):
    """Their load_trajectory reads gt_ORB.csv as it is; the headsets' marker poses are cleaned."""
    ref, est = _jumpy()
    p = ref.positions.copy()
    p[50] += [0.5, 0, 0]  # a ground-truth glitch: 15 m/s out and back
    glitchy = ref.replace(positions=p)
    _, _, ext = lossy
    raw = (glitchy, est)
    orb_ref, _ = study.prepare_pair(raw, "ORB3", ext, study.AUTHORS)
    assert len(orb_ref) == len(ref)
    out, _ = study.prepare_pair(raw, "MQ3", ext, study.AUTHORS)
    assert len(out) == len(ref) - 2 and "ground-truth poses deleted" in out.meta["scoring_notes"][0]
    fixed, _ = study.prepare_pair(raw, "MQ3", ext, study.AUTHORS_FIXED)
    assert len(fixed) == len(ref) and "scoring_notes" not in fixed.meta


def test_authors_way_uses_the_grid_lever_arm_and_authors_fixed_the_least_squares_one(lossy):
    _, _, ext = lossy
    marker = _traj(np.arange(10) * 0.01, np.zeros((10, 3)))
    for settings, want in ((study.AUTHORS, ext["MQ3"].lever_arm_grid_m),
                           (study.AUTHORS_FIXED, ext["MQ3"].lever_arm_translation_only_m)):
        ref, _ = study.prepare_pair((marker, marker), "MQ3", ext, settings)
        np.testing.assert_allclose(ref.positions[0], want, rtol=0, atol=1e-15)
    assert not np.allclose(ext["MQ3"].lever_arm_grid_m, ext["MQ3"].lever_arm_translation_only_m, atol=1e-4)


# ------------------------------------------------------------------------------------ the grid
def test_grid_equals_a_transcription_of_their_calibration_notebook():
    """grid_search_authors (cleaning at 2.75 m/s, prepare, 11^3) against ExtrincsCalibration.ipynb's
    objective transcribed on evo, on the first 6 s of a calibration run with a ground-truth glitch:
    the same objective at every grid point and the same best point."""
    rec = next(r for r in io.discover(ensure_test_dataset()) if r.kind == "calibration" and r.device == "AVP")
    gt, dev = study.read_device(rec, "AVP")
    gt, dev = gt.crop(None, gt.timestamps[0] + 6.0), dev.crop(None, gt.timestamps[0] + 6.0)
    p = gt.positions.copy()
    p[200] += [0.05, 0.0, 0.0]  # 5 m/s out and back: their 2.75 m/s rule deletes two poses
    gt = gt.replace(positions=p)
    ours = grid_search_authors(gt, dev, ranges=AVP_RANGES_M)
    assert "2 ground-truth poses around 2 steps" in ours.notes[-1]
    pairs = [port.prepare_traj_pair(_evo(gt), _evo(dev))]
    axes = [np.linspace(lo, hi, 11) for lo, hi in AVP_RANGES_M]
    theirs = np.array([[[port.perform_xyz_transform_ape(x, y, z, pairs, np.eye(4)) for z in axes[2]]
                        for y in axes[1]] for x in axes[0]])
    np.testing.assert_allclose(ours.rmse_grid_m, theirs, rtol=1e-9)
    best = np.unravel_index(np.argmin(theirs), theirs.shape)  # their np.argmin over itertools.product
    np.testing.assert_allclose(ours.lever_arm_m, [axes[k][best[k]] for k in range(3)], rtol=0, atol=1e-15)
    loop = grid_search_authors(gt, dev, ranges=AVP_RANGES_M, method="loop")
    np.testing.assert_array_equal(loop.lever_arm_m, ours.lever_arm_m)


def test_grid_ranges_of_the_other_devices():
    r = ranges_around([0.0186, 0.0663, -0.1327])
    np.testing.assert_allclose(r, [[0.01, 0.03], [0.06, 0.08], [-0.145, -0.115]], atol=1e-12)
    np.testing.assert_allclose(np.diff(r, axis=1)[:, 0], np.diff(np.asarray(AVP_RANGES_M), axis=1)[:, 0])


def test_rule_nearly_collinear_region_is_fitted_with_evos_rank_test():
    """A straight region (0.8 m, one pose 0.2 micrometre off the line): evo's degeneracy test
    passes it, so their code fits it; xrlab's strict test would call it collinear and the region
    would be replaced by its ground truth."""
    n = 90
    t = np.arange(n) / 30.0
    ref = np.column_stack([np.sin(t), np.cos(0.7 * t), 0.2 * np.sin(1.3 * t)])
    ref[25:55] = ref[25] + 0.04 * np.arange(30)[:, None] * np.array([0.6, 0.8, 0.0])  # a straight stretch
    ref[40] += 2e-7 * np.array([0.8, -0.6, 0.0])
    ref[55:] += ref[54] - ref[55] + [0.04, 0.0, 0.0]  # continuous again after it
    est = 0.9 * ref @ np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]]).T
    est[30:50] += [0.0, 0.0, 2.0]  # jumps at steps 29 and 49: the region [29, 49) lies on the line
    r, e, regions = authors.align_regions_sim3(_traj(t, ref), _traj(t, est))
    straight = regions[regions["start_idx"] == 29].iloc[0]
    assert straight["stop_idx"] == 49 and straight["status"] == "aligned"
    x = est[29:49].copy()
    x[0], x[-1] = x[1], x[-2]  # the region as fitted, after the boundary copies
    with pytest.raises(AlignmentError, match="collinear"):
        umeyama(x, ref[29:49], with_scale=True)


def test_calibration_file_grid_lever_arm(tmp_path):
    """``lever_arm_grid_m`` round-trips, a bad one is refused naming the file and device, and the
    published offsets written before the key existed count as the grid's (they are its results)."""
    import json

    from xrlab.errors import FormatError

    ext = extrinsics.authors_extrinsics()
    path = extrinsics.write_calibration(tmp_path, ext, "test")
    back, _ = extrinsics.read_calibration(path)
    for dev, e in ext.items():
        np.testing.assert_array_equal(back[dev].lever_arm_grid_m, e.lever_arm_grid_m)
    doc = json.loads(path.read_text())
    for entry in doc["devices"].values():
        del entry["lever_arm_grid_m"]  # as write_authors_calibration wrote it before
    path.write_text(json.dumps(doc))
    old, _ = extrinsics.read_calibration(path)
    np.testing.assert_array_equal(old["MQ3"].lever_arm_grid_m, ext["MQ3"].lever_arm_translation_only_m)
    doc["devices"]["MQ3"]["lever_arm_grid_m"] = [0.1, "x", 0.2]
    path.write_text(json.dumps(doc))
    with pytest.raises(FormatError, match=r"calibration.json.*'MQ3'.*lever_arm_grid_m"):
        extrinsics.read_calibration(path)
    # an entry without a grid lever arm (a hand-written file): the least-squares one, said in the log
    doc["devices"]["MQ3"].pop("lever_arm_grid_m")
    doc["devices"]["MQ3"]["method"] = "hand-written"
    path.write_text(json.dumps(doc))
    hand, _ = extrinsics.read_calibration(path)
    marker = _traj(np.arange(10) * 0.01, np.zeros((10, 3)))
    ref, _ = study.prepare_pair((marker, marker), "MQ3", hand, study.AUTHORS)
    assert "no grid lever arm" in ref.meta["scoring_notes"][0]


def test_a_grid_that_fails_leaves_the_other_calibrations_and_says_why(monkeypatch):
    from xrlab.errors import CalibrationError

    rec = next(r for r in io.discover(ensure_test_dataset()) if r.kind == "calibration" and r.device == "MQ3")

    def refuse(*args, **kwargs):
        raise CalibrationError("no grid today")

    monkeypatch.setattr(extrinsics, "grid_search_authors", refuse)
    e = extrinsics._calibrate_one(str(rec.path), "MQ3", str(rec.gt_files["MQ3"]), str(rec.device_files["MQ3"]),
                                  rec.device_format("MQ3"))
    assert e.lever_arm_grid_m is None and e.info["grid_error"] == "no grid today"
    assert np.isfinite(e.lever_arm_translation_only_m).all()
