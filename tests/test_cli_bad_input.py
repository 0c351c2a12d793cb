"""Every ``xrlab`` sub-command refuses bad options and bad files with exit status 2, one message
naming the problem (``xrlab CMD: error: ...``) and no traceback.

The table is the test: one row ``("argv with {placeholders}", "expected substring")`` per bad
input. Placeholders name the files of the ``files`` fixture (good and bad ones, made once per
module). To cover a new sub-command or option, add rows to ``ROWS`` (in-process, fast),
``NO_DAC_ROWS`` (cases that need a file this process may not read or write: run in a child
process without root's DAC override) or ``SUBPROCESS_ROWS`` (run through ``python -m xrlab``, to
show that no traceback reaches a real terminal). ``test_every_subcommand_has_rows`` fails until
every sub-command that ``xrlab --help`` lists has at least one row.
"""

from __future__ import annotations

import json
import os
import shlex
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from xrlab.cli import build_parser, main

TUM = "".join(f"{t:.1f} {t % 3:.1f} {t % 2:.1f} {t % 5:.1f} 0 0 0 1\n" for t in range(1, 30))
EYE = [[1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, 0, 1.0, 0], [0, 0, 0, 1.0]]

# ------------------------------------------------------------------------------------- the table
ROWS = [
    # --- ape / rpe: options
    ("ape {good} {good} --max-diff nan", "argument --max-diff"),
    ("ape {good} {good} --max-diff -1", "argument --max-diff: must be >= 0"),
    ("ape {good} {good} --max-diff 0.0l", "argument --max-diff"),
    ("ape {good} {good} --offset nan", "argument --offset: must be a finite"),
    ("ape {good} {good} --offset inf", "argument --offset: must be a finite"),
    ("ape {good} {good} --offset 0_5", "argument --offset"),
    ("ape {good} {good} --align bogus", "argument --align: invalid choice"),
    ("ape {good} {good} --relation bogus", "argument --relation: invalid choice"),
    ("ape {good} {good} --ref-format bogus", "argument --ref-format: invalid choice"),
    ("ape {good} {good} --gravity-axis up", "argument --gravity-axis: invalid choice"),
    ("ape {good}", "required: EST"),
    ("rpe {good} {good} --delta inf", "argument --delta: must be a finite"),
    ("rpe {good} {good} --delta nan", "argument --delta: must be a finite"),
    ("rpe {good} {good} --delta 1e30", "no pose pairs"),
    ("rpe {good} {good} --delta -1", "argument --delta: must be > 0"),
    ("rpe {good} {good} --delta 0", "argument --delta: must be > 0"),
    ("rpe {good} {good} --delta 1.5", "argument --delta: a delta in frames"),
    ("rpe {good} {good} --delta one", "argument --delta"),
    ("rpe {good} {good} --delta 1 --delta-unit s --all-pairs --rel-delta-tol nan", "argument --rel-delta-tol"),
    ("rpe {good} {good} --rel-delta-tol -0.1", "argument --rel-delta-tol: must be >= 0"),
    ("rpe {good} {good} --delta-unit furlong", "argument --delta-unit: invalid choice"),
    ("rpe {good} {good} --delta 200 --delta-unit deg", "an angle delta must be within [0, 180"),
    ("ape {good} {good} --recall 0.05", "argument --recall: '0.05': give TRANSLATION_M,ROTATION_DEG"),
    ("ape {good} {good} --recall 0.05,nan", "argument --recall: '0.05,nan': both parts must be decimal"),
    ("ape {good} {good} --recall 0_5,5", "argument --recall: '0_5,5': both parts must be decimal"),
    ("ape {good} {good} --recall=-1,5", "argument --recall: '-1,5': the translation threshold must be > 0"),
    ("ape {good} {good} --recall 0,5", "the translation threshold must be > 0"),
    ("ape {good} {good} --recall 0.05,200", "the rotation threshold must be in (0, 180]"),
    ("ape {good} {aria_bad}", "lacks the pose columns"),
    # --- ape / rpe: files
    ("ape {good} {missing}", "argument EST: {missing}: not found"),
    ("ape {missing} {good}", "argument REF: {missing}: not found"),
    ("ape {good} {folder}", "folder"),
    ("ape {good} {empty}", "empty.txt: empty file"),
    ("ape {good} {binary}", "binary.txt"),
    ("ape {good} {nonutf8}", "nonutf8.txt"),
    ("ape {good} {truncated}", "truncated.txt"),
    ("ape {good} {header_only}", "header_only.txt"),
    ("rpe {empty} {good}", "empty.txt: empty file"),
    ("rpe {good} {binary}", "binary.txt"),
    # --- ape / rpe: handedness (positions and orientations mirrored together, or only one of them)
    ("ape {head} {head_mirrored}", "MIRRORED"),
    ("ape {head} {head_mirrored} --align se3", "--est-frame unity"),
    ("ape {head} {head_pos_mirrored}", "OPPOSITE HANDEDNESS"),
    ("ape {head} {head_pos_mirrored} --align se3", "OPPOSITE HANDEDNESS"),
    ("rpe {head} {head_rot_mirrored} --align sim3", "OPPOSITE HANDEDNESS"),
    ("ape {head} {head_pos_mirrored} --est-frame lefty", "argument --est-frame: invalid choice"),
    # --- calibrate
    ("calibrate {good} {good} --time-offset nan", "argument --time-offset"),
    ("calibrate {good} {good} --time-offset inf", "argument --time-offset"),
    ("calibrate {good} {good} --time-offset soon", "argument --time-offset: must be 'estimate' or seconds"),
    ("calibrate {good} {good} --dev-frame lefty", "argument --dev-frame: invalid choice"),
    ("calibrate {good} {good} --ref-format bogus", "argument --ref-format: invalid choice"),
    ("calibrate {good} {missing}", "argument DEV: {missing}: not found"),
    ("calibrate {good} {folder}", "folder"),
    ("calibrate {good} {empty}", "empty.txt: empty file"),
    ("calibrate {binary} {good}", "binary.txt"),
    # --- sync-server / sync-client
    ("sync-server --port 99999", "argument --port: must be >= 0 and <= 65535, got 99999"),
    ("sync-server --port -1", "argument --port"),
    ("sync-server --port http", "argument --port: must be an integer"),
    ("sync-server --device-port 70000", "argument --device-port"),
    ("sync-server --duration 0", "argument --duration: must be > 0"),
    ("sync-server --duration nan", "argument --duration"),
    ("sync-server --interval -0.1", "argument --interval"),
    ("sync-server --stop-repeats 0", "argument --stop-repeats: must be >= 1"),
    ("sync-server --max-clients 0", "argument --max-clients"),
    ("sync-server --client-ttl inf", "argument --client-ttl"),
    ("sync-server --run-for -1", "argument --run-for"),
    ("sync-server --logger 127.0.0.1:99999", "argument --logger: port"),
    ("sync-server --logger nowhere", "argument --logger: expected HOST:PORT"),
    ("sync-server --clock sundial", "argument --clock: invalid choice"),
    ("sync-server --bind 192.0.2.1 --port 0 --no-logger", "192.0.2.1"),  # TEST-NET-1: never this host's
    ("sync-client --server 127.0.0.1:99999", "argument --server: port"),
    ("sync-client --server localhost", "argument --server: expected HOST:PORT"),
    ("sync-client -n 0", "argument -n: must be >= 1"),
    ("sync-client -k -2", "argument -k"),
    ("sync-client --interval nan", "argument --interval"),
    ("sync-client --timeout 0", "argument --timeout: must be > 0"),
    ("sync-client --method sundial", "argument --method: invalid choice"),
    ("sync-client --bind 127.0.0.1:65536", "argument --bind: port"),
    # --- simulate
    ("simulate", "required: --out"),
    ("simulate --out {good}", "argument --out: {good}: exists and is not a folder"),
    ("simulate --out {good}/sub", "is a file"),
    ("simulate --out {tmp}/sim --duration 0", "argument --duration: must be > 0"),
    ("simulate --out {tmp}/sim --duration nan", "argument --duration"),
    ("simulate --out {tmp}/sim --duration 1e400", "argument --duration"),
    ("simulate --out {tmp}/sim --seed -1", "argument --seed: must be >= 0"),
    ("simulate --out {tmp}/sim --seed 1.5", "argument --seed: must be an integer"),
    ("simulate --out {tmp}/sim --jobs 0", "argument --jobs: give a number of worker processes (>= 1) or 'serial'"),
    ("simulate --out {tmp}/sim --jobs inline", "argument --jobs: give a number of worker processes"),
    ("simulate --out {tmp}/sim --scheduler tcp://127.0.0.1:8786", "unrecognized arguments: --scheduler"),
    ("simulate --out {tmp}/sim --frames all", "argument --frames: invalid choice"),
    ("simulate --out {tmp}/sim --group S3", "argument --group: invalid choice"),
    ("simulate --out {tmp}/sim --scenario Bogus --quiet", "argument --scenario: scenario 'Bogus'"),
    ("simulate --out {tmp}/sim --scenario Rotation_Nowhere_50", "argument --scenario"),
    # --- study
    ("study {dataset} --ways bogus", "argument --ways: unknown 'bogus'"),
    ("study {dataset} --ways ,", "argument --ways: empty"),
    ("study {missing}", "argument DIR: {missing}: not found"),
    ("study {good}", "argument DIR: {good}: is not a folder"),
    ("study {dataset} --jobs 0", "argument --jobs: give a number of worker processes (>= 1) or 'serial'"),
    ("study {dataset} --jobs 1.5", "argument --jobs: give a number of worker processes"),
    ("study {dataset} --inline", "unrecognized arguments: --inline"),
    ("study {dataset} --scheduler nowhere", "argument --scheduler: expected a dask.distributed scheduler address"),
    ("study {dataset} --scheduler tcp://host:99999", "argument --scheduler: expected a dask.distributed"),
    ("study {dataset} --jobs 2 --scheduler tcp://127.0.0.1:8786", "not allowed with argument"),
    ("study {cal_list} --jobs serial --no-progress", "calibration.json: expected a JSON object"),
    ("study {cal_bytes} --jobs serial --no-progress", "calibration.json: not UTF-8"),
    ("study {cal_schema} --jobs serial --no-progress",
     "calibration.json: device 'MQ3': 'extrinsic' must be 4x4, got a JSON array of shape (2, 2): [[1, 2], [3, 4]]"),
    ("study {cal_offset} --jobs serial --no-progress",
     "device 'MQ3': 'time_offset_s' must be a finite number of seconds, got a JSON string: \"soon\""),
    ("study {cal_json} --jobs serial --no-progress", "calibration.json:1: not valid JSON"),
    ("study {cal_empty} --jobs serial --no-progress", "calibration.json:1: not valid JSON"),
    ("study {cal_devices} --jobs serial --no-progress", "got 'devices' a JSON array"),
    # calibration.json entries of the wrong type: the device and the value, not "no calibration" later
    ("study {cal_number} --jobs serial --no-progress",
     "calibration.json: device 'MQ3': expected an object {{\"extrinsic\": 4x4, ...}}, got a JSON number: 0.05"),
    ("study {cal_string} --jobs serial --no-progress", "device 'MQ3': expected an object {{\"extrinsic\": 4x4, ...}}, got a "
                                                       "JSON string: \"0.024 0.074 -0.130\""),
    ("study {cal_array} --jobs serial --no-progress", "device 'MQ3': expected an object {{\"extrinsic\": 4x4, ...}}, got a "
                                                      "JSON array: [0.024, 0.074, -0.13]"),
    ("study {cal_flat} --jobs serial --no-progress", "device 'MQ3': 'extrinsic' must be 4x4, got a JSON array of shape (16,)"),
    ("study {cal_text} --jobs serial --no-progress", "device 'MQ3': 'extrinsic' must be 4x4 of JSON numbers, got \"eye(4)\""),
    ("study {cal_scaled} --jobs serial --no-progress", "device 'MQ3': 'extrinsic' is not a rigid transform"),
    ("study {cal_lever} --jobs serial --no-progress",
     "device 'MQ3': 'lever_arm_translation_only_m' must be 3 numbers, got a JSON array of shape (2,): [0.1, 0.2]"),
    ("study {cal_alias} --jobs serial --no-progress", "device 'MetaQuest3': name it by its device id 'MQ3'"),
    ("study {cal_top} --jobs serial --no-progress",
     "no \"devices\" object (keys: 'MQ3'); 'MQ3' at the top level: device entries go under \"devices\""),
    # one log per device per recording: a Calib_<Device> run with two logs stops the derived calibration
    ("study {dup_calib} --jobs serial --no-progress --work {tmp}/work",
     "2 device logs for MQ3 in xr/ (MetaQuest3_2025_02_20_17_05.csv, MetaQuest3_2025_02_20_17_30.csv)"),
    # --- reproduce (all refused before any notebook runs)
    ("reproduce --timeout nan", "argument --timeout"),
    ("reproduce --jobs 0", "argument --jobs: give a number of worker processes"),
    ("reproduce --jobs serial --scheduler tcp://127.0.0.1:8786", "not allowed with argument"),
    ("reproduce --scheduler 127.0.0.1", "argument --scheduler: expected a dask.distributed"),
    ("reproduce --timeout 0", "argument --timeout: must be > 0"),
    ("reproduce --seed -3", "argument --seed"),
    ("reproduce --notebooks {missing}", "argument --notebooks: {missing}: not found"),
    ("reproduce --notebooks {good}", "argument --notebooks: {good}: is not a folder"),
    ("reproduce --out {good}", "argument --out: {good}: exists and is not a folder"),
    ("reproduce --data {good}", "argument --data: {good}: is not a folder"),
    ("reproduce --data {good}/sub", "argument --data: {good}/sub: {good} is a file"),
    # --- the top level
    ("no-such-command", "invalid choice"),
    # --- drift (xrlab.cli.drift_cmd)
    ("drift {good} {good} --lengths 0,1", "positive"),
    ("drift {good} {good} --lengths 1,inf", "not a number"),
    ("drift {good} {good} --lengths 1,0_5", "not a number"),
    ("drift {good} {good} --lengths 1,abc", "not a number"),
    ("drift {good} {good} --lengths 1,1.0", "twice"),
    ("drift {good} {good} --step-frames 0", "positive integer"),
    ("drift {good} {good} --step-frames 2.5", "positive integer"),
    ("drift {good} {good} --method rpg --step-frames 3", "kitti only"),
    ("drift {good} {good} --method bogus", "argument --method: invalid choice"),
    ("drift {good} {good} --max-diff nan", "argument --max-diff"),
    ("drift {good} {missing}", "not found"),
    ("drift {good} {folder}", "folder"),
    ("drift {good} {good} --save-results {tmp}/r.json", "must end in .zip"),
    ("drift {good} {good} --plot-bounds 0,1", "give --save-plot"),
    ("drift {good} {good} --method sdm --tolerance 0", "argument --tolerance: must be > 0"),
    ("drift {good} {good} --method sdm --tolerance nan", "argument --tolerance: must be a finite"),
    ("drift {good} {good} --tolerance 0.01", "--tolerance applies to --method sdm only"),
    ("drift {good} {good} --method sdm --lengths 1,2", "--lengths does not apply to --method sdm"),
    ("drift {good} {good} --method sdm --step-frames 3", "--step-frames does not apply to --method sdm"),
    # --- res (xrlab.cli.res_cmd)
    ("res {good}", "not a zip"),
    ("res {missing}", "no such file"),
    ("res {folder}", "zip"),
    ("res {empty}", "zip"),
    ("res {binary}", "zip"),
    ("res {good} --trials bogus", "argument --trials: invalid choice"),
    ("res {good} --latex {tmp}/table.txt", "argument --latex: " + repr("{tmp}/table.txt") + ": the file name must end in .tex"),
    ("res {good} --statistic n", "argument --statistic: invalid choice"),
    # --- traj (xrlab.cli.traj_cmd)
    ("traj {good} --convert tum", "needs --out"),
    ("traj {good} --out {tmp}/o", "give --convert"),
    ("traj {good} --convert ply --out {tmp}/o", "invalid choice"),
    ("traj {good} --align se3", "give --ref"),
    ("traj {good} --gap-factor -1", "positive"),
    ("traj {good} --gap-factor nan", "gap-factor"),
    ("traj {good} --tf world", "PARENT,CHILD"),
    ("traj {good} --topic /pose", "is for bags"),
    ("traj {missing}", "not found"),
    ("traj {empty}", "{empty}"),
    ("traj {nonutf8}", "{nonutf8}"),
    ("traj {good} --convert tum --out {good}", "is a file"),

]

#: rows that need a file this process may not read or a folder it may not write: as root they run
#: in a child without CAP_DAC_OVERRIDE/CAP_DAC_READ_SEARCH (setpriv), else in-process
NO_DAC_ROWS = [
    ("ape {good} {secret}", "argument EST: {secret}: permission denied"),
    ("calibrate {secret} {good}", "argument REF: {secret}: permission denied"),
    ("rpe {good} {secret}", "permission denied"),
    ("study {locked_dir}", "permission denied"),
    ("simulate --out {readonly}/new --reduced --quiet", "argument --out: {readonly}/new: cannot write into"),
    ("simulate --out {readonly} --reduced --quiet", "cannot write into"),
    # --data is input: a read-only dataset is accepted (argparse converts --data first, then fails on --out)
    ("reproduce --data {readonly} --out {readonly}/reports", "argument --out: {readonly}/reports: cannot write"),
]

#: through `python -m xrlab`, as a user's terminal sees it
SUBPROCESS_ROWS = [
    ("rpe {good} {good} --delta inf", "argument --delta"),
    ("sync-server --port 99999", "argument --port"),
    ("study {cal_list} --jobs serial --no-progress", "calibration.json"),
    ("ape {good} {binary}", "binary.txt"),
    ("simulate --out {good}", "not a folder"),
    ("calibrate {good} {folder}", "folder"),
]


# ------------------------------------------------------------------------------------- fixtures
def _recording_root(path, calibration=None):
    """A dataset root that discovery accepts (one recording folder), with a calibration.json."""
    for sub in ("gt", "xr", "sensor"):
        (path / "S1_Rotation_Featurerich_50" / "data0" / sub).mkdir(parents=True)
    if calibration is not None:
        data = calibration if isinstance(calibration, bytes) else calibration.encode()
        (path / "calibration.json").write_bytes(data)
    return path


def _head_motion(n=900, rate=60.0):
    """t x y z qx qy qz qw of a head-like motion: +-0.8 m about a room, +-5 cm height (y up),
    yaw +-45 deg, pitch and roll a few degrees."""
    t = np.arange(n) / rate
    s = lambda f, ph, a: a * np.sin(2 * np.pi * f * t + ph)  # noqa: E731
    p = np.column_stack([s(0.11, 0, 0.8) + s(0.27, 1, 0.3), 1.6 + s(0.4, 2, 0.05), s(0.09, 3, 0.8) + s(0.2, 4, 0.2)])
    ypr = np.column_stack([s(0.13, 5, 0.8), s(0.31, 6, 0.2), s(0.23, 7, 0.08)])
    return np.column_stack([t, p, Rotation.from_euler("YXZ", ypr).as_quat()])


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("bad_input")
    f = {"tmp": str(d)}

    def put(name, data):
        p = d / name
        p.write_bytes(data if isinstance(data, bytes) else data.encode())
        f[name.split(".")[0]] = str(p)
        return p

    put("good.txt", TUM)
    put("empty.txt", b"")
    put("binary.txt", b"\x00\x01\x02\xff\xfe\x00 not text\n" * 4)
    first, _, rest = TUM.partition("\n")
    put("nonutf8.txt", (first + "\n").encode() + b"2.0 \xe9\xff 0 0 0 0 0 1\n" + rest.encode())  # latin-1 bytes
    put("truncated.txt", "1.0 0 0 0")  # cut inside its first line
    put("header_only.txt", "timestamp tx ty tz qx qy qz qw\n")
    put("aria_bad.csv", "tracking_timestamp_us,tx_world_device,ty_world_device\n1,2,3\n")  # an MPS header, no pose
    (d / "folder").mkdir()
    f["folder"] = str(d / "folder")
    f["missing"] = str(d / "does_not_exist.txt")
    secret = put("secret.txt", TUM)
    secret.chmod(0)
    (d / "locked_dir").mkdir()
    (d / "locked_dir").chmod(0)
    f["locked_dir"] = str(d / "locked_dir")
    (d / "readonly").mkdir()
    (d / "readonly").chmod(stat.S_IRUSR | stat.S_IXUSR | stat.S_IRGRP | stat.S_IXGRP)
    f["readonly"] = str(d / "readonly")
    head, M = _head_motion(), np.diag([1.0, 1.0, -1.0])
    R = Rotation.from_quat(head[:, 4:]).as_matrix()
    q_mirrored = Rotation.from_matrix(M @ R @ M).as_quat()
    for name, p, q in (("head", head[:, 1:4], head[:, 4:]), ("head_mirrored", head[:, 1:4] @ M, q_mirrored),
                       ("head_pos_mirrored", head[:, 1:4] @ M, head[:, 4:]),
                       ("head_rot_mirrored", head[:, 1:4], q_mirrored)):
        out = d / f"{name}.txt"
        np.savetxt(out, np.column_stack([head[:, 0], p, q]), fmt="%.9f")
        f[name] = str(out)
    entry = {"extrinsic": EYE, "time_offset_s": 0.0}
    roots = {
        "dataset": None,
        "cal_list": "[]",
        "cal_bytes": b"\xff\xfe\x00\x01\x89PNG\r\n",
        "cal_schema": json.dumps({"devices": {"MQ3": {"extrinsic": [[1, 2], [3, 4]]}}}),
        "cal_offset": json.dumps({"devices": {"MQ3": dict(entry, time_offset_s="soon")}}),
        "cal_number": json.dumps({"devices": {"MQ3": 0.05}}),
        "cal_string": json.dumps({"devices": {"MQ3": "0.024 0.074 -0.130"}}),
        "cal_array": json.dumps({"devices": {"MQ3": [0.024, 0.074, -0.130]}}),
        "cal_flat": json.dumps({"devices": {"MQ3": {"extrinsic": sum(EYE, [])}}}),
        "cal_text": json.dumps({"devices": {"MQ3": {"extrinsic": "eye(4)"}}}),
        "cal_scaled": json.dumps({"devices": {"MQ3": {"extrinsic": [[2.0, 0, 0, 0]] + EYE[1:]}}}),
        "cal_lever": json.dumps({"devices": {"MQ3": dict(entry, lever_arm_translation_only_m=[0.1, 0.2])}}),
        "cal_alias": json.dumps({"devices": {"MetaQuest3": entry}}),
        "cal_top": json.dumps({"MQ3": entry}),
        "cal_json": "{devices: }",
        "cal_empty": "",
        "cal_devices": json.dumps({"devices": [entry]}),
    }
    for name, cal in roots.items():
        f[name] = str(_recording_root(d / name, cal))
    dup = _recording_root(d / "dup_calib")
    for sub, names in (("gt", ["MetaQuest3_2025-02-20_17-05-00.csv"]),
                       ("xr", ["MetaQuest3_2025_02_20_17_05.csv", "MetaQuest3_2025_02_20_17_30.csv"])):
        (dup / "Calib_MetaQuest3" / "data0" / sub).mkdir(parents=True)
        for n in names:
            (dup / "Calib_MetaQuest3" / "data0" / sub / n).write_text(TUM)
    f["dup_calib"] = str(dup)
    yield f
    for p in (secret, d / "locked_dir", d / "readonly"):
        p.chmod(0o700)


def _argv(row, files):
    argv, expected = row
    return shlex.split(argv.format(**files)), expected.format(**files)


def _ids(rows):
    return [r[0] for r in rows]


def _check(code, err, expected, argv):
    assert code == 2, f"{argv}: exit {code}\n{err}"
    assert "Traceback" not in err, err
    assert "error:" in err, err
    assert expected.lower() in err.lower(), f"{argv}: expected {expected!r} in:\n{err}"


# ------------------------------------------------------------------------------------- tests
@pytest.mark.parametrize("row", ROWS, ids=_ids(ROWS))
def test_bad_input_is_refused_in_process(row, files, capsys):
    argv, expected = _argv(row, files)
    code = main(argv)
    _check(code, capsys.readouterr().err, expected, argv)


def _python_m_xrlab(argv, *, drop_dac=False, timeout=120):
    root = str(Path(__file__).resolve().parents[1])
    env = dict(os.environ, PYTHONPATH=root + os.pathsep + os.environ.get("PYTHONPATH", ""),
               MPLBACKEND="Agg", OPENBLAS_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "xrlab", *argv]
    if drop_dac:
        cmd = ["setpriv", "--bounding-set=-dac_override,-dac_read_search", *cmd]
    p = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=timeout)
    return p.returncode, p.stderr


@pytest.mark.parametrize("row", NO_DAC_ROWS, ids=_ids(NO_DAC_ROWS))
def test_unreadable_and_unwritable_paths_are_refused(row, files, capsys):
    argv, expected = _argv(row, files)
    if os.geteuid() != 0:
        code, err = main(argv), capsys.readouterr().err
    else:
        if shutil.which("setpriv") is None:
            pytest.skip("running as root and setpriv is absent: cannot make a file this process may not read")
        code, err = _python_m_xrlab(argv, drop_dac=True)
        if "Operation not permitted" in err and "setpriv" in err:
            pytest.skip(f"setpriv may not drop capabilities here: {err.strip()}")
    _check(code, err, expected, argv)


@pytest.mark.parametrize("row", SUBPROCESS_ROWS, ids=_ids(SUBPROCESS_ROWS))
def test_no_traceback_reaches_a_terminal(row, files):
    argv, expected = _argv(row, files)
    code, err = _python_m_xrlab(argv)
    _check(code, err, expected, argv)
    assert err.strip().splitlines()[-1].startswith(f"xrlab {argv[0]}: error:"), err


def _subcommands():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    return sorted(sub.choices)


@pytest.mark.parametrize("command", _subcommands())
def test_every_subcommand_refuses_an_unknown_option(command, capsys):
    code = main([command, "--no-such-option"])
    err = capsys.readouterr().err
    # argparse names the unknown option, or first the required arguments that are missing
    _check(code, err, "unrecognized arguments: --no-such-option" if "required" not in err else "required", command)


def test_every_subcommand_has_rows():
    covered = {shlex.split(r[0])[0] for r in ROWS + NO_DAC_ROWS + SUBPROCESS_ROWS}
    missing = [c for c in _subcommands() if c not in covered]
    assert not missing, f"add rows for {missing} to ROWS in {__file__}"


def test_help_and_version_exit_0(capsys):
    assert main(["--version"]) == 0
    for command in [None, *_subcommands()]:
        assert main([command, "--help"] if command else ["--help"]) == 0
    assert "Traceback" not in capsys.readouterr().err


def test_refused_simulate_creates_no_folder(files, capsys):
    out = Path(files["tmp"]) / "never_created"
    assert main(["simulate", "--out", str(out), "--scenario", "Bogus", "--quiet"]) == 2  # made it empty before
    assert not out.exists()


def test_handedness_fixes_named_in_the_refusals_work(files, capsys):
    # --est-frame unity converts a left-handed log (positions and orientations together): APE 0
    assert main(["ape", files["head"], files["head_mirrored"], "--est-frame", "unity", "--json"]) == 0
    out, err = capsys.readouterr()
    assert json.loads(out)["rmse"] < 1e-6 and "unity -> arkit" in err
    # evo's behaviour on request: scored as it is, a plausible-looking few centimetres
    assert main(["ape", files["head"], files["head_pos_mirrored"], "--align", "se3", "--no-handedness-check",
                 "--json"]) == 0
    assert 0.01 < json.loads(capsys.readouterr().out)["rmse"] < 0.2
    # the proper pair passes the check, aligned or not
    for extra in ([], ["--align", "sim3"]):
        assert main(["ape", files["head"], files["head"], "--json", *extra]) == 0
        assert json.loads(capsys.readouterr().out)["rmse"] < 1e-9
