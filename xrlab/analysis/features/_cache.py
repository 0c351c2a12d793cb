"""On-disk cache of per-frame image features, through :mod:`xrlab.analysis.cache` (data only: npz read
without pickle).

One file per feature-settings hash, ``<cache_dir>/image-features-<hash>.npz``, holding

``keys``     (M,) str     one key per cached frame (see :func:`frame_key`)
``values``   (M, K) f8    the features, in ``columns`` order
``columns``  (K,) str
``settings`` () str       the settings, for humans
``stamp``    () str       JSON: entry format, settings hash, columns and the xrlab source hash
                          (:func:`xrlab.analysis.cache.package_hash`); a file with another stamp is
                          discarded (its frames recomputed), and so is one that cannot be read

A frame's key is ``"<absolute path>|<size in bytes>|<mtime_ns>"`` (``key="stat"``, the default:
no extra I/O) or ``"<absolute path>|<blake2b of the bytes>"`` (``key="content"``: survives
``touch`` and copies, costs one extra read of each file); a stereo frame joins the left and right
keys with ``"||"``. A changed file gets a new key and is recomputed; its stale entry is dropped
when the cache is rewritten. Writes are atomic (:func:`xrlab.analysis.cache.atomic_write`), so a crash or
two concurrent writers leave a valid file (the last writer wins); an unwritable folder gives one
:class:`~xrlab.errors.CacheWarning` and the features are returned uncached.
"""

from __future__ import annotations

import hashlib
import json
import os
import warnings
from pathlib import Path

import numpy as np

from xrlab.analysis import cache as _cache

__all__ = ["frame_key", "FeatureCache"]


def frame_key(path, key="stat"):
    """The cache key of one image file (raises OSError when the file is missing)."""
    p = os.path.abspath(os.fspath(path))
    if key == "stat":
        st = os.stat(p)
        return f"{p}|{st.st_size}|{st.st_mtime_ns}"
    if key == "content":
        with open(p, "rb") as fh:
            return f"{p}|{hashlib.blake2b(fh.read(), digest_size=16).hexdigest()}"
    raise ValueError(f"cache key must be 'stat' or 'content', got {key!r}")


def _path_of(k):
    return k.split("|", 1)[0]


class FeatureCache:
    """Load, query and rewrite one cache file.

    ``reason`` is None when the file was used (or did not exist), else why it was discarded.
    """

    def __init__(self, cache_dir, settings):
        self.dir = Path(cache_dir)
        self.settings = settings
        self.columns = tuple(settings.columns)
        self.path = self.dir / f"image-features-{settings.key()}.npz"
        self.stamp = {"format": _cache.FORMAT, "settings": settings.key(), "columns": list(self.columns),
                      "code": _cache.package_hash()}
        self.reason = None
        self._rows = {}
        self._values = np.empty((0, len(self.columns)))
        if self.path.exists():
            try:
                with _cache.load_npz(self.path) as z:
                    old = json.loads(str(z["stamp"][()])) if "stamp" in z.files else None
                    if old != self.stamp:
                        self.reason = _cache.stale_reason(old, self.stamp)
                    else:
                        values = np.asarray(z["values"], dtype=np.float64)
                        keys = z["keys"].tolist()
                        if values.shape != (len(keys), len(self.columns)):
                            raise ValueError(f"values of shape {values.shape} for {len(keys)} keys")
                        self._values = values
                        self._rows = {k: i for i, k in enumerate(keys)}
            except Exception as exc:  # noqa: BLE001 - a damaged cache is rebuilt, loudly, never trusted
                self.reason = f"unreadable entry ({type(exc).__name__}: {exc})"
                warnings.warn(f"ignoring unreadable feature cache {self.path}: {exc}", stacklevel=3)

    def __len__(self):
        return len(self._rows)

    def get(self, keys):
        """``(hit mask (N,), values (N, K) with NaN rows for misses)``."""
        idx = np.array([self._rows.get(k, -1) for k in keys], dtype=np.intp)
        hit = idx >= 0
        out = np.full((len(keys), len(self.columns)), np.nan)
        out[hit] = self._values[idx[hit]]
        return hit, out

    def update(self, keys, values):
        """Add or replace entries and drop stale entries of the same files; rewrite the file.

        Returns ``True`` on success, ``False`` (with a :class:`~xrlab.errors.CacheWarning`) when
        the directory is not writable.
        """
        keys = list(keys)
        fresh_paths = {_path_of(k) for k in keys}
        fresh = set(keys)
        keep = [(k, i) for k, i in self._rows.items() if k not in fresh and _path_of(k) not in fresh_paths]
        all_keys = [k for k, _ in keep] + keys
        old = self._values[[i for _, i in keep]] if keep else np.empty((0, len(self.columns)))
        all_values = np.vstack([old, np.asarray(values, dtype=np.float64).reshape(len(keys), -1)])

        def write(fh):
            np.savez(fh, keys=np.array(all_keys, dtype=str), values=all_values,
                     columns=np.array(self.columns, dtype=str), settings=np.array(repr(self.settings)),
                     stamp=np.array(json.dumps(self.stamp)))

        if not _cache.atomic_write(self.path, write, what="feature cache"):
            return False
        self._rows = {k: i for i, k in enumerate(all_keys)}
        self._values = all_values
        return True
