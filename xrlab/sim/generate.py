"""Generate the virtual testbed dataset (the default data of xrlab).

:func:`generate_dataset` simulates and writes every selected recording (in parallel, one
process per recording; deterministic for a seed whatever the number of workers, see
:mod:`xrlab.sim.specs`) and a manifest ``xrlab_sim.json`` at the root. :data:`REDUCED` is the
keyword set of a small dataset with every kind of recording, for notebook tests.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path

from .profiles import PROFILE_PATH, load_profiles
from .sensors import FRAMES_MODES
from .specs import select_specs
from .testbed import DEFAULT_DURATION_S, simulate_recording
from .writer import write_recording

__all__ = ["generate_dataset", "generate_recording", "REDUCED", "DEFAULT_SAMPLE_EVERY_S", "MANIFEST"]

#: spacing of the rendered frames with ``frames="sample"``, s
DEFAULT_SAMPLE_EVERY_S = 5.0
MANIFEST = "xrlab_sim.json"

#: a small dataset for the notebook tests: 12 s trials, four scenarios in both groups (so S1 and
#: S2 sensors, both environments, both paces and two motions exist), the four case-study
#: recordings and the five calibration runs; a stereo pair every 4 s. Generates in ~15-30 s.
REDUCED = dict(
    duration_s=12.0,
    frames="sample",
    sample_every_s=4.0,
    # pairs that differ in one factor each, so the pace (R-FR 50/75) and environment (R-FR/FL 50)
    # comparisons of notebooks 06 and 07 have cells to compare
    scenarios=("Rotation_Featurerich_50", "Rotation_Featurerich_75", "Rotation_Featureless_50",
               "Petrol_Featureless_75"),
    groups=("S1", "S2"),
    include_case_study=True,
    include_calibration=True,
)


def generate_recording(spec, out_dir, *, seed=0, duration_s=None, frames="sample", sample_every_s=None,
                       profiles=None):
    """Simulate and write one recording; returns its trial folder."""
    sample_every_s = sample_every_s or DEFAULT_SAMPLE_EVERY_S
    trial = Path(out_dir) / spec.name / "data0"
    if trial.exists():
        shutil.rmtree(trial)
    image_dir = trial / "sensor" if (spec.sensors and frames != "none") else None
    rec = simulate_recording(spec, seed=seed, duration_s=duration_s, profiles=profiles, sensors=True,
                             frames=frames, sample_every_s=sample_every_s, image_dir=image_dir)
    return write_recording(rec, out_dir)


def _job(args):
    spec, out_dir, seed, duration_s, frames, sample_every_s = args
    t0 = time.perf_counter()
    generate_recording(spec, out_dir, seed=seed, duration_s=duration_s, frames=frames, sample_every_s=sample_every_s)
    return spec.name, time.perf_counter() - t0


def generate_dataset(out_dir, *, seed=0, duration_s=None, frames="sample", scenarios=None, groups=None,
                     include_case_study=True, include_calibration=True, progress=True, workers=None,
                     sample_every_s=None):
    """Simulate the testbed and write it in the authors' layout under ``out_dir``.

    Parameters
    ----------
    out_dir : path
        Dataset root (created). Recording folders already there are replaced.
    seed : int
        Master seed; the dataset is a deterministic function of it and the other arguments.
    duration_s : float, optional
        Trial length in seconds (default :data:`xrlab.sim.testbed.DEFAULT_DURATION_S` = 60).
    frames : {"none", "sample", "full"}
        PNG stereo frames: none, one pair every ``sample_every_s`` (default 5 s), or all at 30 FPS
        (see :mod:`xrlab.sim.sensors`; the trajectories do not depend on it).
    scenarios : iterable of str, optional
        Subset of the 16 scenarios, e.g. ``["Rotation_Featurerich_50", "Petrol_Featureless_75"]``
        (also ``"rotate_fr_50"``, or a full folder name such as ``"S1_Side_Featureless_75"``).
    groups : iterable of {"S1", "S2"}, optional
    include_case_study, include_calibration : bool
        The four ``AVPGT_*`` recordings; the five ``Calib_<Device>`` runs.
    progress : bool
        A tqdm bar over recordings.
    workers : int, optional
        Processes (default: the number of CPUs); 1 runs in this process.
    sample_every_s : float, optional

    Returns
    -------
    pathlib.Path
        ``out_dir``.
    """
    if frames not in FRAMES_MODES:
        raise ValueError(f"frames must be one of {FRAMES_MODES}, got {frames!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    specs = select_specs(scenarios=scenarios, groups=groups, include_case_study=include_case_study,
                         include_calibration=include_calibration)
    # longest first (scenarios with sensors), for load balancing
    specs = sorted(specs, key=lambda s: (not s.sensors, s.index))
    workers = int(workers or os.cpu_count() or 1)
    jobs = [(s, out, int(seed), duration_s, frames, sample_every_s) for s in specs]
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(jobs), desc="simulating testbed", unit="rec")
    timings = {}
    try:
        if workers <= 1:
            for j in jobs:
                name, dt = _job(j)
                timings[name] = dt
                if bar:
                    bar.update()
        else:
            from concurrent.futures import ProcessPoolExecutor, as_completed

            with ProcessPoolExecutor(max_workers=workers) as ex:
                futs = [ex.submit(_job, j) for j in jobs]
                for f in as_completed(futs):
                    name, dt = f.result()
                    timings[name] = dt
                    if bar:
                        bar.update()
    finally:
        if bar:
            bar.close()
    prof = load_profiles()
    manifest = {
        "generator": "xrlab.sim.generate_dataset", "seed": int(seed),
        "duration_s": float(duration_s or DEFAULT_DURATION_S), "frames": frames,
        "sample_every_s": float(sample_every_s or DEFAULT_SAMPLE_EVERY_S),
        "recordings": sorted(s.name for s in specs), "profiles_file": PROFILE_PATH.name,
        "profiles_fit": prof.get("_fit", {}),
    }
    (out / MANIFEST).write_text(json.dumps(manifest, indent=1) + "\n", encoding="utf-8")
    return out
