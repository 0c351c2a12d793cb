"""Figures for the measures beyond APE/RPE (:mod:`xrlab.core.drift`, :mod:`xrlab.core.xr_measures`).

Tidy DataFrames (or result objects) in, a matplotlib Figure out, axes labelled with units, a
legend, a title; like :mod:`xrlab.plots` it never calls ``show`` and chooses no backend.

==============================  =============================================================
function                        draws
==============================  =============================================================
:func:`drift_by_length`         KITTI-style t_err (%) and r_err (deg/m) against segment length
:func:`decomposition_bars`      RMS of the APE's along / cross / vertical parts per system (cm)
:func:`latency_over_time`       per-window lag (ms, with 1-sigma bars) against time (s)
==============================  =============================================================
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from xrlab.plots import DEVICE_COLORS, _require

__all__ = ["drift_by_length", "decomposition_bars", "latency_over_time"]


def _color(name, k):
    return DEVICE_COLORS.get(name, f"C{k % 10}")


def drift_by_length(df, *, system="system", title="Drift over segment length"):
    """Two panels: ``t_err_pct`` and ``r_err_deg_per_m`` against ``length_m``, one line per
    ``system``. ``df`` columns: ``system, length_m, t_err_pct, r_err_deg_per_m`` (one row per
    system and length; rows with missing values are skipped)."""
    _require(df, [system, "length_m", "t_err_pct", "r_err_deg_per_m"], "drift_by_length")
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for k, (name, g) in enumerate(df.dropna(subset=["t_err_pct"]).groupby(system, sort=False)):
        g = g.sort_values("length_m")
        for ax, col in zip(axes, ("t_err_pct", "r_err_deg_per_m")):
            ax.plot(g["length_m"], g[col], marker="o", color=_color(name, k), label=str(name))
    axes[0].set_ylabel("translation drift t_err (% of segment length)")
    axes[1].set_ylabel("rotation drift r_err (deg/m)")
    for ax in axes:
        ax.set_xlabel("segment length L (m of reference path)")
        ax.set_xscale("log")
        ax.grid(True, alpha=0.3)
    axes[0].legend(title=system, fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def decomposition_bars(df, *, system="system", title="Where the absolute error lies"):
    """Grouped bars of the RMS ``along_cm``, ``cross_cm`` and ``vertical_cm`` per ``system``."""
    parts = ["along_cm", "cross_cm", "vertical_cm"]
    _require(df, [system, *parts], "decomposition_bars")
    fig, ax = plt.subplots(figsize=(max(5, 1.2 * len(df) + 2), 4))
    x = np.arange(len(df))
    w = 0.8 / len(parts)
    for k, col in enumerate(parts):
        ax.bar(x + (k - 1) * w, df[col], width=w, label=col.replace("_cm", "-track" if col != "vertical_cm" else ""),
               color=f"C{k}")
    ax.set_xticks(x, df[system].astype(str))
    ax.set_ylabel("RMS of the APE component (cm)")
    ax.set_xlabel(system)
    ax.legend(title="component (gravity = vertical)")
    ax.set_title(title)
    fig.tight_layout()
    return fig


def latency_over_time(windows, *, max_uncertainty_s=0.01, title="Latency over the recording"):
    """Per-window lag deviation (``LatencyWindows.lag_s``, ms) with 1-sigma error bars against the
    window centre (s from the start), one series per ``{label: LatencyWindows}``; windows with
    an uncertainty above ``max_uncertainty_s`` (or none) are left out and counted in the legend."""
    fig, ax = plt.subplots(figsize=(9, 4))
    for k, (label, L) in enumerate(windows.items()):
        ok = np.isfinite(L.offset_s) & (L.uncertainty_s <= max_uncertainty_s)
        t = L.t_centre - L.t_centre[0] + 0.5 * L.info.get("window_s", 0.0)
        ax.errorbar(t[ok], 1e3 * L.lag_s[ok], yerr=1e3 * L.uncertainty_s[ok], marker="o", capsize=3,
                    color=_color(label, k), label=f"{label} ({int((~ok).sum())} of {len(ok)} windows left out)")
    ax.axhline(0.0, color="0.5", lw=0.8)
    ax.set_xlabel("window centre (s from the start of the recording)")
    ax.set_ylabel("lag minus its recording mean (ms)")
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    ax.set_title(title)
    fig.tight_layout()
    return fig
