"""``xrlab drift``: drift over path length (the KITTI odometry segment measure) from two files.

Reading, association (nearest timestamp, or by index for KITTI files) and alignment are those
of ``xrlab ape`` (:mod:`xrlab.cli.metrics_cmd`); then :func:`xrlab.core.drift.segment_drift`
(``--method kitti``, the default), :func:`xrlab.core.drift.subtrajectory_drift` (``--method rpg``)
or Monado's segment drift per metre and per second, :func:`xrlab.core.sdm.segment_drift_per_metre`
(``--method sdm``: re-anchor at a segment's start, grow it until the position error passes
``--tolerance``, 1 cm by default).

Examples
--------
    xrlab drift gt.txt est.txt                       # room-scale lengths 0.5,1,2,3,5 m
    xrlab drift 00_gt.txt 00_est.txt --lengths kitti --float32 --json   # the KITTI devkit
    xrlab drift gt.txt est.txt --lengths 1,2.5 --step-frames 1 --json

``--json`` prints exactly one JSON object ``{"n", "t_err_pct", "r_err_deg_per_m", "lengths":
{"<L>": {"n", "t_err_pct", "r_err_deg_per_m"}, ...}}`` on stdout, the lengths keyed as written
on the command line (``null`` where a length has no segment); with ``--method sdm`` the object of
:attr:`xrlab.core.sdm.SDMResult.stats` (``n``, ``sdm_m_per_m``, ``sds_m_per_s``, ``mean_length_m``,
...). Everything else goes to stderr.

    xrlab drift gt.txt est.txt --method sdm --tolerance 0.01 --json
"""

from __future__ import annotations

import argparse
import json

from xrlab.core.drift import segment_drift, subtrajectory_drift
from xrlab.core.sdm import SDM_TOLERANCE_M, segment_drift_per_metre
from xrlab.errors import XrlabError
from xrlab.cli._args import positive_float, positive_int, segment_lengths
from xrlab.cli._outputs import add_output_options, save_outputs
from xrlab.cli.metrics_cmd import _inputs, _prepare, _say

METHODS = ("kitti", "rpg", "sdm")


def add_drift_parser(subparsers):
    p = subparsers.add_parser("drift", help="drift over path segments (KITTI t_err %% and r_err deg/m)",
                              description="Drift over path length: KITTI's segment measure or rpg's "
                                          "sub-trajectory variant.")
    _inputs(p)
    p.add_argument("--lengths", type=segment_lengths, default=None, metavar="L1,L2,...",
                   help="segment lengths in metres, comma separated; 'room' = 0.5,1,2,3,5 (the default for "
                        "--method kitti), 'kitti' = 100,200,...,800; --method rpg defaults to 10-50%% of the path")
    p.add_argument("--step-frames", default=None, metavar="N",
                   help="a segment starts every N-th pose (KITTI: 10, the default; --method kitti only)")
    p.add_argument("--method", default="kitti", choices=METHODS,
                   help="kitti: the devkit's calcSequenceErrors; rpg: rpg_trajectory_evaluation's "
                        "sub-trajectories (every start, nearest end within 20%% of L); sdm: Monado's segment "
                        "drift per metre/second (re-anchored segments grown until the error passes --tolerance)")
    p.add_argument("--tolerance", type=positive_float, default=None, metavar="M",
                   help=f"--method sdm: the position error that ends a segment, metres (default {SDM_TOLERANCE_M:g})")
    p.add_argument("--float32", action="store_true",
                   help="the devkit's single precision (--method kitti only)")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object with n, t_err_pct, r_err_deg_per_m and per-length values")
    add_output_options(p)
    p.set_defaults(func=run_drift)


def _parse_step(text):
    try:
        return positive_int(text)
    except argparse.ArgumentTypeError:
        raise XrlabError(f"--step-frames {text!r}: must be a positive integer (KITTI: 10)") from None


def _compute(args):
    """Validate the options, read and associate, and compute; returns (result, labels)."""
    explicit = args.lengths is not None
    if args.plot_bounds is not None and args.save_plot is None:  # before any work, as ape/rpe
        raise XrlabError("--plot-bounds sets the colour scale of --save-plot; give --save-plot FILE.png too")
    if args.method == "sdm":
        for given, opt in ((explicit, "--lengths"), (args.step_frames is not None, "--step-frames"),
                           (args.float32, "--float32")):
            if given:
                raise XrlabError(f"{opt} does not apply to --method sdm (its segments end where the error passes "
                                 "--tolerance)")
        r, e = _prepare(args)
        res = segment_drift_per_metre(r, e, tolerance_m=SDM_TOLERANCE_M if args.tolerance is None else args.tolerance)
        _say(f"segments: {len(res)} (sdm, tolerance {res.tolerance_m:g} m; reference path "
             f"{res.info['path_length_m']:.4g} m; unfinished last segment dropped: {res.info['n_unfinished_dropped']})")
        return res, None, r, e
    if args.tolerance is not None:
        raise XrlabError("--tolerance applies to --method sdm only")
    if args.method == "rpg":
        if args.step_frames is not None:
            raise XrlabError("--step-frames applies to --method kitti only (rpg starts at every pose)")
        if args.float32:
            raise XrlabError("--float32 applies to --method kitti only")
    lengths, labels = segment_lengths("room") if args.lengths is None else args.lengths
    step = 10 if args.step_frames is None else _parse_step(args.step_frames)
    r, e = _prepare(args)
    if args.method == "rpg":
        res = (subtrajectory_drift(r, e, lengths=lengths, gravity_axis=args.gravity_axis) if explicit
               else subtrajectory_drift(r, e, gravity_axis=args.gravity_axis))
        if not explicit:
            labels = [f"{v:g}" for v in res.lengths]
    else:
        res = segment_drift(r, e, lengths=lengths, step_frames=step,
                            dtype="float32" if args.float32 else "float64")
    _say(f"segments: {len(res)} ({res.method}; reference path {res.info['path_length_m']:.4g} m)")
    return res, labels, r, e


def _emit_sdm(res, args, ref, est):
    s = res.stats
    if getattr(args, "save_results", None) or getattr(args, "save_plot", None):
        if len(res) == 0:
            raise XrlabError("no segment to save or plot: the error never passed the tolerance")
        title = f"SDM (tolerance / segment length, m/m), tolerance {res.tolerance_m:g} m\n{args.align} alignment"
        save_outputs(args, res.to_metric_result(ref, est), ref=ref, est=est, title=title)
    if args.json:
        print(json.dumps(s))
        return 0
    print(f"drift (sdm, tolerance {s['tolerance_m']:g} m): {s['n']} segments, SDM {_fmt(s['sdm_m_per_m'], 'm/m')} "
          f"(sd {_fmt(s['sdm_sd'], 'm/m')}), SDS {_fmt(s['sds_m_per_s'], 'm/s')}")
    print(f"  mean segment {_fmt(s['mean_length_m'], 'm')}, {_fmt(s['mean_duration_s'], 's')}; "
          f"{_fmt(s['segments_per_m'], 'segments/m')}, {_fmt(s['segments_per_s'], 'segments/s')}")
    return 0


def _emit(res, labels, args, ref, est):
    if args.method == "sdm":
        return _emit_sdm(res, args, ref, est)
    summary = res.summary(labels)
    if getattr(args, "save_results", None) or getattr(args, "save_plot", None):
        if len(res) == 0:
            raise XrlabError("no segment to save or plot: the reference path is shorter than every length "
                             "(give shorter --lengths)")
        title = (f"drift t_err (%) over {res.method} segments of "
                 f"{', '.join(labels)} m\n{args.align} alignment")
        save_outputs(args, res.to_metric_result(ref, est), ref=ref, est=est, title=title)
    if args.json:
        print(json.dumps(summary))
        return 0
    print(f"drift ({res.method}): {summary['n']} segments, t_err {_fmt(summary['t_err_pct'], '%')}, "
          f"r_err {_fmt(summary['r_err_deg_per_m'], 'deg/m')}")
    for lab, v in summary["lengths"].items():
        print(f"  {lab:>8} m  n={v['n']:<6d} t_err {_fmt(v['t_err_pct'], '%'):>12}  "
              f"r_err {_fmt(v['r_err_deg_per_m'], 'deg/m'):>16}")
    return 0


def _fmt(v, unit):
    return "n/a" if v is None else f"{v:.6g} {unit}"


def run_drift(args):
    res, labels, ref, est = _compute(args)
    return _emit(res, labels, args, ref, est)
