"""Score simulated recordings through :mod:`xrlab.analysis.study`, print them beside the paper, and
fit the device profiles (``profiles.json``) to the paper's overall table.

Scoring is :func:`xrlab.analysis.study.score_loaded` on the in-memory recordings (no files): the
same tidy scores frame as :func:`xrlab.analysis.study.score_dataset`, with the authors'
published lever arms (:func:`xrlab.analysis.extrinsics.authors_extrinsics`, the simulator's
truth) as the calibration. Every table (per-scenario, overall with the authors' "AVP and ORB3
from S2 only" rule, the quoted changes, the qualitative checks) is the study's; the paper's
numbers are :mod:`xrlab.analysis.paper`'s.

The fit: multiplicative fixed-point updates of each device's ``jitter`` (-> RPE) and ``drift``
(-> APE), ``x <- x (paper / simulated)^gain``, on the overall table averaged over the seeds.
It is how ``xrlab/sim/profiles.json`` was made; re-run it with::

    python -m xrlab.sim.fit --iterations 4 --seeds 0 1 --out my_profiles.json

(never written over the shipped ``profiles.json`` unless ``--out`` names it and ``--overwrite``
is given). Entry points: :func:`loaded_recording`, :func:`score_simulated`,
:func:`simulated_scores`, :func:`fit_profiles`, :func:`print_comparison` (``xrlab simulate
--compare``), :func:`fit_command` (``python -m xrlab.sim.fit``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd

from xrlab.analysis import paper, study
from xrlab.analysis.extrinsics import authors_extrinsics
from xrlab.analysis.jobs import map_jobs
from xrlab.sim.profiles import PROFILE_PATH, load_profiles, save_profiles
from xrlab.sim.specs import select_specs
from xrlab.sim.testbed import simulate_recording

__all__ = ["FIT_DEVICES", "loaded_recording", "score_simulated", "simulated_scores", "fit_profiles", "print_comparison",
           "fit_command"]

#: the simulator's recording kinds -> :class:`xrlab.io.Recording` kinds
_KINDS = {"scenario": "scenario", "avpgt": "case_study", "calib": "calibration"}
#: the devices :func:`fit_profiles` fits by default
FIT_DEVICES = ("AVP", "MQ3", "ML2", "XR2U", "HL2", "ORB3")


def loaded_recording(rec):
    """A simulated recording (:class:`xrlab.sim.testbed.SimulatedRecording`) as the study's
    :class:`~xrlab.analysis.study.LoadedRecording`: per device its Vicon marker poses and its
    log made right-handed (:func:`xrlab.analysis.study.right_handed`), and ORB3's
    ``(gt_ORB, ORB_traj)`` when the RealSense was simulated -- what
    :func:`xrlab.analysis.study.read_device` reads from the written files."""
    spec = rec.spec
    pairs = {dev: (rec.gt[dev], study.right_handed(rec.xr[dev])) for dev in rec.xr}
    if rec.sensors is not None and rec.sensors.orb_traj is not None:
        pairs["ORB3"] = (rec.sensors.gt_orb, rec.sensors.orb_traj)
    return study.LoadedRecording(spec.name, _KINDS[spec.kind], spec.group, spec.motion, spec.env, spec.bpm, pairs)


def score_simulated(recordings, *, ways=("authors",), keep_errors=()):
    """Score simulated recordings with the authors' published lever arms ->
    :class:`xrlab.analysis.study.StudyResult` (the frames of :func:`xrlab.analysis.study.score_dataset`)."""
    return study.score_loaded([loaded_recording(r) for r in recordings], authors_extrinsics(), ways=ways,
                              keep_errors=keep_errors)


def _score_job(spec, seed, duration_s, profiles, sensors):
    rec = simulate_recording(spec, seed=seed, duration_s=duration_s, profiles=profiles, sensors=sensors, frames="none")
    return score_simulated([rec]).scores.assign(seed=seed)


def simulated_scores(*, specs=None, seeds=(0,), duration_s=None, profiles=None, devices_only=False, executor=None,
                     progress=False):
    """Simulate (in memory, no frames rendered) and score the scenario recordings for each seed.

    Parameters
    ----------
    specs : sequence of RecordingSpec, optional
        Default all 32 scenario recordings (:func:`xrlab.sim.specs.select_specs`).
    seeds : sequence of int
    duration_s : float, optional
        Trial length, s (default 60 s, what the profiles are fitted at).
    profiles : dict, optional
        Device profiles (default ``profiles.json``).
    devices_only : bool
        Skip the RealSense and ORB3 (faster). Otherwise ORB3 is simulated in group S2 only,
        where the overall table takes it from.
    executor
        Where the (spec, seed) jobs run: :func:`xrlab.analysis.jobs.map_jobs`' ``executor``.
    progress : bool

    Returns
    -------
    pandas.DataFrame
        The study's tidy scores frame (way ``authors``) with a ``seed`` column.
    """
    specs = specs if specs is not None else select_specs(include_case_study=False, include_calibration=False)
    jobs = [(s, seed, duration_s, profiles, (not devices_only) and s.group == "S2") for seed in seeds for s in specs]
    parts = map_jobs(_score_job, jobs, executor=executor, progress=progress, desc="scoring")
    return pd.concat(parts, ignore_index=True)


def _overall_over_seeds(scores):
    """The overall table (cm, :func:`xrlab.analysis.study.overall_table`, way ``authors``) per
    seed, then averaged over the seeds: Series indexed by ``(device, metric)``."""
    per_seed = [study.overall_table(g, way="authors") for _seed, g in scores.groupby("seed")]
    return pd.concat(per_seed).groupby(["device", "metric"])["value_cm"].mean()


def fit_profiles(*, seeds=(0, 1), duration_s=None, iterations=4, devices=None, gain=1.0, profiles=None, specs=None,
                 executor=None, progress=True):
    """Fit each device's ``jitter`` (RPE) and ``drift`` (APE) scale so that the overall table
    matches the paper's (:func:`xrlab.analysis.paper.overall_cm`).

    Each iteration scores :func:`simulated_scores` and multiplies ``jitter`` by
    ``(paper RPE / simulated RPE)^gain`` and ``drift`` by ``(paper APE / simulated APE)^gain``.

    Returns
    -------
    profiles : dict
        The updated profiles; ``profiles["_fit"]`` records the seeds, the trial length, the
        iterations and ``result_cm_rpe_ape`` (the last iteration's measurement, before its own
        update, per device ``[RPE, APE]`` in cm). Write them with
        :func:`xrlab.sim.profiles.save_profiles`.
    history : pandas.DataFrame
        The simulated overall table (cm) of every iteration, one column per iteration.
    """
    profiles = profiles or load_profiles()
    target = paper.overall_cm().set_index(["device", "metric"])["value_cm"]
    devices = list(devices or FIT_DEVICES)
    history = []
    for it in range(iterations):
        sc = simulated_scores(specs=specs, seeds=seeds, duration_s=duration_s, profiles=profiles,
                              devices_only="ORB3" not in devices, executor=executor, progress=progress)
        ov = _overall_over_seeds(sc)
        history.append(ov.rename(f"iter{it}"))
        if progress:
            print(f"iteration {it}:", " ".join(f"{d} {ov.get((d, 'RPE'), np.nan):.2f}/{ov.get((d, 'APE'), np.nan):.2f}"
                                               for d in devices), flush=True)
        for d in devices:
            if (d, "RPE") not in ov:
                continue
            profiles[d]["jitter"] *= (target[(d, "RPE")] / ov[(d, "RPE")]) ** gain
            profiles[d]["drift"] *= (target[(d, "APE")] / ov[(d, "APE")]) ** gain
    if history:
        fit = profiles.setdefault("_fit", {})
        fit.update(seeds=[int(s) for s in seeds], duration_s=float(duration_s or 60.0), iterations=int(iterations),
                   result_cm_rpe_ape={d: [round(float(ov[(d, "RPE")]), 2), round(float(ov[(d, "APE")]), 2)]
                                      for d in devices if (d, "RPE") in ov})
        if specs is not None:
            fit["recordings"] = [s.name for s in specs]
    return profiles, (pd.concat(history, axis=1) if history else pd.DataFrame())


def _tables(scores):
    """Paper beside simulation, every table from :mod:`xrlab.analysis.study` and :mod:`xrlab.analysis.paper`."""
    run = study.overall_table(scores, way="authors")[["device", "metric", "value_cm"]]
    keys = ["device", "motion", "environment", "pace_bpm", "scenario_id", "scenario", "metric"]
    per = paper.compare_with_paper(study.scenario_table(scores, way="authors")[keys + ["value_cm"]],
                                   paper.per_scenario_table()[keys + ["value_cm"]], on=keys)
    return {"overall": paper.compare_with_paper(run, paper.overall_cm()[["device", "metric", "value_cm"]],
                                                on=["device", "metric"]),
            "quoted": study.quoted_comparison(scores, way="authors"),
            "checks": study.qualitative_checks(scores, way="authors"), "per_scenario": per, "scores": scores}


def print_comparison(root_or_scores, *, progress=False, file=None):
    """Print the overall table, the quoted per-scenario numbers and the qualitative checks, paper
    beside simulation (the authors' way).

    ``root_or_scores``: a dataset folder (scored by :func:`xrlab.analysis.study.score_dataset`,
    way ``authors``) or a study scores frame. Returns the tables: a dict with ``overall``,
    ``quoted``, ``checks``, ``per_scenario`` and ``scores``.
    """
    if isinstance(root_or_scores, pd.DataFrame):
        scores = root_or_scores
    else:
        scores = study.score_dataset(root_or_scores, ways=("authors",), progress=progress).scores
    t = _tables(scores)
    with pd.option_context("display.width", 200, "display.max_columns", 30, "display.max_colwidth", 80):
        print("Overall (cm): mean of the 16 per-scenario means; AVP and ORB3 from S2", file=file)
        print(t["overall"].round(3).to_string(index=False), file=file)
        print("\nNumbers quoted in the paper's text (cm; change in % or ratio)", file=file)
        q = t["quoted"][["section", "device", "metric", "scenario", "from_label", "to_label", "quoted",
                         "run_from_cm", "run_to_cm", "run_computed", "kind"]]
        print(q.round(2).to_string(index=False), file=file)
        print("\nQualitative findings", file=file)
        print(t["checks"].to_string(index=False), file=file)
    return t


def fit_command(argv=None):
    """``python -m xrlab.sim.fit``: run :func:`fit_profiles` and write the fitted profiles."""
    ap = argparse.ArgumentParser(prog="python -m xrlab.sim.fit", description=(
        "Fit the simulator's device profiles (jitter -> RPE, drift -> APE) to the paper's overall table, "
        "scoring simulated recordings through xrlab.analysis.study, and write them to --out."))
    ap.add_argument("--out", required=True, metavar="FILE", help="profiles JSON to write")
    ap.add_argument("--overwrite", action="store_true", help="allow --out to be the shipped xrlab/sim/profiles.json")
    ap.add_argument("--iterations", type=int, default=4, help="fixed-point iterations (default 4)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1], help="seeds averaged (default 0 1)")
    ap.add_argument("--duration", type=float, default=None, metavar="S", help="trial length, s (default 60)")
    ap.add_argument("--gain", type=float, default=1.0, help="update exponent (default 1)")
    ap.add_argument("--device", action="append", choices=FIT_DEVICES, help="fit only this device (repeatable)")
    ap.add_argument("--scenario", action="append", metavar="NAME",
                    help="only this scenario, e.g. Rotation_Featurerich_50 (repeatable; default all 16)")
    ap.add_argument("--profiles", metavar="FILE", default=None, help="start from these profiles (default the shipped)")
    ap.add_argument("--executor", default=None, metavar="N|serial",
                    help="where the jobs run: a number of local processes or 'serial' (default: all CPUs)")
    ap.add_argument("--quiet", action="store_true", help="no progress output")
    args = ap.parse_args(argv)
    out = Path(args.out)
    if out.resolve() == PROFILE_PATH.resolve() and not args.overwrite:
        ap.error(f"--out {out} is the shipped profiles file; pass --overwrite to replace it")
    executor = int(args.executor) if args.executor and args.executor.isdigit() else args.executor
    try:
        specs = (select_specs(scenarios=args.scenario, include_case_study=False, include_calibration=False)
                 if args.scenario else None)
    except ValueError as exc:
        ap.error(str(exc))
    profiles, history = fit_profiles(seeds=args.seeds, duration_s=args.duration, iterations=args.iterations,
                                     devices=args.device, gain=args.gain, profiles=load_profiles(args.profiles),
                                     specs=specs, executor=executor, progress=not args.quiet)
    save_profiles(profiles, out)
    if not args.quiet:
        print(history.round(3).to_string())
        print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(fit_command())
