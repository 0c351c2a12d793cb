"""The README's calibration accuracy claims (the Speed table's calibration rows), reproduced
deterministically and held to their printed digits.

The setting is ``benchmarks/bench_calib.py``'s (60 s run, 72 Hz device, the MQ3 lever arm with a
14 deg extrinsic rotation, clock offset 0.2373 s, seed 11: keep the two in step); the times
stay in the benchmark (``--check`` there), the accuracies are held here. Measured (the default
generalised least squares): lever-arm error 0.0302 mm and rotation error 0.00276 deg (full model,
offset given), 0.0303 mm / 0.00270 deg with the offset estimated (error -0.018 ms); the ordinary
least squares (``noise="white"``, the right model for this white-noise run) 0.0291 mm / 0.00152
deg; translation-only 0.0293 mm; APE on the grid's
objective 1.13482 mm at the least-squares solution, 1.31500 mm at the grid's best node (1.200 mm
from the truth). The README's digits leave 0.004 mm / 0.00003 deg / 0.0003 mm of room: any
change of the solver that moves them shows.
"""

import re

import numpy as np
import pytest

from xrlab.sim.calibration import MQ3_LEVER_ARM_M, rigid, simulate_calibration_run
from xrlab.core.calib import calibrate, grid_search_lever_arm
from xrlab.core.rotations import rotation_angle
from xrlab.testing.readme import assert_printed, row_with

SECTION = "Speed (measured here, 2 shared cores)"
#: benchmarks/bench_calib.py's run and grid
X = rigid((4.0, -12.0, 6.0), MQ3_LEVER_ARM_M)
OFFSET_S = 0.2373
RANGES = ((0.0153, 0.0353), (0.0648, 0.0848), (-0.1462, -0.1162))


@pytest.fixture(scope="module")
def run():
    return simulate_calibration_run(duration_s=60.0, dev_rate_hz=72.0, extrinsic=X, time_offset_s=OFFSET_S, seed=11)


def _grid_objective(run, lever_arm):
    """The grid's own objective at one lever arm (m): nearest association, SE(3) alignment, APE RMSE."""
    return grid_search_lever_arm(run.reference, run.device, ranges=[(v, v) for v in lever_arm], steps=1, offset=OFFSET_S,
                                 method="loop").rmse_m


def _rotation_error_deg(cal):
    return float(np.degrees(rotation_angle(cal.extrinsic[:3, :3].T @ X[:3, :3])))


def test_translation_only_and_grid_rows(run):
    row = row_with(SECTION, "lever-arm calibration, translation-only")
    m_lsq = re.fullmatch(r"[\d.]+ s, APE ([\d.]+) mm", row["xrlab"])
    m_grid = re.fullmatch(r"grid: [\d.]+ s, APE ([\d.]+) mm", row["baseline"])
    assert m_lsq and m_grid, f"README row changed shape: {row}"
    cal = calibrate(run.reference, run.device, rotation=False, time_offset=OFFSET_S)
    assert_printed(_grid_objective(run, cal.lever_arm_m) * 1e3, m_lsq.group(1), "least-squares APE (mm)")
    # the vectorised grid evaluates the loop's objective in closed form (equal to ~1e-13 m)
    grid = grid_search_lever_arm(run.reference, run.device, ranges=RANGES, offset=OFFSET_S, method="vectorised")
    assert_printed(grid.rmse_m * 1e3, m_grid.group(1), "grid APE (mm)")
    assert grid.rmse_m == pytest.approx(_grid_objective(run, grid.lever_arm_m), abs=1e-12)
    assert np.abs(grid.lever_arm_m - run.lever_arm_m).max() == pytest.approx(1.2e-3, abs=1e-9)  # a grid node
    assert np.abs(cal.lever_arm_m - run.lever_arm_m).max() < 0.035e-3


def test_full_model_row(run):
    row = row_with(SECTION, "full 6-DoF calibration")
    m = re.fullmatch(r"[\d.]+ s, lever arm error ([\d.]+) mm, rotation ([\d.]+)°", row["xrlab"])
    assert m, f"README row changed shape: {row}"
    for kw in (dict(time_offset=OFFSET_S), dict(time_offset="estimate")):
        cal = calibrate(run.reference, run.device, **kw)
        assert_printed(np.abs(cal.lever_arm_m - run.lever_arm_m).max() * 1e3, m.group(1), f"lever-arm error (mm), {kw}")
        assert_printed(_rotation_error_deg(cal), m.group(2), f"rotation error (deg), {kw}")
        if kw["time_offset"] == "estimate":
            assert abs(cal.time_offset_s - OFFSET_S) < 0.05e-3  # measured -0.018 ms
