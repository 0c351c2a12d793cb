"""Image features of many frames: chunked, cached, on any executor (:mod:`xrlab.analysis.jobs`).

See :mod:`xrlab.analysis.features.image` for the feature definitions. The frames are computed in
chunks by :func:`xrlab.analysis.jobs.map_jobs`; ``executor=`` is its argument (``"serial"``, an
int, any ``concurrent.futures.Executor``, a ``dask.distributed.Client(...).get_executor()``
included), except that ``None`` runs in this process for fewer than :data:`PARALLEL_MIN_FRAMES`
frames to compute (a pool's start, ~1-2 s, would cost more) and in a local pool of at most 4
processes above. The pools built for ``None`` or an int run one OpenCV thread per process; they
start from a fork server (:mod:`xrlab.analysis.jobs`), so a *script* calling this needs the
``if __name__ == "__main__":`` guard (notebooks need nothing), or ``executor="serial"``. A process
pool of your own should not fork this process (``mp_context=multiprocessing.get_context("spawn")``
or ``"forkserver"``): a worker forked from a process that has run OpenCV's threads can deadlock. Results are identical and in input order
whatever the executor.
"""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np
import pandas as pd

from xrlab.analysis.cache import entry_path
from xrlab.analysis.jobs import SERIAL, map_jobs
from xrlab.errors import FeatureError, FormatError
from xrlab.analysis.features._cache import FeatureCache, frame_key
from xrlab.analysis.features.image import ImageFeatureSettings, _compute_chunk, _is_path
from xrlab.io import read_camera_list

__all__ = ["image_features", "frame_features_from_list", "PARALLEL_MIN_FRAMES"]

#: with ``executor=None``, a local process pool is used from this many frames to compute on
PARALLEL_MIN_FRAMES = 1000
#: with ``executor=None``, the local pool has at most this many worker processes
_MAX_LOCAL_WORKERS = 4


def _one_cv2_thread():
    """Worker-process setup: one OpenCV thread per worker process (no oversubscription)."""
    cv2.setNumThreads(1)


def _normalise_items(images_or_paths, what):
    if isinstance(images_or_paths, np.ndarray):
        if images_or_paths.ndim == 2:
            raise FeatureError(f"{what}: got one (H, W) image; pass a list of frames or an (N, H, W) stack")
        return list(images_or_paths)
    if isinstance(images_or_paths, (str, os.PathLike)):
        raise FeatureError(f"{what}: got a single path {os.fspath(images_or_paths)!r}; pass a list of "
                           "frames, or use frame_features_from_list for a camera list file")
    return list(images_or_paths)


def _chunks(n, chunk_size):
    return [(i, min(i + chunk_size, n)) for i in range(0, n, chunk_size)]


def _compute(lefts, rights, settings, *, executor, progress, chunk_size):
    """Features of ``lefts`` (with ``rights``) in order, chunk by chunk on ``executor``; returns
    (values (n, K), failures [(index, source, message)] sorted)."""
    n = len(lefts)
    values = np.full((n, len(settings.columns)), np.nan)
    if n == 0:
        return values, []
    if executor is None:  # small jobs are not worth a pool's start (~1-2 s)
        executor = SERIAL if n < PARALLEL_MIN_FRAMES else min(os.cpu_count() or 1, _MAX_LOCAL_WORKERS)
    if chunk_size is None:  # about 4 tasks per worker, between 8 and 256 frames
        workers = executor if isinstance(executor, int) else os.cpu_count() or 1
        chunk_size = int(np.clip(-(-n // (4 * workers)), 8, 256)) if executor != SERIAL else 64
    spans = _chunks(n, int(chunk_size))
    jobs = [(lefts[a:b], None if rights is None else rights[a:b], settings) for a, b in spans]
    parts = map_jobs(_compute_chunk, jobs, executor=executor, progress=progress, desc="image features",
                     setup=_one_cv2_thread)
    failures = []
    for (a, b), (v, f) in zip(spans, parts):
        values[a:b] = v
        failures.extend((a + j, s, m) for j, s, m in f)
    failures.sort()
    return values, failures


def image_features(images_or_paths, *, timestamps=None, orb=True, stereo_pairs=None, progress=True,
                   executor=None, cache_dir=None, settings=None, chunk_size=None, on_error="raise",
                   cache_key="stat"):
    """Per-frame image features (one row per frame, in input order).

    Parameters
    ----------
    images_or_paths : sequence of path-like or of (H, W) uint8 arrays, or (N, H, W) uint8 array
        The frames (8-bit grey; colour is converted, 16-bit refused).
    timestamps : array_like (N,), optional
        Frame times, seconds; written to column ``t``.
    orb : bool
        Count ORB keypoints (``NumberKeyPoints``); overrides ``settings.orb``.
    stereo_pairs : sequence, optional
        The right (cam1) image of each frame, same length as ``images_or_paths`` (``None`` for
        a frame without a partner gives NaN); adds ``StereoInliers``.
    progress : bool
        A progress bar over chunks (:func:`xrlab.analysis.jobs.map_jobs`).
    executor : None, "serial", int or concurrent.futures.Executor
        Where to run the chunks (module docstring); results are identical whatever it is.
    cache_dir : path-like, optional
        Cache directory (frames must be files); see :mod:`xrlab.analysis.features._cache` for the key.
        Cache hits are not recomputed; the others are computed and added. ``attrs["cache"]``
        gets a ``reason`` when an existing cache file was discarded.
    settings : ImageFeatureSettings, optional
        Feature definitions' parameters (Laplacian aperture, ORB and stereo settings).
    chunk_size : int, optional
        Frames per task (default: about 4 tasks per worker, between 8 and 256; 64 when serial).
    on_error : {"raise", "nan"}
        An unreadable frame raises :class:`~xrlab.errors.FormatError` (default) or gives a NaN
        row; failures are listed in ``df.attrs["failed"]`` as ``(index, source, message)``.
    cache_key : {"stat", "content"}
        How a frame file is identified in the cache.

    Returns
    -------
    pandas.DataFrame
        Columns ``t`` (when timestamps are given), ``path`` (for file input), ``path_right``
        (for stereo file input), then ``settings.columns``. ``attrs`` holds ``settings``,
        ``failed`` and ``cache`` (``{"path", "hits", "misses"}`` or None).

    Examples
    --------
    >>> import numpy as np
    >>> frames = np.random.default_rng(0).integers(0, 256, (3, 48, 64), dtype=np.uint8)
    >>> df = image_features(frames, timestamps=[0.0, 1 / 30, 2 / 30], progress=False)
    >>> list(df.columns)
    ['t', 'Brightness', 'Contrast', 'Entropy', 'Laplacian', 'NumberKeyPoints']
    """
    settings = (settings or ImageFeatureSettings()).with_(orb=bool(orb), stereo=stereo_pairs is not None)
    if on_error not in ("raise", "nan"):
        raise FeatureError(f"on_error must be 'raise' or 'nan', got {on_error!r}")
    lefts, rights, timestamps = _inputs(images_or_paths, stereo_pairs, timestamps)
    values = np.full((len(lefts), len(settings.columns)), np.nan)
    todo, cache, keys, cache_info = np.arange(len(lefts)), None, None, None
    if cache_dir is not None:
        cache, keys, todo, cache_info = _read_cache(lefts, rights, settings, cache_dir, cache_key, values)
    computed, failures = _compute([lefts[i] for i in todo], None if rights is None else [rights[i] for i in todo],
                                  settings, executor=executor, progress=progress, chunk_size=chunk_size)
    values[todo] = computed
    failed = [(int(todo[j]), src, msg) for j, src, msg in failures]
    if failed and on_error == "raise":
        _raise_first(failed, lefts)
    if cache is not None and len(todo):
        bad = {i for i, _, _ in failed}
        ok = [i for i in todo if i not in bad and keys[i] is not None]
        if ok:
            cache.update([keys[i] for i in ok], values[ok])
    df = _table(lefts, rights, timestamps, values, settings)
    df.attrs["settings"] = settings
    df.attrs["failed"] = failed
    df.attrs["cache"] = cache_info
    return df


def _inputs(images_or_paths, stereo_pairs, timestamps):
    """(lefts, rights or None, timestamps or None), checked; paths as plain str (cheap to pickle,
    stable in the output)."""
    lefts = _normalise_items(images_or_paths, "images_or_paths")
    n = len(lefts)
    rights = None
    if stereo_pairs is not None:
        rights = _normalise_items(stereo_pairs, "stereo_pairs")
        if len(rights) != n:
            raise FeatureError(f"stereo_pairs has {len(rights)} frames, images_or_paths has {n}")
        rights = [os.fspath(r) if _is_path(r) else r for r in rights]
    if timestamps is not None:
        timestamps = np.asarray(timestamps, dtype=np.float64).reshape(-1)
        if len(timestamps) != n:
            raise FeatureError(f"{len(timestamps)} timestamps for {n} frames")
    lefts = [os.fspath(x) if _is_path(x) else x for x in lefts]
    return lefts, rights, timestamps


def _read_cache(lefts, rights, settings, cache_dir, cache_key, values):
    """Fill ``values`` with the cache's hits; returns (cache, keys, indices to compute, info)."""
    if not (all(_is_path(x) for x in lefts) and (rights is None or all(r is None or _is_path(r) for r in rights))):
        raise FeatureError("cache_dir needs frames given as file paths (in-memory arrays have no "
                           "file to key the cache on)")
    cache = FeatureCache(cache_dir, settings)
    keys = []
    for i in range(len(lefts)):
        try:
            kk = frame_key(lefts[i], cache_key)
            if rights is not None and rights[i] is not None:
                kk += "||" + frame_key(rights[i], cache_key)
        except OSError:
            kk = None  # missing file: never cached, reported by the worker
        keys.append(kk)
    hit, cached = cache.get([k if k is not None else "" for k in keys])
    values[hit] = cached[hit]
    info = {"path": str(cache.path), "hits": int(hit.sum()), "misses": int((~hit).sum())}
    if cache.reason:  # an existing file was discarded (other xrlab source, unreadable)
        info["reason"] = cache.reason
    return cache, keys, np.flatnonzero(~hit), info


def _raise_first(failed, lefts):
    """Raise the first failure: FormatError for a file, FeatureError for an array."""
    i, src, msg = failed[0]
    more = f" (and {len(failed) - 1} more)" if len(failed) > 1 else ""
    if _is_path(lefts[i]):
        raise FormatError(src, None, f"frame {i}: {msg.split(': ', 1)[-1]}{more}")
    raise FeatureError(f"frame {i}: {msg}{more}")


def _table(lefts, rights, timestamps, values, settings):
    """The output frame: ``t``, ``path``, ``path_right`` when they apply, then the features."""
    cols = {}
    if timestamps is not None:
        cols["t"] = timestamps
    if any(_is_path(x) for x in lefts):
        cols["path"] = [x if _is_path(x) else None for x in lefts]
    if rights is not None and any(r is not None and _is_path(r) for r in rights):
        cols["path_right"] = [r if (r is not None and _is_path(r)) else None for r in rights]
    feat = pd.DataFrame(values, columns=list(settings.columns))
    return pd.concat([pd.DataFrame(cols), feat], axis=1) if len(cols) else feat


def _frame_source(frames):
    """(timestamps, files, list_path) of a FrameList, a (timestamps, paths) pair or a list file."""
    if isinstance(frames, (str, os.PathLike)):
        res = read_camera_list(frames)
        fl = res[0] if isinstance(res, tuple) else res
        t, files, _ = _frame_source(fl)
        return t, files, Path(frames)
    if hasattr(frames, "timestamps") and (hasattr(frames, "files") or hasattr(frames, "paths")):
        files = getattr(frames, "files", None)
        if files is None:
            files = frames.paths
        meta = getattr(frames, "meta", None) or {}
        src = next((meta[k] for k in ("path", "source", "list_path") if isinstance(meta.get(k), (str, os.PathLike))), None)
        return np.asarray(frames.timestamps, dtype=np.float64), [os.fspath(f) for f in files], (
            Path(src) if src else None)
    try:
        t, paths = frames
    except (TypeError, ValueError):
        raise FeatureError("frames must be a FrameList, a (timestamps, paths) pair or a camera list path") from None
    return np.asarray(t, dtype=np.float64).reshape(-1), [os.fspath(p) for p in paths], None


def frame_features_from_list(frames, *, right=None, pair_tolerance=1e-3, cache_dir="auto", **kwargs):
    """Image features of one camera's frames, with timestamps (and optional stereo partner).

    Parameters
    ----------
    frames : FrameList, (timestamps, paths) or path-like
        A :class:`xrlab.io.FrameList` (its resolved ``files`` are read), a pair of arrays, or a
        camera list file (read with ``xrlab.io.read_camera_list``).
    right : same kinds, optional
        The right camera (cam1). Each left frame is paired with the right frame nearest in
        time within ``pair_tolerance`` s (RealSense IR frames of one frameset share a
        timestamp); unpaired left frames get ``StereoInliers = NaN``, counted in
        ``df.attrs["n_unpaired"]``.
    pair_tolerance : float
        Seconds.
    cache_dir : path-like, "auto" or None
        "auto": a folder of xrlab's cache (:func:`xrlab.config.cache_dir`, ``features/<hash>``)
        named after the camera list file when it is known, else after the folder of the first
        frame; never beside the data (old ``*.xrlab-cache`` folders there are not read).
    **kwargs
        Passed to :func:`image_features`.

    Returns
    -------
    pandas.DataFrame
        As :func:`image_features`, with column ``t``.
    """
    t, files, list_path = _frame_source(frames)
    if len(t) != len(files):
        raise FeatureError(f"{len(t)} timestamps for {len(files)} frame paths")
    stereo = None
    n_unpaired = 0
    if right is not None:
        tr, fr, _ = _frame_source(right)
        stereo = [None] * len(t)
        if len(tr):
            order = np.argsort(tr, kind="stable")
            trs = tr[order]
            j = np.clip(np.searchsorted(trs, t), 1, max(len(trs) - 1, 1))
            jl = np.clip(j - 1, 0, len(trs) - 1)
            jr = np.clip(j, 0, len(trs) - 1)
            pick = np.where(np.abs(trs[jl] - t) <= np.abs(trs[jr] - t), jl, jr)
            ok = np.abs(trs[pick] - t) <= pair_tolerance
            for i in np.flatnonzero(ok):
                stereo[i] = fr[order[pick[i]]]
        n_unpaired = sum(s is None for s in stereo)
    if isinstance(cache_dir, str) and cache_dir == "auto":
        source = list_path if list_path is not None else (Path(files[0]).parent if files else None)
        cache_dir = None if source is None else entry_path(
            "features", {"frames": os.path.abspath(source)}, "")
    df = image_features(files, timestamps=t, stereo_pairs=stereo, cache_dir=cache_dir, **kwargs)
    df.attrs["n_unpaired"] = n_unpaired
    return df
