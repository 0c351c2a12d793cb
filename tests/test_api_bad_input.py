"""The public Python API refuses bad arguments with xrlab's own errors (``XrlabError``, a
``ValueError``) whose message names the argument, never a raw ``TypeError``/``IndexError`` from
numpy or a silently accepted NaN.

One row per bad call: ``(id, call, expected substring)``, where ``call(traj)`` receives a valid
50-pose trajectory to misuse. Add rows for new public functions or arguments.
"""

from __future__ import annotations

import numpy as np
import pytest

import xrlab
from xrlab import Trajectory
from xrlab.core.align import align_piecewise, check_mirror
from xrlab.core.calib import CalibrationOptions, calibrate
from xrlab.errors import ArgumentError, XrlabError
from xrlab.core.metrics import rpe_pairs
from xrlab.analysis.extrinsics import read_calibration
from xrlab.analysis.study import SOUND, load_or_score, prepare_pair, score_dataset, way_differences
from xrlab.analysis.extrinsics import truth_extrinsics
from xrlab.analysis.truth import offsets_against_truth, overall_against_truth
from xrlab.core import authors
from xrlab.core.calib.grid import grid_search_authors, ranges_around
from xrlab.core.hygiene import DropoutLimits, find_dropouts
from xrlab.core.rotations import umeyama
from xrlab.io import discover
from xrlab.core.associate import associate_with_report
from xrlab.core.offset import OffsetSearch, estimate_time_offset
from xrlab.analysis.stats import bootstrap_ci
from xrlab.report import claims
from xrlab.core.consistency import nees
from xrlab.core.coverage import completion, recall
from xrlab.core.sdm import segment_drift_per_metre

Q1 = [0.0, 0.0, 0.0, 1.0]
EYE = np.eye(4).tolist()


def _calibration_file(doc):
    """A calibration.json holding ``doc`` (in a fresh temporary folder)."""
    import json
    import tempfile
    from pathlib import Path

    p = Path(tempfile.mkdtemp()) / "calibration.json"
    p.write_text(json.dumps(doc))
    return p


def _a_folder(name="", text=None):
    """A fresh temporary folder, or a file ``name`` holding ``text`` in one."""
    import tempfile
    from pathlib import Path

    d = Path(tempfile.mkdtemp())
    if not name:
        return d
    (d / name).write_text(text)
    return d / name


def _dataset_without_truth():
    """A dataset root with one scenario recording (a ground truth and a log) and no truth.json."""
    import tempfile
    from pathlib import Path

    d = Path(tempfile.mkdtemp()) / "S1_Rotation_Featurerich_50" / "data0"
    for sub, name in (("gt", "MetaQuest3_2025-02-20_14-00-00.csv"), ("xr", "MetaQuest3_2025_02_20_14_00.csv")):
        (d / sub).mkdir(parents=True)
        (d / sub / name).write_text("1 0 0 0 0 0 0 1\n")
    return d.parents[1]


def _two_logs_of_one_device():
    """A dataset root whose one recording has two MQ3 logs in xr/."""
    import tempfile
    from pathlib import Path

    d = Path(tempfile.mkdtemp()) / "S1_Rotation_Featurerich_50" / "data0"
    for sub, names in (("gt", ["MetaQuest3_2025-02-20_14-00-00.csv"]),
                       ("xr", ["MetaQuest3_2025_02_20_14_00.csv", "MetaQuest3_2025_02_20_14_30.csv"])):
        (d / sub).mkdir(parents=True)
        for n in names:
            (d / sub / n).write_text("1 0 0 0 0 0 0 1\n")
    return d.parent.parent


def _traj(n=50):
    rng = np.random.default_rng(0)
    return Trajectory(np.arange(n) * 0.1, rng.normal(size=(n, 3)).cumsum(axis=0), np.tile(Q1, (n, 1)), name="t")


ROWS = [
    # Trajectory
    ("Trajectory strings", lambda T: Trajectory("abc", "def", "ghi"), "must be numeric arrays"),
    ("Trajectory shape", lambda T: Trajectory(T.timestamps, np.zeros((3, 3)), T.orientations), "positions must be (50, 3)"),
    ("Trajectory nan time", lambda T: Trajectory(T.timestamps * np.nan, T.positions, T.orientations), "non-finite timestamps"),
    ("Trajectory[str]", lambda T: T["x"], "index"),
    ("Trajectory.transform 3x3", lambda T: T.transform(np.eye(3)), "4x4"),
    ("Trajectory.transform nan", lambda T: T.transform(np.full((4, 4), np.nan)), "4x4"),
    ("Trajectory.transform scale nan", lambda T: T.transform(np.eye(4), scale=np.nan), "scale"),
    ("Trajectory.transform scale str", lambda T: T.transform(np.eye(4), scale="2"), "scale"),
    ("Trajectory.in_frame", lambda T: T.in_frame("lefty"), "unknown frame convention"),
    ("Trajectory columns length", lambda T: T.replace(columns={"q": np.zeros(3)}), "first dimension"),
    ("Trajectory columns type", lambda T: T.replace(columns=[1.0]), "columns"),
    # completion, recall, SDM, NEES
    ("completion str", lambda T: completion("a", T), "ref"),
    ("completion max_diff nan", lambda T: completion(T, T, max_diff=np.nan), "max_diff"),
    ("completion gap_factor", lambda T: completion(T, T, gap_factor=0.5), "gap_factor"),
    ("recall thresholds", lambda T: recall(T, T, thresholds=[(np.nan, 5)]), "thresholds"),
    ("recall offset str", lambda T: recall(T, T, offset="1"), "offset"),
    ("sdm tolerance", lambda T: segment_drift_per_metre(T, T, tolerance_m=-0.01), "tolerance_m"),
    ("sdm unfinished", lambda T: segment_drift_per_metre(T, T, unfinished="no"), "unfinished"),
    ("nees no covariance", lambda T: nees(T, T), "no covariance"),
    ("nees confidence", lambda T: nees(T, T, confidence=1.5), "confidence"),
    # read
    ("read None", lambda T: xrlab.read(None), "path"),
    ("read int", lambda T: xrlab.read(3), "path"),
    ("read missing", lambda T: xrlab.read("/nonexistent/x.txt"), "/nonexistent/x.txt"),
    ("read format", lambda T: xrlab.read(__file__, format="bogus"), "format"),
    ("read_with_report None", lambda T: xrlab.read_with_report(None), "path"),
    # associate
    ("associate str", lambda T: xrlab.associate("a", T), "ref"),
    ("associate est None", lambda T: xrlab.associate(T, None), "est"),
    ("associate max_diff nan", lambda T: xrlab.associate(T, T, max_diff=np.nan), "max_diff"),
    ("associate max_diff str", lambda T: xrlab.associate(T, T, max_diff="0.01"), "max_diff"),
    ("associate max_diff <0", lambda T: xrlab.associate(T, T, max_diff=-1), "max_diff"),
    ("associate offset nan", lambda T: xrlab.associate(T, T, offset=np.nan), "offset"),
    ("associate offset inf", lambda T: xrlab.associate(T, T, offset=np.inf), "offset"),
    ("associate offset str", lambda T: xrlab.associate(T, T, offset="1"), "offset"),
    ("associate method", lambda T: xrlab.associate(T, T, method="bogus"), "method"),
    ("associate max_gap nan", lambda T: associate_with_report(T, T, max_gap=np.nan), "max_gap"),
    # align / check_mirror
    ("align str", lambda T: xrlab.align(T, "a"), "est"),
    ("align method", lambda T: xrlab.align(T, T, method=3), "alignment method"),
    ("align n_to_align", lambda T: xrlab.align(T, T, n_to_align=0), "n_to_align"),
    ("align n_to_align float", lambda T: xrlab.align(T, T, n_to_align=2.5), "n_to_align"),
    ("align gravity_axis", lambda T: xrlab.align(T, T, method="yaw", gravity_axis="up"), "gravity_axis"),
    ("align unequal", lambda T: xrlab.align(T[:10], T), "equal length"),
    ("align_piecewise str", lambda T: align_piecewise(T, "a"), "est"),
    ("check_mirror str", lambda T: check_mirror("a", T), "ref"),
    ("check_mirror max_pairs", lambda T: check_mirror(T, T, max_pairs=-1), "max_pairs"),
    ("check_mirror max_pairs nan", lambda T: check_mirror(T, T, max_pairs=np.nan), "max_pairs"),
    # ape / rpe
    ("ape str", lambda T: xrlab.ape("a", T), "ref"),
    ("ape None", lambda T: xrlab.ape(T, None), "est"),
    ("ape relation", lambda T: xrlab.ape(T, T, relation="bogus"), "relation"),
    ("ape unequal", lambda T: xrlab.ape(T, T[:10]), "equal length"),
    ("rpe delta nan", lambda T: xrlab.rpe(T, T, delta=np.nan), "delta"),
    ("rpe delta inf", lambda T: xrlab.rpe(T, T, delta=np.inf), "delta"),
    ("rpe delta 1e30", lambda T: xrlab.rpe(T, T, delta=1e30), "delta"),
    ("rpe delta str", lambda T: xrlab.rpe(T, T, delta="1"), "delta"),
    ("rpe delta -1", lambda T: xrlab.rpe(T, T, delta=-1, delta_unit="m"), "delta"),
    ("rpe delta 1.5 frames", lambda T: xrlab.rpe(T, T, delta=1.5), "delta"),
    ("rpe delta inf s", lambda T: xrlab.rpe(T, T, delta=np.inf, delta_unit="s"), "delta"),
    ("rpe delta_unit", lambda T: xrlab.rpe(T, T, delta=1, delta_unit="furlong"), "delta unit"),
    ("rpe rel_delta_tol nan", lambda T: xrlab.rpe(T, T, delta=0.5, delta_unit="m", all_pairs=True, rel_delta_tol=np.nan), "rel_delta_tol"),
    ("rpe rel_delta_tol <0", lambda T: xrlab.rpe(T, T, delta=0.5, delta_unit="m", all_pairs=True, rel_delta_tol=-1), "rel_delta_tol"),
    ("rpe rel_delta_tol str", lambda T: xrlab.rpe(T, T, delta=0.5, delta_unit="m", rel_delta_tol="x"), "rel_delta_tol"),
    ("rpe relation", lambda T: xrlab.rpe(T, T, relation="bogus"), "relation"),
    ("rpe_pairs delta nan", lambda T: rpe_pairs(T, np.nan), "delta"),
    # calibrate / estimate_time_offset
    ("calibrate str", lambda T: calibrate("a", T), "Trajectory"),
    ("calibrate time_offset nan", lambda T: calibrate(T, T, time_offset=np.nan), "time_offset"),
    ("calibrate time_offset str", lambda T: calibrate(T, T, time_offset="soon"), "time_offset"),
    ("calibrate robust_loss", lambda T: calibrate(T, T, options=CalibrationOptions(robust_loss="bogus")), "robust_loss"),
    ("estimate_time_offset str", lambda T: estimate_time_offset("a", T), "Trajectory"),
    ("estimate_time_offset grid_dt nan", lambda T: estimate_time_offset(T, T, search=OffsetSearch(grid_dt=np.nan)), "grid_dt"),
    ("estimate_time_offset grid_dt 0", lambda T: estimate_time_offset(T, T, search=OffsetSearch(grid_dt=0)), "grid_dt"),
    ("estimate_time_offset max_offset nan", lambda T: estimate_time_offset(T, T, max_offset=np.nan), "max_offset"),
    ("estimate_time_offset max_offset str", lambda T: estimate_time_offset(T, T, max_offset="1"), "max_offset"),
    ("estimate_time_offset max_offset pair", lambda T: estimate_time_offset(T, T, max_offset=(1, np.inf)), "max_offset"),
    ("estimate_time_offset n_boot", lambda T: estimate_time_offset(T, T, search=OffsetSearch(n_boot=-1)), "n_boot"),
    ("estimate_time_offset prior word", lambda T: estimate_time_offset(T, T, prior="soon"), "prior must be 'auto', None"),
    ("estimate_time_offset prior nan", lambda T: estimate_time_offset(T, T, prior=np.nan), "prior (seconds)"),
    ("estimate_time_offset prior window", lambda T: estimate_time_offset(T, T, search=OffsetSearch(prior_window_s=-1.0)),
     "prior_window_s"),
    ("CalibrationOptions noise", lambda T: CalibrationOptions(noise="pink"), "noise must be one of"),
    ("CalibrationOptions bin_s", lambda T: CalibrationOptions(bin_s=0), "bin_s must be positive"),
    # find_dropouts / DropoutLimits
    ("find_dropouts str", lambda T: find_dropouts("gt.csv"), "ref"),
    ("find_dropouts limits dict", lambda T: find_dropouts(T, limits={"max_speed_m_s": 3}), "limits"),
    ("DropoutLimits speed <0", lambda T: DropoutLimits(max_speed_m_s=-1), "max_speed_m_s"),
    ("DropoutLimits floor nan", lambda T: DropoutLimits(min_deviation_m=np.nan), "min_deviation_m"),
    ("DropoutLimits frozen 1", lambda T: DropoutLimits(min_frozen_samples=1), "min_frozen_samples"),
    # discover: one log per device per recording
    ("discover two logs strict", lambda T: discover(_two_logs_of_one_device(), strict=True),
     "2 device logs for MQ3 in xr/ (MetaQuest3_2025_02_20_14_00.csv, MetaQuest3_2025_02_20_14_30.csv)"),
    # read_calibration: entries of the wrong type, named with the device and the value
    ("read_calibration number", lambda T: read_calibration(_calibration_file({"devices": {"MQ3": 0.05}})),
     "device 'MQ3': expected an object"),
    ("read_calibration string", lambda T: read_calibration(_calibration_file({"devices": {"MQ3": "0.02 0.07 -0.13"}})),
     'got a JSON string: "0.02 0.07 -0.13"'),
    ("read_calibration list", lambda T: read_calibration(_calibration_file({"devices": {"MQ3": [0.02, 0.07]}})),
     "device 'MQ3': expected an object {\"extrinsic\": 4x4, ...}, got a JSON array: [0.02, 0.07]"),
    ("read_calibration shape", lambda T: read_calibration(_calibration_file({"devices": {"MQ3": {"extrinsic": EYE[:3]}}})),
     "device 'MQ3': 'extrinsic' must be 4x4, got a JSON array of shape (3, 4)"),
    ("read_calibration offset", lambda T: read_calibration(
        _calibration_file({"devices": {"MQ3": {"extrinsic": EYE, "time_offset_s": [0.1]}}})), "'time_offset_s'"),
    ("read_calibration alias", lambda T: read_calibration(_calibration_file({"devices": {"Hololens2": {"extrinsic": EYE}}})),
     "name it by its device id 'HL2'"),
    ("read_calibration top level", lambda T: read_calibration(_calibration_file({"MQ3": {"extrinsic": EYE}})),
     'no "devices" object'),
    ("prepare_pair no entry", lambda T: prepare_pair((T, T), "MQ3", {}, SOUND, where="S1_x"),
     "S1_x: no calibration for MQ3 in the dataset's calibration.json (it has no devices"),
    # score_dataset
    ("score_dataset None", lambda T: score_dataset(None), "root"),
    ("score_dataset missing", lambda T: score_dataset("/nonexistent"), "/nonexistent"),
    ("score_dataset ways", lambda T: score_dataset("/nonexistent", ways=["bogus"]), "ways"),
    ("score_dataset ways str", lambda T: score_dataset("/nonexistent", ways="authors"), "ways"),
    ("score_dataset truth str", lambda T: score_dataset("/nonexistent", truth="yes"), "truth: must be True, False"),
    ("load_or_score truth 'False'", lambda T: load_or_score("/nonexistent", truth="False"), "truth: must be True"),
    ("score_dataset truth without truth.json", lambda T: score_dataset(_dataset_without_truth(), truth=True),
     "needs the simulator's truth.json in every recording scored; 1 of 1 have none (S1_Rotation_Featurerich_50)"),
    ("load_or_score truth without truth.json", lambda T: load_or_score(_dataset_without_truth(), truth="offsets"),
     "1 of 1 have none"),
    # the simulator's truth
    ("truth_extrinsics not JSON", lambda T: truth_extrinsics(_a_folder("truth.json", "{")), "not valid JSON"),
    ("truth_extrinsics no devices", lambda T: truth_extrinsics(_a_folder("truth.json", "{}")), 'no "devices" object'),
    ("truth_extrinsics no extrinsic", lambda T: truth_extrinsics(_a_folder("truth.json", '{"devices": {"MQ3": {}}}')),
     "device 'MQ3': 'T_marker_device_rh_axes' must be 4x4"),
    ("truth_extrinsics offset str", lambda T: truth_extrinsics(_a_folder(
        "truth.json", '{"devices": {"MQ3": {"time_offset_s": "0.01", "T_marker_device_rh_axes": %s}}}' % EYE)),
     "'time_offset_s' must be a finite number of seconds"),
    ("offsets_against_truth kinds str", lambda T: offsets_against_truth(_a_folder(), kinds="scenario"), "kinds"),
    ("offsets_against_truth kinds bogus", lambda T: offsets_against_truth(_a_folder(), kinds=["bogus"]), "kinds"),
    ("offsets_against_truth n_boot", lambda T: offsets_against_truth(_a_folder(), n_boot=-1), "n_boot"),
    ("offsets_against_truth no truth", lambda T: offsets_against_truth(_dataset_without_truth()),
     "no scenario/calibration recording with a truth.json (1 found)"),
    ("overall_against_truth ways str", lambda T: overall_against_truth(None, None, ways="sound"), "ways"),
    # statistics and the claims ledger's verdicts
    ("bootstrap_ci no finite value", lambda T: bootstrap_ci([np.nan, np.inf]), "no finite values"),
    ("bootstrap_ci nan_policy", lambda T: bootstrap_ci([1.0, 2.0], nan_policy="drop"), "nan_policy"),
    ("bootstrap_ci block_len 0", lambda T: bootstrap_ci([1.0, 2.0], block_len=0), "block_len"),
    ("verdict_interval reversed", lambda T: claims.verdict_interval(1.0, 1.0, 1.2, 0.8), "low end is above"),
    ("verdict_interval str", lambda T: claims.verdict_interval(1.0, 1.0, "low", "high"), "must be numbers"),
    ("verdict_interval tolerance", lambda T: claims.verdict_interval(1.0, 1.0, 0.9, 1.1, tolerance=-1), "tolerance"),
    ("verdict_span empty", lambda T: claims.verdict_span(), "no verdict"),
    ("way_differences ways str", lambda T: way_differences(None, ways="authors"), "ways"),
    # the authors' rules (xrlab.core.authors), their grid
    ("drop_non_increasing str", lambda T: authors.drop_non_increasing("a"), "traj"),
    ("drop_fast_steps speed nan", lambda T: authors.drop_fast_steps(T, np.nan), "speed_threshold"),
    ("drop_fast_steps speed 0", lambda T: authors.drop_fast_steps(T, 0), "speed_threshold"),
    ("find_align_regions str", lambda T: authors.find_align_regions("a"), "est"),
    ("find_align_regions jump_speed str", lambda T: authors.find_align_regions(T, jump_speed="3"), "jump_speed"),
    ("find_align_regions rescale 0", lambda T: authors.find_align_regions(T, rescale_threshold=0), "rescale_threshold"),
    ("align_regions_sim3 ref str", lambda T: authors.align_regions_sim3("a", T), "ref"),
    ("align_regions_sim3 max_diff nan", lambda T: authors.align_regions_sim3(T, T, max_diff=np.nan), "max_diff"),
    ("umeyama rank_test", lambda T: umeyama(T.positions, T.positions, rank_test="loose"), "rank_test"),
    ("ranges_around nan", lambda T: ranges_around([np.nan, 0, 0]), "ranges_around"),
    ("grid_search_authors str", lambda T: grid_search_authors("a", T), "traj"),
]


@pytest.mark.parametrize("row", ROWS, ids=[r[0] for r in ROWS])
def test_bad_argument_raises_a_typed_xrlab_error(row):
    _, call, expected = row
    with pytest.raises(XrlabError) as ei:
        call(_traj())
    assert isinstance(ei.value, ValueError)
    assert expected.lower() in str(ei.value).lower(), str(ei.value)


def test_every_xrlab_error_is_a_value_error_and_argument_error_names_the_argument():
    for name in xrlab.errors.__all__:
        cls = getattr(xrlab.errors, name)
        if issubclass(cls, Warning):  # CacheWarning: a warning, never raised
            assert not issubclass(cls, XrlabError), name
            continue
        assert issubclass(cls, XrlabError) and issubclass(cls, ValueError), name
    # every exception class of the package is in errors.py (none defined elsewhere)
    import ast
    import pathlib

    pkg = pathlib.Path(xrlab.__file__).parent
    elsewhere = [f"{p.relative_to(pkg)}: {n.name}" for p in pkg.rglob("*.py") if p.name != "errors.py"
                 for n in ast.walk(ast.parse(p.read_text(encoding="utf-8")))
                 if isinstance(n, ast.ClassDef) and n.name.endswith(("Error", "Exception", "Warning"))]
    assert elsewhere == []
    err = ArgumentError("max_diff", "must be >= 0, got -1")
    assert err.argument == "max_diff" and str(err) == "max_diff: must be >= 0, got -1"
    import pickle

    back = pickle.loads(pickle.dumps(err))  # crosses a process pool intact
    assert type(back) is ArgumentError and back.argument == "max_diff" and str(back) == str(err)


def test_valid_edge_values_are_still_accepted():
    T = _traj()
    assert len(xrlab.rpe(T, T, delta=np.int64(2)).pairs) > 0
    assert len(xrlab.rpe(T, T, delta=2.0).pairs) > 0  # a whole float is a frame count
    assert xrlab.associate(T, T, max_diff=0, offset=np.float32(0.0))[0] is not None
    assert len(T[np.arange(3)]) == 3 and len(T[T.timestamps > 1.0]) > 0
    with pytest.raises(IndexError):  # an int out of range stays an IndexError (iteration protocol)
        T[len(T)]
