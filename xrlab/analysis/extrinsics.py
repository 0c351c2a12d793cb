"""The dataset's calibration file: per-device extrinsics used for scoring.

A testbed dataset carries one ``calibration.json`` at its root::

    {"source": "...", "devices": {"MQ3": {"extrinsic": [[4x4]], "lever_arm_m": [x, y, z],
                                          "lever_arm_translation_only_m": [x, y, z],
                                          "lever_arm_grid_m": [x, y, z],
                                          "time_offset_s": 0.0, ...}, ...}}

- ``extrinsic`` is ``T_MD``, the device frame's pose in the device's marker rigid-body frame
  (the full 6-DoF calibration), so the device-centred ground truth is
  ``T_W,marker(t) @ extrinsic``;
- ``lever_arm_translation_only_m`` is the authors' model (rotation fixed to identity,
  reference-testbed.md 3.6) fitted by xrlab's least squares, used by ``way="authors_fixed"``;
- ``lever_arm_grid_m`` is the same model found by the authors' own method, their 11^3 grid
  (:func:`xrlab.core.calib.grid.grid_search_authors`), used by ``way="authors"``: on a
  ``Calib_<Device>`` recording over the AVP's ranges of their notebook for the AVP, and for the
  other devices (whose ranges they picked by hand, +-1-1.5 cm around a guess) over ranges of the
  AVP's widths centred on the least-squares translation-only lever arm rounded to the
  centimetre (``grid_ranges_m`` in the entry); for their dataset, their published offsets;
- ``time_offset_s`` (``t_reference = t_device + offset``) is a constant clock correction if the
  calibration found one that holds for the whole dataset (usually 0: every recording is
  synchronised on its own).

For the authors' dataset the file holds their published offsets (:data:`xrlab.analysis.paper.AUTHORS_LEVER_ARMS_M`,
written by :func:`write_authors_calibration` when you call it). A dataset without the file is
calibrated by xrlab on its own ``Calib_<Device>`` recordings (:func:`calibrate_dataset`; for a
simulated dataset never the simulator's truth), and :func:`ensure_calibration` keeps that derived
calibration in xrlab's cache folder (:func:`xrlab.config.cache_dir`), keyed on the calibration
recordings and the xrlab source: the dataset folder is only read. :func:`write_calibration` writes
a ``calibration.json`` into a dataset, only when called (``xrlab study --write-calibration``).
Each derived entry also keeps what the calibration states about its own uncertainty (the lever
arm's covariance, degrees of freedom and 95 % region; the recording's clock offset, its standard
error and 95 % interval). :func:`truth_extrinsics` reads a simulated recording's true calibration
and clock offsets from its ``truth.json`` in the same form, for scoring with the truth
(``xrlab.analysis.study.score_dataset(..., truth=True)``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from xrlab import io
from xrlab.analysis import cache
from xrlab.analysis.jobs import map_jobs
from xrlab.analysis.paper import AUTHORS_LEVER_ARMS_M
from xrlab.core.associate import associate
from xrlab.core.calib import calibrate
from xrlab.core.calib.grid import AVP_RANGES_M, grid_search_authors, ranges_around
from xrlab.core.calib.closed_form import hand_eye_rotation, relative_rotation_vectors
from xrlab.core.hygiene import find_dropouts
from xrlab.core.rotations import pose_matrix
from xrlab.errors import FormatError, SyncError, XrlabError
from xrlab.io import discover
from xrlab.io.dataset import DEVICE_IDS, device_id

__all__ = [
    "CALIBRATION_FILE",
    "DERIVED_SOURCE",
    "DeviceExtrinsics",
    "read_calibration",
    "calibration_doc",
    "write_calibration",
    "authors_extrinsics",
    "truth_extrinsics",
    "TRUTH_SOURCE",
    "write_authors_calibration",
    "calibrate_dataset",
    "ensure_calibration",
    "calibration_inputs",
    "calibration_path",
    "orb_body_rotation",
]

CALIBRATION_FILE = "calibration.json"
#: what a refused calibration file's message tells the user to do
_FIX = "fix it or delete it to have it recomputed"
#: the ``source`` of a calibration xrlab derived from a dataset's ``Calib_<Device>`` recordings
DERIVED_SOURCE = "xrlab.core.calib on the dataset's Calib_<Device> recordings"



@dataclass
class DeviceExtrinsics:
    """One device's entry of the calibration file (see the module docstring for conventions)."""

    device: str
    extrinsic: np.ndarray
    lever_arm_translation_only_m: np.ndarray
    time_offset_s: float = 0.0
    info: dict = field(default_factory=dict)
    #: the authors' grid lever arm (m, marker frame), None when the entry has none
    lever_arm_grid_m: np.ndarray | None = None

    @property
    def lever_arm_m(self):
        """Translation of :attr:`extrinsic`: the device origin in the marker frame, metres."""
        return self.extrinsic[:3, 3].copy()

    @property
    def translation_only(self):
        """``[I | lever_arm_translation_only_m]``, the authors' model, as a 4x4."""
        return pose_matrix(t=self.lever_arm_translation_only_m)

    def to_dict(self):
        return {
            "extrinsic": np.asarray(self.extrinsic).tolist(),
            "lever_arm_m": self.lever_arm_m.tolist(),
            "lever_arm_translation_only_m": np.asarray(self.lever_arm_translation_only_m).tolist(),
            **({} if self.lever_arm_grid_m is None else {"lever_arm_grid_m": np.asarray(self.lever_arm_grid_m).tolist()}),
            "time_offset_s": float(self.time_offset_s),
            **self.info,
        }


def read_calibration(path_or_root):
    """Read ``calibration.json`` (or the one at a dataset root) -> ``(dict[device, DeviceExtrinsics], source)``.

    Raises
    ------
    FormatError
        Missing or unreadable file, not UTF-8, bad JSON, not the schema (an object whose ``devices``
        maps names to entries with a finite 4x4 ``extrinsic``, a 3-vector
        ``lever_arm_translation_only_m`` and numeric ``time_offset_s`` where given).
    """
    p = Path(path_or_root)
    if p.is_dir():
        p = p / CALIBRATION_FILE
    if not p.exists():
        raise FormatError(p, None, "no calibration file; run xrlab.analysis.extrinsics.calibrate_dataset(root) on a "
                                   "simulated dataset, or write_authors_calibration(root) for the authors' one")
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise FormatError(p, exc.lineno, f"not valid JSON: {exc.msg}; {_FIX}") from None
    except UnicodeDecodeError as exc:
        raise FormatError(p, None, f"not UTF-8 text (byte {exc.start}): not a calibration file; {_FIX}") from None
    except OSError as exc:
        raise FormatError(p, None, f"cannot read: {exc.strerror or exc}") from None
    return _parse_calibration(doc, p)


def _parse_calibration(doc, p):
    """``(extrinsics, source)`` of a calibration document (the parsed JSON of file ``p``).

    Raises a :class:`~xrlab.errors.FormatError` naming ``p``, the device and the offending value
    for anything that is not the schema (module docstring): no ``devices`` object (device entries
    at the top level are named), an entry that is not an object, a device named by its file-name
    prefix instead of its id, an ``extrinsic`` that is not a finite rigid 4x4, a
    ``lever_arm_translation_only_m`` that is not 3 finite numbers, a ``time_offset_s`` that is
    not a finite number of seconds.
    """
    if not isinstance(doc, dict) or not isinstance(doc.get("devices", {}), dict):
        got = _json_type(doc) if not isinstance(doc, dict) else f"'devices' a JSON {_json_type(doc['devices'])}"
        raise FormatError(p, None, 'expected a JSON object {"source": ..., "devices": {NAME: {"extrinsic": 4x4, ...}}}, '
                                   f"got {got}; {_FIX}")
    if "devices" not in doc:
        at_top = [k for k in doc if device_id(k)]
        where = (f"; {', '.join(map(repr, at_top))} at the top level: device entries go under \"devices\""
                 if at_top else "")
        raise FormatError(p, None, f'no "devices" object (keys: {", ".join(map(repr, doc)) or "none"}){where}; {_FIX}')
    out = {}
    for dev, entry in doc["devices"].items():
        X, t_only, offset = _parse_entry(dev, entry, p)
        info = {k: v for k, v in entry.items()
                if k not in ("extrinsic", "lever_arm_m", "lever_arm_translation_only_m", "time_offset_s", "lever_arm_grid_m")}
        out[dev] = DeviceExtrinsics(dev, X, t_only, offset, info, _grid_lever_arm(entry, t_only, dev, p))
    return out, str(doc.get("source", ""))


def _json_type(value):
    """The JSON name of a parsed value's type (``object``, ``array``, ``string``, ``number``...)."""
    if value is None:
        return "null"
    for kind, name in ((bool, "boolean"), (dict, "object"), (list, "array"), (str, "string"), ((int, float), "number")):
        if isinstance(value, kind):
            return name
    return type(value).__name__


def _shown(value, limit=80):
    text = json.dumps(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _parse_entry(dev, entry, p):
    """``(extrinsic 4x4, translation-only lever arm (3,), time offset s)`` of one device entry."""
    def bad(what):
        raise FormatError(p, None, f"device {dev!r}: {what}; {_FIX}")

    canonical = device_id(dev)
    if canonical is not None and canonical != dev:
        bad(f"name it by its device id {canonical!r}, as xrlab does (ids: {', '.join(sorted(set(DEVICE_IDS.values())))})")
    if not isinstance(entry, dict):
        bad(f'expected an object {{"extrinsic": 4x4, ...}}, got a JSON {_json_type(entry)}: {_shown(entry)}')
    if "extrinsic" not in entry:
        bad(f"no 'extrinsic' (a 4x4 list of lists: the device pose in its marker frame); keys: {sorted(entry)}")
    X = _numbers(entry["extrinsic"], (4, 4), "'extrinsic'", bad)
    R = X[:3, :3]
    if np.abs(X[3] - [0, 0, 0, 1]).max() > 1e-9 or np.abs(R.T @ R - np.eye(3)).max() > 1e-6 or np.linalg.det(R) < 0:
        bad(f"'extrinsic' is not a rigid transform (a rotation to 1e-6 and a last row 0 0 0 1): {_shown(entry['extrinsic'])}")
    t_only = X[:3, 3]
    if "lever_arm_translation_only_m" in entry:
        t_only = _numbers(entry["lever_arm_translation_only_m"], (3,), "'lever_arm_translation_only_m'", bad)
    offset = entry.get("time_offset_s", 0.0)
    if isinstance(offset, bool) or not isinstance(offset, (int, float)) or not np.isfinite(offset):
        bad(f"'time_offset_s' must be a finite number of seconds, got a JSON {_json_type(offset)}: {_shown(offset)}")
    return X, np.array(t_only, dtype=float), float(offset)


def _only_numbers(value):
    """Whether ``value`` is a JSON number or (nested) arrays of them only."""
    if isinstance(value, list):
        return all(_only_numbers(v) for v in value)
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _numbers(value, shape, name, bad):
    """``value`` as a finite float array of ``shape``, or ``bad(...)`` naming it and the value."""
    want = "x".join(map(str, shape)) if len(shape) > 1 else f"{shape[0]} numbers"
    try:
        if not _only_numbers(value):  # numpy would read "1.5" as 1.5: JSON strings are not numbers
            raise TypeError
        a = np.array(value, dtype=float)
    except (TypeError, ValueError):
        bad(f"{name} must be {want} of JSON numbers, got {_shown(value)}")
    if a.shape != shape:
        bad(f"{name} must be {want}, got a JSON {_json_type(value)} of shape {a.shape}: {_shown(value)}")
    if not np.isfinite(a).all():
        bad(f"{name} holds a non-finite number: {_shown(value)}")
    return a


def _grid_lever_arm(entry, t_only, dev, p):
    """An entry's ``lever_arm_grid_m`` (3 finite numbers) or None; the published offsets written
    before the key existed are the authors' grid result already."""
    grid = entry.get("lever_arm_grid_m")
    if grid is None:
        return np.asarray(t_only, float).copy() if entry.get("method") == _AUTHORS_METHOD else None

    def bad(what):
        raise FormatError(p, None, f"device {dev!r}: {what}; {_FIX}")

    return _numbers(grid, (3,), "'lever_arm_grid_m' (metres)", bad)


def calibration_doc(extrinsics, source):
    """The JSON document of a calibration (``calibration.json``'s content) from ``{device: DeviceExtrinsics}``."""
    return {"source": source, "convention": "extrinsic = T_marker_device; t_reference = t_device + time_offset_s",
            "devices": {d: e.to_dict() for d, e in sorted(extrinsics.items())}}


def write_calibration(root, extrinsics, source):
    """Write ``calibration.json`` at ``root`` from ``{device: DeviceExtrinsics}``; returns its path.

    This writes into the dataset folder: xrlab calls it only when asked to
    (``xrlab study --write-calibration``); derived calibrations otherwise stay in the cache.
    """
    p = Path(root) / CALIBRATION_FILE
    p.write_text(json.dumps(calibration_doc(extrinsics, source), indent=2) + "\n")
    return p


#: the ``source`` of the authors' published offsets
_AUTHORS_SOURCE = "authors' published offsets (reference-testbed.md 3.6)"
#: the ``method`` of their entries (their grid's results, published)
_AUTHORS_METHOD = "authors' grid search (published)"


def authors_extrinsics():
    """The authors' published lever arms (:data:`xrlab.analysis.paper.AUTHORS_LEVER_ARMS_M`,
    rotation identity, no time offset) as ``{device: DeviceExtrinsics}``, as the translation-only
    and the grid lever arm (they are their grid's results); ORB3's entry is the identity,
    relative to ``gt/gt_ORB.csv``, which already carries the RealSense lever arm."""
    ext = {d: DeviceExtrinsics(d, pose_matrix(t=t), np.asarray(t, float), 0.0, {"method": _AUTHORS_METHOD},
                               lever_arm_grid_m=np.asarray(t, float))
           for d, t in AUTHORS_LEVER_ARMS_M.items() if d != "ORB3"}
    ext["ORB3"] = DeviceExtrinsics("ORB3", np.eye(4), np.zeros(3), 0.0,
                                   {"method": "identity relative to gt_ORB.csv",
                                    "published_lever_arm_m": list(AUTHORS_LEVER_ARMS_M["ORB3"])},
                                   lever_arm_grid_m=np.zeros(3))
    return ext


#: the ``source`` of a calibration read from the simulator's truth (:func:`truth_extrinsics`)
TRUTH_SOURCE = "the simulator's truth.json of each recording (true extrinsics and clock offsets)"


def truth_extrinsics(truth_path, *, estimated=None):
    """The true calibration and clock offsets of one simulated recording, from its ``truth.json``.

    Parameters
    ----------
    truth_path : path
        A recording's ``truth.json`` (:attr:`xrlab.io.Recording.truth`).
    estimated : dict[str, DeviceExtrinsics], optional
        The dataset's estimated calibration (:func:`ensure_calibration`): ORB3's entry is taken
        from it when the truth has no RealSense rotation (and said so in the entry's ``method``).

    Returns
    -------
    dict[str, DeviceExtrinsics]
        Per device of the truth: ``extrinsic`` = ``T_marker_device_rh_axes`` (the extrinsic with
        the device's right-handed log axes, what :func:`xrlab.core.calib.calibrate` finds), and its
        lever arm also as ``lever_arm_translation_only_m`` and ``lever_arm_grid_m`` (the true lever
        arm replaces the authors' translation-only and grid ones); ``time_offset_s`` = the
        recording's true clock offset of the device (``truth.json``'s ``time_offset_s``;
        :data:`xrlab.core.conventions.TRUE_OFFSET`), which :func:`xrlab.analysis.study.prepare_pair`
        applies. ORB3 (a recording with the RealSense): ``extrinsic`` = the RealSense body
        ``T_marker_body`` relative to ``gt/gt_ORB.csv`` (the AVP markers times ``[I | the published
        ORB3 lever arm]``, as the simulator writes it), ``time_offset_s`` = ``orb_time_offset_s``
        (the error the end alignment of its stamps left).

    Raises
    ------
    FormatError
        The file cannot be read, is not JSON, or a device entry lacks ``T_marker_device_rh_axes``
        (a 4x4) or ``time_offset_s``.
    """
    p = Path(truth_path)
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise FormatError(p, None, f"cannot read the truth file: {exc}") from None
    except json.JSONDecodeError as exc:
        raise FormatError(p, exc.lineno, f"not valid JSON: {exc.msg}") from None
    fix = "a truth.json as xrlab.sim writes it (xrlab simulate --out DIR) is needed"

    def bad(what):
        raise FormatError(p, None, f"{what}; {fix}")

    devices = doc.get("devices") if isinstance(doc, dict) else None
    if not isinstance(devices, dict):
        bad('no "devices" object')
    out = {}
    for dev, d in devices.items():
        if not isinstance(d, dict):
            bad(f"device {dev!r}: expected an object, got a JSON {_json_type(d)}")
        X = _numbers(d.get("T_marker_device_rh_axes"), (4, 4), f"device {dev!r}: 'T_marker_device_rh_axes'", bad)
        offset = d.get("time_offset_s")
        if isinstance(offset, bool) or not isinstance(offset, (int, float)) or not np.isfinite(offset):
            bad(f"device {dev!r}: 'time_offset_s' must be a finite number of seconds, got {_shown(offset)}")
        out[dev] = DeviceExtrinsics(dev, X, X[:3, 3].copy(), float(offset),
                                    {"method": "truth.json: T_marker_device_rh_axes, time_offset_s", "truth": str(p)},
                                    lever_arm_grid_m=X[:3, 3].copy())
    rs = doc.get("realsense")
    if isinstance(rs, dict) and "T_marker_body" in rs:
        T_MB = _numbers(rs["T_marker_body"], (4, 4), "realsense 'T_marker_body'", bad)
        offset = rs.get("orb_time_offset_s", 0.0)
        if isinstance(offset, bool) or not isinstance(offset, (int, float)) or not np.isfinite(offset):
            bad(f"realsense 'orb_time_offset_s' must be a finite number of seconds, got {_shown(offset)}")
        X = np.linalg.inv(pose_matrix(t=AUTHORS_LEVER_ARMS_M["ORB3"])) @ T_MB
        out["ORB3"] = DeviceExtrinsics("ORB3", X, X[:3, 3].copy(), float(offset),
                                       {"method": "truth.json: realsense T_marker_body relative to gt_ORB.csv, "
                                                  "orb_time_offset_s", "truth": str(p)},
                                       lever_arm_grid_m=X[:3, 3].copy())
    elif estimated is not None and "ORB3" in estimated:
        e = estimated["ORB3"]
        out["ORB3"] = DeviceExtrinsics("ORB3", e.extrinsic, e.lever_arm_translation_only_m, e.time_offset_s,
                                       {**e.info, "method": "estimated (truth.json has no RealSense rotation): "
                                                            + str(e.info.get("method", ""))},
                                       lever_arm_grid_m=e.lever_arm_grid_m)
    return out


def write_authors_calibration(root):
    """Write :func:`authors_extrinsics` as the dataset's calibration file
    (``<root>/calibration.json``: a write into the dataset, done only when you call it)."""
    return write_calibration(root, authors_extrinsics(), _AUTHORS_SOURCE)


def _calibrate_one(rec_path, device, gt_path, dev_path, dev_format):
    """Full, translation-only and the authors' grid calibration of one Calib_<Device> recording
    (module level: picklable)."""
    raw = io.read(gt_path, format="vicon")
    dev = io.read(dev_path, format=dev_format)
    if dev.frame == "unity":
        dev = dev.in_frame("arkit")
    # motion-capture dropouts (zero or held poses, jumps) out of xrlab's calibrations, as the sound
    # way drops them from a scenario's ground truth; the authors' grid keeps its own speed rule
    dropouts = find_dropouts(raw)
    ref = dropouts.trajectory

    offset_start = "data-driven estimate (xrlab.core.offset), refined"
    try:
        # the recording is UDP-synchronised: a residual offset is milliseconds, so search +-0.5 s
        full = calibrate(ref, dev, rotation=True, time_offset="estimate", max_offset=0.5)
    except SyncError as exc:
        # too little rotation for the angular-speed correlation (a short or gentle run): the
        # recording is UDP-synchronised, so start from 0 and let the least squares refine it
        full = calibrate(ref, dev, rotation=True, time_offset=0.0, refine_time_offset=True)
        offset_start = f"0 (UDP-synchronised recording), refined; the data-driven start failed: {exc}"
    t_only = calibrate(ref, dev, rotation=False, time_offset=full.time_offset_s)
    info = {
        "method": "xrlab.core.calib.calibrate (hand-eye + generalised least squares) on " + Path(rec_path).parent.name,
        "time_offset_start": offset_start,
        "rotation_deg": float(full.rotation_deg),
        "residual_rmse_m": float(full.residual_rmse_m),
        "n_pairs": int(full.n_pairs),
        "recording_time_offset_s": float(full.time_offset_s),
        "translation_only_residual_rmse_m": float(t_only.residual_rmse_m),
        "reference_rows_dropped": {k: v for k, v in dropouts.counts.items() if v},
        **_stated_uncertainty(full),
    }
    t_only_m = np.asarray(t_only.extrinsic)[:3, 3]
    grid, grid_info = _authors_grid(ref, dev, device, t_only_m)
    info.update(grid_info)
    return DeviceExtrinsics(device, np.asarray(full.extrinsic), t_only_m, 0.0, info, lever_arm_grid_m=grid)


def _stated_uncertainty(cal):
    """What a full calibration states about its own uncertainty, as JSON values for its entry: the
    lever arm's covariance (m^2), its degrees of freedom and 95 % region
    (:meth:`xrlab.core.calib.Calibration.lever_arm_in_region`'s threshold and rule), and the
    recording's clock offset's standard error and 95 % interval (s): what
    :func:`xrlab.analysis.truth.calibration_against_truth` holds against the truth."""
    d = cal.to_dict()
    return {"lever_arm_std_m": d["std_errors"].get("lever_arm_m"),
            "lever_arm_covariance_m2": d.get("lever_arm_covariance_m2"),
            "lever_arm_dof": d.get("dof"),
            "lever_arm_region_95": d.get("lever_arm_region_95"),
            "recording_time_offset_std_s": d["std_errors"].get("time_offset_s"),
            "recording_time_offset_dof": d.get("time_offset_dof"),
            "recording_time_offset_interval_95_s": d.get("time_offset_interval_95_s")}


def _authors_grid(ref, dev, device, guess_m):
    """The authors' grid on one calibration run: their AVP ranges for the AVP, ranges of the same
    widths around ``guess_m`` rounded to the centimetre for the others (theirs were hand-picked)."""
    if device == "AVP":
        ranges, how = np.asarray(AVP_RANGES_M, float), "the authors' AVP ranges (ExtrincsCalibration.ipynb)"
    else:
        ranges = ranges_around(guess_m)
        how = ("the AVP's widths centred on the least-squares translation-only lever arm rounded to the cm "
               "(the authors picked these ranges by hand)")
    try:
        res = grid_search_authors(ref, dev, ranges=ranges)
    except XrlabError as exc:  # the other calibrations stand; the authors' way then says it used least squares
        return None, {"grid_ranges_m": ranges.tolist(), "grid_ranges": how, "grid_error": str(exc)}
    return res.lever_arm_m, {"grid_ranges_m": ranges.tolist(), "grid_ranges": how, "grid_rmse_m": float(res.rmse_m),
                             "grid_on_edge": bool(res.on_edge), "grid_notes": list(res.notes)}


def calibrate_dataset(root, *, executor=None, progress=True):
    """Calibrate every device that has a ``Calib_<Device>`` recording (nothing is written: see
    :func:`ensure_calibration` for the cached result, :func:`write_calibration` to write it).

    The time offset is estimated per calibration recording (and recorded in the entry as
    ``recording_time_offset_s``) but not carried over: each recording is synchronised on its own,
    so the file's ``time_offset_s`` is 0.

    ORB3 has no calibration recording of its own; its ground truth is ``gt/gt_ORB.csv``, which
    already carries the RealSense lever arm on the AVP's markers (translation only). The rotation
    between that frame and ORB-SLAM3's body frame matters for the relative-pose RPE of the
    ``sound`` way, so it is solved here from the scenario recordings pooled (the RealSense is
    rigid on the AVP, and the pooled motions turn about every axis): a hand-eye rotation
    (:func:`orb_body_rotation`), stored as the ORB3 entry's ``extrinsic`` = ``[R | 0]`` relative
    to ``gt_ORB.csv``. ``executor`` and ``progress`` are :func:`xrlab.analysis.jobs.map_jobs`'
    (one job per ``Calib_<Device>`` recording).

    Returns
    -------
    dict[str, DeviceExtrinsics]
    """
    found = discover(root)
    recs = [r for r in found if r.kind == "calibration"]
    if not recs:
        raise XrlabError(f"{root}: no Calib_<Device> recordings to calibrate from")
    jobs = []
    for r in recs:
        dev = r.device or (r.devices[0] if r.devices else None)
        if dev is None or dev not in r.device_files or dev not in r.gt_files:
            raise XrlabError(r.duplicate_reason(dev) or
                             f"{r.path}: calibration recording lacks a device log or its Vicon file")
        jobs.append((str(r.path), dev, str(r.gt_files[dev]), str(r.device_files[dev]), r.device_format(dev)))
    results = map_jobs(_calibrate_one, jobs, executor=executor, progress=progress, desc="calibrating")
    ext = {e.device: e for e in results}
    scen = [r for r in found if r.kind == "scenario" and "ORB3" in r.device_files and "ORB3" in r.gt_files]
    if scen:
        R, info = orb_body_rotation([(r.gt_files["ORB3"], r.device_files["ORB3"]) for r in scen])
        # the file travels with the dataset: name the skipped logs relative to its root
        info["skipped"] = [[_relative(p, root), msg] for p, msg in info["skipped"]]
        X = np.eye(4)
        X[:3, :3] = R
        ext["ORB3"] = DeviceExtrinsics("ORB3", X, np.zeros(3), 0.0, info, lever_arm_grid_m=np.zeros(3))
    return ext


def _relative(path, root):
    try:
        return Path(path).relative_to(root).as_posix()
    except ValueError:
        return str(path)


def orb_body_rotation(pairs, *, max_diff=0.02, per_recording=120):
    """Hand-eye rotation of ORB-SLAM3's body frame in the ``gt_ORB.csv`` frame, pooled over recordings.

    Parameters
    ----------
    pairs : list of (gt_path, orb_traj_path)
    max_diff : float
        Nearest-time association tolerance, seconds.
    per_recording : int
        Key frames per recording for the relative rotations.

    Returns
    -------
    R : ndarray (3, 3)
    info : dict
        ``method``, ``n_relative_rotations``, ``rms_deg`` (fit residual), ``recordings`` (used),
        ``skipped`` (``[orb_traj_path, reason]`` of the pairs that could not be associated).
    """
    alphas, betas, skipped = [], [], []
    for gt_path, orb_path in pairs:
        ref = io.read(gt_path, format="tum")
        est = io.read(orb_path, format="tum")
        try:
            r, e = associate(ref, est, max_diff=max_diff)
        except XrlabError as exc:
            skipped.append([str(orb_path), str(exc)])
            continue
        a, b = relative_rotation_vectors(r.rotation_matrices(), e.rotation_matrices(), n_keyframes=per_recording)
        alphas.append(a)
        betas.append(b)
    if not alphas or sum(len(a) for a in alphas) < 3:
        why = "; ".join(f"{p}: {msg}" for p, msg in skipped)
        raise XrlabError("too few ORB3 relative rotations to solve its body rotation"
                         + (f" (skipped: {why})" if why else ""))
    R, rms = hand_eye_rotation(np.concatenate(alphas), np.concatenate(betas))
    return R, {"method": "hand-eye rotation (Park) pooled over the scenario recordings; translation is in gt_ORB.csv",
               "n_relative_rotations": int(sum(len(a) for a in alphas)), "rms_deg": float(np.degrees(rms)),
               "recordings": len(alphas), "skipped": skipped}


def calibration_inputs(root):
    """The files :func:`calibrate_dataset` reads (the ``Calib_<Device>`` recordings' logs and the
    scenario recordings' ORB3 files), sorted: what a derived calibration is keyed on."""
    files = set()
    for r in discover(root):
        if r.kind == "calibration":
            files.update(r.gt_files.values())
            files.update(r.device_files.values())
        elif r.kind == "scenario" and "ORB3" in r.device_files and "ORB3" in r.gt_files:
            files.update((r.gt_files["ORB3"], r.device_files["ORB3"]))
    return sorted(files)


def _derived_entry(root, work):
    root = Path(root).resolve()
    path = cache.entry_path("calibration", {"root": str(root)}, ".json", work=work)
    stamp = {"format": cache.FORMAT, "root": str(root), "inputs": cache.files_fingerprint(calibration_inputs(root), root),
             "code": cache.package_hash()}
    return path, stamp


def calibration_path(root, *, work=None):
    """The file :func:`ensure_calibration` reads: the dataset's ``calibration.json`` when it has
    one, else the cache entry of its derived calibration (which may not exist yet)."""
    own = Path(root) / CALIBRATION_FILE
    return own if own.exists() else _derived_entry(root, work)[0]


def ensure_calibration(root, *, executor=None, progress=True, work=None):
    """The dataset's calibration -> ``(dict[device, DeviceExtrinsics], source)``.

    The dataset's own ``calibration.json`` when it has one (the authors' published offsets, or
    one you wrote); otherwise xrlab's calibration of its ``Calib_<Device>`` recordings
    (:func:`calibrate_dataset`), kept in the cache folder (``work``, else
    :func:`xrlab.config.cache_dir`) and recomputed when the calibration recordings (paths, sizes,
    modification times) or the xrlab source change, or when the entry cannot be read. The
    dataset folder is never written; an unwritable cache folder gives one
    :class:`~xrlab.errors.CacheWarning` and the calibration is returned uncached.
    ``executor`` and ``progress`` are :func:`xrlab.analysis.jobs.map_jobs`' (one job per device).
    """
    own = Path(root) / CALIBRATION_FILE
    if own.exists():
        return read_calibration(own)
    path, stamp = _derived_entry(root, work)
    doc, _reason = cache.load_json(path, stamp)
    if doc is not None:
        try:
            return _parse_calibration(doc, path)
        except FormatError:
            pass  # a damaged entry with a valid stamp: recompute, never trust
    ext = calibrate_dataset(root, executor=executor, progress=progress)
    cache.save_json(path, calibration_doc(ext, DERIVED_SOURCE), stamp)
    return _parse_calibration(calibration_doc(ext, DERIVED_SOURCE), path)
