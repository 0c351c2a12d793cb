"""Benchmark: image features per core at 640×480, and ORB counting against a bare OpenCV loop.

    python benchmarks/bench_features.py [--frames 150] [--repeat 5] [--out benchmarks/results/bench_features.md]

OpenCV is pinned to one thread (``cv2.setNumThreads(1)``) and times are CPU times of this
process (``time.process_time``), so every rate is per core and other jobs on a shared machine
do not inflate it (cache and frequency effects remain). Frames
are synthetic 640×480 uint8 images (blurred noise at several scales plus a gradient, so ORB
finds between a few hundred and 1250 corners). Each measurement is the best of ``--repeat``
runs, the compared functions interleaved round by round. Rows:

- the four intensity features, in memory: ``xrlab.analysis.features.intensity_features`` in a loop,
  ``image_features(frames, orb=False)`` (the DataFrame API), and a bare OpenCV loop doing the
  same calls;
- ORB keypoint counting: ``xrlab.analysis.features.orb_keypoint_count`` and
  ``image_features(..., orb=True)`` minus its intensity part, against a bare
  ``len(orb.detect(img))`` loop;
- from PNG files on disk: ``image_features(paths)`` against a bare ``imread`` + features + ORB loop.

Targets (issue "The analysis layer"): ≥ 300 frames/s per core for the four intensity
features; ORB counting within 10 % of the bare loop.
"""

from __future__ import annotations

import argparse
import platform
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from xrlab.analysis.features import (
    ImageFeatureSettings,
    image_features,
    intensity_features,
    orb_keypoint_count,
)


def make_frames(n, seed=0):
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:480, 0:640]
    grad = (xx / 640.0 * 60.0 + yy / 480.0 * 30.0)
    frames = []
    for i in range(n):
        sigma = 0.8 + 4.0 * (i % 10) / 9.0
        noise = cv2.GaussianBlur(rng.normal(0, 60, (480, 640)), (0, 0), sigma)
        img = np.clip(100 + grad + noise * (1 + sigma / 3), 0, 255).astype(np.uint8)
        frames.append(img)
    return frames


def best_times(fns, repeat):
    """Best CPU time (``time.process_time``: this process only, so other jobs on a shared machine
    do not count) of each function; the functions run interleaved, round after round."""
    for fn in fns:
        fn()  # warm-up (allocations, lazily created OpenCV objects)
    best = [float("inf")] * len(fns)
    for _ in range(repeat):
        for i, fn in enumerate(fns):
            t0 = time.process_time()
            fn()
            best[i] = min(best[i], time.process_time() - t0)
    return best


def bare_intensity(frames):
    out = []
    for img in frames:
        h = cv2.calcHist([img], [0], None, [256], [0, 256]).ravel()
        p = h / h.sum()
        p = p[p > 0]
        m, s = cv2.meanStdDev(img)
        lap = cv2.Laplacian(img, cv2.CV_16S, ksize=1)
        _, ls = cv2.meanStdDev(lap)
        out.append((m[0, 0], s[0, 0], -(p * np.log2(p)).sum(), ls[0, 0] ** 2))
    return out


def run(n_frames=300, repeat=3):
    cv2.setNumThreads(1)
    frames = make_frames(n_frames)
    s = ImageFeatureSettings()
    orb = cv2.ORB_create(nfeatures=s.orb_nfeatures, scaleFactor=s.orb_scale_factor, nlevels=s.orb_nlevels,
                         edgeThreshold=s.orb_edge_threshold, patchSize=s.orb_patch_size,
                         fastThreshold=s.orb_fast_threshold)
    rows = []

    def add(name, seconds, ref=None):
        rows.append({"what": name, "seconds": seconds, "fps": n_frames / seconds,
                     "vs_bare": None if ref is None else seconds / ref})

    t_bare_int, t_int, t_df_int = best_times([
        lambda: bare_intensity(frames),
        lambda: [intensity_features(f) for f in frames],
        lambda: image_features(frames, orb=False, executor="serial", progress=False)], repeat)
    add("intensity: bare OpenCV loop (calcHist, meanStdDev, Laplacian)", t_bare_int)
    add("intensity: xrlab intensity_features loop", t_int, t_bare_int)
    add("intensity: xrlab image_features(orb=False)", t_df_int, t_bare_int)

    t_bare_orb, t_orb, t_df_all, t_df_int2 = best_times([
        lambda: [len(orb.detect(f, None)) for f in frames],
        lambda: [orb_keypoint_count(f, s) for f in frames],
        lambda: image_features(frames, orb=True, executor="serial", progress=False),
        lambda: image_features(frames, orb=False, executor="serial", progress=False)], repeat)
    add("ORB count: bare cv2.ORB.detect loop", t_bare_orb)
    add("ORB count: xrlab orb_keypoint_count loop", t_orb, t_bare_orb)
    add("ORB count: xrlab image_features(orb=True) minus orb=False", t_df_all - t_df_int2, t_bare_orb)
    add("all five: xrlab image_features(orb=True), in memory", t_df_all, t_bare_int + t_bare_orb)

    with tempfile.TemporaryDirectory() as d:
        paths = []
        for i, f in enumerate(frames):
            p = str(Path(d) / f"{i / 30:.6f}.png")
            cv2.imwrite(p, f)
            paths.append(p)

        def bare_disk():
            for p in paths:
                img = cv2.imread(p, cv2.IMREAD_UNCHANGED)
                bare_intensity([img])
                len(orb.detect(img, None))

        t_decode, t_bare_disk, t_disk, t_disk_int = best_times([
            lambda: [cv2.imread(p, cv2.IMREAD_UNCHANGED) for p in paths],
            bare_disk,
            lambda: image_features(paths, executor="serial", progress=False),
            lambda: image_features(paths, orb=False, executor="serial", progress=False)], repeat)
        add("PNG decode only (cv2.imread)", t_decode)
        add("from PNG, all five: bare loop (imread + features + ORB)", t_bare_disk)
        add("from PNG, all five: xrlab image_features(paths)", t_disk, t_bare_disk)
        add("from PNG, intensity only: xrlab image_features(paths, orb=False)", t_disk_int)
    return rows, frames


def table(rows):
    lines = ["| what | CPU time (s) | frames/s per core | time / bare |", "|---|---:|---:|---:|"]
    for r in rows:
        ratio = "" if r["vs_bare"] is None else f"{r['vs_bare']:.3f}"
        lines.append(f"| {r['what']} | {r['seconds']:.4f} | {r['fps']:.0f} | {ratio} |")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=150)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "bench_features.md"))
    ap.add_argument("--check", action="store_true", help="exit 1 when a target is missed (>= 300 frames/s per core "
                    "for the intensity features, ORB counting within 10 %% of the bare loop)")
    args = ap.parse_args(argv)
    rows, frames = run(args.frames, args.repeat)
    kp = [orb_keypoint_count(f) for f in frames[:10]]
    head = (f"# bench_features\n\n{args.frames} synthetic 640×480 uint8 frames (ORB keypoints per frame "
            f"{min(kp)}–{max(kp)} over the first 10), best of {args.repeat}; OpenCV {cv2.__version__} "
            f"with 1 thread; numpy {np.__version__}; {platform.processor() or platform.machine()}, "
            f"Python {platform.python_version()}.\n\n"
            "Command: `python benchmarks/bench_features.py "
            f"--frames {args.frames} --repeat {args.repeat}`\n\n")
    by = {r["what"]: r for r in rows}
    int_fps = by["intensity: xrlab image_features(orb=False)"]["fps"]
    orb_ratio = by["ORB count: xrlab orb_keypoint_count loop"]["vs_bare"]
    verdict = (f"\nTargets: intensity features {int_fps:.0f} frames/s per core in memory "
               f"({'meets' if int_fps >= 300 else 'MISSES'} ≥ 300); ORB counting at {orb_ratio:.3f}× the bare "
               f"loop's time ({'within' if orb_ratio <= 1.10 else 'OUTSIDE'} 10 %). "
               "CPU times of this process; the machine is shared, so expect a few % of noise in the ratios.\n")
    text = head + table(rows) + "\n" + verdict
    print(text)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    if args.check and not (int_fps >= 300 and orb_ratio <= 1.10):
        print("check: a target is missed (see Targets)")
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
