"""``xrlab traj``: a trajectory file's facts, conversion between formats, and plots (evo_traj's jobs).

Examples
--------
    xrlab traj gt.txt est.txt --json
    xrlab traj est.txt --ref gt.txt --align se3 --save-plot traj.png
    xrlab traj gt.txt --convert kitti --out converted/
    xrlab traj run.bag --tf world,headset --convert tum --out converted/

``--json`` prints one JSON object per file (one per line), exactly
``{"name", "n", "duration_s", "path_length_m", "rate_hz", "t_start", "t_end", "gaps"}``:
``n`` poses; ``duration_s = t_end - t_start``; ``path_length_m`` the sum of the steps between
consecutive positions (evo's ``path_length``); ``rate_hz = (n - 1) / duration_s`` (the mean
rate; null for fewer than two poses); ``gaps`` the steps longer than ``--gap-factor`` (default 3)
times the median step, as ``[t_before, t_after]`` pairs in seconds. KITTI files have no time:
their "seconds" are frame indices. Everything else (formats read, refusals) goes to stderr.

``--convert FORMAT --out DIR`` writes each input as ``DIR/<stem>.<ext>``: ``tum`` (.tum),
``kitti`` (.kitti; timestamps are dropped, as the format has none), ``euroc`` (.csv, integer
nanoseconds) or ``bag`` (ROS 1 .bag of PoseStamped). With ``--ref``/``--align`` the aligned
trajectory is what is written and plotted (as evo_traj does with ``--align --save_as_*``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path

from xrlab import io
from xrlab.cli._outputs import plot_to_png, suffix_path
from xrlab.cli.metrics_cmd import FORMAT_CHOICES
from xrlab.core.align import align
from xrlab.core.associate import associate_with_report
from xrlab.core.facts import trajectory_facts
from xrlab.errors import XrlabError

__all__ = ["add_traj_parser", "run_traj", "CONVERT_FORMATS"]

#: --convert FORMAT -> file suffix
CONVERT_FORMATS = {"tum": ".tum", "kitti": ".kitti", "euroc": ".csv", "bag": ".bag"}
ALIGN_CHOICES = ("none", "se3", "sim3", "yaw")


def _positive(text):
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"{text!r}: must be a positive number")
    return v


def _frames(text):
    parts = [s.strip() for s in text.split(",")]
    if len(parts) != 2 or not all(parts):
        raise argparse.ArgumentTypeError(f"{text!r}: give PARENT,CHILD frame ids, e.g. world,headset")
    return tuple(parts)


def add_traj_parser(subparsers):
    p = subparsers.add_parser("traj", help="facts, conversion and plots of trajectory files",
                              description=__doc__.split("\n\n")[0])
    p.add_argument("files", metavar="FILE", nargs="+", help="trajectory files (any format xrlab reads)")
    p.add_argument("--format", default="auto", choices=FORMAT_CHOICES, metavar="F",
                   help=f"format of the FILEs and REF: {', '.join(FORMAT_CHOICES)} (default: auto)")
    p.add_argument("--topic", default=None, metavar="T",
                   help="for bags: the pose topic (default: the only one), or the /tf topic with --tf")
    p.add_argument("--tf", type=_frames, default=None, metavar="PARENT,CHILD",
                   help="for bags: read the /tf transform of CHILD in PARENT (chained, /tf_static included)")
    p.add_argument("--ref", metavar="REF", default=None, help="reference trajectory drawn with the others")
    p.add_argument("--align", default="none", choices=ALIGN_CHOICES,
                   help="align each FILE onto REF (Umeyama se3/sim3, or yaw only) before plotting/converting")
    p.add_argument("--max-diff", type=_positive, default=0.01, metavar="S",
                   help="association tolerance for --align, seconds (default: 0.01)")
    p.add_argument("--gap-factor", type=_positive, default=3.0, metavar="K",
                   help="a gap is a step longer than K x the median step (default: 3)")
    p.add_argument("--json", action="store_true", help="one JSON object of facts per file")
    p.add_argument("--convert", choices=sorted(CONVERT_FORMATS), default=None, metavar="FORMAT",
                   help=f"write each FILE as {', '.join(CONVERT_FORMATS)} into --out DIR")
    p.add_argument("--out", metavar="DIR", default=None, help="folder for --convert")
    p.add_argument("--save-plot", metavar="FILE.png", type=suffix_path(".png"), default=None,
                   help="draw the trajectories (top view, x/y/z over time) to a PNG")
    p.set_defaults(func=run_traj)


def _say(msg):
    print(msg, file=sys.stderr)


def _read(path, args, label):
    if not os.path.exists(path):
        raise XrlabError(f"{label} file not found: {path}")
    opts = {}
    if args.tf is not None:
        opts = {"parent_frame": args.tf[0], "child_frame": args.tf[1]}
    if args.topic is not None:
        opts["topic"] = args.topic
    fmt = args.format
    if opts:
        if fmt == "auto":
            fmt = io.detect_format(path)[0]
        if fmt != "bag":
            raise XrlabError(f"--{'tf' if args.tf else 'topic'} is for bags; {path} is {fmt}")
    traj, rep = io.read_with_report(path, fmt, **opts)
    _say(f"{label}: {path}: format {traj.meta.get('format')} ({traj.meta.get('format_reason', '')}); "
         f"{len(traj)} poses")
    if rep.refused_total or rep.repaired:
        _say(f"  {rep}")
    return traj


def _text(f):
    rate = "n/a" if f["rate_hz"] is None else f"{f['rate_hz']:.6g} Hz"
    lines = [f"{f['name']}:", f"  poses        {f['n']}", f"  duration     {f['duration_s']:.6g} s",
             f"  path length  {f['path_length_m']:.6g} m", f"  mean rate    {rate}",
             f"  time         {f['t_start']!r} .. {f['t_end']!r} s", f"  gaps         {len(f['gaps'])}"]
    lines += [f"    {a!r} .. {b!r} s ({b - a:.6g} s)" for a, b in f["gaps"][:10]]
    if len(f["gaps"]) > 10:
        lines.append(f"    ... {len(f['gaps']) - 10} more (--json lists all)")
    return "\n".join(lines)


def _write(traj, fmt, out_dir, src):
    target = Path(out_dir) / (Path(src).stem + CONVERT_FORMATS[fmt])
    if target.resolve() == Path(src).resolve():
        raise XrlabError(f"--convert would overwrite its input {src}; choose another --out")
    writer = {"tum": io.write_tum, "kitti": io.write_kitti, "euroc": io.write_euroc_gt, "bag": io.write_bag}[fmt]
    return writer(target, traj)


def run_traj(args):
    if args.convert and not args.out:
        raise XrlabError("--convert needs --out DIR (the folder to write into)")
    if args.out and not args.convert:
        raise XrlabError("--out is the folder of --convert; give --convert FORMAT too")
    if args.align != "none" and not args.ref:
        raise XrlabError(f"--align {args.align} aligns each FILE onto a reference; give --ref REF")
    if args.out and Path(args.out).exists() and not Path(args.out).is_dir():
        raise XrlabError(f"--out {args.out} is a file; it must be a folder (created if missing)")
    ref = _read(args.ref, args, "reference") if args.ref else None
    trajs = []
    for path in args.files:
        tr = _read(path, args, "file")
        if args.align != "none":
            r, e, rep = associate_with_report(ref, tr, max_diff=args.max_diff)
            _, res = align(r, e, method=args.align)
            tr = res.apply(tr)
            _say(f"  aligned ({args.align}) on {rep.n_matched} pairs, fit rmse {res.rmse:.6g} m")
        trajs.append(tr)
        f = trajectory_facts(tr, gap_factor=args.gap_factor)
        print(json.dumps(f) if args.json else _text(f))
        if args.convert:
            _say(f"  wrote {_write(tr, args.convert, args.out, path)}")
    if args.save_plot:
        title = f"{len(trajs)} trajectories" + (f", {args.align}-aligned onto {ref.name}" if args.align != "none" else "")
        _say(f"plot: {plot_to_png('trajectories_figure', args.save_plot, trajs, ref=ref, title=title)}")
    return 0
