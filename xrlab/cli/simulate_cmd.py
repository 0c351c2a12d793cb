"""``xrlab simulate --out DIR``: generate the virtual testbed dataset (see :mod:`xrlab.sim`).

Writes the authors' folder layout (32 scenario recordings, 4 case-study recordings, 5
calibration runs, each ``<name>/data0/`` with ``gt/``, ``xr/``, ``sensor/`` and ``truth.json``)
with a progress bar; ``--compare`` then scores it the authors' way and prints the paper's
overall table beside the simulated one.
"""

from __future__ import annotations

import argparse

from xrlab.errors import XrlabError
from xrlab.cli._args import nonneg_int, output_dir, positive_float
from xrlab.cli._executor import add_executor_options


def _scenario(text):
    """argparse type of --scenario: a name xrlab.sim.specs.scenario_key takes (checked before the
    output folder is created)."""
    from xrlab.sim.specs import scenario_key  # local import: the simulator (cv2, pandas) only for this command

    try:
        scenario_key(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def run_simulate(args):
    from xrlab.sim import REDUCED, generate_dataset  # local import: as in _scenario

    kw = dict(REDUCED) if args.reduced else {}
    if args.duration is not None:
        kw["duration_s"] = args.duration
    if args.frames is not None:
        kw["frames"] = args.frames
    if args.scenario:
        kw["scenarios"] = args.scenario
    if args.group:
        kw["groups"] = args.group
    if args.no_case_study:
        kw["include_case_study"] = False
    if args.no_calibration:
        kw["include_calibration"] = False
    try:
        out = generate_dataset(args.out, seed=args.seed, executor=args.jobs, progress=not args.quiet, **kw)
    except ValueError as exc:
        raise XrlabError(str(exc)) from None
    print(f"wrote {out}")
    if args.compare:
        from xrlab.sim.fit import print_comparison  # local import: as in _scenario

        print_comparison(out, progress=not args.quiet)
    return 0


def add_simulate_parser(subparsers):
    p = subparsers.add_parser(
        "simulate",
        help="generate the virtual testbed dataset (the paper's testbed, simulated, with known truth)",
        description=("Simulate the paper's testbed (motions, helmet rig, Vicon, five headsets with their own "
                     "clocks and tracking errors, RealSense IMU and stereo frames, ORB-SLAM3 baseline) and "
                     "write it in the authors' dataset layout, with truth.json per recording."),
    )
    p.add_argument("--out", required=True, metavar="DIR", type=output_dir,
                   help="dataset folder to write (created; an existing folder must be writable)")
    p.add_argument("--seed", type=nonneg_int, default=0, help="master seed (default 0); the dataset is a function of it")
    p.add_argument("--duration", default=None, metavar="S", type=positive_float, help="trial length in seconds (default 60)")
    p.add_argument("--frames", choices=("none", "sample", "full"), default=None,
                   help="stereo PNGs: none, a pair every 5 s (default), or all at 30 FPS")
    p.add_argument("--scenario", action="append", metavar="NAME", type=_scenario,
                   help="only this scenario, e.g. Rotation_Featurerich_50 (repeatable; default all 16)")
    p.add_argument("--group", action="append", choices=("S1", "S2"), help="only this group (repeatable)")
    p.add_argument("--no-case-study", action="store_true", help="skip the AVPGT_* recordings")
    p.add_argument("--no-calibration", action="store_true", help="skip the Calib_* recordings")
    p.add_argument("--reduced", action="store_true",
                   help="the small dataset the notebook tests use (xrlab.sim.REDUCED); other options override it")
    add_executor_options(p, jobs_help="simulate in N local processes, or 'serial' in this one "
                                      "(default: one process per CPU)")
    p.add_argument("--compare", action="store_true", help="score the result and print paper vs simulation")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run_simulate)
    return p
