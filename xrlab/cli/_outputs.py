"""Output options shared by the metric commands: ``--save-results``, ``--save-plot``, ``--plot-bounds``.

A command wires them with two lines::

    add_output_options(parser)                       # in register()
    save_outputs(args, result, ref=r, est=e)          # before printing the result

``--save-results FILE.zip`` writes evo's result format (:mod:`xrlab.io.evo_results`: ``evo_res``
reads it); ``--save-plot FILE.png`` the metric along the trajectory and over time
(:func:`xrlab.plots.trajectory.error_figure`, headless); ``--plot-bounds MIN,MAX`` fixes its colour
scale and error axis, in the metric's unit, so that figures of different runs compare.
"""

from __future__ import annotations

import argparse
import math
import sys

from xrlab.errors import XrlabError
from xrlab.io.evo_results import save_results

__all__ = ["add_output_options", "save_outputs", "plot_to_png", "plot_bounds", "suffix_path"]


def plot_bounds(text):
    """argparse type of ``--plot-bounds``: ``"MIN,MAX"`` -> ``(min, max)``, finite, MIN < MAX."""
    parts = text.split(",")
    try:
        lo, hi = (float(x) for x in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: give two numbers MIN,MAX, e.g. 0,0.05") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise argparse.ArgumentTypeError(f"{text!r}: need finite MIN < MAX")
    return lo, hi


def suffix_path(*suffixes):
    """argparse type: a file path ending in one of ``suffixes`` (case-insensitive)."""
    def check(text):
        if not text.lower().endswith(suffixes):
            raise argparse.ArgumentTypeError(f"{text!r}: the file name must end in {' or '.join(suffixes)}")
        return text
    check.__name__ = "path"  # argparse names the type in its message
    return check


def add_output_options(parser, *, results=True, plot=True):
    """Add ``--save-results`` (if ``results``) and ``--save-plot`` / ``--plot-bounds`` (if ``plot``)."""
    if results:
        parser.add_argument("--save-results", metavar="FILE.zip", type=suffix_path(".zip"), default=None,
                            help="also write the result as an evo result zip (evo_res and xrlab res read it)")
    if plot:
        parser.add_argument("--save-plot", metavar="FILE.png", type=suffix_path(".png"), default=None,
                            help="also draw the error along the trajectory and over time to a PNG")
        parser.add_argument("--plot-bounds", metavar="MIN,MAX", type=plot_bounds, default=None,
                            help="fixed colour scale / error axis of --save-plot, in the metric's unit")


def _say(msg):
    print(msg, file=sys.stderr)


def save_outputs(args, result, *, ref=None, est=None, alignment=None, title=None):
    """Write what the output options ask for; says each file on stderr.

    Parameters
    ----------
    args : argparse.Namespace
        With ``save_results``, ``save_plot``, ``plot_bounds`` (absent ones count as not given).
    result : MetricResult
        Or any object with ``kind``, ``errors``, ``stats``, ``info``, ``timestamps_est`` (and
        ``j`` to place errors on the path).
    ref, est : Trajectory
        The associated (and aligned) trajectories the result was computed on.
    alignment : AlignmentResult, optional
        Default: ``args.alignment`` when the command stored it.
    title : str, optional
        The zip's title (default: evo's title of the APE/RPE metric, :func:`~xrlab.io.evo_results.evo_title`).
    """
    zip_path = getattr(args, "save_results", None)
    png = getattr(args, "save_plot", None)
    bounds = getattr(args, "plot_bounds", None)
    if bounds is not None and png is None:
        raise XrlabError("--plot-bounds sets the colour scale of --save-plot; give --save-plot FILE.png too")
    if alignment is None:
        alignment = getattr(args, "alignment", None)
    if zip_path:
        _say(f"results: {save_results(zip_path, result, ref=ref, est=est, alignment=alignment, title=title)}")
    if png:
        _say(f"plot: {plot_to_png('error_figure', png, ref, est, result, bounds=bounds, title=title)}")


def plot_to_png(figure, path, *args, **kwargs):
    """Draw ``xrlab.plots.trajectory.<figure>(*args, **kwargs)`` (e.g. ``"error_figure"``) with
    matplotlib's non-interactive Agg backend, write it as PNG to ``path`` and close it; returns
    the path written (:func:`xrlab.plots.savefig`)."""
    import matplotlib  # local import: matplotlib, seaborn and pandas only when a plot is asked for

    matplotlib.use("Agg", force=True)  # before xrlab.plots imports pyplot: no display needed
    from xrlab.plots import savefig, trajectory  # local import: as above (xrlab.plots imports pyplot)

    fig = getattr(trajectory, figure)(*args, **kwargs)
    try:
        return savefig(fig, path)
    finally:
        matplotlib.pyplot.close(fig)  # pyplot keeps every figure it made until closed
