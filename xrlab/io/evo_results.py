"""evo's result files (the ``.zip`` of ``evo_ape/evo_rpe --save_results``): write and read them.

A result zip written here is read by ``evo_res`` and ``evo.tools.file_interface.load_res_file``
next to evo's own, and :func:`load_results` reads evo's zips. The members are evo 1.38.1's:

==================================  ==========================================================
member                              content
==================================  ==========================================================
``info.json``                       ``title``, ``ref_name``, ``est_name``, ``label`` (evo's
                                    keys, evo's wording, so ``evo_res`` sees no title conflict
                                    between an xrlab run and an evo run of the same metric),
                                    plus flat ``xrlab_*`` keys (kind, relation, unit, alignment,
                                    delta...) that evo ignores
``stats.json``                      ``rmse mean median std min max sse`` (evo's seven; ``n`` is
                                    the length of ``error_array``)
``error_array.npy``                 the errors, in the metric's unit
``timestamps.npy``                  the estimate's stamps of each error (s; RPE: the end pose)
``seconds_from_start.npy``          ``timestamps - timestamps[0]`` of the estimate's poses
``distances.npy``                   path length of the estimate up to each error (m)
``distances_from_start.npy``        the same on the reference (m)
``alignment_transformation_sim3``   4x4 ``[[s R, t], [0, 1]]`` when the estimate was aligned
``<name>.tum``                      the associated (and aligned) reference and estimate
==================================  ==========================================================

For RPE, as evo does, the saved trajectories are reduced to pose 0 plus the pairs' end poses,
and the distances are those of the reduced trajectories (evo's ``reduce_to_ids`` then
``distances[1:]``).

Reading is defensive (a zip is input from elsewhere): only the members above (any ``.npy``
name, ``.npz`` of one array as old evo wrote, ``.tum``/``.kitti``) are accepted; names with
folders, ``..``, absolute paths or other suffixes, members over 512 MiB uncompressed, and
arrays that need pickle are refused with :class:`~xrlab.errors.FormatError` naming the member.
Only numpy, json and zipfile are used; nothing is unpickled.
"""

from __future__ import annotations

import io
import json
import re
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from xrlab.errors import FormatError, XrlabError
from xrlab.core.rotations import quat_from_matrix
from xrlab.core.trajectory import REPEATED_TIMESTAMPS_KEY, Trajectory
from xrlab.io._write import fmt_repr, open_for_write

__all__ = ["EvoResult", "save_results", "load_results", "EVO_STAT_KEYS", "evo_title"]

#: the statistics evo stores, in its order (``StatisticsType``)
EVO_STAT_KEYS = ("rmse", "mean", "median", "std", "min", "max", "sse")
#: xrlab relation -> evo's ``PoseRelation`` text
_EVO_RELATION = {"trans": "translation part", "angle_deg": "rotation angle in degrees",
                 "angle_rad": "rotation angle in radians", "full": "full transformation",
                 "point_distance": "point distance", "rot": "rotation part"}
#: xrlab delta unit -> evo's ``Unit`` text
_EVO_DELTA_UNIT = {"f": "frames", "m": "m", "s": "s", "deg": "deg", "rad": "rad"}
#: xrlab alignment -> the line evo adds to the title
_EVO_ALIGN = {"none": "(not aligned)", "se3": "(with SE(3) Umeyama alignment)",
              "sim3": "(with Sim(3) Umeyama alignment)", "scale": "(scale corrected)",
              "origin": "(with origin alignment)", "yaw": "(with yaw-only (4-DoF) alignment)"}
_MAX_MEMBER = 512 << 20  # bytes, uncompressed
_NAME = re.compile(r"[^/\\]+\.(json|npy|npz|tum|kitti)")


@dataclass
class EvoResult:
    """The content of one result zip (evo's ``Result``, without evo).

    Attributes
    ----------
    info : dict
        ``title``, ``ref_name``, ``est_name``, ``label`` and whatever else the writer put.
    stats : dict
        ``rmse, mean, median, std, min, max, sse`` (floats, in the unit of the label).
    arrays : dict of str -> ndarray
        ``error_array`` and, when present, ``timestamps``, ``seconds_from_start``, ``distances``,
        ``distances_from_start``, ``alignment_transformation_sim3``.
    trajectories : dict of str -> Trajectory
        The ``.tum`` members (seconds, metres, xyzw) and ``.kitti`` ones (time = frame index).
    source : str
        The file it was read from (empty when built in memory).
    """

    info: dict
    stats: dict
    arrays: dict = field(default_factory=dict)
    trajectories: dict = field(default_factory=dict)
    source: str = ""

    @property
    def errors(self):
        """``arrays["error_array"]`` (empty when absent)."""
        return np.asarray(self.arrays.get("error_array", np.zeros(0)), dtype=np.float64)

    @property
    def n(self):
        """Number of errors."""
        return int(self.errors.size)

    @property
    def label(self):
        """evo's axis label, e.g. ``"APE (m)"``."""
        return str(self.info.get("label", ""))


def evo_title(kind, relation, unit, *, align="none", delta=None, delta_unit="f", all_pairs=False):
    """The title evo gives the same metric (``str(metrics.APE)`` plus the alignment line)."""
    rel = _EVO_RELATION.get(relation, relation)
    unit_txt = unit or "unit-less"
    if kind == "rpe":
        d = int(delta) if delta_unit == "f" else delta
        title = (f"RPE w.r.t. {rel} ({unit_txt})\nfor delta = {d} ({_EVO_DELTA_UNIT.get(delta_unit, delta_unit)})"
                 + (" using all pairs" if all_pairs else " using consecutive pairs"))
    else:
        title = f"APE w.r.t. {rel} ({unit_txt})"
    return title + "\n" + _EVO_ALIGN.get(align, f"({align} alignment)")


def _npy_bytes(a):
    buf = io.BytesIO()
    np.save(buf, np.asarray(a), allow_pickle=False)
    return buf.getvalue()


def _tum_text(traj):
    a = np.column_stack([traj.timestamps, traj.positions, traj.orientations])
    return "".join(" ".join(r) + "\n" for r in fmt_repr(a))


def _member_stem(name, taken):
    # evo names the members after the trajectories; a topic like /a/b cannot be a zip member
    stem = re.sub(r"[^A-Za-z0-9._-]+", "_", str(name)).strip("._") or "trajectory"
    while stem in taken:
        stem += "_"
    taken.add(stem)
    return stem


def save_results(path, result, *, ref=None, est=None, alignment=None, title=None, extra_info=None):
    """Write ``result`` as an evo result zip.

    Parameters
    ----------
    path : str or os.PathLike
        The ``.zip`` to write (parent folders are created; an existing file is replaced).
    result : MetricResult
        From :func:`xrlab.core.metrics.ape` / :func:`~xrlab.core.metrics.rpe`, or any object with
        ``kind``, ``errors``, ``stats`` (evo's seven keys at least), ``info`` and
        ``timestamps_est``; ``pairs`` (K, 2) for RPE.
    ref, est : Trajectory, optional
        The associated (and aligned) trajectories the result was computed on; they give the
        distances and the ``.tum`` members. Without them only the errors and timestamps are saved.
    alignment : AlignmentResult, optional
        Saved as ``alignment_transformation_sim3``; its method goes in the title.
    title : str, optional
        Default: evo's title of the same metric (:func:`evo_title`).
    extra_info : dict, optional
        More flat ``info.json`` entries (str, number or bool values).

    Returns
    -------
    pathlib.Path
    """
    p = Path(path)
    if p.suffix.lower() != ".zip":
        raise XrlabError(f"{p}: a result file is a .zip (evo's format); name it {p.with_suffix('.zip').name}")
    missing = [k for k in EVO_STAT_KEYS if k not in result.stats]
    if missing:
        raise XrlabError(f"save_results: the result has no statistics {missing}")
    inf = dict(getattr(result, "info", {}) or {})
    kind = getattr(result, "kind", "metric")
    unit = inf.get("unit", "")
    method = getattr(alignment, "method", "none") if alignment is not None else "none"
    if title is None:
        title = evo_title(kind, inf.get("relation", ""), unit, align=method, delta=inf.get("delta"),
                          delta_unit=inf.get("delta_unit", "f"), all_pairs=bool(inf.get("all_pairs")))
    ref_name = inf.get("ref_name") or getattr(ref, "name", "") or "reference"
    est_name = inf.get("est_name") or getattr(est, "name", "") or "estimate"
    info = {"title": title, "ref_name": str(ref_name), "est_name": str(est_name),
            "label": f"{kind.upper()} ({unit or 'unit-less'})", "xrlab_kind": kind, "xrlab_alignment": method}
    for k, v in inf.items():
        if isinstance(v, (str, int, float, bool)) and k not in ("ref_name", "est_name"):
            info[f"xrlab_{k}"] = v
    for k, v in (extra_info or {}).items():
        if not isinstance(v, (str, int, float, bool)):
            raise XrlabError(f"save_results: extra_info[{k!r}] must be a str, number or bool, got {type(v).__name__}")
        info[k] = v
    stats = {k: float(result.stats[k]) for k in EVO_STAT_KEYS}
    arrays = {"error_array": np.asarray(result.errors, dtype=np.float64)}
    trajs = {}
    # evo's per-error trajectory members exist for APE (every pose) and RPE (the pairs' end poses);
    # any other result (drift segments) is stored as errors + timestamps only
    if ref is not None and est is not None and kind in ("ape", "rpe"):
        if kind == "rpe" and getattr(result, "pairs", None) is not None and np.ndim(result.pairs) == 2:
            ids = np.concatenate([[0], np.asarray(result.pairs)[:, 1]]).astype(np.int64)
            # evo: pose 0 (for plotting) + the pairs' end poses; values belong to [1:]
            r_red, e_red = _take(ref, ids), _take(est, ids)
            sel = slice(1, None)
        else:
            r_red, e_red, sel = ref, est, slice(None)
        t = e_red.timestamps
        arrays["seconds_from_start"] = (t - t[0])[sel] if len(t) else t
        arrays["timestamps"] = t[sel]
        arrays["distances_from_start"] = r_red.distances()[sel]
        arrays["distances"] = e_red.distances()[sel]
        taken = set()
        trajs[_member_stem(ref_name, taken)] = r_red
        trajs[_member_stem(est_name, taken)] = e_red
    else:
        arrays["timestamps"] = np.asarray(result.timestamps_est, dtype=np.float64)
    if alignment is not None:
        arrays["alignment_transformation_sim3"] = alignment.matrix
    p = open_for_write(p)
    with zipfile.ZipFile(p, "w", compression=zipfile.ZIP_DEFLATED) as z:
        z.writestr("info.json", json.dumps(info))
        z.writestr("stats.json", json.dumps(stats))
        for name, a in arrays.items():
            z.writestr(f"{name}.npy", _npy_bytes(a))
        for name, tr in trajs.items():
            z.writestr(f"{name}.tum", _tum_text(tr).encode("utf-8"))
    return p


def _take(traj, ids):
    # an RPE id list may repeat a pose (pose 0 is also an end pose when delta wraps); evo keeps it
    meta = dict(traj.meta)
    if len(ids) > 1 and np.any(np.diff(ids) <= 0):
        meta[REPEATED_TIMESTAMPS_KEY] = True
    return Trajectory(traj.timestamps[ids], traj.positions[ids], traj.orientations[ids], name=traj.name,
                      frame=traj.frame, meta=meta)


# ----------------------------------------------------------------------------------- reading
def _refuse(path, member, why):
    raise FormatError(Path(path), None, f"member {member!r}: {why}; not an evo result file, or damaged")


def _json_member(z, path, name):
    try:
        obj = json.loads(z.read(name).decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        _refuse(path, name, f"not JSON ({e})")
    if not isinstance(obj, dict):
        _refuse(path, name, f"must hold a JSON object, holds a {type(obj).__name__}")
    return obj


def _array_member(z, path, name):
    data = z.read(name)
    if not data.startswith((b"\x93NUMPY", b"PK\x03\x04")):  # np.load would try pickle on anything else
        _refuse(path, name, "not a numpy .npy/.npz (no magic bytes)")
    try:
        a = np.load(io.BytesIO(data), allow_pickle=False)
    except ValueError as e:  # object arrays need pickle: refused
        _refuse(path, name, f"an array that needs pickle or is unreadable ({e})")
    except Exception as e:
        _refuse(path, name, f"not a numpy .npy/.npz ({type(e).__name__}: {e})")
    if isinstance(a, np.lib.npyio.NpzFile):
        with a:
            keys = list(a.keys())
            if len(keys) != 1:
                _refuse(path, name, f"an .npz with {len(keys)} arrays (evo stores one per member)")
            a = a[keys[0]]
    if a.dtype.kind not in "biuf":
        _refuse(path, name, f"dtype {a.dtype} (numbers expected)")
    return a


def _traj_member(z, path, name):
    text = z.read(name).decode("utf-8", errors="strict")
    rows = [ln.split() for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    ncol = 8 if name.endswith(".tum") else 12
    try:
        a = np.array(rows, dtype=np.float64).reshape(-1, ncol)
    except ValueError:
        _refuse(path, name, f"not {ncol} numbers per line")
    stem = name.rsplit(".", 1)[0]
    try:
        if ncol == 8:
            # evo's RPE trajectories repeat pose 0 when it is also an end pose: allow it
            return Trajectory(a[:, 0], a[:, 1:4], a[:, 4:8], name=stem,
                              meta={REPEATED_TIMESTAMPS_KEY: True, "source": f"{path}:{name}"})
        M = a.reshape(-1, 3, 4)
        return Trajectory(np.arange(len(a), dtype=np.float64), M[:, :, 3], quat_from_matrix(M[:, :, :3]),
                          name=stem, meta={"time_is_index": True, "source": f"{path}:{name}"})
    except XrlabError as e:
        _refuse(path, name, str(e))


def load_results(path, *, trajectories=True):
    """Read an evo result zip (evo's own or one written by :func:`save_results`).

    Parameters
    ----------
    path : str or os.PathLike
    trajectories : bool
        Also read the ``.tum`` / ``.kitti`` members (default True).

    Returns
    -------
    EvoResult

    Raises
    ------
    FormatError
        Not a zip, no ``info.json``/``stats.json``, a member that is not one of evo's (name,
        suffix, size), an array that would need pickle, a statistic that is not a number.
    """
    p = Path(path)
    if not p.is_file():
        raise FormatError(p, None, "no such file (an evo result .zip expected)")
    try:
        z = zipfile.ZipFile(p)
    except (zipfile.BadZipFile, OSError) as e:
        raise FormatError(p, None, f"not a zip file ({e}); evo result files are .zip") from None
    with z:
        infos = z.infolist()
        names = [i.filename for i in infos]
        for i in infos:
            n = i.filename
            if i.is_dir() or not _NAME.fullmatch(n) or n in (".", "..") or ".." in n.split("/"):
                _refuse(p, n, "unexpected member (evo writes info.json, stats.json, <name>.npy, <name>.tum/.kitti "
                              "at the top level only)")
            if n.endswith(".json") and n not in ("info.json", "stats.json"):
                _refuse(p, n, "unexpected JSON member (only info.json and stats.json)")
            if i.file_size > _MAX_MEMBER:
                _refuse(p, n, f"{i.file_size} bytes uncompressed, over the {_MAX_MEMBER >> 20} MiB limit")
        if len(set(names)) != len(names):
            _refuse(p, sorted(n for n in names if names.count(n) > 1)[0], "appears twice")
        if not {"info.json", "stats.json"} <= set(names):
            raise FormatError(p, None, "no info.json / stats.json member: not an evo result file")
        info = _json_member(z, p, "info.json")
        stats = _json_member(z, p, "stats.json")
        for k, v in stats.items():
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                _refuse(p, "stats.json", f"statistic {k!r} is {v!r}, not a number")
        arrays = {n.rsplit(".", 1)[0]: _array_member(z, p, n) for n in names if n.endswith((".npy", ".npz"))}
        trajs = {}
        if trajectories:
            for n in names:
                if n.endswith((".tum", ".kitti")):
                    trajs[n.rsplit(".", 1)[0]] = _traj_member(z, p, n)
    return EvoResult(info=info, stats={k: float(v) for k, v in stats.items()}, arrays=arrays,
                     trajectories=trajs, source=str(p))
