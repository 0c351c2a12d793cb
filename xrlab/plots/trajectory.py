"""Figures of the command-line tools: a metric along the trajectory, trajectories side by side,
and saved runs compared (the plots of ``evo_ape --plot``, ``evo_traj --plot`` and ``evo_res``).

Every function returns a :class:`matplotlib.figure.Figure` with labelled axes (units), a legend
and, where colour carries a value, a colour bar; ``bounds=(lo, hi)`` fixes the colour scale (and
the error axis) so that figures of different runs compare (evo issue #41). Save with
:func:`xrlab.plots.savefig`. Units: metres and seconds; errors in the metric's own unit.
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from xrlab.errors import XrlabError
from xrlab.plots import _plane_axes, _style

__all__ = ["error_figure", "trajectories_figure", "results_figure"]

_AXES = "xyz"


def _bounds(bounds, values):
    if bounds is None:
        v = np.asarray(values, dtype=float)
        v = v[np.isfinite(v)]
        return (float(v.min()), float(v.max())) if v.size else (0.0, 1.0)
    lo, hi = (float(b) for b in bounds)
    if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
        raise XrlabError(f"plot bounds must be two finite numbers MIN < MAX, got {bounds}")
    return lo, hi


def _unit_label(name, unit):
    return f"{name} ({unit})" if unit else f"{name} (unit-less)"


def error_figure(ref, est, result, *, bounds=None, title=None):
    """The metric along the trajectory (top view, coloured, with a colour bar) and over time.

    Parameters
    ----------
    ref, est : Trajectory
        The associated (and aligned) trajectories ``result`` was computed on (metres, seconds).
    result : MetricResult
        Errors with ``timestamps_est`` and, for placing them on the path, ``j`` (the pose index of
        each error: the pose for APE, the pair's end pose for RPE). Without ``j`` only the
        over-time panel is drawn.
    bounds : (float, float), optional
        Colour scale and error-axis limits in the metric's unit (default: the data's min, max).
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    err = np.asarray(result.errors, dtype=float)
    if err.size == 0:
        raise XrlabError("error_figure: the result has no errors to plot")
    lo, hi = _bounds(bounds, err)
    kind = getattr(result, "kind", "error").upper()
    unit = getattr(result, "unit", "")
    label = _unit_label(kind, unit)
    t = np.asarray(result.timestamps_est, dtype=float)
    t0 = float(est.timestamps[0]) if len(est) else float(t[0])
    j = getattr(result, "j", None)
    on_path = j is not None and len(j) == err.size
    with _style():
        fig, axes = plt.subplots(1, 2 if on_path else 1, figsize=(12.0, 4.8) if on_path else (7.0, 4.2),
                                 squeeze=False, gridspec_kw={"width_ratios": [1, 1.2]} if on_path else None)
        axes = axes[0]
        if on_path:
            ax = axes[0]
            plane, how = _plane_axes(est.positions, est.frame)
            a, b = plane
            ax.plot(ref.positions[:, a], ref.positions[:, b], "--", color="0.5", lw=1,
                    label=f"reference: {ref.name or 'reference'}")
            ax.plot(est.positions[:, a], est.positions[:, b], "-", color="0.8", lw=0.8, zorder=1)
            pos = est.positions[np.asarray(j, dtype=np.int64)]
            sc = ax.scatter(pos[:, a], pos[:, b], c=err, cmap="viridis", vmin=lo, vmax=hi, s=7 if err.size > 300 else 24, zorder=3,
                            label=f"estimate: {est.name or 'estimate'}"
                                  + (" (pair end poses)" if kind == "RPE" else ""))
            ax.plot(*est.positions[0, [a, b]], "o", color="black", ms=6, label="start", zorder=4)
            cb = fig.colorbar(sc, ax=ax)
            cb.set_label(label)
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_xlabel(f"{_AXES[a]} (m)")
            ax.set_ylabel(f"{_AXES[b]} (m)")
            ax.set_title(f"{kind} along the trajectory, top view\n({how})", fontsize=10)
            ax.legend(loc="best", fontsize=8)
        ax = axes[-1]
        ax.plot(t - t0, err, "-" if err.size > 300 else ".-", color="tab:blue", lw=0.9, label=kind)
        st = result.stats
        for key, style in (("rmse", ("tab:red", "-")), ("mean", ("tab:green", "--")),
                           ("median", ("tab:purple", ":"))):
            ax.axhline(st[key], color=style[0], ls=style[1], lw=1.2, label=f"{key} {st[key]:.4g}")
        if bounds is not None:
            ax.set_ylim(lo, hi)
        ax.set_xlabel("time since the estimate's first pose (s)")
        ax.set_ylabel(label)
        ax.set_title(f"{kind} over time (n = {err.size})", fontsize=10)
        ax.legend(loc="upper right", fontsize=8)
        head = result.title() if hasattr(result, "title") else kind
        fig.suptitle(title or f"{head}: {est.name or 'estimate'} vs {ref.name or 'reference'}", fontsize=11)
        fig.tight_layout()
    return fig


def trajectories_figure(trajs, *, ref=None, title=None):
    """Several trajectories against a reference: top view and x, y, z over time.

    Parameters
    ----------
    trajs : sequence of Trajectory
        Metres, seconds (align them first if they should overlay: :func:`xrlab.core.align.align`).
    ref : Trajectory, optional
        Drawn dashed in grey.

    Returns
    -------
    matplotlib.figure.Figure
    """
    trajs = list(trajs)
    if not trajs and ref is None:
        raise XrlabError("trajectories_figure: no trajectory to plot")
    every = ([ref] if ref is not None else []) + trajs
    pos = np.concatenate([tr.positions for tr in every if len(tr)])
    plane, how = _plane_axes(pos, every[0].frame)
    a, b = plane
    t0 = min(float(tr.timestamps[0]) for tr in every if len(tr))
    with _style():
        fig = plt.figure(figsize=(12.0, 5.6))
        gs = fig.add_gridspec(3, 2, width_ratios=[1, 1.3])
        top = fig.add_subplot(gs[:, 0])
        comp = [fig.add_subplot(gs[k, 1]) for k in range(3)]
        for k in (1, 2):
            comp[k].sharex(comp[0])
        series = [(ref, dict(color="black", ls="--", lw=1.0, zorder=3), f"reference: {ref.name or 'reference'}")] if ref is not None else []
        colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
        series += [(tr, dict(color=colors[i % len(colors)], lw=1.0, alpha=0.85), tr.name or f"trajectory {i + 1}")
                   for i, tr in enumerate(trajs)]
        for tr, style, name in series:
            top.plot(tr.positions[:, a], tr.positions[:, b], label=name, **style)
            for k in range(3):
                comp[k].plot(tr.timestamps - t0, tr.positions[:, k], **style)
        top.set_aspect("equal", adjustable="datalim")
        top.set_xlabel(f"{_AXES[a]} (m)")
        top.set_ylabel(f"{_AXES[b]} (m)")
        top.set_title(f"top view ({how})", fontsize=10)
        top.legend(loc="best", fontsize=8)
        for k in range(3):
            comp[k].set_ylabel(f"{_AXES[k]} (m)")
            if k < 2:
                comp[k].tick_params(labelbottom=False)
        comp[2].set_xlabel("time since the first pose (s)")
        comp[0].set_title("position over time", fontsize=10)
        fig.suptitle(title or "Trajectories", fontsize=11)
        fig.tight_layout()
    return fig


def results_figure(runs, *, kind="box", bounds=None, ylabel="error", title=None):
    """Saved runs compared: the distribution of each run's errors (box or violin) with its mean.

    Parameters
    ----------
    runs : sequence of (str, ndarray)
        Run label and its errors (one unit for all; ``label`` of the first result names it).
    kind : {"box", "violin"}
    bounds : (float, float), optional
        Error-axis limits, fixed so that figures of different run sets compare.
    ylabel : str
        The error axis, with its unit (e.g. evo's label ``"APE (m)"``).

    Returns
    -------
    matplotlib.figure.Figure
    """
    runs = [(str(name), np.asarray(e, dtype=float)) for name, e in runs]
    if not runs:
        raise XrlabError("results_figure: no runs")
    if kind not in ("box", "violin"):
        raise XrlabError(f"results_figure: kind must be 'box' or 'violin', got {kind!r}")
    names = [n for n, _ in runs]
    data = [e[np.isfinite(e)] for _, e in runs]
    empty = [n for n, e in zip(names, data) if not e.size]
    if empty:
        raise XrlabError(f"results_figure: run(s) without finite errors: {', '.join(empty)}")
    with _style():
        fig, ax = plt.subplots(figsize=(max(5.0, 1.3 * len(runs) + 2.5), 4.6))
        x = np.arange(1, len(runs) + 1)
        if kind == "box":
            ax.boxplot(data, positions=x, widths=0.6, showfliers=True, flierprops={"markersize": 2},
                       medianprops={"color": "tab:orange"})
        else:
            parts = ax.violinplot(data, positions=x, widths=0.8, showmedians=True)
            parts["cmedians"].set_color("tab:blue")
        ax.plot([], [], "-", color="tab:orange" if kind == "box" else "tab:blue", label="median")
        ax.plot(x, [d.mean() for d in data], "D", color="tab:red", ms=5, label="mean")
        ax.plot(x, [np.sqrt(np.mean(d ** 2)) for d in data], "^", color="tab:green", ms=5, label="rmse")
        ax.set_xticks(x, [f"{n}\n(n={d.size})" for n, d in zip(names, data)], fontsize=8)
        if bounds is not None:
            ax.set_ylim(*_bounds(bounds, []))
        ax.set_xlabel("run")
        ax.set_ylabel(ylabel)
        ax.set_title(title or f"{len(runs)} saved runs ({kind} plot)", fontsize=10)
        ax.legend(loc="upper right", fontsize=8)
        fig.tight_layout()
    return fig
