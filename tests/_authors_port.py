"""The authors' own evaluation rules, transcribed onto evo 1.38.1 for the tests (not part of xrlab).

Transcribed from their repository (github.com/Duke-I3T-Lab/XR_Tracking_Evaluation):
``software/analysis/poseEvaluation.py`` (``PoseErrorEvaluator.find_align_regions``,
``load_trajectory``, ``calculate_RE``, ``calculate_APE``), ``software/calibration/utils.py``
(``check_monotionic_increaseing``, ``check_gt_abnormal_traj``, ``calculate_APE``,
``calculate_RE``) and ``software/calibration/ExtrincsCalibration.ipynb`` (``prepare_traj_pair``,
``align_trajectory``, ``perform_xyz_transform_ape``). The logic is theirs line by line; only the
calls evo 1.38.1 changed are adapted, each marked ``# evo 1.38.1:``:

1. ``traj._positions_xyz`` / ``traj._orientations_quat_wxyz`` (evo <= 1.35) are
   ``traj.positions_xyz`` / ``traj.orientations_quat_wxyz`` (the same arrays, held by the pose
   cache, so the in-place boundary copies of ``load_trajectory`` still write through);
2. ``associate_trajectories(ref, est, max_diff)``: ``max_diff`` is keyword-only;
3. the cleaning functions assign ``traj.timestamps`` and the private arrays of a trajectory whose
   ``speeds`` are cached in 1.38.1: the trajectory is rebuilt from the remaining rows instead;
4. nothing else (``np.concat`` exists in numpy 2).

Not in their repository and therefore not transcribed: how a headset log becomes a TUM file
(here xrlab's reader, Unity logs mirrored z -> -z) and how the headsets were aligned (here their
calibration notebook's ``align_trajectory``: associate within 0.05 s, one SE(3) fit of the
device onto its ground truth), and where their headset evaluation called the ground-truth
cleaning (here as ``prepare_traj_pair`` does, with ``check_gt_abnormal_traj``'s default 6 m/s).
"""

from __future__ import annotations

import copy
import logging

import numpy as np

from evo import core
from evo.core import metrics, sync
from evo.core.trajectory import PoseTrajectory3D
from evo.tools import file_interface

logging.getLogger("evo").setLevel(logging.ERROR)

MAX_DIFF = 0.05


# --------------------------------------------------------------------------- utils.py
def _rebuilt(traj, rows):
    # evo 1.38.1: rebuild instead of assigning timestamps / _positions_xyz / _orientations_quat_wxyz
    return PoseTrajectory3D(np.delete(traj.positions_xyz, rows, axis=0),
                            np.delete(traj.orientations_quat_wxyz, rows, axis=0),
                            np.delete(traj.timestamps, rows, axis=0))


def check_monotionic_increaseing(traj, type="gt"):
    non_monotonic_rows = np.where((traj.timestamps[:-1] < traj.timestamps[1:]) == False)[0]  # noqa: E712
    total_non_monotonic_rows = 0
    while len(non_monotonic_rows) > 0:
        traj = _rebuilt(traj, non_monotonic_rows)
        total_non_monotonic_rows += len(non_monotonic_rows)
        non_monotonic_rows = np.where((traj.timestamps[:-1] <= traj.timestamps[1:]) == False)[0]  # noqa: E712
    return traj, total_non_monotonic_rows


def check_gt_abnormal_traj(traj_gt, speed_threshold=6):
    abnormal_step_rows = np.where(traj_gt.speeds >= speed_threshold)[0]
    total_abnormal_step_rows = 0
    while len(abnormal_step_rows) > 0:
        to_delete_rows = np.unique(np.sort(np.concat([abnormal_step_rows,
                                                      abnormal_step_rows - 1,
                                                      abnormal_step_rows + 1])))[1:-1]
        traj_gt = _rebuilt(traj_gt, to_delete_rows)
        total_abnormal_step_rows += len(abnormal_step_rows)
        abnormal_step_rows = np.where(traj_gt.speeds >= speed_threshold)[0]
    return traj_gt, total_abnormal_step_rows


def calculate_APE(traj_est, traj_gt, est_offset=0):
    traj_est_copy = copy.deepcopy(traj_est)
    traj_est_copy.timestamps = traj_est_copy.timestamps + est_offset
    traj_ref = copy.deepcopy(traj_gt)
    traj_ref, traj_est_copy = sync.associate_trajectories(traj_ref, traj_est_copy, max_diff=0.05)
    ape_metric = metrics.APE(metrics.PoseRelation.point_distance)
    ape_metric.process_data((traj_ref, traj_est_copy))
    return ape_metric


def calculate_RE(traj_est, traj_gt, est_offset=0):
    traj_est_copy = copy.deepcopy(traj_est)
    traj_est_copy.timestamps = traj_est_copy.timestamps + est_offset
    traj_ref = copy.deepcopy(traj_gt)
    traj_ref, traj_est_copy = sync.associate_trajectories(traj_ref, traj_est_copy, max_diff=0.05)
    rpe_metric = metrics.RPE(pose_relation=metrics.PoseRelation.point_distance, delta=0.1,
                             delta_unit=metrics.Unit.meters, all_pairs=True)
    rpe_metric.process_data((traj_ref, traj_est_copy))
    return rpe_metric


def get_traj_from_gt(lever_arm_m, traj_gt):
    transform_matrix = np.eye(4, dtype=float)
    transform_matrix[:3, 3] = lever_arm_m
    traj_gt_xr = copy.deepcopy(traj_gt)
    traj_gt_xr.transform(t=transform_matrix, right_mul=True, propagate=False)
    return traj_gt_xr


# --------------------------------------------------------------------------- ExtrincsCalibration.ipynb
def align_trajectory(traj_ref, traj_est, offset):
    traj_est_aligned = copy.deepcopy(traj_est)
    traj_ref_aligned = copy.deepcopy(traj_ref)
    traj_ref_aligned, traj_est_aligned = sync.associate_trajectories(traj_ref_aligned, traj_est_aligned,
                                                                     max_diff=0.05, offset_2=offset)
    traj_est_aligned.align(traj_ref_aligned, correct_scale=False, correct_only_scale=False)
    return traj_ref_aligned, traj_est_aligned


def prepare_traj_pair(traj_gt, traj_xr, offset=0):
    traj_gt, _ = check_monotionic_increaseing(traj_gt)
    traj_gt, _ = check_gt_abnormal_traj(traj_gt, speed_threshold=2.75)
    traj_xr, _ = check_monotionic_increaseing(traj_xr, type="xr")
    return align_trajectory(traj_gt, traj_xr, offset=offset)


def perform_xyz_transform_ape(x, y, z, traj_pair_list, extrinsic_transform):
    transformation_matrix_test = copy.deepcopy(extrinsic_transform)
    transformation_matrix_test[0, 3] = x
    transformation_matrix_test[1, 3] = y
    transformation_matrix_test[2, 3] = z
    ape_list = []
    total_length = 0
    for traj_gt_cp, traj_xr_cp in traj_pair_list:
        traj_gt_align = copy.deepcopy(traj_gt_cp)
        traj_gt_align.transform(t=transformation_matrix_test, right_mul=True, propagate=False)
        traj_gt_align, traj_xr_cp = align_trajectory(traj_gt_align, traj_xr_cp, offset=0)
        ape_metric = calculate_APE(traj_xr_cp, traj_gt_align, est_offset=0)
        ape = ape_metric.get_statistic(metrics.StatisticsType.rmse)
        ape_list.append(ape * traj_gt_cp.num_poses)
        total_length += traj_gt_cp.num_poses
    return np.sum(ape_list) / total_length


# --------------------------------------------------------------------------- poseEvaluation.py
def find_align_regions(traj_est, speed_threshold=3, rescale_threshold=5000000):
    zero_indices = np.where(traj_est.speeds == 0.0)[0]
    lost_regions = []
    if len(zero_indices) > 0:
        start = zero_indices[0]
        end = zero_indices[0]
        for num in zero_indices[1:]:
            if num == end + 1:
                end = num
            else:
                if end - start > 1:
                    lost_regions.append([start, end])
                end = num
                start = num
    shift_checkpoints = np.where(traj_est.speeds > speed_threshold)[0]
    checkpoints = [0, traj_est.num_poses - 1]
    lost_checkpoints = []
    for lost_region in lost_regions:
        lost_checkpoints.append(lost_region[0])
        lost_checkpoints.append(lost_region[1])
    checkpoints = checkpoints + lost_checkpoints
    checkpoints = checkpoints + list(shift_checkpoints)
    checkpoints = sorted(set(checkpoints))
    aux_checkpoints = []
    aux_checkpoint = checkpoints[0]
    for checkpoint in checkpoints[1:]:
        while checkpoint - aux_checkpoint > rescale_threshold:
            aux_checkpoint += rescale_threshold
            aux_checkpoints.append(aux_checkpoint)
        aux_checkpoint = checkpoint
    checkpoints = sorted(set(checkpoints + aux_checkpoints))
    align_regions = []
    start = checkpoints[0]
    for checkpoint in checkpoints[1:]:
        if checkpoint - start <= 1:
            if start in lost_checkpoints and checkpoint in shift_checkpoints:
                start = checkpoint
            if start in shift_checkpoints and checkpoint in shift_checkpoints:
                pass
        else:
            align_regions.append([start, checkpoint])
            start = checkpoint
    return {"align_regions": align_regions, "lost_regions": lost_regions,
            "shift_checkpoints": shift_checkpoints, "aux_checkpoints": aux_checkpoints}


def load_trajectory(ref_file, est_file, max_diff=MAX_DIFF):
    """``PoseErrorEvaluator.load_trajectory`` -> ``(traj_ref, traj_est_aligned, n_failed_regions)``."""
    traj_est = file_interface.read_tum_trajectory_file(est_file)
    traj_ref = file_interface.read_tum_trajectory_file(ref_file)
    align_regions_dict = find_align_regions(traj_est)
    n_failed = 0
    if len(align_regions_dict["align_regions"]) > 0:
        xyz = traj_est.positions_xyz  # evo 1.38.1: traj_est._positions_xyz
        quat = traj_est.orientations_quat_wxyz  # evo 1.38.1: traj_est._orientations_quat_wxyz
        time = traj_est.timestamps
        subtrajectories = []
        for region in align_regions_dict["align_regions"]:
            xyz_sub = xyz[region[0]:region[1], :]
            xyz_sub[0, :] = xyz_sub[1, :]
            xyz_sub[-1, :] = xyz_sub[-2, :]
            quat_sub = quat[region[0]:region[1], :]
            quat_sub[0, :] = quat_sub[1, :]
            quat_sub[-1, :] = quat_sub[-2, :]
            time_sub = time[region[0]:region[1]]
            traj_sub = PoseTrajectory3D(xyz_sub, quat_sub, time_sub)
            try:
                traj_ref_copy = file_interface.read_tum_trajectory_file(ref_file)
                traj_ref_copy, traj_sub = sync.associate_trajectories(traj_ref_copy, traj_sub, max_diff=0.05)
                traj_sub.align(traj_ref_copy, correct_scale=True, correct_only_scale=False)
                subtrajectories.append(traj_sub)
            except Exception:
                n_failed += 1
                traj_ref_copy = file_interface.read_tum_trajectory_file(ref_file)
                # evo 1.38.1: max_diff is keyword-only
                traj_ref_sub, traj_sub = sync.associate_trajectories(traj_ref_copy, traj_sub, max_diff=max_diff)
                subtrajectories.append(traj_ref_sub)
        traj_est_aligned = core.trajectory.merge(subtrajectories)
        traj_ref, traj_est_aligned = sync.associate_trajectories(traj_ref, traj_est_aligned, max_diff=max_diff)
    else:
        traj_ref, traj_est_aligned = sync.associate_trajectories(traj_ref, traj_est, max_diff=max_diff)
    return traj_ref, traj_est_aligned, n_failed


def orb_scores(ref_file, est_file):
    """ORB3 of one recording as ``GenerateSLAMDataset.ipynb`` scores it: ``(APE mean, RPE mean)``, metres."""
    traj_ref, traj_est, _ = load_trajectory(ref_file, est_file)
    rpe = metrics.RPE(pose_relation=metrics.PoseRelation.point_distance, delta=0.1,
                      delta_unit=metrics.Unit.meters, all_pairs=True)
    rpe.process_data((traj_ref, traj_est))
    ape = metrics.APE(metrics.PoseRelation.point_distance)
    ape.process_data((traj_ref, traj_est))
    return float(np.mean(ape.error)), float(np.mean(rpe.error))


def headset_scores(gt_file, xr_traj, lever_arm_m, speed_threshold=6):
    """A headset of one recording: ``(APE mean, RPE mean)``, metres (see the module docstring for
    what is inferred). ``xr_traj`` is an evo PoseTrajectory3D of the right-handed device log."""
    traj_gt = file_interface.read_tum_trajectory_file(gt_file)
    traj_gt, _ = check_monotionic_increaseing(traj_gt)
    traj_gt, _ = check_gt_abnormal_traj(traj_gt, speed_threshold=speed_threshold)
    traj_xr, _ = check_monotionic_increaseing(xr_traj, type="xr")
    traj_gt_dev = get_traj_from_gt(lever_arm_m, traj_gt)
    traj_gt_dev, traj_xr = align_trajectory(traj_gt_dev, traj_xr, offset=0)
    ape = calculate_APE(traj_xr, traj_gt_dev)
    rpe = calculate_RE(traj_xr, traj_gt_dev)
    return float(np.mean(ape.error)), float(np.mean(rpe.error))
