"""Save a notebook's figures and tables for the report: ``<reports>/figures`` and ``<reports>/tables``.

* :func:`save_figure` ``(fig, name)`` -> ``<reports>/figures/<name>.png``
* :func:`save_table` ``(df, name, caption=None, paper_vs_run=False)`` ->
  ``<reports>/tables/<name>.csv``; tables flagged ``paper_vs_run`` are printed in the summary.
* :func:`markdown_table` -- a frame as GitHub Markdown (what ``summary.md`` prints).

Each saved file gets a JSON side-car (``<name>.json``: caption, flag, notebook, time), which is
how the registrations of separately running kernels reach :mod:`xrlab.report.notebooks`'s summary.
``<reports>`` is :func:`xrlab.config.reports_dir` unless ``out_dir`` is given.
"""

from __future__ import annotations

import json
import os
import re
import time
from pathlib import Path

import numpy as np
import pandas as pd

from xrlab import config
from xrlab.errors import XrlabError
from xrlab.plots import savefig

__all__ = ["save_figure", "save_table", "markdown_table", "format_cell"]

_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


def _check_name(name):
    name = str(name)
    if not _NAME.match(name) or name.endswith((".png", ".csv", ".json")):
        raise XrlabError(f"figure/table name {name!r}: use letters, digits, '_', '-', '.' and no extension "
                         "(e.g. 'overall_rpe')")
    return name


def _out(out_dir):
    return Path(out_dir) if out_dir is not None else config.reports_dir()


def _sidecar(path, **meta):
    meta.update({"notebook": os.environ.get(config.NOTEBOOK_ENV) or None, "saved_at": time.time()})
    path.with_suffix(".json").write_text(json.dumps(meta, indent=1) + "\n", encoding="utf-8")


def save_figure(fig, name, *, caption=None, out_dir=None, dpi=150):
    """Save a figure for the report: ``<reports>/figures/<name>.png`` (PNG, ``dpi``, tight).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    name : str
        File stem: letters, digits, ``_ - .``; saving the same name again replaces it.
    caption : str, optional
        Shown beside the figure in ``summary.md``.
    out_dir : path, optional
        Report folder; default :func:`xrlab.config.reports_dir`.

    Returns
    -------
    pathlib.Path
        The PNG written.
    """
    name = _check_name(name)
    path = savefig(fig, _out(out_dir) / "figures" / f"{name}.png", dpi=dpi)
    _sidecar(path, kind="figure", name=name, caption=caption, file=path.name)
    return path


def save_table(df, name, caption=None, paper_vs_run=False, *, out_dir=None, index=False):
    """Save a table for the report: ``<reports>/tables/<name>.csv`` (+ its registration).

    Parameters
    ----------
    df : pandas.DataFrame
        Tidy table; units belong in the column names (``value_cm``).
    name : str
        File stem (letters, digits, ``_ - .``).
    caption : str, optional
        Printed above the table in ``summary.md``.
    paper_vs_run : bool
        Print this table in ``summary.md`` (the paper's numbers beside this run's).
    out_dir : path, optional
        Report folder; default :func:`xrlab.config.reports_dir`.
    index : bool
        Write the frame's index as well (for frames whose index carries the keys).

    Returns
    -------
    pathlib.Path
        The CSV written.
    """
    if not isinstance(df, pd.DataFrame):
        raise XrlabError(f"save_table: expected a pandas DataFrame, got {type(df).__name__}")
    name = _check_name(name)
    path = _out(out_dir) / "tables" / f"{name}.csv"
    path.parent.mkdir(parents=True, exist_ok=True)
    df.to_csv(path, index=index)
    _sidecar(path, kind="table", name=name, caption=caption, paper_vs_run=bool(paper_vs_run),
             file=path.name, rows=int(len(df)), columns=[str(c) for c in df.columns])
    return path


def format_cell(v):
    """One Markdown table cell: floats to 4 significant digits (scientific below 1e-3 and from
    1e5), NaN/None/NA empty, ``|`` escaped, newlines as spaces."""
    if isinstance(v, (float, np.floating)):
        if not np.isfinite(v):
            return "" if np.isnan(v) else str(v)
        if v != 0 and (abs(v) >= 1e5 or abs(v) < 1e-3):
            return f"{v:.3e}"
        return f"{v:.4g}" if abs(v) < 1000 else f"{v:.0f}"
    if v is None or (isinstance(v, float) and np.isnan(v)):
        return ""
    if v is pd.NA:
        return ""
    return str(v).replace("|", "\\|").replace("\n", " ")


def markdown_table(df, *, max_rows=60):
    """A GitHub-flavoured Markdown table of ``df`` (floats to 4 significant digits).

    Rows beyond ``max_rows`` are left out and the omission is stated under the table.
    """
    cols = [str(c) for c in df.columns]
    lines = ["| " + " | ".join(format_cell(c) for c in cols) + " |",
             "|" + "|".join("---:" if pd.api.types.is_numeric_dtype(df[c]) else "---" for c in df.columns) + "|"]
    for row in df.head(max_rows).itertuples(index=False):
        lines.append("| " + " | ".join(format_cell(v) for v in row) + " |")
    if len(df) > max_rows:
        lines.append(f"\n*{len(df) - max_rows} more rows not shown.*")
    return "\n".join(lines)
