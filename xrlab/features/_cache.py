"""On-disk cache of per-frame image features (npz; pyarrow is not a dependency).

One file per feature-settings hash, ``<cache_dir>/image-features-<hash>.npz``, holding

``keys``     (M,) str     one key per cached frame (see :func:`frame_key`)
``values``   (M, K) f8    the features, in ``columns`` order
``columns``  (K,) str
``settings`` () str       the settings as JSON, for humans

A frame's key is ``"<absolute path>|<size in bytes>|<mtime_ns>"`` (``key="stat"``, the default:
no extra I/O) or ``"<absolute path>|<blake2b of the bytes>"`` (``key="content"``: survives
``touch`` and copies, costs one extra read of each file); a stereo frame joins the left and right
keys with ``"||"``. A changed file gets a new key and is recomputed; its stale entry is dropped
when the cache is rewritten. Writes are atomic (temporary file + ``os.replace``), so a crash or
two concurrent writers leave a valid file (the last writer wins).
"""

from __future__ import annotations

import hashlib
import os
import tempfile
import warnings
from pathlib import Path

import numpy as np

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
    """Load, query and rewrite one cache file."""

    def __init__(self, cache_dir, settings):
        self.dir = Path(cache_dir)
        self.settings = settings
        self.columns = tuple(settings.columns)
        self.path = self.dir / f"image-features-{settings.key()}.npz"
        self._rows = {}
        self._values = np.empty((0, len(self.columns)))
        if self.path.exists():
            try:
                with np.load(self.path, allow_pickle=False) as z:
                    if tuple(z["columns"].tolist()) == self.columns:
                        self._values = np.asarray(z["values"], dtype=np.float64)
                        self._rows = {k: i for i, k in enumerate(z["keys"].tolist())}
            except (OSError, ValueError, KeyError) as exc:  # a corrupt cache is rebuilt, loudly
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

        Returns ``True`` on success, ``False`` (with a warning) when the directory is not writable.
        """
        keys = list(keys)
        fresh_paths = {_path_of(k) for k in keys}
        fresh = set(keys)
        keep = [(k, i) for k, i in self._rows.items() if k not in fresh and _path_of(k) not in fresh_paths]
        all_keys = [k for k, _ in keep] + keys
        old = self._values[[i for _, i in keep]] if keep else np.empty((0, len(self.columns)))
        all_values = np.vstack([old, np.asarray(values, dtype=np.float64).reshape(len(keys), -1)])
        try:
            self.dir.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=".npz", dir=self.dir)
            try:
                with os.fdopen(fd, "wb") as fh:
                    np.savez(fh, keys=np.array(all_keys, dtype=str), values=all_values,
                             columns=np.array(self.columns, dtype=str),
                             settings=np.array(repr(self.settings)))
                os.replace(tmp, self.path)
            except BaseException:
                if os.path.exists(tmp):
                    os.unlink(tmp)
                raise
        except OSError as exc:
            warnings.warn(f"feature cache not written ({self.path}: {exc}); features were computed "
                          "but will be recomputed next time", stacklevel=3)
            return False
        self._rows = {k: i for i, k in enumerate(all_keys)}
        self._values = all_values
        return True
