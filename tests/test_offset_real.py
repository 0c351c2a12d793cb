"""Data-driven clock offset on the real Quest 2 / UR5e calibration run (through ``real_dir``).

Two pairs of the same run: the prepared CSVs (relative clocks, not synchronised) and the raw
Unity log (.NET ticks) against the ROS bag of the robot's tool pose (Unix seconds).
"""

import numpy as np
import pandas as pd
import pytest

from xrlab.sync.offset import estimate_time_offset
from xrlab.trajectory import Trajectory

pytestmark = pytest.mark.real

QUEST2 = "quest_head_trajectory/data/experiments/quest2"
DOTNET_UNIX_EPOCH_TICKS = 621355968000000000  # .NET ticks (100 ns since 0001-01-01) at 1970-01-01


def _csv_traj(path, suffix, name):
    df = pd.read_csv(path)  # quoted CSV, header t_<s>,x_<s>,...,qw_<s>
    cols = [f"{c}_{suffix}" for c in ("t", "x", "y", "z", "qx", "qy", "qz", "qw")]
    a = df[cols].to_numpy(dtype=np.float64)
    return Trajectory(a[:, 0], a[:, 1:4], a[:, 4:8], name=name)


@pytest.fixture(scope="module")
def csv_pair(real_dir):
    d = real_dir / QUEST2 / "hand_eye_calib_input_data"
    return _csv_traj(d / "calib_tool.csv", "tool", "tool1"), _csv_traj(d / "calib_unity.csv", "unity", "quest2")


def test_csv_pair_offset_is_stable_across_halves(csv_pair):
    ref, dev = csv_pair
    full = estimate_time_offset(ref, dev)
    assert full.method == "angular-speed-xcorr+rotation-fit"
    assert full.correlation_peak > 0.95  # a strong, single peak
    assert full.details["second_peak"] < 0.7 * full.correlation_peak
    assert full.uncertainty_s < 3e-3
    half = dev.timestamps[0] + dev.duration / 2
    first = estimate_time_offset(ref, dev.crop(None, half))
    second = estimate_time_offset(ref, dev.crop(half, None))
    assert abs(first.offset_s - second.offset_s) < 3e-3
    assert abs(first.offset_s - full.offset_s) < 3e-3
    assert abs(second.offset_s - full.offset_s) < 3e-3
    # the clocks are not synchronised: the offset is far from zero compared to its uncertainty
    assert abs(full.offset_s) > 20 * full.uncertainty_s
    # without the rotation-fit refinement the estimate is coarser but consistent
    coarse = estimate_time_offset(ref, dev, refine=False)
    assert abs(coarse.offset_s - full.offset_s) < 3 * coarse.uncertainty_s + 5e-3
    print(f"\ncalib_tool.csv vs calib_unity.csv: offset {full.offset_s * 1e3:.2f} +- {full.uncertainty_s * 1e3:.2f} ms "
          f"(halves {first.offset_s * 1e3:.2f}, {second.offset_s * 1e3:.2f} ms; r={full.correlation_peak:.3f})")


def _read_unity_ticks_log(path):
    """Raw Unity log: 16 comma-separated fields, no header; ticks_a is the pose time."""
    rows = []
    bad = 0
    with open(path) as fh:
        for line in fh:
            parts = line.strip().split(",")
            if len(parts) != 16:  # a partially written last line
                bad += 1
                continue
            rows.append(parts)
    ticks = np.array([int(r[0]) for r in rows], dtype=np.int64)
    vals = np.array([[float(v) for v in r[9:16]] for r in rows])
    # subtract in integers first: ticks ~6e17 do not fit a float64 exactly
    t = (ticks - DOTNET_UNIX_EPOCH_TICKS).astype(np.float64) * 1e-7
    order = np.argsort(t, kind="stable")
    t, vals = t[order], vals[order]
    keep = np.r_[True, np.diff(t) > 0]
    return Trajectory(t[keep], vals[keep, :3], vals[keep, 3:], name="quest2"), bad, int((~keep).sum())


def _read_bag(path, topic="/my_ur5e/endeffpos"):
    from rosbags.highlevel import AnyReader

    rows = []
    with AnyReader([path]) as reader:
        cons = [c for c in reader.connections if c.topic == topic]
        assert cons, f"{path}: no topic {topic}"
        for con, _, raw in reader.messages(connections=cons):
            m = reader.deserialize(raw, con.msgtype)
            p, q = m.pose.position, m.pose.orientation
            rows.append((m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, p.x, p.y, p.z, q.x, q.y, q.z, q.w))
    a = np.array(rows)
    return Trajectory(a[:, 0], a[:, 1:4], a[:, 4:8], name="tool1")


def test_raw_ticks_log_vs_ros_bag(real_dir, csv_pair):
    dev, bad, dup = _read_unity_ticks_log(real_dir / QUEST2 / "center_eye_data" / "calib.txt")
    ref = _read_bag(real_dir / QUEST2 / "tcp_bags" / "calib.bag")
    assert bad <= 1 and dup == 0
    res = estimate_time_offset(ref, dev, max_offset=10.0)
    assert res.correlation_peak > 0.95
    assert res.uncertainty_s < 3e-3
    # both clocks are Unix time, so the offset is small (well under a second) but not zero
    assert 0.05 < abs(res.offset_s) < 1.0
    # the search without a bound finds the same peak
    free = estimate_time_offset(ref, dev)
    assert abs(free.offset_s - res.offset_s) < 1e-3
    # the prepared CSVs put the tool on the Unity log's first tick: both pairs agree
    csv = estimate_time_offset(*csv_pair)
    shift = (ref.timestamps[0] - dev.timestamps[0]) - (csv_pair[0].timestamps[0] - csv_pair[1].timestamps[0])
    assert abs(shift) < 2e-3
    assert abs((res.offset_s - shift) - csv.offset_s) < 3e-3
    print(f"\ncalib.txt (ticks) vs calib.bag: offset {res.offset_s * 1e3:.2f} +- {res.uncertainty_s * 1e3:.2f} ms "
          f"(r={res.correlation_peak:.3f}); CSV pair {csv.offset_s * 1e3:.2f} ms, start shift {shift * 1e3:.2f} ms")
