"""``xrlab calibrate REF DEV``: the device frame in the reference body frame, world and clock.

Prints the lever arm, the rotation of the extrinsic, the time offset, residuals, the noise model
and standard errors (or, with ``--json``, one JSON object, with the lever arm's covariance, its
degrees of freedom and 95 % region, and the offset's 95 % interval). See
:func:`xrlab.core.calib.calibrate`.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from xrlab.core.frames import FRAMES, UNKNOWN, describe_conversion, handedness
from xrlab.io import read
from xrlab.io.detect import TRAJECTORY_FORMATS
from xrlab.cli._args import existing_path, finite_float

DEV_FRAMES = (*FRAMES, UNKNOWN)
FORMAT_CHOICES = ("auto", *TRAJECTORY_FORMATS)


def _time_offset(text):
    """argparse type of --time-offset: 'estimate' or finite seconds."""
    if text == "estimate":
        return "estimate"
    try:
        return finite_float(text)
    except argparse.ArgumentTypeError as exc:
        raise argparse.ArgumentTypeError(f"must be 'estimate' or seconds; {exc}") from None


def to_right_handed(traj, label, notes):
    """Convert a left-handed trajectory to the right-handed ARKit convention, saying so in ``notes``."""
    if traj.frame != UNKNOWN and handedness(traj.frame) == "left":
        notes.append(f"{label}: {describe_conversion(traj.frame, 'arkit')} first "
                     "(no rigid transform absorbs a mirror)")
        return traj.in_frame("arkit")
    return traj


def right_handed_pair(ref, other, labels, option, notes, *, dev_frame):
    """Both trajectories right-handed (:func:`to_right_handed`); ``other`` already carries the frame
    ``option`` gave, and ``dev_frame`` is what its reader said (noted when overridden)."""
    if other.frame != dev_frame and dev_frame != UNKNOWN:
        notes.append(f"{labels[1]}: frame {dev_frame!r} from the reader overridden by {option} {other.frame}")
    return to_right_handed(ref, labels[0], notes), to_right_handed(other, labels[1], notes)


def run_calibrate(args):
    from xrlab.core.calib import calibrate  # local import: scipy.optimize and tqdm only for this command

    offset = args.time_offset
    ref = read(args.ref, format=args.ref_format)
    dev = read(args.dev, format=args.dev_format)
    notes = []
    ref, dev = right_handed_pair(ref, dev.replace(frame=args.dev_frame) if args.dev_frame else dev,
                                 ("reference", "device"), "--dev-frame", notes, dev_frame=dev.frame)
    cal = calibrate(ref, dev, time_offset=offset)
    out = cal.to_dict()
    out["notes"] = notes + out["notes"]
    out.update(reference=str(args.ref), device=str(args.dev), device_frame=dev.frame)
    if args.json:
        json.dump(out, sys.stdout, indent=2)
        sys.stdout.write("\n")
        return 0
    for n in out["notes"]:
        print(f"note: {n}")
    print(f"pairs: {cal.n_pairs} of {cal.n_device} device poses")
    print(cal.summary())
    se = cal.std_errors
    how = ("independent residuals; x{:.1f} for the residuals' autocorrelation".format(
        cal.residual_stats["std_error_inflation_ar1"]) if cal.noise.get("model", "white") == "white"
        else "the noise model's, autocorrelation allowed for")
    print("std errors (1 sigma, {}): rotation ({}) deg, world rotation ({}) deg, world translation ({}) mm".format(
        how, ", ".join(f"{v:.4f}" for v in se["rotation_deg"]) if se["rotation_deg"] is not None else "-",
        ", ".join(f"{v:.4f}" for v in se["world_rotation_deg"]),
        ", ".join(f"{v * 1e3:.3f}" for v in se["world_translation_m"])))
    with np.printoptions(precision=6, suppress=True):
        print("extrinsic T_MD (device pose in the reference body frame):")
        print(np.asarray(cal.extrinsic))
        print("world T_W'W (device world in the reference world):")
        print(np.asarray(cal.world))
    return 0


def add_calibrate_parser(subparsers):
    p = subparsers.add_parser(
        "calibrate",
        help="extrinsic calibration: device frame in the reference body frame (+ world, clock offset)",
        description=("Solve T_ref(t_dev + offset) X = Y T_dev(t_dev) for the extrinsic X (the device pose in the "
                     "reference body frame; its translation is the lever arm), the world transform Y and, "
                     "optionally, the clock offset (t_reference = t_device + offset)."),
    )
    p.add_argument("ref", metavar="REF", type=existing_path, help="reference trajectory file (motion capture rigid body, robot tool)")
    p.add_argument("dev", metavar="DEV", type=existing_path, help="device trajectory file (the headset's own poses)")
    p.add_argument("--ref-format", default="auto", metavar="F", choices=FORMAT_CHOICES,
                   help=f"reference file format: {', '.join(FORMAT_CHOICES)} (default: auto)")
    p.add_argument("--dev-format", default="auto", metavar="F", choices=FORMAT_CHOICES,
                   help="device file format (same choices; default: auto)")
    p.add_argument("--dev-frame", choices=DEV_FRAMES, default=None,
                   help="the device's frame convention; a left-handed one (unity) is converted to the "
                        "right-handed arkit convention first (default: what the reader says)")
    p.add_argument("--time-offset", default=None, metavar="{estimate,SECONDS}", type=_time_offset,
                   help="'estimate' (from the data, then refined), or a known offset in seconds with "
                        "t_reference = t_device + offset (default: 0, clocks already synchronised)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run_calibrate)
    return p
