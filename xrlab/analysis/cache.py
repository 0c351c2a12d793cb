"""xrlab's one on-disk cache: data-only entries, keyed on everything that shapes them.

Every cache of xrlab (the scored study, derived calibrations, image features) goes through
this module, so the rules hold everywhere:

- **Data only.** Entries are ``.npz`` files read with ``allow_pickle=False`` (numeric columns as
  arrays, text columns as integer codes plus a JSON list of their values) or JSON files. No
  format that can run code is ever written or read; old ``*.pkl`` entries are never opened.
- **Outside the data.** Entries live under :func:`xrlab.config.cache_dir` (``$XRLAB_CACHE``,
  ``$XDG_CACHE_HOME/xrlab``, ``~/.cache/xrlab``, or an explicit ``work=`` folder), never in a
  dataset folder.
- **Keyed on the content.** Each entry carries a *stamp* (a JSON dict: the input files'
  fingerprint, the arguments, :func:`package_hash` of the whole xrlab source); an entry whose
  stamp differs from the expected one, or that cannot be read, is recomputed and the reason is
  said (``"stale: code changed"``, ``"unreadable entry (...)"``).
- **Never losing work.** Writes are atomic (temporary file + ``os.replace``); a folder that
  cannot be written gives one :class:`CacheWarning` per folder and the result is returned
  uncached.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
import warnings
from pathlib import Path

import numpy as np

from xrlab.config import cache_dir
from xrlab.errors import CacheWarning, XrlabError

__all__ = [
    "FORMAT",
    "package_hash",
    "tree_fingerprint",
    "files_fingerprint",
    "entry_path",
    "work_dir",
    "stale_reason",
    "atomic_write",
    "save_json",
    "load_json",
    "save_frames",
    "load_frames",
    "load_npz",
]

#: version of the entry layout written by this module (part of every stamp)
FORMAT = 2


# --------------------------------------------------------------------------- keys
def package_hash(package_dir=None):
    """SHA-256 (hex, 16 characters) of every file of the xrlab package: relative paths and bytes
    of all ``.py`` and data files under ``xrlab/`` (``__pycache__`` left out), so any change to
    the code or its data files invalidates every cache entry."""
    base = Path(package_dir) if package_dir is not None else Path(__file__).resolve().parent
    h = hashlib.sha256()
    files = []
    for dirpath, dirnames, filenames in os.walk(base):
        dirnames[:] = sorted(d for d in dirnames if d != "__pycache__" and not d.startswith("."))
        files += [Path(dirpath) / f for f in filenames if not f.endswith((".pyc", ".pyo")) and not f.startswith(".")]
    for f in sorted(files, key=lambda p: p.relative_to(base).as_posix()):
        h.update(f.relative_to(base).as_posix().encode("utf-8", "surrogateescape") + b"\0")
        h.update(f.read_bytes())
        h.update(b"\0")
    return h.hexdigest()[:16]


def _stat_lines(entries):
    h = hashlib.sha256()
    for rel, size, mtime in sorted(entries):
        h.update(f"{rel}\0{size}\0{mtime}\n".encode("utf-8", "surrogateescape"))
    return h.hexdigest()


def tree_fingerprint(root):
    """``(SHA-256 over (relative path, size, mtime_ns) of every file under root, file count)``.

    Hidden entries (``.complete``, an old ``.xrlab-cache/``) and old feature caches
    (``*.xrlab-cache``) are left out: they are derived, not data.
    """
    root = Path(root)
    entries, stack = [], [root]
    while stack:
        d = stack.pop()
        with os.scandir(d) as it:
            for e in it:
                if e.name.startswith(".") or e.name.endswith(".xrlab-cache"):
                    continue
                if e.is_dir(follow_symlinks=False):
                    stack.append(Path(e.path))
                elif e.is_file():
                    st = e.stat()
                    entries.append((os.path.relpath(e.path, root), st.st_size, st.st_mtime_ns))
    return _stat_lines(entries), len(entries)


def files_fingerprint(paths, root=None):
    """SHA-256 over (path, size, mtime_ns) of the given files (paths relative to ``root`` when
    given); a missing file counts as ``(path, -1, -1)``."""
    entries = []
    for p in paths:
        p = Path(p)
        try:
            st = p.stat()
            size, mtime = st.st_size, st.st_mtime_ns
        except OSError:
            size, mtime = -1, -1
        rel = os.path.relpath(p, root) if root is not None else os.path.abspath(p)
        entries.append((rel, size, mtime))
    return _stat_lines(entries)


def entry_path(kind, name_parts, suffix, *, work=None):
    """``<cache dir>/<kind>/<sha256 of name_parts>[:16]<suffix>``: where one entry lives.

    ``name_parts`` (any JSON-able value: the dataset's absolute path, the arguments) picks the
    slot; the stamp inside the entry decides whether its content is still valid.
    """
    key = hashlib.sha256(json.dumps(name_parts, sort_keys=True, default=str).encode()).hexdigest()[:16]
    return cache_dir(work) / kind / f"{key}{suffix}"


def work_dir(path, *, option="--work"):
    """Check an explicit work folder: created when missing, refused (``XrlabError``) when it is a
    file or cannot be written. Returns it as a Path."""
    p = Path(path).expanduser()
    if p.exists() and not p.is_dir():
        raise XrlabError(f"{option} {p}: is a file, not a folder; give a folder for caches and derived files")
    try:
        p.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".xrlab-write-test-", dir=p)
        os.close(fd)
        os.unlink(tmp)
    except OSError as exc:
        raise XrlabError(f"{option} {p}: cannot write there ({exc.strerror or exc}); give a writable folder") from None
    return p


def stale_reason(old, new):
    """``"stale: a, b changed"`` naming the stamp keys whose values differ."""
    old = old if isinstance(old, dict) else {}
    changed = [k for k in new if old.get(k) != new[k]] + [k for k in old if k not in new]
    return "stale: " + ", ".join(changed) + " changed"


# --------------------------------------------------------------------------- writing
def atomic_write(path, write, *, what="cache entry"):
    """Write ``path`` through ``write(binary file)`` atomically; ``True`` on success.

    A folder that cannot be written (read-only, a file in the way) gives one
    :class:`CacheWarning` naming the folder and returns ``False``: the caller keeps its result.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=path.suffix, dir=path.parent)
        try:
            with os.fdopen(fd, "wb") as fh:
                write(fh)
            os.replace(tmp, path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise
    except OSError as exc:
        # the message names the folder, not the entry: Python shows a given warning once
        warnings.warn(CacheWarning(f"{what} not written: cannot write to {path.parent} "
                                   f"({exc.strerror or exc}); results are computed and returned "
                                   "but will be recomputed next time (set XRLAB_CACHE or --work "
                                   "to a writable folder)"), stacklevel=3)
        return False
    return True


# --------------------------------------------------------------------------- JSON values
_TAGS = ("__tuple__", "__items__", "__ndarray__", "__path__")


def _encode(x):
    """A JSON-able form of ``x`` that :func:`_decode` turns back into an equal value."""
    if x is None or isinstance(x, (bool, str)):
        return x
    if isinstance(x, np.generic):
        return _encode(x.item())
    if isinstance(x, (int, float)):
        return x
    if isinstance(x, tuple):
        return {"__tuple__": [_encode(v) for v in x]}
    if isinstance(x, list):
        return [_encode(v) for v in x]
    if isinstance(x, dict):
        if all(isinstance(k, str) for k in x) and not any(k in _TAGS for k in x):
            return {k: _encode(v) for k, v in x.items()}
        return {"__items__": [[_encode(k), _encode(v)] for k, v in x.items()]}
    if isinstance(x, np.ndarray) and x.dtype.kind in "biuf":
        return {"__ndarray__": x.tolist(), "dtype": x.dtype.str}
    if isinstance(x, os.PathLike):
        return {"__path__": os.fspath(x)}
    raise TypeError(f"cannot store a {type(x).__name__} in a data-only cache entry")


def _decode(x):
    if isinstance(x, list):
        return [_decode(v) for v in x]
    if isinstance(x, dict):
        if "__tuple__" in x:
            return tuple(_decode(v) for v in x["__tuple__"])
        if "__items__" in x:
            return {_hashable(_decode(k)): _decode(v) for k, v in x["__items__"]}
        if "__ndarray__" in x:
            return np.asarray(x["__ndarray__"], dtype=np.dtype(x["dtype"]))
        if "__path__" in x:
            return Path(x["__path__"])
        return {k: _decode(v) for k, v in x.items()}
    return x


def _hashable(k):
    return tuple(k) if isinstance(k, list) else k


def save_json(path, value, stamp):
    """Write ``{"stamp": stamp, "value": value}`` as JSON (atomic); ``True`` on success."""
    text = json.dumps({"stamp": stamp, "value": _encode(value)}, indent=1, sort_keys=False) + "\n"
    return atomic_write(path, lambda fh: fh.write(text.encode("utf-8")))


def load_json(path, stamp):
    """``(value, "")`` of a valid entry, else ``(None, reason)`` (missing, unreadable, stale)."""
    path = Path(path)
    if not path.is_file():
        return None, "no cache entry"
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
        if not isinstance(doc, dict) or "value" not in doc:
            raise ValueError("not a cache entry")
    except (OSError, ValueError) as exc:
        return None, f"unreadable entry ({type(exc).__name__}: {exc})"
    if doc.get("stamp") != stamp:
        return None, stale_reason(doc.get("stamp"), stamp)
    return _decode(doc["value"]), ""


# --------------------------------------------------------------------------- tables
def _encode_column(s, prefix, arrays):
    """Put one pandas column into ``arrays``; returns its JSON description."""
    import pandas as pd

    dtype = s.dtype
    if isinstance(dtype, np.dtype) and dtype.kind in "biufcmM":
        arrays[prefix] = s.to_numpy()
        return {"enc": "raw"}
    if isinstance(dtype, pd.CategoricalDtype):
        arrays[prefix] = s.cat.codes.to_numpy()
        return {"enc": "category", "categories": _encode(list(dtype.categories)), "ordered": bool(dtype.ordered)}
    # text, object and extension columns: integer codes + the distinct values as JSON
    values = s.to_numpy(dtype=object)
    codes, uniques = pd.factorize(values, use_na_sentinel=True)
    desc = {"enc": "codes", "dtype": str(dtype), "values": _encode(list(uniques))}
    missing = np.flatnonzero(codes < 0)
    if len(missing):  # keep None apart from NaN in object columns
        desc["none_at"] = [int(i) for i in missing if values[i] is None]
    arrays[prefix] = codes.astype(np.int32 if len(uniques) < 2**31 else np.int64)
    return desc


def _decode_column(desc, arr, n):
    import pandas as pd

    if desc["enc"] == "raw":
        return arr
    if desc["enc"] == "category":
        dt = pd.CategoricalDtype(_decode(desc["categories"]), ordered=desc["ordered"])
        return pd.Categorical.from_codes(arr, dtype=dt)
    uniques = _decode(desc["values"])
    table = np.empty(len(uniques) + 1, dtype=object)
    table[:-1] = uniques
    table[-1] = np.nan
    out = table[arr]
    for i in desc.get("none_at", ()):
        out[i] = None
    if desc["dtype"] == "object":
        return out
    return pd.array(out, dtype=desc["dtype"])


def save_frames(path, frames, stamp):
    """Write DataFrames (``{name: DataFrame}``, their ``attrs`` included) as one ``.npz`` entry.

    Returns ``True`` on success, ``False`` when the folder cannot be written (with a
    :class:`CacheWarning`) or a value cannot be stored as data (also a warning).
    """
    import pandas as pd

    arrays, meta = {}, {"stamp": stamp, "frames": {}}
    try:
        for name, df in frames.items():
            cols = []
            for i, col in enumerate(df.columns):
                cols.append({"name": _encode(col), **_encode_column(df[col], f"{name}/{i}", arrays)})
            if isinstance(df.index, pd.RangeIndex) and df.index.start == 0 and df.index.step == 1:
                index = None
            else:
                index = _encode_column(df.index.to_series(), f"{name}/index", arrays)
            meta["frames"][name] = {"n": len(df), "columns": cols, "index": index, "attrs": _encode(dict(df.attrs))}
        text = json.dumps(meta)
    except (TypeError, ValueError) as exc:
        warnings.warn(CacheWarning(f"cache entry {path} not written: {exc}"), stacklevel=2)
        return False
    arrays["__digest__"] = np.array(_digest(arrays))
    arrays["__meta__"] = np.array(text)
    return atomic_write(path, lambda fh: np.savez(fh, **arrays))


def _digest(arrays):
    """SHA-256 over the names, dtypes, shapes and bytes of the data arrays: an entry whose
    content was changed after it was written (or damaged in place) is recomputed."""
    h = hashlib.sha256()
    for name in sorted(k for k in arrays if not k.startswith("__")):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}\0{a.dtype.str}\0{a.shape}\0".encode())
        h.update(a.view(np.uint8).reshape(-1) if a.size else b"")
    return h.hexdigest()


def load_npz(path):
    """``np.load(path, allow_pickle=False)``: an npz whose members are data only."""
    return np.load(path, allow_pickle=False)


def load_frames(path, stamp):
    """``({name: DataFrame}, "")`` of a valid :func:`save_frames` entry, else ``(None, reason)``."""
    import pandas as pd

    path = Path(path)
    if not path.is_file():
        return None, "no cache entry"
    try:
        with load_npz(path) as z:
            meta = json.loads(str(z["__meta__"][()]))
            if meta.get("stamp") != stamp:
                return None, stale_reason(meta.get("stamp"), stamp)
            arrays = {k: z[k] for k in z.files if not k.startswith("__")}
            if _digest(arrays) != str(z["__digest__"][()]):
                raise ValueError("the content does not match the digest written with it")
            out = {}
            for name, fm in meta["frames"].items():
                n = int(fm["n"])
                data = {}
                for i, c in enumerate(fm["columns"]):
                    data[_decode(c["name"])] = _decode_column(c, arrays[f"{name}/{i}"], n)
                index = None if fm["index"] is None else _decode_column(fm["index"], arrays[f"{name}/index"], n)
                df = pd.DataFrame(data, index=index)
                if index is None:
                    df.index = pd.RangeIndex(n)
                if len(df) != n:
                    raise ValueError(f"frame {name!r}: {len(df)} rows, {n} expected")
                df.attrs = _decode(fm["attrs"])
                out[name] = df
    except Exception as exc:  # noqa: BLE001 - damage of any kind (zip, JSON, shapes): recompute, never trust
        return None, f"unreadable entry ({type(exc).__name__}: {exc})"
    return out, ""
