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
"sse"}`` on stdout (``xrlab ape`` adds ``"completion"``, and ``"recall"`` with ``--recall``);
everything else (detected formats, association and alignment summaries) goes to stderr.

``xrlab ape`` also says how much of the reference was tracked (:func:`xrlab.core.coverage.completion`:
the share of the reference's duration with an estimate pose within ``--max-diff``, gaps counted;
null for KITTI files, which have no time). ``--recall T,R`` (repeatable, e.g. ``--recall 0.05,5``)
adds LaMAR's recall (:func:`xrlab.core.coverage.recall`): the share of the reference's poses whose
estimate (after ``--align``) is within T metres and R degrees, a missing estimate counting as a
failure, as ``"recall": [{"t_m", "r_deg", "recall"}, ...]``.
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
from xrlab.core.coverage import completion, recall
from xrlab.core.metrics import ape, rpe
from xrlab.io.detect import TRAJECTORY_FORMATS
from xrlab.core.trajectory import FILE_ORDER_KEY
from xrlab.cli._args import existing_path, finite_float, nonneg_float, positive_float, recall_threshold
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
    pa.add_argument("--recall", type=recall_threshold, action="append", default=None, metavar="T,R",
                    help="also the share of REF's poses that EST gets within T metres and R degrees (after "
                         "--align; a missing pose fails, LaMAR's recall); repeatable, e.g. --recall 0.05,5")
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
    for label, tr in (("reference", ref), ("estimate", est)):
        changes = tr.meta.get("frame_changes")
        if changes:
            _say(f"warning: the {label} changes coordinate frame {len(changes)} time(s) (first at pose "
                 f"{changes[0][0]}: {changes[0][1]} -> {changes[0][2]}); one alignment across frames mixes unrelated "
                 "poses: score each frame apart (xrlab.core.xr_measures.frame_segments, align_piecewise)")
    args.unassociated = (ref, est)  # for completion and recall, which see every pose
    kitti = "kitti" in (ref.meta.get("format"), est.meta.get("format"))
    args.kitti = kitti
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


def _emit(result, args, extra=None):
    if args.json:
        out = {k: result.stats[k] for k in ("n", "rmse", "mean", "median", "std", "min", "max", "sse")}
        out.update({k: v for k, v in (extra or {}).items() if not k.startswith("_")})
        print(json.dumps(out))
    else:
        print(result.table())
        for line in _coverage_lines(extra or {}):
            print(line)
    return 0


def _coverage_lines(extra):
    lines = []
    if extra.get("completion") is not None:
        c = extra["_completion"]
        lines.append(f"completion  {c.completion:.6g} of {c.duration_s:.6g} s (lost {c.lost_s:.6g} s in "
                     f"{len(c.lost)} interval{'s' if len(c.lost) != 1 else ''})")
    for row in extra.get("recall", []):
        lines.append(f"recall      {row['recall']:.6g} within {row['t_m']:g} m and {row['r_deg']:g} deg")
    return lines


def _coverage(args):
    """``completion`` (and ``recall`` with --recall) of the whole, unassociated pair."""
    ref, est = args.unassociated
    if args.kitti:
        if args.recall:
            raise XrlabError("--recall needs timestamps; KITTI files have none (score a TUM or EuRoC file)")
        _say("completion: n/a (KITTI files have no time)")
        return {"completion": None}
    c = completion(ref, est, max_diff=args.max_diff, offset=args.offset)
    _say(f"completion: {c.completion:.6g} of the reference's {c.duration_s:.6g} s tracked; {len(c.lost)} lost "
         f"interval(s), {c.lost_s:.6g} s (gaps > {c.gap_s:.3g} s, tolerance {c.max_diff_s:g} s)")
    out = {"completion": c.completion, "_completion": c}
    if args.recall:
        fit = getattr(args, "alignment", None)
        est_w = fit.apply(est) if fit is not None else est
        rec = recall(ref, est_w, thresholds=args.recall, max_diff=args.max_diff, offset=args.offset)
        _say(f"recall: over {rec.n} reference poses, {rec.n_missing} without an estimate")
        out["recall"] = rec.stats["thresholds"]
    return out


def run_ape(args):
    r, e = _prepare(args)
    res = ape(r, e, relation=args.relation)
    save_outputs(args, res, ref=r, est=e)
    return _emit(res, args, _coverage(args))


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
