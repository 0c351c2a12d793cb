"""Statistics over repeated trials of one configuration, and the LaTeX table a paper prints.

What rpg_trajectory_evaluation's ``analyze_trajectories.py --mul_trials N`` and OpenVINS'
``ov_eval error_comparison`` report per configuration (algorithm x dataset) over its trials:

- rpg (``MulTrajError``, ``results_writer.compute_statistics``): of each trial's ATE RMSE, the
  mean, median, std, min and max; its ``--rmse_table`` LaTeX cells read
  ``mean, median (min - max)``; its std is ``np.std`` (population, ddof 0);
- ov_eval (``Statistics::calculate``, ``error_comparison``): mean and std of the trials' RMSE,
  std with ``n - 1`` (sample), printed in a LaTeX table.

Here: per configuration, ``n_trials``, ``mean``, ``sd`` (sample, ``ddof=1`` as ov_eval; None for
one trial; rpg's population sd is ``sd * sqrt((n - 1) / n)``), ``median``, ``min``, ``max`` of
the per-trial values of one statistic (APE RMSE by default), and :func:`latex_table` with cells
``mean ± sd`` and ``median (min, max)``.

Grouping runs into configurations (:func:`configuration_of`): by the file name with the trial
number dropped (``vio_MH01_2.zip`` -> ``vio_MH01``: a trailing ``_N``, ``-N``, ``.N``, ``trialN``
or ``runN``), or by the folder holding the file (``runs/vio_MH01/0.zip``).
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from xrlab.errors import XrlabError

__all__ = ["GROUPINGS", "configuration_of", "trial_statistics", "trials_table", "latex_table"]

#: how :func:`configuration_of` names a run's configuration
GROUPINGS = ("name", "folder")
_TRIAL = re.compile(r"^(?P<config>.+?)(?:[_\-.](?:trial|run)?|trial|run)(?P<trial>\d+)$", re.IGNORECASE)


def configuration_of(path, grouping="name"):
    """``(configuration, trial)`` of a result file: ``grouping="name"`` drops a trailing trial
    number from the file's stem (``None`` as trial when there is none: a configuration of one);
    ``"folder"``: the parent folder's name, the stem as trial."""
    if grouping not in GROUPINGS:
        raise XrlabError(f"grouping must be one of {GROUPINGS}, got {grouping!r}")
    p = Path(path)
    if grouping == "folder":
        return p.parent.name or ".", p.stem
    m = _TRIAL.match(p.stem)
    return (m.group("config"), m.group("trial")) if m else (p.stem, None)


def trial_statistics(values):
    """``{"n_trials", "mean", "sd", "median", "min", "max"}`` of the finite ``values`` (sd with
    ddof=1, None for a single trial; all None without a value)."""
    v = np.asarray([x for x in values if x is not None and math.isfinite(float(x))], dtype=np.float64)
    if not len(v):
        return {"n_trials": 0, "mean": None, "sd": None, "median": None, "min": None, "max": None}
    return {"n_trials": int(len(v)), "mean": float(v.mean()), "sd": float(v.std(ddof=1)) if len(v) > 1 else None,
            "median": float(np.median(v)), "min": float(v.min()), "max": float(v.max())}


def trials_table(runs, *, statistic="rmse"):
    """One row per configuration, in order of first appearance.

    Parameters
    ----------
    runs : sequence of (configuration, value, unit)
        One per trial: the trial's value of ``statistic`` and its unit.
    statistic : str
        The statistic's name, for the ``statistic`` column.

    Returns
    -------
    list of dict
        ``configuration, statistic, unit, n_trials, mean, sd, median, min, max``.

    Raises
    ------
    XrlabError
        A configuration whose trials are in different units.
    """
    groups, units = {}, {}
    for config, value, unit in runs:
        groups.setdefault(config, []).append(value)
        units.setdefault(config, set()).add(unit)
    rows = []
    for config, values in groups.items():
        if len(units[config]) > 1:
            raise XrlabError(f"configuration {config!r}: its trials are in different units "
                             f"({', '.join(sorted(map(str, units[config])))}); compare like with like")
        rows.append({"configuration": config, "statistic": statistic, "unit": next(iter(units[config])),
                     **trial_statistics(values)})
    return rows


_LATEX_ESCAPES = {"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_",
                  "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}"}


def _tex(text):
    return "".join(_LATEX_ESCAPES.get(c, c) for c in str(text))


def _num(v, digits):
    return "--" if v is None else f"{v:.{digits}g}"


def latex_table(rows, *, caption=None, label=None, digits=3, scale=1.0, unit=None):
    """A LaTeX ``table`` of :func:`trials_table` rows: configuration, trials, ``mean $\\pm$ sd``,
    ``median (min, max)``.

    Parameters
    ----------
    rows : list of dict
    caption, label : str, optional
    digits : int
        Significant digits of every number.
    scale : float
        Multiplies every value (e.g. 100 for metres -> centimetres); ``unit`` then names the new
        unit (default: the rows' unit).

    Returns
    -------
    str
        Needs only the standard LaTeX (``tabular``, ``\\hline``); names are escaped.
    """
    if not rows:
        raise XrlabError("no configuration to tabulate")
    units = {r["unit"] for r in rows}
    shown = unit if unit is not None else (next(iter(units)) if len(units) == 1 else "")
    stat = rows[0]["statistic"]

    def s(v):
        return None if v is None else v * scale

    lines = [r"\begin{table}[t]", r"  \centering", r"  \begin{tabular}{lrrr}", r"    \hline",
             f"    configuration & trials & {_tex(stat)} mean $\\pm$ sd{' (' + _tex(shown) + ')' if shown else ''} "
             r"& median (min, max) \\", r"    \hline"]
    for r in rows:
        sd = "" if r["sd"] is None else f" $\\pm$ {_num(s(r['sd']), digits)}"
        lines.append(f"    {_tex(r['configuration'])} & {r['n_trials']} & {_num(s(r['mean']), digits)}{sd} & "
                     f"{_num(s(r['median']), digits)} ({_num(s(r['min']), digits)}, {_num(s(r['max']), digits)}) \\\\")
    lines += [r"    \hline", r"  \end{tabular}"]
    if caption:
        lines.append(f"  \\caption{{{_tex(caption)}}}")
    if label:
        lines.append(f"  \\label{{{label}}}")
    lines.append(r"\end{table}")
    return "\n".join(lines) + "\n"
