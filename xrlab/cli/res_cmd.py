"""``xrlab res``: compare saved runs (evo result zips, xrlab's or evo's) in one table and plot.

Examples
--------
    xrlab res run1.zip run2.zip evo_run.zip
    xrlab res runs/*.zip --json
    xrlab res runs/*.zip --save-plot runs.png --plot violin --plot-bounds 0,0.05

The table is tidy, one row per run x statistic (``run, statistic, value, unit, title, file``;
statistics ``n rmse mean median std min max sse`` in the label's unit, ``n`` the number of
errors), as evo_res's statistics table but long instead of wide. ``--json`` prints the same rows
as one JSON list. ``run`` is the result's ``est_name`` (its base name, as evo_res) or, with
``--use-filenames`` or when two runs share a name, the file name. Runs of different metrics
(titles) are listed but not plotted together: the plot needs one unit.

Over trials (``--trials``, as rpg_trajectory_evaluation's ``--mul_trials`` and ov_eval's
``error_comparison``): the runs are grouped into configurations (``--trials name``: the file name
without its trailing trial number, ``vio_MH01_2.zip`` -> ``vio_MH01``; ``--trials folder``: the
folder holding the zip) and each configuration gets the trials' ``n_trials, mean, sd, median,
min, max`` of one per-run ``--statistic`` (default ``rmse``; :mod:`xrlab.analysis.trials`).
``--latex FILE.tex`` writes them as a LaTeX table (``mean ± sd``, ``median (min, max)``; implies
``--trials name`` when ``--trials`` is not given).

    xrlab res runs/*.zip --trials --latex table.tex
    xrlab res runs/*/*.zip --trials folder --statistic mean --json
"""

from __future__ import annotations

import json
import os
import sys

from xrlab.analysis.trials import GROUPINGS, configuration_of, latex_table, trials_table
from xrlab.errors import XrlabError
from xrlab.cli._outputs import plot_bounds, plot_to_png, suffix_path
from xrlab.io._write import open_for_write
from xrlab.io.evo_results import load_results

__all__ = ["add_res_parser", "run_res", "tidy_rows"]

STATS = ("n", "rmse", "mean", "median", "std", "min", "max", "sse")


def add_res_parser(subparsers):
    p = subparsers.add_parser("res", help="compare saved result zips (evo's format) in a table and a plot",
                              description=__doc__.split("\n\n")[0])
    p.add_argument("files", metavar="FILE.zip", nargs="+", help="result files (xrlab --save-results or evo's)")
    p.add_argument("--json", action="store_true", help="print the tidy rows as one JSON list")
    p.add_argument("--use-filenames", action="store_true", help="label runs by file name instead of est_name")
    p.add_argument("--save-plot", metavar="FILE.png", type=suffix_path(".png"), default=None,
                   help="box (or violin) plot of each run's errors")
    p.add_argument("--plot", choices=("box", "violin"), default="box", help="kind of --save-plot (default: box)")
    p.add_argument("--plot-bounds", metavar="MIN,MAX", type=plot_bounds, default=None,
                   help="fixed error axis of --save-plot, in the runs' unit, so figures compare")
    p.add_argument("--trials", nargs="?", const="name", default=None, choices=GROUPINGS,
                   help="statistics over trials per configuration: configurations by file name without the trial "
                        "number (name, the default when given bare) or by folder")
    p.add_argument("--statistic", default="rmse", choices=[s for s in STATS if s != "n"],
                   help="the per-run statistic summarised over trials (default: rmse)")
    p.add_argument("--latex", metavar="FILE.tex", type=suffix_path(".tex"), default=None,
                   help="write the over-trials table as LaTeX (implies --trials)")
    p.set_defaults(func=run_res)


def _unit(label):
    # evo's label is "APE (m)": the unit is in the parentheses
    return label[label.rfind("(") + 1:label.rfind(")")] if label.endswith(")") and "(" in label else ""


def _labels(results, files, use_filenames):
    names = [os.path.basename(f) if use_filenames else os.path.basename(str(r.info.get("est_name", ""))) or
             os.path.basename(f) for r, f in zip(results, files)]
    dup = {n for n in names if names.count(n) > 1}
    if dup and not use_filenames:
        _say(f"runs named alike ({', '.join(sorted(dup))}): labelled by file name instead")
        names = [f if n in dup else n for n, f in zip(names, files)]
    return names


def tidy_rows(results, labels):
    """One dict per run x statistic: ``run, statistic, value, unit, title, file``."""
    rows = []
    for res, lab in zip(results, labels):
        unit = _unit(res.label)
        title = str(res.info.get("title", "")).replace("\n", " ")
        for k in STATS:
            if k == "n":
                v = res.n
            elif k in res.stats:
                v = res.stats[k]
            else:
                continue
            rows.append({"run": lab, "statistic": k, "value": v,
                         "unit": "" if k == "n" else (f"{unit}^2" if k == "sse" and unit else unit),
                         "title": title, "file": res.source})
    return rows


def _say(msg):
    print(msg, file=sys.stderr)


def _over_trials(results, args):
    """The over-trials rows (``--trials``), said on stdout (or as JSON) and written as LaTeX."""
    grouping = args.trials or "name"
    runs = []
    for res, f in zip(results, args.files):
        config, _ = configuration_of(f, grouping)
        if args.statistic not in res.stats:
            raise XrlabError(f"{f}: the result has no statistic {args.statistic!r} (it has "
                             f"{', '.join(sorted(res.stats))})")
        runs.append((config, float(res.stats[args.statistic]), _unit(res.label)))
    rows = trials_table(runs, statistic=args.statistic)
    if args.latex:
        path = open_for_write(args.latex)
        path.write_text(latex_table(rows, caption=f"{args.statistic} over trials per configuration"),
                        encoding="utf-8")
        _say(f"latex: {path}")
    if args.json:
        print(json.dumps(rows))
    else:
        import pandas as pd  # local import: pandas only for the printed table

        cols = ["configuration", "n_trials", "mean", "sd", "median", "min", "max", "unit"]
        print(pd.DataFrame(rows)[cols].to_string(index=False, float_format=lambda v: f"{v:.6g}"))
    return 0


def run_res(args):
    if args.plot_bounds is not None and not args.save_plot:
        raise XrlabError("--plot-bounds sets the axis of --save-plot; give --save-plot FILE.png too")
    results = [load_results(f, trajectories=False) for f in args.files]
    if args.trials or args.latex:
        if args.save_plot:
            raise XrlabError("--save-plot draws the runs' errors; give it without --trials / --latex")
        return _over_trials(results, args)
    labels = _labels(results, args.files, args.use_filenames)
    titles = {str(r.info.get("title", "")) for r in results}
    if len(titles) > 1:
        _say(f"the runs hold {len(titles)} different metrics (titles); compare like with like")
    rows = tidy_rows(results, labels)
    if args.json:
        print(json.dumps(rows))
    else:
        import pandas as pd  # local import: pandas only for the printed table, not for --json

        df = pd.DataFrame(rows)
        for t in sorted(titles):
            _say(f"title: {t}")
        print(df[["run", "statistic", "value", "unit"]].to_string(index=False, float_format=lambda v: f"{v:.6g}"))
    if args.save_plot:
        units = {r.label for r in results}
        if len(units) > 1:
            raise XrlabError(f"--save-plot: the runs measure different things ({', '.join(sorted(units))}); "
                             "plot each metric separately")
        missing = [f for r, f in zip(results, args.files) if r.n == 0]
        if missing:
            raise XrlabError(f"--save-plot: no error_array in {', '.join(missing)}")
        title = next(iter(titles)).replace("\n", " ") if len(titles) == 1 else None
        runs = [(lab, r.errors) for lab, r in zip(labels, results)]
        png = plot_to_png("results_figure", args.save_plot, runs, kind=args.plot, bounds=args.plot_bounds,
                          ylabel=results[0].label or "error", title=title)
        _say(f"plot: {png}")
    return 0
