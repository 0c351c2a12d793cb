"""Image features of many frames: chunked, cached, on any ``concurrent.futures`` executor.

See :mod:`xrlab.analysis.features.image` for the feature definitions.
"""

from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import Executor, ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np
import pandas as pd
from tqdm import tqdm

from xrlab.analysis.cache import entry_path
from xrlab.errors import FeatureError, FormatError
from xrlab.analysis.features._cache import FeatureCache, frame_key
from xrlab.analysis.features.image import ImageFeatureSettings, _compute_chunk, _is_path

__all__ = ["image_features", "frame_features_from_list", "PARALLEL_MIN_FRAMES"]

#: with ``executor=None``, a local process pool is used from this many frames to compute on
PARALLEL_MIN_FRAMES = 1000


def _init_worker():
    import cv2

    cv2.setNumThreads(1)  # one OpenCV thread per worker process: no oversubscription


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


def _run(lefts, rights, settings, executor, progress, chunk_size, desc):
    """Compute features of ``lefts`` (with ``rights``) in order; returns (values, failures)."""
    n = len(lefts)
    k = len(settings.columns)
    values = np.full((n, k), np.nan)
    failures = []
    if n == 0:
        return values, failures
    own = None
    if executor is None and n >= PARALLEL_MIN_FRAMES and (os.cpu_count() or 1) > 1:
        workers = min(os.cpu_count() or 1, 4)
        # spawn, not fork: forking a process that holds OpenCV / BLAS thread pools can deadlock
        own = executor = ProcessPoolExecutor(max_workers=workers, initializer=_init_worker,
                                             mp_context=multiprocessing.get_context("spawn"))
    elif executor == "serial":
        executor = None
    elif executor is not None and not isinstance(executor, Executor) and not hasattr(executor, "submit"):
        raise FeatureError(f"executor must be a concurrent.futures.Executor, 'serial' or None, got {executor!r}")
    if chunk_size is None:
        workers = getattr(executor, "_max_workers", None) or (os.cpu_count() or 1)
        chunk_size = int(np.clip(-(-n // (4 * workers)), 8, 256)) if executor is not None else 64
    spans = _chunks(n, int(chunk_size))
    bar = tqdm(total=n, desc=desc, unit="frame", disable=not progress, leave=False)
    try:
        if executor is None:
            for a, b in spans:
                v, f = _compute_chunk(lefts[a:b], None if rights is None else rights[a:b], settings)
                values[a:b] = v
                failures.extend((a + j, s, m) for j, s, m in f)
                bar.update(b - a)
        else:
            futures = {executor.submit(_compute_chunk, lefts[a:b],
                                       None if rights is None else rights[a:b], settings): (a, b)
                       for a, b in spans}
            for fut in as_completed(futures):
                a, b = futures[fut]
                v, f = fut.result()
                values[a:b] = v
                failures.extend((a + j, s, m) for j, s, m in f)
                bar.update(b - a)
    finally:
        bar.close()
        if own is not None:
            own.shutdown(wait=True, cancel_futures=True)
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
        Show a tqdm progress bar.
    executor : concurrent.futures.Executor, "serial" or None
        Where to run the chunks: any Executor (Thread/ProcessPoolExecutor, a
        ``dask.distributed.Client(...).get_executor()``...). ``None``: in-process for fewer than
        :data:`PARALLEL_MIN_FRAMES` frames to compute, else a local process pool (≤ 4 workers,
        one OpenCV thread each, ~1–2 s to start). The pool uses the ``spawn`` start method
        (forking a process that holds OpenCV/BLAS threads can deadlock), so a *script* calling
        this must guard its entry point with ``if __name__ == "__main__":`` (notebooks need
        nothing), or pass ``executor="serial"``. Results are identical and in order whatever
        the executor.
    cache_dir : path-like, optional
        Cache directory (frames must be files); see :mod:`xrlab.analysis.features._cache` for the key.
        Cache hits are not recomputed; the others are computed and added. ``attrs["cache"]``
        gets a ``reason`` when an existing cache file was discarded.
    settings : ImageFeatureSettings, optional
        Feature definitions' parameters (Laplacian aperture, ORB and stereo settings).
    chunk_size : int, optional
        Frames per task (default: about 4 tasks per worker, between 8 and 256).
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
    lefts = _normalise_items(images_or_paths, "images_or_paths")
    n = len(lefts)
    rights = None
    if stereo_pairs is not None:
        rights = _normalise_items(stereo_pairs, "stereo_pairs")
        if len(rights) != n:
            raise FeatureError(f"stereo_pairs has {len(rights)} frames, images_or_paths has {n}")
    if timestamps is not None:
        timestamps = np.asarray(timestamps, dtype=np.float64).reshape(-1)
        if len(timestamps) != n:
            raise FeatureError(f"{len(timestamps)} timestamps for {n} frames")
    is_path = [_is_path(x) for x in lefts]
    all_paths = all(is_path)
    if rights is not None:
        all_paths = all_paths and all(r is None or _is_path(r) for r in rights)
    # keep paths as plain str (cheap to pickle, stable in the output)
    if any(is_path):
        lefts = [os.fspath(x) if p else x for x, p in zip(lefts, is_path)]
    if rights is not None:
        rights = [os.fspath(r) if _is_path(r) else r for r in rights]

    values = np.full((n, len(settings.columns)), np.nan)
    todo = np.arange(n)
    cache = None
    cache_info = None
    keys = None
    if cache_dir is not None:
        if not all_paths:
            raise FeatureError("cache_dir needs frames given as file paths (in-memory arrays have no "
                               "file to key the cache on)")
        cache = FeatureCache(cache_dir, settings)
        keys = []
        for i in range(n):
            try:
                kk = frame_key(lefts[i], cache_key)
                if rights is not None and rights[i] is not None:
                    kk += "||" + frame_key(rights[i], cache_key)
            except OSError:
                kk = None  # missing file: never cached, reported by the worker
            keys.append(kk)
        hit, cached = cache.get([k if k is not None else "" for k in keys])
        values[hit] = cached[hit]
        todo = np.flatnonzero(~hit)
        cache_info = {"path": str(cache.path), "hits": int(hit.sum()), "misses": int((~hit).sum())}
        if cache.reason:  # an existing file was discarded (other xrlab source, unreadable)
            cache_info["reason"] = cache.reason

    sub_l = [lefts[i] for i in todo]
    sub_r = None if rights is None else [rights[i] for i in todo]
    computed, failures = _run(sub_l, sub_r, settings, executor, progress, chunk_size,
                              desc="image features")
    values[todo] = computed
    failed = [(int(todo[j]), src, msg) for j, src, msg in failures]
    if failed and on_error == "raise":
        i, src, msg = failed[0]
        more = f" (and {len(failed) - 1} more)" if len(failed) > 1 else ""
        if _is_path(lefts[i]):
            raise FormatError(src, None, f"frame {i}: {msg.split(': ', 1)[-1]}{more}")
        raise FeatureError(f"frame {i}: {msg}{more}")
    if cache is not None and len(todo):
        bad = {i for i, _, _ in failed}
        ok = [i for i in todo if i not in bad and keys[i] is not None]
        if ok:
            cache.update([keys[i] for i in ok], values[ok])

    cols = {}
    if timestamps is not None:
        cols["t"] = timestamps
    if any(is_path):
        cols["path"] = [x if p else None for x, p in zip(lefts, is_path)]
    if rights is not None and any(r is not None and _is_path(r) for r in rights):
        cols["path_right"] = [r if (r is not None and _is_path(r)) else None for r in rights]
    df = pd.DataFrame(cols)
    feat = pd.DataFrame(values, columns=list(settings.columns))
    df = pd.concat([df, feat], axis=1) if len(cols) else feat
    df.attrs["settings"] = settings
    df.attrs["failed"] = failed
    df.attrs["cache"] = cache_info
    return df


def _frame_source(frames):
    """(timestamps, files, list_path) of a FrameList, a (timestamps, paths) pair or a list file."""
    if isinstance(frames, (str, os.PathLike)):
        try:
            from xrlab.io import read_camera_list
        except ImportError:
            raise FeatureError("reading a camera list file needs xrlab.io.read_camera_list, which is "
                               "not available; pass (timestamps, paths) instead") from None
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
