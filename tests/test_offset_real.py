"""Data-driven clock offset on the real Quest 2 / UR5e calibration run (through ``real_dir``),
read with xrlab's own readers and held to the digits the README prints.

Two pairs of the same run: the prepared CSVs (relative clocks, not synchronised; read as
``csv``, named columns) and the raw Unity log (.NET ticks; ``unity-ticks``) against the ROS bag
of the robot's tool pose (Unix seconds; ``bag``). Every number of the README's row "same run,
raw Unity log (.NET ticks) vs the ROS bag" must be what the code gives to its last printed digit
(0.05 ms), tighter than the +-2 ms a real change would need to be caught.
"""

import re

import pytest

from xrlab import io
from xrlab.core.offset import estimate_time_offset
from xrlab.testing.readme import assert_printed, numbers, row_with

pytestmark = pytest.mark.real

QUEST2 = "quest_head_trajectory/data/experiments/quest2"


@pytest.fixture(scope="module")
def csv_pair(real_dir):
    d = real_dir / QUEST2 / "hand_eye_calib_input_data"
    ref, rep_ref = io.read_with_report(d / "calib_tool.csv", name="tool1")
    dev, rep_dev = io.read_with_report(d / "calib_unity.csv", name="quest2")
    # auto-detected as named-column CSVs; every data line kept
    assert (ref.meta["format"], dev.meta["format"]) == ("csv", "csv")
    assert (rep_ref.data_lines_kept, rep_ref.refused_total) == (7653, 0)
    assert (rep_dev.data_lines_kept, rep_dev.refused_total) == (16869, 0)
    return ref, dev


@pytest.fixture(scope="module")
def raw_pair(real_dir):
    dev, rep_dev = io.read_with_report(real_dir / QUEST2 / "center_eye_data" / "calib.txt", name="quest2")
    ref, rep_ref = io.read_with_report(real_dir / QUEST2 / "tcp_bags" / "calib.bag", name="tool1")
    assert (dev.meta["format"], ref.meta["format"]) == ("unity-ticks", "bag")
    # the Unity log's last line was cut mid-write: refused and counted, nothing else
    assert (rep_dev.data_lines_kept, rep_dev.refused_total) == (16869, 1)
    assert rep_dev.refused == {"truncated_last_line": 1}
    assert (rep_ref.data_lines_kept, rep_ref.refused_total) == (7653, 0)
    return ref, dev


def _claim():
    """(raw offset, raw +-, CSV offset, CSV +-, first half, second half), as printed (ms)."""
    text = row_with("On real recordings", "raw Unity log")["result"]
    m = re.fullmatch(r"clock offset (.+) ms ± (.+) ms \(the CSV pair: (.+) ± (.+) ms; halves (.+) and (.+) ms\)", text)
    assert m, f"README row changed shape: {text!r}"
    return [numbers(g)[0] for g in m.groups()]


def test_csv_pair_offset_is_stable_across_halves(csv_pair):
    _, _, off, se, h1, h2 = _claim()
    ref, dev = csv_pair
    full = estimate_time_offset(ref, dev)
    assert full.method == "angular-speed-xcorr+rotation-fit"
    half = dev.timestamps[0] + dev.duration / 2
    first = estimate_time_offset(ref, dev.crop(None, half))
    second = estimate_time_offset(ref, dev.crop(half, None))
    print(f"\ncalib_tool.csv vs calib_unity.csv: offset {full.offset_s * 1e3:.3f} +- {full.uncertainty_s * 1e3:.3f} ms "
          f"(halves {first.offset_s * 1e3:.3f}, {second.offset_s * 1e3:.3f} ms; r={full.correlation_peak:.4f})")
    assert_printed(full.offset_s * 1e3, off, "CSV-pair offset (ms)")
    assert_printed(full.uncertainty_s * 1e3, se, "CSV-pair offset uncertainty (ms)")
    assert_printed(first.offset_s * 1e3, h1, "first-half offset (ms)")
    assert_printed(second.offset_s * 1e3, h2, "second-half offset (ms)")
    # a strong, single peak (measured r = 0.9926, second peak 0.417)
    assert full.correlation_peak == pytest.approx(0.9926, abs=0.001)
    assert full.details["second_peak"] < 0.5 * full.correlation_peak
    # without the rotation-fit refinement: 257.5 +- 9.7 ms, consistent within its uncertainty
    coarse = estimate_time_offset(ref, dev, refine=False)
    assert coarse.offset_s * 1e3 == pytest.approx(257.48, abs=0.05)
    assert abs(coarse.offset_s - full.offset_s) < coarse.uncertainty_s


def test_raw_ticks_log_vs_ros_bag(raw_pair, csv_pair):
    off, se, csv_off, _, _, _ = _claim()
    ref, dev = raw_pair
    assert dev.meta["time_column"] == "ticks_b"  # ticks_a and ticks_b agree to 2 us on this log
    res = estimate_time_offset(ref, dev, max_offset=10.0)
    print(f"\ncalib.txt (ticks) vs calib.bag: offset {res.offset_s * 1e3:.3f} +- {res.uncertainty_s * 1e3:.3f} ms "
          f"(r={res.correlation_peak:.4f})")
    assert_printed(res.offset_s * 1e3, off, "raw log vs bag offset (ms)")
    assert_printed(res.uncertainty_s * 1e3, se, "raw log vs bag offset uncertainty (ms)")
    assert res.correlation_peak == pytest.approx(0.9926, abs=0.001)
    # the search without a bound finds the same peak
    free = estimate_time_offset(ref, dev)
    assert free.offset_s == pytest.approx(res.offset_s, abs=1e-9)
    # the prepared CSVs start the tool on the Unity log's first tick (to 0.30 ms): the raw pair's
    # offset, moved by that start shift, is the CSV pair's (measured 0.28 ms apart)
    csv_ref, csv_dev = csv_pair
    shift = (ref.timestamps[0] - dev.timestamps[0]) - (csv_ref.timestamps[0] - csv_dev.timestamps[0])
    assert shift * 1e3 == pytest.approx(-0.303, abs=0.01)
    csv = estimate_time_offset(csv_ref, csv_dev)
    assert_printed(csv.offset_s * 1e3, csv_off, "CSV-pair offset (ms)")
    assert abs((res.offset_s - shift) - csv.offset_s) < 0.5e-3
