"""``xrlab study DIR [--json]``: score a whole testbed dataset and print the overall table both ways."""

from __future__ import annotations

import json
import sys

from ._args import comma_choices, existing_dir

#: the scoring ways `--ways` takes (the keys of xrlab.study.WAYS, kept here so that --help imports no pandas)
WAY_CHOICES = ("authors", "sound")


def register(sub):
    p = sub.add_parser("study", help="score a whole testbed dataset; the paper's overall table, both ways")
    p.add_argument("root", metavar="DIR", type=existing_dir, help="dataset root (S1_Rotation_Featurerich_50/data0/... folders)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of tables")
    p.add_argument("--ways", default=list(WAY_CHOICES), type=comma_choices(WAY_CHOICES),
                   help="comma-separated: authors, sound (default both)")
    p.add_argument("--inline", action="store_true", help="run in this process (no process pool)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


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


def run(args):
    from .. import study

    ways = args.ways
    res = study.score_dataset(args.root, ways=ways, executor="inline" if args.inline else None,
                              progress=not args.no_progress and not args.json)
    doc, tables = {}, {}
    if "authors" in ways:
        t = study.overall_table(res.scores, way="authors")
        tables["authors (the paper's exact settings; mean of per-scenario means; AVP/ORB3 from S2)"] = t
        doc["authors"] = _by_device(t, {("RPE", "mean"): "rpe_mean_m", ("APE", "mean"): "ape_mean_m"})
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
                d[dev][f"{k}_mean_ci95_m"] = [float(r["ci_low_cm"]) / 100.0, float(r["ci_high_cm"]) / 100.0]
        doc["sound"] = d
    problems = res.log[res.log["problem"].astype(bool)] if len(res.log) else res.log
    if args.json:
        print(json.dumps(doc, indent=1))
    else:
        from .. import paper

        pap = paper.overall_table().set_index(["device", "metric"])["value_cm"]
        for title, t in tables.items():
            print(f"\n{title}")
            t = t.assign(paper_cm=[pap.get((d, m)) for d, m in zip(t["device"], t["metric"])])
            wide = t.pivot_table(index="device", columns="metric", values=["value_cm", "paper_cm", "pct_of_avp"],
                                 sort=False)
            print(wide.round(2).to_string())
    for _, r in problems.iterrows():
        print(f"note: {r['recording']} {r['device']} ({r['way']}): {r['problem']}", file=sys.stderr)
    return 0
