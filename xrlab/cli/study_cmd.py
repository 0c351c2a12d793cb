"""``xrlab study DIR [--json]``: score a whole testbed dataset and print the overall table each way
(``authors``, ``authors_fixed``, ``sound``; the JSON's keys are the way names).

The dataset folder is only read: the scores are cached (data only) and a derived calibration is
kept in the cache folder (``--work DIR``, else ``$XRLAB_CACHE``, ``$XDG_CACHE_HOME/xrlab`` or
``~/.cache/xrlab``); ``--write-calibration`` writes ``calibration.json`` into the dataset on
request. ``--jobs N|serial`` runs the calibration and the scoring in N local processes or in this
one, ``--scheduler ADDRESS`` on a dask.distributed cluster (the same scores, to the bit on
machines of one CPU model). Every recording/device that could not be scored is named on stderr (``not scored:``)
and in the JSON (``not_scored``); the exit status is 0 when the rest was scored. Every
ground-truth file from which the sound way dropped motion-capture dropouts is named on stderr
(``cleaned:``, with the rows dropped by kind and the share of its time) and in the JSON
(``cleaned``).
"""

from __future__ import annotations

import json
import sys
import warnings
from pathlib import Path

from xrlab.analysis import cache
from xrlab.errors import CacheWarning, XrlabError

from xrlab.cli._args import comma_choices, existing_dir
from xrlab.cli._executor import add_executor_options, open_executor

#: the scoring ways `--ways` takes (the keys of xrlab.analysis.study.WAYS, kept here so that --help imports no pandas)
WAY_CHOICES = ("authors", "authors_fixed", "sound")


def add_study_parser(sub):
    p = sub.add_parser("study", help="score a whole testbed dataset; the paper's overall table, each way")
    p.add_argument("root", metavar="DIR", type=existing_dir, help="dataset root (S1_Rotation_Featurerich_50/data0/... folders)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of tables")
    p.add_argument("--ways", default=list(WAY_CHOICES), type=comma_choices(WAY_CHOICES),
                   help="comma-separated: authors (their code, bugs included), authors_fixed (their settings, "
                        "bugs fixed), sound (default all three)")
    add_executor_options(p, jobs_help="calibrate and score in N local processes, or 'serial' in this one "
                                      "(default: one process per CPU)",
                         scheduler_help="calibrate and score on a dask.distributed cluster, e.g. tcp://HOST:8786")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--work", metavar="DIR", default=None,
                   help="folder for caches and derived files such as the calibration (default $XRLAB_CACHE, "
                        "else $XDG_CACHE_HOME/xrlab, else ~/.cache/xrlab); the dataset is never written")
    p.add_argument("--refresh", action="store_true", help="score again even when the cache holds the result")
    p.add_argument("--write-calibration", action="store_true",
                   help="write the calibration used into the dataset as DIR/calibration.json (off by default)")
    p.set_defaults(func=run_study)


def _by_device(table, metrics):
    out = {}
    for dev, g in table.groupby("device", sort=False):
        entry = {}
        for (metric, stat), key in metrics.items():
            v = g.loc[g["metric"] == metric, "value_cm"]
            if len(v):
                entry[key] = float(v.iloc[0]) / 100.0
        out[dev] = entry
    return out


def run_study(args):
    from xrlab.analysis import paper, study  # local import: pandas and statsmodels only for this command

    ways = args.ways
    # absolute: the jobs carry the recordings' paths to workers that may run in another folder
    root = Path(args.root).resolve()
    work = cache.work_dir(args.work) if args.work is not None else None
    caught = []
    try:  # the warnings are shown even when scoring fails
        with warnings.catch_warnings(record=True) as caught, open_executor(args) as executor:
            warnings.simplefilter("always", CacheWarning)
            res = study.load_or_score(root, ways=ways, executor=executor,
                                      progress=not args.no_progress and not args.json, refresh=args.refresh,
                                      work=work)
    finally:
        _report_warnings(caught, CacheWarning)
    doc, tables = {}, {}
    for way, title in (("authors", "authors (their code, bugs included; mean of per-scenario means; AVP/ORB3 from S2)"),
                       ("authors_fixed", "authors_fixed (their settings, bugs fixed: least-squares lever arms, "
                                         "xrlab's piecewise alignment for ORB3)")):
        if way in ways:
            t = study.overall_table(res.scores, way=way)
            tables[title] = t
            doc[way] = _by_device(t, {("RPE", "mean"): "rpe_mean_m", ("APE", "mean"): "ape_mean_m"})
    if "sound" in ways:
        mean = study.overall_table(res.scores, way="sound", statistic="mean", ci=True)
        rmse = study.overall_table(res.scores, way="sound", statistic="rmse")
        tables["sound (full extrinsic, interpolated truth, SE(3) for all, RPE translation; mean, both groups, 95% CI)"] = mean
        d = _by_device(mean, {("RPE", "mean"): "rpe_mean_m", ("APE", "mean"): "ape_mean_m"})
        for dev, e in _by_device(rmse, {("RPE", "rmse"): "rpe_rmse_m", ("APE", "rmse"): "ape_rmse_m"}).items():
            d.setdefault(dev, {}).update(e)
        for dev, g in mean.groupby("device"):
            for _, r in g.iterrows():
                k = r["metric"].lower()
                if r["no_interval"]:  # null, never NaN (not JSON) nor a zero-width [x, x]; and why
                    d[dev][f"{k}_mean_ci95_m"] = None
                    d[dev][f"{k}_mean_ci95_missing"] = r["no_interval"]
                else:
                    d[dev][f"{k}_mean_ci95_m"] = [float(r["ci_low_cm"]) / 100.0, float(r["ci_high_cm"]) / 100.0]
        doc["sound"] = d
    not_scored = res.scores.attrs.get("not_scored", [])
    doc["not_scored"] = not_scored
    cleaned = res.scores.attrs.get("cleaned", [])
    doc["cleaned"] = cleaned
    scored = res.log["scored"].astype(bool) if "scored" in res.log else True
    problems = res.log[res.log["problem"].astype(bool) & scored] if len(res.log) else res.log
    if args.json:
        print(json.dumps(doc, indent=1))
    else:
        pap = paper.overall_cm().set_index(["device", "metric"])["value_cm"]
        for title, t in tables.items():
            print(f"\n{title}")
            print(_text_table(t, pap))
    for _, r in problems.iterrows():
        print(f"note: {r['recording']} {r['device']} ({r['way']}): {r['problem']}", file=sys.stderr)
    _print_not_scored(not_scored)
    _print_cleaned(cleaned)
    if args.write_calibration:
        return _write_calibration(args.root, work)
    return 0


def _text_table(t, pap):
    """One overall table as text: per device and metric this run's value, the paper's and % of AVP
    (cm), and the 95 % interval where the table has one ("—" where a row has none, the reasons
    listed under the table)."""
    import pandas as pd

    rows, missing = [], []
    for _, r in t.iterrows():
        row = {"device": r["device"], "metric": r["metric"], "value_cm": round(float(r["value_cm"]), 2),
               "paper_cm": pap.get((r["device"], r["metric"])), "pct_of_avp": round(float(r["pct_of_avp"]), 1)}
        if "ci_low_cm" in t.columns:
            if r["no_interval"]:
                row["95% CI (cm)"] = "—"
                missing.append(f"  — {r['device']} {r['metric']}: {r['no_interval']}")
            else:
                row["95% CI (cm)"] = f"[{r['ci_low_cm']:.2f}, {r['ci_high_cm']:.2f}]"
        rows.append(row)
    text = pd.DataFrame(rows).to_string(index=False)
    return "\n".join([text, *(["no interval:"] + missing if missing else [])])


def _report_warnings(caught, CacheWarning):
    """Cache warnings once on stderr (one line, however many entries were not written); others as usual."""
    cache_msgs = [str(w.message) for w in caught if issubclass(w.category, CacheWarning)]
    if cache_msgs:
        more = f" ({len(cache_msgs) - 1} more cache entries not written)" if len(cache_msgs) > 1 else ""
        print(f"xrlab study: warning: {cache_msgs[0]}{more}", file=sys.stderr)
    for w in caught:
        if not issubclass(w.category, CacheWarning):
            warnings.showwarning(w.message, w.category, w.filename, w.lineno)


def _print_not_scored(entries):
    """One ``not scored:`` line per recording/device and reason (the ways it concerns in brackets)."""
    grouped = {}
    for e in entries:
        key = (e["recording"], e["device"], e["reason"])
        grouped.setdefault(key, []).append(e["way"])
    for (rec, dev, reason), ways in grouped.items():
        what = rec if dev is None else f"{rec} {dev}"
        ways = [w for w in ways if w]
        print(f"not scored: {what}" + (f" ({', '.join(ways)})" if ways else "") + f": {reason}", file=sys.stderr)
    if entries:
        print(f"xrlab study: {len(grouped)} recording/device entries not scored (listed above); "
              "the tables are over what was scored", file=sys.stderr)


def _print_cleaned(entries):
    """One ``cleaned:`` line per ground-truth file that lost rows to dropouts (its ways in brackets)."""
    grouped = {}
    for e in entries:
        key = (e["recording"], e["device"], e["file"], e["n_dropped"], e["n_rows"], e["share_of_time"],
               tuple(sorted(e["rows"].items())))
        grouped.setdefault(key, []).append(e["way"])
    for (rec, dev, file, n, n_rows, share, rows), ways in grouped.items():
        kinds = ", ".join(f"{k} {v}" for k, v in rows if v)
        print(f"cleaned: {rec} {dev} {file} ({', '.join(w for w in ways if w)}): dropped {n} of {n_rows} rows "
              f"({kinds}), {100.0 * share:.1f} % of its time", file=sys.stderr)
    if entries:
        print(f"xrlab study: motion-capture dropouts dropped from {len(grouped)} ground-truth file(s) (listed "
              "above; xrlab.core.hygiene.find_dropouts)", file=sys.stderr)


def _write_calibration(root, work):
    from xrlab.analysis import extrinsics  # local import: as in run_study

    own = Path(root) / extrinsics.CALIBRATION_FILE
    if own.exists():
        print(f"xrlab study: {own} already exists (it is the calibration used); not rewritten", file=sys.stderr)
        return 0
    ext, source = extrinsics.ensure_calibration(root, progress=False, work=work)
    try:
        path = extrinsics.write_calibration(root, ext, source)
    except OSError as exc:
        raise XrlabError(f"--write-calibration: cannot write {own} ({exc.strerror or exc}); the scores above "
                         "are complete and cached") from None
    print(f"xrlab study: wrote {path}", file=sys.stderr)
    return 0
