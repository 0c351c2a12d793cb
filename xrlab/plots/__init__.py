"""Figures for the paper's comparisons: tidy DataFrames in, a matplotlib Figure out.

Every function takes tidy frames (columns documented per function), draws with matplotlib and
seaborn's styling, labels its axes with units, adds a legend and a title, and returns the
:class:`matplotlib.figure.Figure` (it never calls ``show``; close it with
``matplotlib.pyplot.close(fig)`` in scripts). No backend is chosen here: under ``make
reproduce`` / ``make test`` ``MPLBACKEND=Agg``, in JupyterLab the inline backend. Save with
:func:`savefig` (PNG, 150 dpi, tight) or, in a notebook, :func:`xrlab.report.save_figure`.

Units: values are read from a ``value_cm`` column, or from ``value_m`` (converted to cm), or
from the column named by ``value=`` (a name ending in ``_m`` is converted, anything else is taken
as cm). The paper prints cm, so the figures do. Device ids are the canonical ones of
:mod:`xrlab.analysis.paper` (``AVP``, ``MQ3``, ``HL2``, ``ML2``, ``XR2U``, ``ORB3``); any other name is
plotted after them in its own colour.

==========================  ==================================================================
function                    paper counterpart
==========================  ==================================================================
:func:`scenario_bars`       Fig. ``fig:BarChartofAllDevice`` (per-scenario APE / RPE)
:func:`overall_comparison`  Table ``tab:OverallTrackingResult`` (paper vs this run)
:func:`correlation_bars`    Fig. ``fig:CorrelationAnalysis`` (r per feature per device)
:func:`agreement_scatter`   Fig. ``fig:AVPGT`` (error w.r.t. mocap vs w.r.t. AVP truth)
:func:`bland_altman_plot`   (agreement of two error measurements; not in the paper)
:func:`trajectory_error_plot`  (top view coloured by error; the authors' ``<device>.png``)
:func:`tolerance_plot`      sec. 7 (AR 3.2 mm / VR 15.6 mm drift tolerances)
==========================  ==================================================================
"""

from __future__ import annotations

from contextlib import contextmanager
from pathlib import Path

import matplotlib
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import seaborn as sns
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from xrlab.analysis import paper as _paper
from xrlab.analysis import stats as _stats
from xrlab.core.frames import FRAMES
from xrlab.errors import XrlabError

__all__ = [
    "DEVICE_COLORS",
    "scenario_bars",
    "overall_comparison",
    "correlation_bars",
    "agreement_scatter",
    "bland_altman_plot",
    "trajectory_error_plot",
    "tolerance_plot",
    "savefig",
    "frame_pair",
    "r2_intervals",
]

_PALETTE = sns.color_palette("colorblind", 10)
#: one fixed colour per canonical device, the same in every figure
DEVICE_COLORS = dict(zip(_paper.DEVICES, [_PALETTE[i] for i in (0, 1, 3, 2, 4, 7)]))
_EXTRA_COLORS = [_PALETTE[i] for i in (5, 6, 8, 9)]

_RC = {
    **sns.axes_style("whitegrid"),
    "font.size": 10,
    "axes.titlesize": 11,
    "axes.labelsize": 10,
    "legend.fontsize": 9,
    "figure.titlesize": 13,
    "figure.dpi": 100,
}


@contextmanager
def _style():
    # rc_context restores every rcParam on exit, 'interactive' included; IPython's inline backend
    # switches 'interactive' on when the session's first figure is created, so a first figure made
    # inside the context would leave it off and no later figure would be shown in the notebook
    with plt.rc_context(_RC):
        try:
            yield
        finally:
            interactive = matplotlib.is_interactive()
    matplotlib.interactive(interactive)


# ------------------------------------------------------------------------------------------
# input helpers
# ------------------------------------------------------------------------------------------

def _require(df, columns, what):
    if not isinstance(df, pd.DataFrame):
        raise XrlabError(f"{what}: expected a pandas DataFrame, got {type(df).__name__}")
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise XrlabError(f"{what}: missing column(s) {', '.join(missing)}; "
                         f"have {', '.join(map(str, df.columns))}")
    if df.empty:
        raise XrlabError(f"{what}: the frame is empty")


def _value_column(df, value, what):
    """(column name, factor to cm)."""
    if value is None:
        if "value_cm" in df.columns:
            return "value_cm", 1.0
        if "value_m" in df.columns:
            return "value_m", 100.0
        raise XrlabError(f"{what}: no value column: add 'value_cm' or 'value_m', or pass value=<column>")
    if value not in df.columns:
        raise XrlabError(f"{what}: value column {value!r} not in frame ({', '.join(map(str, df.columns))})")
    return value, (100.0 if str(value).endswith("_m") else 1.0)


def _with_cm(df, value, what, error=None):
    """A copy with ``_v`` (and ``_e``) in cm."""
    col, factor = _value_column(df, value, what)
    out = df.copy()
    out["_v"] = out[col].astype(float) * factor
    if error is not None:
        if error not in df.columns:
            raise XrlabError(f"{what}: error column {error!r} not in frame")
        out["_e"] = out[error].astype(float) * (100.0 if str(error).endswith("_m") else 1.0)
    return out


def _device_order(devices):
    present = list(dict.fromkeys(devices))
    known = [d for d in _paper.DEVICES if d in present]
    return known + [d for d in present if d not in known]


def _colors(devices):
    colors, extra = {}, iter(_EXTRA_COLORS * 10)
    for d in devices:
        colors[d] = DEVICE_COLORS.get(d) or next(extra)
    return colors


def _finite_pairs(x, y, labels):
    x = np.asarray(x, dtype=float).ravel()
    y = np.asarray(y, dtype=float).ravel()
    if x.shape != y.shape:
        raise XrlabError(f"x and y must have the same length, got {x.size} and {y.size}")
    lab = None if labels is None else np.asarray(labels, dtype=object).ravel()
    if lab is not None and lab.shape != x.shape:
        raise XrlabError(f"labels must have one entry per point, got {lab.size} for {x.size} points")
    ok = np.isfinite(x) & np.isfinite(y)
    if ok.sum() < 2:
        raise XrlabError(f"need at least 2 points with finite x and y, have {int(ok.sum())}")
    return x[ok], y[ok], (None if lab is None else lab[ok]), int((~ok).sum())


def _grouped_bars(ax, groups, series, table, colors, *, width=0.8, err=None, **bar_kw):
    """Bars at group index + series offset. ``table[(group, series)] -> value``; returns the
    x position of each (group, series)."""
    n = max(len(series), 1)
    w = width / n
    pos = {}
    for j, s in enumerate(series):
        xs, hs, es = [], [], []
        for i, g in enumerate(groups):
            x = i - width / 2 + w * (j + 0.5)
            pos[(g, s)] = x
            xs.append(x)
            hs.append(table.get((g, s), np.nan))
            es.append(np.nan if err is None else err.get((g, s), np.nan))
        yerr = None if err is None or np.all(np.isnan(es)) else np.nan_to_num(es)
        ax.bar(xs, np.nan_to_num(hs), width=w * 0.92, color=colors[s], label=str(s), yerr=yerr,
               error_kw={"elinewidth": 0.8, "capsize": 2}, **bar_kw)
    ax.set_xticks(range(len(groups)))
    ax.set_xticklabels([str(g) for g in groups])
    return pos


# ------------------------------------------------------------------------------------------
# figures
# ------------------------------------------------------------------------------------------

def scenario_bars(df, metric="APE", *, value=None, error=None, paper=None, title=None):
    """Per-scenario bars of one metric per device, faceted by pace (rows) and motion (columns).

    The readable counterpart of the paper's Fig. ``fig:BarChartofAllDevice``: each panel is one
    motion at one pace, with the two visual environments side by side and one bar per device.
    The y axis is shared, so panels compare honestly (Rotate's APE is small).

    Parameters
    ----------
    df : pandas.DataFrame
        Columns ``device, motion, environment, pace_bpm, metric`` and ``value_cm`` (or
        ``value_m`` / ``value=``). Several rows per cell (trials) are averaged.
    metric : {"APE", "RPE"}
        Which rows of ``metric`` to plot.
    error : str, optional
        A column of error-bar half-lengths in the same unit convention (e.g. ``std_cm``),
        averaged like the values.
    paper : pandas.DataFrame or True, optional
        Paper values drawn as black diamonds on the bars; ``True`` means
        :func:`xrlab.analysis.paper.per_scenario_table`.
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    what = "scenario_bars"
    _require(df, ["device", "motion", "environment", "pace_bpm", "metric"], what)
    d = _with_cm(df, value, what, error)
    d = d[d["metric"] == metric]
    if d.empty:
        raise XrlabError(f"{what}: no rows with metric == {metric!r} (have {sorted(df['metric'].unique())})")
    d = d.assign(motion=d["motion"].map(_safe_motion), environment=d["environment"].map(_safe_env))
    keys = ["pace_bpm", "motion", "environment", "device"]
    agg = d.groupby(keys, sort=False)[["_v"] + (["_e"] if error else [])].mean()
    devices = _device_order(d["device"])
    colors = _colors(devices)
    motions = [m for m in _paper.MOTIONS if m in set(d["motion"])] + \
        [m for m in dict.fromkeys(d["motion"]) if m not in _paper.MOTIONS]
    envs = [e for e in _paper.ENVIRONMENTS if e in set(d["environment"])] + \
        [e for e in dict.fromkeys(d["environment"]) if e not in _paper.ENVIRONMENTS]
    paces = sorted(pd.unique(d["pace_bpm"]))

    pap = None
    if paper is not None:
        pdf = _paper.per_scenario_table() if paper is True else paper
        _require(pdf, ["device", "motion", "environment", "pace_bpm", "metric"], f"{what} (paper)")
        pap = _with_cm(pdf, None, f"{what} (paper)")
        pap = pap[pap["metric"] == metric]
        pap = pap.assign(motion=pap["motion"].map(_safe_motion), environment=pap["environment"].map(_safe_env))
        pap = pap.groupby(keys)["_v"].mean()

    with _style():
        fig, axes = plt.subplots(len(paces), len(motions), sharey=True, squeeze=False,
                                 figsize=(3.2 * len(motions) + 1.6, 2.9 * len(paces) + 0.8))
        for r, pace in enumerate(paces):
            for c, motion in enumerate(motions):
                ax = axes[r, c]
                table, err = {}, ({} if error else None)
                for (p, m, e, dev), row in agg.iterrows():
                    if p == pace and m == motion:
                        table[(e, dev)] = row["_v"]
                        if error:
                            err[(e, dev)] = row["_e"]
                pos = _grouped_bars(ax, envs, devices, table, colors, err=err)
                if pap is not None:
                    px = [x for (e, dev), x in pos.items() if (pace, motion, e, dev) in pap.index]
                    py = [pap[(pace, motion, e, dev)] for (e, dev) in pos if (pace, motion, e, dev) in pap.index]
                    ax.plot(px, py, "D", color="black", markersize=4, label="paper", zorder=5)
                ax.set_title(f"{motion} · {int(pace)} BPM")
                if c == 0:
                    ax.set_ylabel(f"mean {metric} (cm)")
                if r == len(paces) - 1:
                    ax.set_xlabel("visual environment")
        handles = [Patch(color=colors[dv], label=dv) for dv in devices]
        if pap is not None:
            handles.append(Line2D([], [], marker="D", color="black", linestyle="", markersize=5, label="paper"))
        fig.legend(handles=handles, loc="center left", bbox_to_anchor=(1.0, 0.5), title="device", frameon=False)
        fig.suptitle(title or f"Trajectory-level mean {metric} per scenario")
        fig.tight_layout()
    return fig


def _safe_motion(m):
    try:
        return _paper.canonical_motion(m)
    except XrlabError:
        return m


def _safe_env(e):
    try:
        return _paper.canonical_environment(e)
    except XrlabError:
        return e


def overall_comparison(sim_df, paper_df=None, *, value=None, paper_value=None, run_label="this run",
                       paper_label="paper", title=None):
    """Paper vs this run per device: the overall mean RPE and APE side by side.

    Parameters
    ----------
    sim_df : pandas.DataFrame
        Columns ``device, metric`` and ``value_cm`` (or ``value_m`` / ``value=``). Several rows
        per device and metric (e.g. per-scenario means) are averaged unweighted, which is how
        the paper's overall table is built from its 16 scenarios.
    paper_df : pandas.DataFrame, optional
        Same columns; default :func:`xrlab.analysis.paper.overall_cm`.
    run_label, paper_label : str
        Legend entries.

    Returns
    -------
    matplotlib.figure.Figure
        One panel per metric; above each pair the ratio run / paper.
    """
    what = "overall_comparison"
    _require(sim_df, ["device", "metric"], what)
    pdf = _paper.overall_cm() if paper_df is None else paper_df
    _require(pdf, ["device", "metric"], f"{what} (paper)")
    run = _with_cm(sim_df, value, what).groupby(["metric", "device"])["_v"].mean()
    pap = _with_cm(pdf, paper_value, f"{what} (paper)").groupby(["metric", "device"])["_v"].mean()
    metrics = [m for m in _paper.METRICS if m in run.index.get_level_values(0)] + \
        [m for m in dict.fromkeys(run.index.get_level_values(0)) if m not in _paper.METRICS]
    devices = _device_order(list(run.index.get_level_values(1)) + list(pap.index.get_level_values(1)))
    with _style():
        fig, axes = plt.subplots(1, len(metrics), squeeze=False, figsize=(5.2 * len(metrics), 4.0))
        for ax, metric in zip(axes[0], metrics):
            table = {}
            for dev in devices:
                table[(dev, paper_label)] = pap.get((metric, dev), np.nan)
                table[(dev, run_label)] = run.get((metric, dev), np.nan)
            colors = {paper_label: "0.7", run_label: sns.color_palette("colorblind")[0]}
            pos = _grouped_bars(ax, devices, [paper_label, run_label], table, colors)
            for dev in devices:
                p, r = table[(dev, paper_label)], table[(dev, run_label)]
                if np.isfinite(p) and np.isfinite(r) and p > 0:
                    ax.annotate(f"×{r / p:.2f}", (pos[(dev, run_label)], r), textcoords="offset points",
                                xytext=(0, 2), ha="center", va="bottom", fontsize=8)
            top = np.nanmax([v for v in table.values() if np.isfinite(v)] or [1.0])
            ax.set_ylim(0, 1.12 * top)
            ax.set_ylabel(f"mean {metric} over scenarios (cm)")
            ax.set_xlabel("device")
            ax.set_title(metric)
            ax.legend(loc="upper left")
        fig.suptitle(title or f"Overall tracking error: {paper_label} vs {run_label}")
        fig.tight_layout()
    return fig


def correlation_bars(df, *, r="r", ci=("ci_low", "ci_high"), paper_signs=True, title=None):
    """Pearson r between each device's RPE and each feature, with CI error bars.

    The counterpart of the paper's Fig. ``fig:CorrelationAnalysis``.

    Parameters
    ----------
    df : pandas.DataFrame
        Columns ``device, feature`` and ``r`` (name via ``r=``); optional confidence bounds
        ``ci_low, ci_high`` (names via ``ci=``; drawn as asymmetric error bars when present).
        ``feature`` may be the authors' column names (``NumberKeyPoints``, ``ACCx``, ...) or
        the paper's labels; known features are shown with the paper's labels, in its order.
    paper_signs : bool
        Print the sign the paper reports for "most devices" above each feature.

    Returns
    -------
    matplotlib.figure.Figure
    """
    what = "correlation_bars"
    _require(df, ["device", "feature", r], what)
    d = df.copy()
    label_of = {f: lab for f, lab, _, _ in _paper.CORRELATION_FEATURES}
    sign_of = {lab: s for _, lab, _, s in _paper.CORRELATION_FEATURES}
    d["_f"] = d["feature"].map(lambda f: label_of.get(f, f))
    has_ci = ci is not None and all(c in d.columns for c in ci)
    cols = [r] + (list(ci) if has_ci else [])
    agg = d.groupby(["_f", "device"], sort=False)[cols].mean()
    order = [lab for _, lab, _, _ in _paper.CORRELATION_FEATURES if lab in set(d["_f"])]
    features = order + [f for f in dict.fromkeys(d["_f"]) if f not in order]
    devices = _device_order(d["device"])
    colors = _colors(devices)
    table = {(f, dev): row[r] for (f, dev), row in agg.iterrows()}
    with _style():
        fig, ax = plt.subplots(figsize=(max(6.0, 0.9 * len(features) + 2.5), 4.4))
        pos = _grouped_bars(ax, features, devices, table, colors)
        if has_ci:
            for (f, dev), row in agg.iterrows():
                lo, hi, val = row[ci[0]], row[ci[1]], row[r]
                if np.isfinite(lo) and np.isfinite(hi):
                    ax.errorbar(pos[(f, dev)], val, yerr=[[max(val - lo, 0)], [max(hi - val, 0)]],
                                fmt="none", ecolor="0.2", elinewidth=0.8, capsize=2)
        ax.axhline(0, color="0.3", linewidth=0.8)
        handles = [Patch(color=colors[dv], label=dv) for dv in devices]
        if has_ci:
            handles.append(Line2D([], [], color="0.2", marker="|", linestyle="", label="CI"))
        if paper_signs:
            for i, f in enumerate(features):
                s = sign_of.get(f)
                if s is not None:
                    ax.annotate("+" if s > 0 else "−", (i, 1.0), xycoords=("data", "axes fraction"),
                                xytext=(0, 2), textcoords="offset points", ha="center", va="bottom",
                                fontsize=11, color="0.25")
            handles.append(Line2D([], [], marker="$\\pm$", color="0.25", linestyle="", markersize=8,
                                  label="paper's sign (most devices)"))
        ax.set_ylabel("Pearson r between RPE and feature")
        ax.set_xlabel("feature (IMU channels as magnitudes)")
        ax.tick_params(axis="x", labelrotation=35)
        for lab in ax.get_xticklabels():
            lab.set_horizontalalignment("right")
        ax.legend(handles=handles, loc="center left", bbox_to_anchor=(1.0, 0.5), title="device", frameon=False)
        ax.set_title(title or "Correlation of per-pose RPE with image, SLAM and IMU features", pad=16)
        fig.tight_layout()
    return fig


def _agreement(x, y):
    slope, intercept = np.polyfit(x, y, 1)
    return {"slope": slope, "intercept": intercept, "r2_fit": _stats.r2_regression(y, x),
            "r2_identity": _stats.r2_identity(x, y)}


def _scatter_by_label(ax, x, y, lab):
    """Scatter ``(x, y)`` in one colour (legend "samples"), or one colour per label of ``lab``
    in order of first appearance (legend: the label)."""
    if lab is None:
        ax.scatter(x, y, s=14, alpha=0.7, color=_PALETTE[0], edgecolor="none", label="samples")
        return
    groups = list(dict.fromkeys(lab))
    for g, col in zip(groups, sns.color_palette("colorblind", len(groups))):
        m = lab == g
        ax.scatter(x[m], y[m], s=14, alpha=0.75, color=col, edgecolor="none", label=str(g))


def agreement_scatter(x, y, labels=None, *, metric="RPE", units="cm", x_name="mocap",
                      y_name="AVP-derived truth", paper_r2=None, title=None):
    """Target's error w.r.t. mocap (x) against its error w.r.t. AVP-derived truth (y).

    The counterpart of the paper's Fig. ``fig:AVPGT``: the identity line (perfect agreement), the
    least-squares line, and two R² in the legend: ``fit`` = squared Pearson r of the fitted
    line, ``identity`` = ``1 - sum((x - y)^2) / sum((x - mean x)^2)`` (the AVP value taken as a
    prediction of the mocap value, as ``sklearn.metrics.r2_score(x, y)``). The paper does not
    say which it reports.

    Parameters
    ----------
    x, y : array_like, shape (N,)
        The same errors (per pose, per segment or per trajectory) measured both ways, in
        ``units``. Pairs with a non-finite side are left out and counted in the title.
    labels : array_like, shape (N,), optional
        A group per point (e.g. the motion); each group gets its own colour.
    metric, units : str
        Axis labels.
    paper_r2 : float, optional
        The paper's value, shown in the title (:data:`xrlab.analysis.paper.CASE_STUDY` ``["r2"]``).

    Returns
    -------
    matplotlib.figure.Figure
    """
    x, y, lab, dropped = _finite_pairs(x, y, labels)
    st = _agreement(x, y)
    with _style():
        fig, ax = plt.subplots(figsize=(5.4, 5.0))
        _scatter_by_label(ax, x, y, lab)
        lo = float(min(x.min(), y.min(), 0.0))
        hi = float(max(x.max(), y.max()))
        hi = hi + 0.05 * (hi - lo if hi > lo else 1.0)
        grid = np.array([lo, hi])
        ax.plot(grid, grid, "--", color="0.4", linewidth=1, label=f"identity y = x (R² = {st['r2_identity']:.3f})")
        ax.plot(grid, st["slope"] * grid + st["intercept"], "-", color="black", linewidth=1.2,
                label=f"fit y = {st['slope']:.2f}x {st['intercept']:+.2f} (R² = {st['r2_fit']:.3f})")
        ax.set_xlim(lo, hi)
        ax.set_ylim(lo, hi)
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel(f"{metric} w.r.t. {x_name} ({units})")
        ax.set_ylabel(f"{metric} w.r.t. {y_name} ({units})")
        ax.legend(loc="upper left", fontsize=8)
        sub = f"n = {x.size}" + (f", {dropped} non-finite pairs left out" if dropped else "")
        if paper_r2 is not None:
            sub += f"; paper R² = {paper_r2:.3f}"
        ax.set_title((title or f"{metric}: {y_name} vs {x_name}") + f"\n{sub}", fontsize=10)
        fig.tight_layout()
    return fig


def bland_altman_plot(a, b, labels=None, *, metric="RPE", units="cm", a_name="mocap", b_name="AVP",
                      title=None):
    """Bland-Altman plot of two measurements of the same errors: mean vs difference ``b - a``.

    Parameters
    ----------
    a, b : array_like, shape (N,)
        The two measurements in ``units`` (e.g. error w.r.t. mocap, w.r.t. AVP). Non-finite pairs
        are left out and counted in the title.
    labels : array_like, shape (N,), optional
        A group per point, coloured separately.

    Returns
    -------
    matplotlib.figure.Figure
        With the bias (mean difference) and the 95 % limits of agreement (bias +- 1.96 SD) in the
        legend.
    """
    a, b, lab, dropped = _finite_pairs(a, b, labels)
    mean = (a + b) / 2
    diff = b - a
    ba = _stats.bland_altman(b, a)  # differences b - a
    bias, sd = ba["bias"], ba["sd"]
    with _style():
        fig, ax = plt.subplots(figsize=(7.4, 4.2))
        _scatter_by_label(ax, mean, diff, lab)
        ax.axhline(bias, color="black", linewidth=1.2, label=f"bias {bias:+.3f} {units}")
        for k, ls in ((1.96, "--"), (-1.96, "--")):
            ax.axhline(bias + k * sd, color="0.4", linestyle=ls, linewidth=1,
                       label=f"95 % limits ±{1.96 * sd:.3f} {units}" if k > 0 else None)
        ax.axhline(0, color="0.7", linewidth=0.8)
        ax.set_xlabel(f"mean of the two {metric} ({units})")
        ax.set_ylabel(f"{metric} {b_name} − {a_name} ({units})")
        ax.legend(loc="center left", bbox_to_anchor=(1.02, 0.5), fontsize=8, frameon=False)
        sub = f"n = {a.size}" + (f", {dropped} non-finite pairs left out" if dropped else "")
        ax.set_title((title or f"Bland-Altman: {metric} w.r.t. {b_name} vs {a_name}") + f"\n{sub}", fontsize=10)
        fig.tight_layout()
    return fig


def _plane_axes(positions, frame):
    names = "xyz"
    if frame in FRAMES:
        up = int(np.argmax(np.abs(FRAMES[frame][1, :])))
        how = f"{frame} frame, {names[up]} up"
    else:
        span = np.nanmax(positions, axis=0) - np.nanmin(positions, axis=0)
        up = int(np.argmin(span))
        how = f"frame unknown: dropped the axis of least extent, {names[up]}"
    keep = tuple(i for i in range(3) if i != up)
    return keep, how


def trajectory_error_plot(traj_positions, errors, *, reference=None, metric="APE", plane=None,
                          frame=None, title=None):
    """Top view of a trajectory, each pose coloured by its error (colour bar in cm).

    Parameters
    ----------
    traj_positions : array_like, shape (N, 3), or Trajectory
        Positions in metres (a :class:`~xrlab.core.trajectory.Trajectory` gives ``positions`` and
        its ``frame``).
    errors : array_like, shape (N,)
        Per-pose error in **metres** (APE per pose; RPE is defined at segment ends and may be
        NaN elsewhere: those poses are drawn small and grey and counted in the legend).
    reference : array_like, shape (M, 3), or Trajectory, optional
        The ground truth, drawn as a grey dashed line in the same plane.
    metric : str
        Name on the colour bar.
    plane : tuple of two ints, optional
        Position axes to draw (0 = x, 1 = y, 2 = z). Default: the two axes orthogonal to "up"
        of the ``frame`` convention (z for ``vicon``, y for ``unity``/``arkit``...); for an
        unknown frame, the axis with the smallest extent is dropped (walking is horizontal).
    frame : str, optional
        Convention name of the positions if not given by a Trajectory.

    Returns
    -------
    matplotlib.figure.Figure
    """
    if hasattr(traj_positions, "positions"):
        frame = frame or getattr(traj_positions, "frame", None)
        name = getattr(traj_positions, "name", "") or "estimate"
        pos = np.asarray(traj_positions.positions, dtype=float)
    else:
        name = "estimate"
        pos = np.asarray(traj_positions, dtype=float)
    if pos.ndim != 2 or pos.shape[1] != 3 or len(pos) < 2:
        raise XrlabError(f"trajectory_error_plot: positions must be (N >= 2, 3), got {pos.shape}")
    err = np.asarray(errors, dtype=float).ravel()
    if err.size != len(pos):
        raise XrlabError(f"trajectory_error_plot: {err.size} errors for {len(pos)} positions; pass one per pose "
                         "(NaN where there is none)")
    if plane is None:
        plane, how = _plane_axes(pos, frame)
    else:
        plane = tuple(int(i) for i in plane)
        if len(plane) != 2 or not all(0 <= i < 3 for i in plane) or plane[0] == plane[1]:
            raise XrlabError(f"plane must be two different axis indices in 0..2, got {plane}")
        how = "axes chosen by caller"
    ref = None
    if reference is not None:
        ref = np.asarray(getattr(reference, "positions", reference), dtype=float)
    a, b = plane
    names = "xyz"
    ok = np.isfinite(err)
    with _style():
        fig, ax = plt.subplots(figsize=(6.4, 5.2))
        if ref is not None:
            ax.plot(ref[:, a], ref[:, b], "--", color="0.55", linewidth=1, label="ground truth")
        ax.plot(pos[:, a], pos[:, b], "-", color="0.8", linewidth=0.8, zorder=1)
        if (~ok).any():
            ax.scatter(pos[~ok, a], pos[~ok, b], s=3, color="0.6", label=f"no {metric} value ({int((~ok).sum())})",
                       zorder=2)
        sc = ax.scatter(pos[ok, a], pos[ok, b], c=err[ok] * 100.0, cmap="viridis", s=8, zorder=3,
                        label=f"{name} (coloured by {metric})")
        ax.plot(*pos[0, [a, b]], "o", color="black", markersize=6, label="start", zorder=4)
        ax.plot(*pos[-1, [a, b]], "s", color="black", markersize=6, label="end", zorder=4)
        cb = fig.colorbar(sc, ax=ax)
        cb.set_label(f"{metric} (cm)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel(f"{names[a]} (m)")
        ax.set_ylabel(f"{names[b]} (m)")
        ax.legend(loc="best", fontsize=8)
        ax.set_title((title or f"{name}: {metric} along the trajectory") + f"\ntop view ({how})", fontsize=10)
        fig.tight_layout()
    return fig


def tolerance_plot(df, *, value=None, metrics=None, title=None):
    """Device mean RPE / APE against the AR (3.2 mm) and VR (15.6 mm) drift tolerances of sec. 7.

    Parameters
    ----------
    df : pandas.DataFrame
        Columns ``device, metric`` and ``value_cm`` (or ``value_m`` / ``value=``); several rows
        per device and metric are averaged (e.g. per-scenario means -> overall).
    metrics : sequence of str, optional
        Panels to draw; default every metric present (RPE first).

    Returns
    -------
    matplotlib.figure.Figure
        The thresholds come from :data:`xrlab.analysis.paper.AR_TOLERANCE_M` and
        :data:`~xrlab.analysis.paper.VR_TOLERANCE_M` (Guan et al. 2023).
    """
    what = "tolerance_plot"
    _require(df, ["device", "metric"], what)
    d = _with_cm(df, value, what)
    agg = d.groupby(["metric", "device"])["_v"].mean()
    present = list(dict.fromkeys(agg.index.get_level_values(0)))
    if metrics is None:
        metrics = [m for m in _paper.METRICS if m in present] + [m for m in present if m not in _paper.METRICS]
    devices = _device_order(agg.index.get_level_values(1))
    colors = _colors(devices)
    ar_cm, vr_cm = _paper.AR_TOLERANCE_M * 100, _paper.VR_TOLERANCE_M * 100
    with _style():
        fig, axes = plt.subplots(1, len(metrics), squeeze=False, figsize=(4.8 * len(metrics), 4.0))
        for ax, metric in zip(axes[0], metrics):
            vals = [agg.get((metric, dv), np.nan) for dv in devices]
            ax.bar(range(len(devices)), np.nan_to_num(vals), color=[colors[dv] for dv in devices], width=0.7)
            ax.set_xticks(range(len(devices)))
            ax.set_xticklabels(devices)
            ax.axhline(ar_cm, color="tab:red", linestyle="--", linewidth=1.2,
                       label=f"AR tolerance {_paper.AR_TOLERANCE_M * 1000:.1f} mm")
            ax.axhline(vr_cm, color="tab:purple", linestyle="-.", linewidth=1.2,
                       label=f"VR tolerance {_paper.VR_TOLERANCE_M * 1000:.1f} mm")
            top = np.nanmax(np.r_[np.asarray(vals, dtype=float), vr_cm])
            ax.set_ylim(0, 1.12 * top)
            ax.set_ylabel(f"mean {metric} (cm)")
            ax.set_xlabel("device")
            ax.set_title(metric)
        handles, labels = axes[0, 0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="lower center", bbox_to_anchor=(0.5, 0.0), ncol=2, frameon=False)
        fig.suptitle(title or "Tracking error against user-tolerance thresholds (Guan et al. 2023)")
        fig.tight_layout(rect=(0, 0.07, 1, 1))
    return fig


def savefig(fig, path, *, dpi=150):
    """Save ``fig`` as PNG (``dpi``, tight bounding box), creating parent folders.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    path : str or os.PathLike
        Target file; ``.png`` is appended when there is no suffix, any other suffix is an error.

    Returns
    -------
    pathlib.Path
        The file written.
    """
    path = Path(path)
    if path.suffix == "":
        path = path.with_suffix(".png")
    if path.suffix.lower() != ".png":
        raise XrlabError(f"savefig writes PNG; {path} has suffix {path.suffix!r}")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi, bbox_inches="tight", format="png")
    return path


def frame_pair(images, titles, *, title=None):
    """Camera frames side by side (paper Fig. ``fig:VisualPattern``: a featureless and a
    feature-rich frame).

    Parameters
    ----------
    images : sequence of array_like (H, W) or paths to PNG files
        Grey-level frames (0-255 or 0-1); paths are read with ``matplotlib.image.imread``.
    titles : sequence of str
        One per frame (e.g. the environment, the recording and the frame's time).
    """
    import matplotlib.image as mpimg

    _style()
    frames = [mpimg.imread(str(im)) if not hasattr(im, "shape") else np.asarray(im) for im in images]
    if not frames:
        raise XrlabError("frame_pair: no frame")
    fig, axes = plt.subplots(1, len(frames), figsize=(4.6 * len(frames), 3.9), squeeze=False)
    for ax, im, t in zip(axes[0], frames, titles):
        h, w = im.shape[:2]
        vmax = 255 if im.max() > 1.0 else 1.0
        ax.imshow(im, cmap="gray", vmin=0, vmax=vmax, extent=(0, w, h, 0))
        ax.set_xlabel("x (px)")
        ax.set_ylabel("y (px)")
        ax.set_title(t, fontsize=9)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def r2_intervals(table, *, paper_r2=None, title=None):
    """The case study's R² per granularity and mapping with their 95 % intervals, beside the
    paper's R² (dashed lines).

    Parameters
    ----------
    table : pandas.DataFrame
        ``mapping metric granularity r2_regression r2_ci_low r2_ci_high`` (rows of
        :func:`xrlab.analysis.casestudy.agreement_table` with a ``mapping`` column).
    paper_r2 : dict, optional
        ``metric -> R²`` (default :data:`xrlab.analysis.paper.CASE_STUDY` ``["r2"]``).
    """
    _style()
    _require(table, ["mapping", "metric", "granularity", "r2_regression", "r2_ci_low", "r2_ci_high"], "r2_intervals")
    paper_r2 = _paper.CASE_STUDY["r2"] if paper_r2 is None else paper_r2
    metrics = [m for m in ("RPE", "APE") if m in set(table["metric"])]
    grans = list(dict.fromkeys(table["granularity"]))
    mappings = list(dict.fromkeys(table["mapping"]))
    fig, axes = plt.subplots(1, len(metrics), figsize=(5.2 * len(metrics), 3.8), sharey=True, squeeze=False)
    width = 0.8 / max(len(mappings), 1)
    for ax, metric in zip(axes[0], metrics):
        for i, mp in enumerate(mappings):
            g = table[(table["metric"] == metric) & (table["mapping"] == mp)].set_index("granularity").reindex(grans)
            x = np.arange(len(grans)) + (i - (len(mappings) - 1) / 2) * width
            y = g["r2_regression"].to_numpy(float)
            lo = np.nan_to_num(y - g["r2_ci_low"].to_numpy(float), nan=0.0)
            hi = np.nan_to_num(g["r2_ci_high"].to_numpy(float) - y, nan=0.0)
            ax.errorbar(x, y, yerr=[lo, hi], fmt="o", capsize=4, label=f"{mp} mapping")
        if metric in paper_r2:
            ax.axhline(paper_r2[metric], color="0.3", linestyle="--", label=f"paper ({paper_r2[metric]:.3f})")
        ax.set_xticks(np.arange(len(grans)), [f"per {g}" for g in grans])
        ax.set_ylim(0, 1.05)
        ax.set_ylabel("R² (regression), 95 % interval")
        ax.set_title(metric)
        ax.legend(fontsize=8, loc="lower left")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig
