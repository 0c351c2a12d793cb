"""``xrlab ape`` and ``xrlab rpe``: score an estimate against a reference from two files.

The order of operations is evo's (``evo_ape``/``evo_rpe``): read both files, associate by
nearest timestamp (by index for KITTI files), align if asked, compute the metric. Defaults are
evo's too: no alignment, ``--max-diff 0.01`` s, offset 0, relation ``trans``, RPE delta 1 frame
with consecutive pairs taken from the estimate.

Examples
--------
    xrlab ape gt.txt est.txt --align se3
    xrlab rpe gt.txt est.txt --align se3 --delta 0.1 --delta-unit m --all-pairs --relation point_distance --json

Reading follows evo too (``--stamps evo``, the default): TUM, Vicon and EuRoC files keep every
row in file order, repeated and unsorted stamps included, and association treats them as
``evo_ape`` does, so n and every statistic are evo 1.38.1's on the files evo reads. The load
report on stderr says what was odd about a file. ``--stamps sort`` applies xrlab's reader
policy instead (stable sort, repeated stamps dropped, the first kept); ``--stamps raise`` refuses
such files. ``--on-bad-lines skip`` drops and counts malformed lines and a junk trailer of any
length (default: refuse them, except a trailer of a few lines).

``--json`` prints exactly one JSON object ``{"n", "rmse", "mean", "median", "std", "min", "max",
"sse"}`` on stdout; everything else (detected formats, association and alignment summaries) goes
to stderr.
"""

from __future__ import annotations

import json
import os
import sys

from xrlab import io
from xrlab.errors import AlignmentError, ArgumentError, XrlabError
from xrlab.core.align import REFUSED_VERDICTS, align, check_mirror, mirror_message
from xrlab.core.associate import associate_by_index, associate_with_report
from xrlab.core.frames import FRAMES, UNKNOWN
from xrlab.core.metrics import ape, rpe
from xrlab.io.detect import TRAJECTORY_FORMATS
from xrlab.core.trajectory import FILE_ORDER_KEY
from xrlab.cli._args import existing_path, finite_float, nonneg_float, positive_float
from xrlab.cli.calibrate_cmd import right_handed_pair
from xrlab.cli._outputs import add_output_options, save_outputs

#: trajectory formats the two commands do not offer
_NOT_SCORED = ("euroc-leica", "orb-log")
#: the trajectory formats the two commands accept (``auto`` detects from the content)
FORMAT_CHOICES = ("auto", *(f for f in TRAJECTORY_FORMATS if f not in _NOT_SCORED))
ALIGN_CHOICES = ("none", "se3", "sim3", "scale", "yaw", "origin")
RELATION_CHOICES = ("trans", "angle_deg", "angle_rad", "full", "point_distance")
DELTA_UNIT_CHOICES = ("f", "m", "s", "deg", "rad")
FRAME_CHOICES = (*FRAMES, UNKNOWN)
#: ``--stamps`` -> the readers' ``time_order`` (:mod:`xrlab.io._common`)
STAMPS_CHOICES = {"evo": "file", "sort": "sort", "raise": "raise"}
#: the formats whose readers take ``time_order`` (the text formats evo reads, and Vicon = TUM bytes)
_TIME_ORDER_FORMATS = ("tum", "vicon", "euroc")


def _common(p):
    _inputs(p)
    p.add_argument("--relation", default="trans", choices=RELATION_CHOICES,
                   help="pose relation (default: trans)")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object with n, rmse, mean, median, std, min, max, sse")


def _inputs(p):
    """REF, EST and the reading, association and alignment options (used by ``xrlab drift`` too)."""
    p.add_argument("ref", metavar="REF", type=existing_path, help="reference trajectory file (e.g. motion capture)")
    p.add_argument("est", metavar="EST", type=existing_path, help="estimated trajectory file (e.g. the headset)")
    p.add_argument("--ref-format", default="auto", choices=FORMAT_CHOICES, metavar="F",
                   help=f"format of REF: {', '.join(FORMAT_CHOICES)} (default: auto, detected and said on stderr)")
    p.add_argument("--est-format", default="auto", choices=FORMAT_CHOICES, metavar="F",
                   help="format of EST (same choices; default: auto)")
    p.add_argument("--align", default="none", choices=ALIGN_CHOICES,
                   help="align EST onto REF before scoring: Umeyama se3/sim3, scale only, yaw only "
                        "(4-DoF), or origin (default: none, as evo)")
    p.add_argument("--gravity-axis", choices=("x", "y", "z"), default=None,
                   help="up axis for --align yaw when the files' frame convention does not say it")
    p.add_argument("--max-diff", type=nonneg_float, default=0.01, metavar="S",
                   help="largest time difference of an associated pair, seconds (default: 0.01)")
    p.add_argument("--offset", type=finite_float, default=0.0, metavar="S",
                   help="seconds added to EST's timestamps for matching, t_ref = t_est + offset (default: 0)")
    p.add_argument("--stamps", default="evo", choices=tuple(STAMPS_CHOICES),
                   help="repeated or unsorted timestamps in TUM/Vicon/EuRoC files: evo keeps every row in "
                        "file order as evo does (default), sort sorts and drops repeats, raise refuses the file")
    p.add_argument("--on-bad-lines", default="raise", choices=("raise", "skip"),
                   help="malformed lines, and a junk trailer longer than a few lines: raise (default) or "
                        "skip (drop and count them in the load report)")
    p.add_argument("--est-frame", choices=FRAME_CHOICES, default=None,
                   help="EST's frame convention, overriding the reader's; a left-handed one (unity) is converted "
                        "to the right-handed arkit convention first, as is a left-handed REF (default: the reader's)")
    p.add_argument("--no-handedness-check", action="store_true",
                   help="score a mirrored EST as it is (evo's behaviour) instead of refusing it; by default a "
                        "mirror, or positions and orientations of opposite handedness, is refused, also without --align")


def add_metrics_parsers(subparsers):
    pa = subparsers.add_parser("ape", help="absolute pose error of EST against REF",
                               description="Absolute pose error (evo_ape semantics).")
    _common(pa)
    add_output_options(pa)
    pa.set_defaults(func=run_ape)
    pr = subparsers.add_parser("rpe", help="relative pose error of EST against REF",
                               description="Relative pose error (evo_rpe semantics).")
    _common(pr)
    add_output_options(pr)
    pr.add_argument("--delta", type=positive_float, default=1.0, metavar="D",
                    help="pair spacing in --delta-unit, > 0; a whole number of frames for f (default: 1)")
    pr.add_argument("--delta-unit", default="f", choices=DELTA_UNIT_CHOICES,
                    help="f frames, m metres of path, s seconds, deg/rad rotation (default: f)")
    pr.add_argument("--all-pairs", action="store_true",
                    help="use all pairs instead of consecutive ones (see xrlab.core.metrics.rpe_pairs)")
    pr.add_argument("--pairs-from-reference", action="store_true",
                    help="choose the pairs on REF instead of EST")
    pr.add_argument("--rel-delta-tol", type=nonneg_float, default=0.1, metavar="X",
                    help="all-pairs tolerance as a fraction of delta (default: 0.1)")
    pr.set_defaults(func=run_rpe)


def _say(msg):
    print(msg, file=sys.stderr)


def _read(path, fmt, label, args):
    if not os.path.exists(path):
        raise XrlabError(f"{label} file not found: {path}")
    reason = f"format={fmt!r} given"
    if fmt == "auto":
        fmt, reason = io.detect_format(path)
    opts = {"on_bad_lines": args.on_bad_lines}
    if fmt in _TIME_ORDER_FORMATS:
        opts["time_order"] = STAMPS_CHOICES[args.stamps]
    traj, rep = io.read_with_report(path, fmt, **opts)
    traj.meta["format_reason"] = reason
    _say(f"{label}: {path}: format {traj.meta.get('format', fmt)} ({reason}); {len(traj)} poses")
    if rep.refused_total or rep.repaired:
        _say(f"  {rep}")
    return traj


def _prepare(args):
    """Read, associate and align; returns (ref_matched, est_aligned)."""
    ref = _read(args.ref, args.ref_format, "reference", args)  # readers always name it (file stem, bag topic)
    est = _read(args.est, args.est_format, "estimate", args)
    ref, est = _conventions(ref, est, args)
    kitti = "kitti" in (ref.meta.get("format"), est.meta.get("format"))
    if kitti:
        r, e = associate_by_index(ref, est)
        _say(f"association: by frame (KITTI files have no timestamps): {r.meta['association'].summary()}")
    else:
        r, e, report = associate_with_report(ref, est, max_diff=args.max_diff, offset=args.offset)
        _say(f"association: {report.summary()}")
    check = not args.no_handedness_check
    if args.align != "none":
        e, res = align(r, e, method=args.align, gravity_axis=args.gravity_axis, check_handedness=check)
        args.alignment = res  # for --save-results
        _say(f"alignment: {args.align} from {res.n_used} poses, scale {res.scale:.9g}, "
             f"fit rmse {res.rmse:.6g} m")
    elif check:  # unaligned, a mirrored estimate would still be scored: refuse it as align does
        mc = check_mirror(r, e)
        if mc.verdict in REFUSED_VERDICTS:
            raise AlignmentError(mirror_message(r, e, mc))
    return r, e


def _conventions(ref, est, args):
    """--est-frame, then left-handed trajectories converted to the right-handed arkit convention
    (a reflection changes no distance, so the metrics are those of the pair in one convention)."""
    notes = []
    ref, est = right_handed_pair(ref, est.replace(frame=args.est_frame) if args.est_frame else est,
                                 ("reference", "estimate"), "--est-frame", notes, dev_frame=est.frame)
    for n in notes:
        _say(f"note: {n}")
    return ref, est


def _emit(result, args):
    if args.json:
        print(json.dumps({k: result.stats[k] for k in ("n", "rmse", "mean", "median", "std", "min", "max", "sse")}))
    else:
        print(result.table())
    return 0


def run_ape(args):
    r, e = _prepare(args)
    res = ape(r, e, relation=args.relation)
    save_outputs(args, res, ref=r, est=e)
    return _emit(res, args)


def run_rpe(args):
    delta = args.delta
    if args.delta_unit == "f":  # checked before reading the files
        if delta != int(delta):
            raise ArgumentError("argument --delta", f"a delta in frames (--delta-unit f) must be a whole number (an integer), got {delta:g}")
        delta = int(delta)
    r, e = _prepare(args)
    if args.delta_unit == "s" and any(tr.meta.get(FILE_ORDER_KEY) for tr in (r, e)):
        raise XrlabError("--delta-unit s needs time-ordered poses, but a file's stamps go back and were kept in "
                         "file order (--stamps evo; evo has no seconds unit): pass --stamps sort")
    res = rpe(r, e, delta=delta, delta_unit=args.delta_unit, all_pairs=args.all_pairs, relation=args.relation,
              pairs_from_reference=args.pairs_from_reference, rel_delta_tol=args.rel_delta_tol)
    _say(f"pairs: {len(res)} ({'all' if args.all_pairs else 'consecutive'}, delta {delta} "
         f"{args.delta_unit}, chosen on the {'reference' if args.pairs_from_reference else 'estimate'})")
    save_outputs(args, res, ref=r, est=e)
    return _emit(res, args)
