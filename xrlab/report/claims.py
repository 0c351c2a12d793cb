"""The claims ledger: every quantitative claim of the paper a notebook checks, what this run
says, and whether the simulator was built to make it hold.

One :class:`Claim` per claim, with the columns of ``reports/claims.csv``:

``section``
    where the paper makes it (``"5.2"``);
``claim``
    short statement;
``paper``, ``run``
    the paper's number (or ranking, sign, count) and this run's, as text;
``verdict``
    one of :data:`VERDICTS`, from the rules below;
``by_construction``
    ``yes`` where the simulator was fitted or built to make the claim hold, ``partly`` where
    hand-set ingredients push it that way but do not fix it, ``no`` otherwise (and always on a
    dataset the simulator did not write);
``where``
    notebook and table;
``injected``
    what the simulator injects that the ``by_construction`` value refers to (empty for ``no``).

Verdict rules (:func:`verdict_value`, :func:`verdict_same`, :func:`verdict_share`), with the
relative tolerance ``tol`` (default :data:`TOLERANCE` = 0.25, i.e. 25 %):

- a number: ``agrees`` if ``|run - paper| <= tol * |paper|``; else ``direction only`` if the
  claim has a direction (a change against 0, a ratio against 1) and run and paper lie on the
  same side of it; else ``disagrees``;
- a ranking, a sign, a yes/no: ``agrees`` if the same, else ``disagrees``;
- a count ``k of n`` (cells where an effect shows): the shares compared as numbers; ``direction
  only`` when both are on the same side of one half (a majority both times, or a minority);
- anything whose run value is missing (NaN, None): ``not testable here``;
- a run value with a confidence interval (:func:`verdict_interval`, :func:`verdict_span`): the
  verdict every value of the interval gets, so ``agrees`` only when the whole interval is inside
  the tolerance band around the paper's value, ``disagrees`` when it is entirely outside, and
  ``inconclusive`` when it reaches both; a ranking or yes/no drawn from values with intervals
  likewise (the verdict at both extremes of the intervals, ``inconclusive`` when they differ).
  A row whose interval is missing gets the verdict of its value, and says "[no interval]".

What the simulator injects is read from its profile file (:func:`simulator_injections`), so the
``by_construction`` column follows the simulator: the device profiles' ``drift`` and ``jitter``
fitted to the paper's overall table, camera cones, blur and the HL2's pose latency set by hand
from the paper's section 5, and the case-study rig's ``shared_weight`` per motion.

A notebook collects its rows in a :class:`Ledger`, saves them with :meth:`Ledger.save`
(``<reports>/tables/NN_claims.csv``) and ends with :meth:`Ledger.display`, a Markdown cell built
only from its rows by :func:`summary_markdown`. :func:`write_ledger` (called by
:func:`xrlab.report.run_notebooks`) collects every notebook's rows into ``<reports>/claims.csv``
whose first line is a ``#`` comment giving the tolerance (``pd.read_csv(path, comment="#")``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from xrlab.analysis import paper
from xrlab.errors import XrlabError
from xrlab.report.tables import save_table
from xrlab.sim import load_profiles
from xrlab.sim.generate import MANIFEST

__all__ = [
    "TOLERANCE", "VERDICTS", "BY_CONSTRUCTION", "COLUMNS", "RULES_TEXT", "Claim", "Injection", "Ledger",
    "verdict_value", "verdict_same", "verdict_share", "verdict_interval", "verdict_span", "is_simulated",
    "simulator_injections",
    "summary_markdown", "counts", "counts_markdown", "collect", "write_ledger", "read_ledger", "fmt_ci",
    "LEDGER_FILE", "add_overall", "add_per_scenario", "add_quoted", "add_effect_counts", "add_motion_pattern",
    "add_camera_claims", "add_featureless_claims", "add_hl2_claims", "add_speed_by_environment",
    "add_correlation_claims", "add_case_study", "add_tolerance_claims",
]

#: default relative tolerance of a numeric agreement (25 %)
TOLERANCE = 0.25
VERDICTS = ("agrees", "direction only", "inconclusive", "disagrees", "not testable here")
BY_CONSTRUCTION = ("yes", "partly", "no")
COLUMNS = ("section", "claim", "paper", "run", "verdict", "by_construction", "where", "injected")
LEDGER_FILE = "claims.csv"
#: the verdict rules in one sentence (``{pct}``: the tolerance in %), for the closing cells and the summary
RULES_TEXT = ("numbers agree within ±{pct} % of the paper's, all of the 95 % interval where a row has one, and are "
              "inconclusive when the interval reaches both inside and outside that band; rankings, signs and yes/no "
              "must be the same, at both ends of the intervals where they are drawn from values with one")


def _missing(v):
    if v is None or v is pd.NA:
        return True
    try:
        return bool(isinstance(v, (float, np.floating)) and not math.isfinite(v))
    except TypeError:
        return False


# ------------------------------------------------------------------------------------------
# verdict rules
# ------------------------------------------------------------------------------------------

def verdict_value(paper, run, *, tolerance=TOLERANCE, baseline=None):
    """Verdict on a number: ``agrees`` within ``tolerance * |paper|``; ``direction only`` when
    ``baseline`` is given (0 for a change in %, 1 for a ratio) and both lie on the same side of
    it; ``disagrees`` otherwise; ``not testable here`` when ``run`` is missing.

    Examples
    --------
    >>> verdict_value(22.0, 58.0, baseline=0.0), verdict_value(0.83, 0.80), verdict_value(3.0, -1.0, baseline=0)
    ('direction only', 'agrees', 'disagrees')
    """
    if tolerance < 0:
        raise XrlabError(f"tolerance must be >= 0, got {tolerance!r}")
    if _missing(run) or _missing(paper):
        return "not testable here"
    paper, run = float(paper), float(run)
    if abs(run - paper) <= tolerance * abs(paper) + 1e-12:
        return "agrees"
    if baseline is not None and np.sign(run - baseline) == np.sign(paper - baseline) != 0:
        return "direction only"
    return "disagrees"


def verdict_interval(paper, run, low, high, *, tolerance=TOLERANCE, baseline=None):
    """Verdict on a number whose run value has a confidence interval ``[low, high]``: the
    :func:`verdict_value` that every value of the interval gets when they all get the same one,
    else ``inconclusive``.

    So ``agrees`` when the whole interval lies inside the band ``paper ± tolerance · |paper|``,
    ``disagrees`` when it lies entirely outside (``direction only`` when, with ``baseline``, it
    lies entirely on the paper's side of the baseline as well), ``inconclusive`` when it reaches
    both inside and outside the band (or, outside it, both sides of the baseline). Without an
    interval (``low`` or ``high`` missing) the verdict is :func:`verdict_value` of ``run``;
    ``not testable here`` when ``run`` is missing.

    Examples
    --------
    >>> verdict_interval(0.83, 0.80, 0.70, 0.90), verdict_interval(0.83, 0.667, 0.0, 0.992)
    ('agrees', 'inconclusive')
    >>> verdict_interval(0.83, 0.30, 0.20, 0.40), verdict_interval(0.83, 0.30, float("nan"), float("nan"))
    ('disagrees', 'disagrees')
    """
    if tolerance < 0:
        raise XrlabError(f"tolerance must be >= 0, got {tolerance!r}")
    if _missing(run) or _missing(paper):
        return "not testable here"
    if _missing(low) or _missing(high):
        return verdict_value(paper, run, tolerance=tolerance, baseline=baseline)
    try:
        paper, low, high = float(paper), float(low), float(high)
    except (TypeError, ValueError):
        raise XrlabError(f"verdict_interval: paper, low and high must be numbers, got {paper!r}, {low!r}, "
                         f"{high!r}") from None
    if low > high:
        raise XrlabError(f"interval [{low!r}, {high!r}]: its low end is above its high end")
    # verdict_value is constant between the band's edges and the baseline: probe the interval's
    # ends, every such edge inside it, and a point between each two of these
    half = tolerance * abs(paper) + 1e-12
    edges = {paper - half, paper + half} | ({float(baseline)} if baseline is not None else set())
    points = [low] + sorted(e for e in edges if low < e < high) + [high]
    probes = points + [(a + b) / 2.0 for a, b in zip(points[:-1], points[1:])]
    return verdict_span(*(verdict_value(paper, x, tolerance=tolerance, baseline=baseline) for x in probes))


def verdict_span(*verdicts):
    """One verdict for a claim whose run value is uncertain, from the verdicts it gets at the
    extremes of the uncertainty (e.g. a ranking at both ends of its values' intervals): that
    verdict when they are all the same, ``not testable here`` when any is, else ``inconclusive``.

    Examples
    --------
    >>> verdict_span("agrees", "agrees"), verdict_span("agrees", "disagrees")
    ('agrees', 'inconclusive')
    """
    found = set(verdicts)
    if not found:
        raise XrlabError("verdict_span: no verdict given")
    if "not testable here" in found:
        return "not testable here"
    return found.pop() if len(found) == 1 else "inconclusive"


def verdict_same(paper, run):
    """Verdict on a ranking, sign or yes/no: ``agrees`` if equal, else ``disagrees``
    (``not testable here`` when ``run`` is missing). Sequences compare element-wise in order."""
    if _missing(run) or (isinstance(run, str) and run == ""):
        return "not testable here"
    if isinstance(paper, (list, tuple)) or isinstance(run, (list, tuple)):
        return "agrees" if list(paper) == list(run) else "disagrees"
    if isinstance(paper, (bool, np.bool_)) or isinstance(run, (bool, np.bool_)):
        return "agrees" if bool(paper) == bool(run) else "disagrees"
    return "agrees" if paper == run else "disagrees"


def verdict_share(paper_k, paper_n, run_k, run_n, *, tolerance=TOLERANCE):
    """Verdict on a count ``k of n``: the shares ``k / n`` compared by :func:`verdict_value`,
    ``direction only`` when both shares are on the same side of one half."""
    if not run_n or _missing(run_k) or not paper_n:
        return "not testable here"
    p, r = paper_k / paper_n, run_k / run_n
    v = verdict_value(p, r, tolerance=tolerance)
    if v == "agrees":
        return v
    if np.sign(p - 0.5) == np.sign(r - 0.5) != 0:
        return "direction only"
    return "disagrees"


# ------------------------------------------------------------------------------------------
# what the simulator injects
# ------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Injection:
    """What the simulator puts in that makes a kind of claim hold: ``level`` (one of
    :data:`BY_CONSTRUCTION`) and ``what`` (a sentence naming it)."""

    level: str
    what: str


def is_simulated(root) -> bool:
    """True if ``root`` was written by :func:`xrlab.sim.generate_dataset` (its manifest is there)."""
    return root is not None and (Path(root) / MANIFEST).is_file()


def simulator_injections(root=None, *, profiles=None, simulated=None):
    """Per kind of claim, the :class:`Injection` that bears on it.

    Parameters
    ----------
    root : path, optional
        The dataset; on a dataset the simulator did not write every kind is ``no``.
    profiles : dict, optional
        The simulator's profiles (default :func:`xrlab.sim.load_profiles`).
    simulated : bool, optional
        Override the detection of a simulated dataset (default :func:`is_simulated` of ``root``;
        True when ``root`` is None).

    Returns
    -------
    dict
        ``kind -> Injection`` for the kinds ``overall, per_scenario, cameras, speed, environment,
        hl2, hl2_motion, view, case_study, case_study_rpe, motion, calibration, rates, layout, link,
        none``.
    """
    sim = (True if root is None else is_simulated(root)) if simulated is None else bool(simulated)
    kinds = ("overall", "per_scenario", "cameras", "speed", "environment", "hl2", "hl2_motion", "view", "case_study",
             "case_study_rpe", "motion", "calibration", "rates", "layout", "link", "none")
    if not sim:
        out = {k: Injection("no", "") for k in kinds}
        out["link"] = Injection("yes", "the relay's delay is this notebook's parameter (the paper's 5.21 ms)")
        return out
    if profiles is None:
        profiles = load_profiles()
    devs = [d for d in profiles if not d.startswith("_")]
    fit = profiles.get("_fit", {})
    target = fit.get("targets", "the paper's overall table")
    cams = ", ".join(f"{d} {len(profiles[d].get('cameras', []))}" for d in devs)
    lat = {d: 1e3 * float(profiles[d].get("latency_s", 0.0)) for d in devs}
    others = ", ".join(f"{d} {v:.0f}" for d, v in lat.items() if d != "HL2")
    sw = profiles.get("_case_study", {}).get("shared_weight", {})
    shared = " / ".join(f"{m} {w:g}" for m, w in sw.items())
    fitted = f"device profiles' drift and jitter fitted so that the authors' scoring gives {target}"
    blur = "motion blur (omega_blur) and the featureless rooms' blur and dimming (blur_featureless) set by hand"
    return {
        "overall": Injection("yes", fitted),
        "per_scenario": Injection("partly", f"{fitted}; camera cones, blur and latencies set by hand from section 5"),
        "cameras": Injection("partly", f"camera count and cones set by hand from tab:XRdeivceSpecs ({cams})"),
        "speed": Injection("partly", f"error growth with speed and angular rate and {blur}"),
        "environment": Injection("partly", f"{blur}; camera cones from tab:XRdeivceSpecs ({cams})"),
        "hl2": Injection("yes", f"HL2 pose latency {lat.get('HL2', float('nan')):.0f} ms set by hand from section 5.1 "
                                f"(others, ms: {others})"),
        "hl2_motion": Injection("partly", f"HL2 pose latency {lat.get('HL2', float('nan')):.0f} ms set by hand "
                                          "from section 5.1; errors grow with the angular rate (hand-set)"),
        "view": Injection("partly", "jitter coupled by hand to the forward view's texture (view_weight) and "
                                    "errors to the angular rate; image features fall with the rendered blur"),
        "case_study": Injection("yes", f"case-study rig: share of the XR2U's drift common with the AVP "
                                       f"(shared_weight {shared})"),
        "case_study_rpe": Injection("partly", "the AVP's and XR2U's fitted jitter sets how much local error each "
                                              f"shows; shared drift (shared_weight {shared}) mostly moves APE"),
        "motion": Injection("partly", "head motions (paths, amplitudes, paces) set by hand from tab:experimentSetting"),
        "calibration": Injection("partly", "the simulated headsets drift during the calibration run as their "
                                           "fitted profiles make them"),
        "rates": Injection("yes", "the simulator writes mocap, IMU and camera streams at the paper's rates"),
        "layout": Injection("yes", "the simulator writes the 32 configurations, the case study and the SDKs' log "
                                   "formats (ARKit for the AVP, Unity for the others)"),
        "link": Injection("yes", "the relay's delay is this notebook's parameter (the paper's 5.21 ms)"),
        "none": Injection("no", ""),
    }


# ------------------------------------------------------------------------------------------
# rows
# ------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Claim:
    """One row of the ledger (see the module docstring for the columns)."""

    section: str
    claim: str
    paper: str
    run: str
    verdict: str
    by_construction: str
    where: str
    injected: str = ""

    def __post_init__(self):
        if self.verdict not in VERDICTS:
            raise XrlabError(f"claim {self.claim!r}: verdict {self.verdict!r} is not one of {VERDICTS}")
        if self.by_construction not in BY_CONSTRUCTION:
            raise XrlabError(f"claim {self.claim!r}: by_construction {self.by_construction!r} is not one of "
                             f"{BY_CONSTRUCTION}")


def _text(v, digits=2, unit=""):
    if _missing(v):
        return "n/a"
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return f"{int(v)}{unit}"
    if isinstance(v, (float, np.floating)):
        return f"{float(v):.{digits}f}{unit}"
    if isinstance(v, (list, tuple)):
        return " < ".join(map(str, v))
    return str(v)


def fmt_ci(value, low, high, digits=2):
    """``"0.81 [0.74, 0.86]"``; the interval left out where it is missing."""
    if _missing(value):
        return "n/a"
    if _missing(low) or _missing(high):
        return f"{value:.{digits}f} [no interval]"
    return f"{value:.{digits}f} [{low:.{digits}f}, {high:.{digits}f}]"


class Ledger:
    """The ledger rows of one notebook.

    Parameters
    ----------
    notebook : str
        The notebook's stem or number (``"04_overall_accuracy"`` or ``"04"``); the rows are
        saved as ``<NN>_claims``.
    root : path, optional
        The dataset (decides whether anything is by construction, :func:`simulator_injections`).
    tolerance : float
        Relative tolerance of numeric agreement.

    Adding a row with the section and claim of an existing one replaces it (re-running a cell
    does not duplicate rows).
    """

    def __init__(self, notebook, *, root=None, tolerance=TOLERANCE, injections=None):
        self.notebook = str(notebook)
        self.number = self.notebook[:2]
        if not self.number.isdigit():
            raise XrlabError(f"Ledger: notebook {notebook!r} must start with its two-digit number")
        if not (isinstance(tolerance, (int, float)) and tolerance >= 0):
            raise XrlabError(f"Ledger: tolerance must be a number >= 0, got {tolerance!r}")
        self.tolerance = float(tolerance)
        self.injections = injections if injections is not None else simulator_injections(root)
        self._rows = {}

    @property
    def rows(self):
        """The rows, in the order first added."""
        return list(self._rows.values())

    def _where(self, where):
        return f"{self.number} · {where}" if where else self.number

    def add(self, section, claim, paper, run, verdict, *, built="none", where=""):
        """Add a row with an explicit verdict; ``built`` is a kind of :func:`simulator_injections`."""
        try:
            inj = self.injections[built]
        except KeyError:
            raise XrlabError(f"Ledger.add: unknown kind {built!r}; known: {sorted(self.injections)}") from None
        row = Claim(str(section), str(claim), str(paper), str(run), verdict, inj.level, self._where(where), inj.what)
        self._rows[(row.section, row.claim)] = row
        return row

    def value(self, section, claim, paper, run, *, built="none", where="", baseline=None, digits=2, unit="",
              paper_text=None, run_text=None, interval=None):
        """A numeric claim (:func:`verdict_value`); with ``interval=(low, high)``, a confidence
        interval of ``run``, :func:`verdict_interval` (``run`` then reads ``"0.67 [0.00, 0.99]"``,
        or ``"[no interval]"`` where the interval is missing)."""
        if interval is None:
            v = verdict_value(paper, run, tolerance=self.tolerance, baseline=baseline)
            text = _text(run, digits, unit)
        else:
            low, high = interval
            v = verdict_interval(paper, run, low, high, tolerance=self.tolerance, baseline=baseline)
            text = fmt_ci(run, low, high, digits) + (unit if not _missing(run) else "")
        return self.add(section, claim, paper_text or _text(paper, digits, unit), run_text or text, v, built=built,
                        where=where)

    def same(self, section, claim, paper, run, *, built="none", where="", paper_text=None, run_text=None,
             run_bounds=None):
        """A ranking, sign or yes/no (:func:`verdict_same`). ``run_bounds``: the run's value at the
        two extremes of the confidence intervals it is drawn from (a claim monotone in those
        values, e.g. the lowest device with each at the top, then the bottom, of its interval);
        the verdict is then :func:`verdict_span` of the three (``inconclusive`` when they differ)."""
        v = verdict_same(paper, run)
        if run_bounds is not None:
            v = verdict_span(v, *(verdict_same(paper, b) for b in run_bounds))
        return self.add(section, claim, paper_text or _text(paper), run_text or _text(run), v,
                        built=built, where=where)

    def share(self, section, claim, paper_k, paper_n, run_k, run_n, *, built="none", where=""):
        """A count ``k of n`` (:func:`verdict_share`)."""
        v = verdict_share(paper_k, paper_n, run_k, run_n, tolerance=self.tolerance)
        run = f"{int(run_k)} of {int(run_n)}" if run_n else "no cell"
        return self.add(section, claim, f"{int(paper_k)} of {int(paper_n)}", run, v, built=built, where=where)

    def untestable(self, section, claim, paper, why, *, where=""):
        """A claim this dataset cannot test (``run`` says why)."""
        return self.add(section, claim, _text(paper), why, "not testable here", built="none", where=where)

    def frame(self):
        """The rows as a DataFrame (:data:`COLUMNS` and ``tolerance``)."""
        df = pd.DataFrame([asdict(r) for r in self.rows], columns=list(COLUMNS))
        return df.assign(tolerance=self.tolerance)

    def save(self, out_dir=None):
        """Write ``<reports>/tables/<NN>_claims.csv`` (:func:`xrlab.report.save_table`)."""
        return save_table(self.frame(), f"{self.number}_claims",
                          caption=f"Claims ledger rows of notebook {self.number}", out_dir=out_dir)

    def markdown(self):
        """:func:`summary_markdown` of the rows."""
        return summary_markdown(self.rows, tolerance=self.tolerance)

    def display(self):
        """The closing cell: the rows as an IPython Markdown display (plain text without IPython)."""
        text = self.markdown()
        try:
            from IPython.display import Markdown
        except ImportError:  # pragma: no cover - IPython is there wherever notebooks run
            return text
        return Markdown(text)


# ------------------------------------------------------------------------------------------
# Markdown and the collected ledger
# ------------------------------------------------------------------------------------------

def _as_frame(rows):
    if isinstance(rows, pd.DataFrame):
        return rows.reindex(columns=list(COLUMNS)).fillna("")
    return pd.DataFrame([asdict(r) if not isinstance(r, dict) else r for r in rows], columns=list(COLUMNS)).fillna("")


def counts(rows):
    """Verdict x by_construction counts (every verdict and level, with totals)."""
    df = _as_frame(rows)
    t = pd.crosstab(pd.Categorical(df["verdict"], VERDICTS), pd.Categorical(df["by_construction"], BY_CONSTRUCTION),
                    dropna=False)
    t = t.reindex(index=list(VERDICTS), columns=list(BY_CONSTRUCTION), fill_value=0)
    t.index.name, t.columns.name = "verdict", "by_construction"
    t["total"] = t.sum(axis=1)
    t.loc["total"] = t.sum(axis=0)
    return t.astype(int)


def _md_escape(s):
    return str(s).replace("|", "\\|").replace("\n", " ")


def counts_markdown(rows):
    """:func:`counts` as a Markdown table."""
    t = counts(rows)
    head = "| verdict | by construction: yes | partly | no | total |"
    lines = [head, "|---|---:|---:|---:|---:|"]
    for v, r in t.iterrows():
        lines.append(f"| {v} | {r['yes']} | {r['partly']} | {r['no']} | {r['total']} |")
    return "\n".join(lines)


def summary_markdown(rows, *, tolerance=TOLERANCE):
    """The closing Markdown of a notebook, a pure function of its ledger rows.

    The counts (verdict x by construction), then one line per claim: section, claim, the paper's
    and this run's values, the verdict in bold, and, where the simulator was built to make it
    hold, what it injects. The only fixed sentences say what holds whatever the run gives.
    """
    df = _as_frame(rows)
    if df.empty:
        return "*No claim of the paper is checked in this notebook.*"
    lines = [f"**The paper's claims checked here: {len(df)}** ({RULES_TEXT.format(pct=f'{100 * tolerance:g}')}).",
             "", counts_markdown(df), ""]
    for r in df.itertuples(index=False):
        built = ""
        if r.by_construction in ("yes", "partly"):
            what = "by construction" if r.by_construction == "yes" else "partly by construction"
            built = f" — *{what}: {_md_escape(r.injected)}*"
        lines.append(f"- §{_md_escape(r.section)} {_md_escape(r.claim)}: paper {_md_escape(r.paper)}, this run "
                     f"{_md_escape(r.run)} → **{r.verdict}**{built}")
    n_built = int((df["by_construction"] == "yes").sum())
    if n_built:
        lines += ["", f"{n_built} of these rows could not have failed on this dataset: the simulator was fitted or "
                      "built to make them hold, so their agreement tests the pipeline, not the headsets."]
    return "\n".join(lines)


def collect(tables_dir, *, notebooks=None):
    """Every ``NN_claims.csv`` in ``tables_dir`` (sorted; restricted to the ``NN`` prefixes of
    ``notebooks`` when given), concatenated; ``tolerance`` kept as a column."""
    parts = []
    prefixes = None if notebooks is None else {str(n)[:2] for n in notebooks}
    for p in sorted(Path(tables_dir).glob("[0-9][0-9]_claims.csv")):
        if prefixes is not None and p.name[:2] not in prefixes:
            continue
        try:
            df = pd.read_csv(p, dtype=str, keep_default_na=False)
        except (OSError, ValueError, pd.errors.ParserError) as exc:
            raise XrlabError(f"{p}: not a claims table ({exc}); delete it and re-run the notebook") from None
        missing = [c for c in COLUMNS if c not in df.columns]
        if missing:
            raise XrlabError(f"{p}: missing column(s) {', '.join(missing)}; re-run notebook {p.name[:2]}")
        parts.append(df)
    if not parts:
        return pd.DataFrame(columns=list(COLUMNS) + ["tolerance"])
    return pd.concat(parts, ignore_index=True)


def write_ledger(out_dir, *, notebooks=None):
    """Collect the notebooks' rows into ``<out_dir>/claims.csv``.

    The first line is a comment with the tolerance(s) the notebooks used and the verdict rules;
    read it with ``pandas.read_csv(path, comment="#")``. Returns ``(path, frame)``.
    """
    out = Path(out_dir)
    df = collect(out / "tables", notebooks=notebooks)
    tols = sorted({float(t) for t in df.get("tolerance", []) if str(t) != ""})
    tol_text = ", ".join(f"{t:g}" for t in tols) if tols else f"{TOLERANCE:g}"
    header = (f"# xrlab claims ledger; tolerance={tol_text} (relative: a number agrees when |run - paper| <= "
              f"tolerance * |paper|, for all of its 95 % interval where it has one, and is inconclusive when the "
              f"interval reaches both inside and outside); verdicts: {', '.join(VERDICTS)}; by_construction: "
              f"{', '.join(BY_CONSTRUCTION)}\n")
    body = df.reindex(columns=list(COLUMNS))
    path = out / LEDGER_FILE
    path.write_text(header + body.to_csv(index=False), encoding="utf-8")
    return path, body


def read_ledger(path):
    """``claims.csv`` as a DataFrame (all text) and the tolerance its header gives (or None)."""
    path = Path(path)
    first = path.read_text(encoding="utf-8").splitlines()[:1]
    tol = None
    if first and first[0].startswith("#") and "tolerance=" in first[0]:
        try:
            tol = float(first[0].split("tolerance=")[1].split()[0].rstrip(";,"))
        except ValueError:
            tol = None
    return pd.read_csv(path, comment="#", dtype=str, keep_default_na=False), tol



# ------------------------------------------------------------------------------------------
# the paper's claims, section by section (each adds rows to a Ledger; pure on its inputs)
# ------------------------------------------------------------------------------------------

_HEADSETS = ("AVP", "MQ3", "HL2", "ML2", "XR2U")


def _lookup(table):
    return table.set_index(["device", "metric"])["value_cm"]


def _bounds(table, value="value_cm", low="ci_low_cm", high="ci_high_cm"):
    """``{key: (low, high)}`` of a table indexed by its keys: its interval where it has one, else the
    value itself at both ends (a row without an interval counts as known exactly); None when the
    table has no interval columns at all."""
    if low not in table.columns or high not in table.columns:
        return None
    out = {}
    for key, r in table.iterrows():
        lo, hi = r[low], r[high]
        if _missing(lo) or _missing(hi):
            lo = hi = r[value]
        out[key] = (float(lo), float(hi))
    return out


def _extreme(bounds, keys, favoured, pick):
    """``pick`` (min or max) over ``keys`` with ``favoured`` at the end of its interval that helps
    it win and every other key at the end that helps it most: ``(favourable, unfavourable)``
    winners, the two extremes of a "``favoured`` is the lowest/highest" claim over the intervals."""
    lowest = pick is min
    fav = {k: bounds[k][0 if (k == favoured) == lowest else 1] for k in keys}
    unf = {k: bounds[k][1 if (k == favoured) == lowest else 0] for k in keys}
    return pick(keys, key=fav.get), pick(keys, key=unf.get)


def _span_text(run, bounds):
    """``run`` and, where the intervals leave it open, what it is at their two extremes."""
    a, b = bounds
    if a == b == run:
        return f"{_text(run)} (at both ends of the 95 % intervals)"
    return f"{_text(run)} (at the ends of the 95 % intervals: {_text(a)} / {_text(b)})"


def add_overall(ledger, run_overall, *, where="04_overall"):
    """Section 5, Table ``tab:OverallTrackingResult`` and the opening paragraph's quotes.

    ``run_overall``: :func:`xrlab.analysis.study.overall_table` of this run (``device metric value_cm
    pct_of_avp``, and ``ci_low_cm ci_high_cm`` with ``ci=True``). Every row is of kind ``overall``
    (the profiles were fitted to this table). With the interval columns, each device's mean is
    judged by its interval (:func:`verdict_interval`) and the rankings drawn from the means at
    both ends of the intervals (:func:`verdict_span`); the % of AVP and the quoted ratios have no
    interval here (the bootstrap is per device, not of the ratio) and are judged by their value.
    Notebook 04 passes the table without intervals: the paper's means are over its 16 fixed
    conditions, and :func:`~xrlab.analysis.stats.bootstrap_ci` over scenarios measures how the
    conditions differ from each other, not the uncertainty of a mean over those same conditions.
    """
    pap = paper.overall_cm().set_index(["device", "metric"])
    run = run_overall.set_index(["device", "metric"])
    rv = run["value_cm"]
    ci = _bounds(run)

    def get(dev, metric, col="value_cm"):
        return float(run[col].get((dev, metric), np.nan)) if (dev, metric) in run.index else np.nan

    for dev in paper.DEVICES:
        for metric in paper.METRICS:
            ledger.value("5", f"{dev} mean {metric} (cm)", pap.loc[(dev, metric), "value_cm"], get(dev, metric),
                         built="overall", where=where,
                         interval=None if ci is None else ci.get((dev, metric), (np.nan, np.nan)))
    for dev in paper.DEVICES:
        if dev == "AVP":
            continue
        for metric in paper.METRICS:
            ledger.value("5", f"{dev} {metric} % of AVP", pap.loc[(dev, metric), "pct_of_avp"],
                         get(dev, metric, "pct_of_avp"), built="overall", where=where, digits=1, unit=" %",
                         baseline=100.0)

    def ratio(dev, metric):
        return get(dev, metric) / get("AVP", metric)

    def quoted(dev, metric):  # the section-5 quote about dev vs AVP, as paper.QUOTED_CHANGES holds it
        (q,) = [c.quoted for c in paper.QUOTED_CHANGES if c.section == "5" and c.varied == "device"
                and c.from_label == "AVP" and c.device == dev and c.metric == metric]
        return q

    for metric in ("RPE", "APE"):
        ledger.value("5", f"MQ3 {metric} higher than AVP (%)", quoted("MQ3", metric), 100 * (ratio("MQ3", metric) - 1),
                     built="overall", where=f"{where} (quote)", digits=1, unit=" %", baseline=0.0)
    ledger.value("5", "HL2 RPE ≈ 2.8× AVP", quoted("HL2", "RPE"), ratio("HL2", "RPE"), built="overall", where=f"{where} (quote)",
                 baseline=1.0, unit="×")
    own = paper.OVERALL_CM["HL2"]["APE"] / paper.OVERALL_CM["AVP"]["APE"]
    ledger.value("5", "HL2 APE ≈ 2.8× AVP", quoted("HL2", "APE"), ratio("HL2", "APE"), built="overall",
                 where=f"{where} (quote)", baseline=1.0, unit="×",
                 paper_text=f"{quoted('HL2', 'APE'):g}× (its own table: {own:.2f}×)")
    ledger.value("5", "HL2 APE ≈ 2.8× AVP, on the paper's own table", quoted("HL2", "APE"), own, built="none",
                 where="paper's tab:OverallTrackingResult", baseline=1.0, unit="×")
    ledger.value("5", "ORB3 RPE ≈ 3× AVP", quoted("ORB3", "RPE"), ratio("ORB3", "RPE"), built="overall", where=f"{where} (quote)",
                 baseline=1.0, unit="×")
    others = [d for d in paper.DEVICES if d != "AVP"]
    xr = [d for d in _HEADSETS if d != "AVP"]
    for metric in paper.METRICS:
        have = [d for d in others if (d, metric) in rv.index]
        ok = all(rv[("AVP", metric)] < rv[(d, metric)] for d in have) if ("AVP", metric) in rv.index and have else None
        b = {d: ci[(d, metric)] for d in have + ["AVP"] if (d, metric) in ci} if ci is not None else None
        if b is not None and ok is not None:  # AVP at the bottom of its interval and the others at the top; then the reverse
            bounds = (all(b["AVP"][0] < b[d][1] for d in have), all(b["AVP"][1] < b[d][0] for d in have))
            ledger.same("5", f"AVP has the lowest {metric} of the six", True, ok, built="overall", where=where,
                        run_bounds=bounds, run_text=_span_text(ok, bounds))
        else:
            ledger.same("5", f"AVP has the lowest {metric} of the six", True, ok, built="overall", where=where)
        have_xr = [d for d in xr if (d, metric) in rv.index]
        best = min(have_xr, key=lambda d: rv[(d, metric)]) if have_xr else None
        worst = max(have_xr, key=lambda d: rv[(d, metric)]) if have_xr else None
        for claim, want, got, pick in ((f"best headset after AVP ({metric})", "MQ3", best, min),
                                       (f"largest {metric} among the headsets", "HL2", worst, max)):
            if ci is not None and want in have_xr:
                bx = {d: ci[(d, metric)] for d in have_xr}
                bounds = _extreme(bx, have_xr, want, pick)
                ledger.same("5", claim, want, got, built="overall", where=where, run_bounds=bounds,
                            run_text=_span_text(got, bounds))
            else:
                ledger.same("5", claim, want, got, built="overall", where=where)
    return ledger


def _avp_best_cells(sc, devices):
    """Scenario x metric cells where the AVP is below every device of ``devices``: (k, n, losers)."""
    w = sc[sc["device"].isin(("AVP",) + tuple(devices))].pivot_table(index=["scenario", "metric"], columns="device",
                                                                      values="value_cm")
    if "AVP" not in w.columns:
        return 0, 0, {}
    w = w.dropna(subset=["AVP"])
    rest = [d for d in devices if d in w.columns]
    below = {d: int((w[d] < w["AVP"]).sum()) for d in rest}
    ok = (w[rest].gt(w["AVP"], axis=0) | w[rest].isna()).all(axis=1)
    return int(ok.sum()), int(len(w)), {d: k for d, k in below.items() if k}


def add_per_scenario(ledger, run_scenarios, *, where="04_per_scenario_cells"):
    """Section 5.1's "the AVP consistently outperformed all other devices" per scenario (on the
    paper's own per-scenario table and on this run), and the per-scenario cells as a whole."""
    pap = paper.per_scenario_table()
    for label, devs in (("headsets", ("MQ3", "HL2", "ML2", "XR2U")), ("devices, ORB3 included",
                                                                      ("MQ3", "HL2", "ML2", "XR2U", "ORB3"))):
        k, n, losers = _avp_best_cells(pap, devs)
        who = ", ".join(f"{d} below AVP in {v}" for d, v in losers.items())
        ledger.add("5.1", f"AVP below all other {label} in every scenario x metric cell, on the paper's own table",
                   f"{n} of {n} ('consistently')", f"{k} of {n}" + (f" ({who})" if who else ""),
                   verdict_same(n, k), built="none", where="paper's per-scenario table")
        rk, rn, rlosers = _avp_best_cells(run_scenarios, devs)
        rwho = ", ".join(f"{d} below AVP in {v}" for d, v in rlosers.items())
        ledger.add("5.1", f"AVP below all other {label} in every scenario x metric cell",
                   f"{n} of {n} ('consistently')",
                   (f"{rk} of {rn}" + (f" ({rwho})" if rwho else "")) if rn else "no cell",
                   verdict_same(rn, rk) if rn else "not testable here", built="per_scenario", where=where)
    cells = paper.compare_with_paper(run_scenarios[["device", "metric", "scenario", "value_cm"]],
                                     pap[["device", "metric", "scenario", "value_cm"]],
                                     on=["device", "metric", "scenario"]).dropna(subset=["paper_cm", "run_cm"])
    for metric in paper.METRICS:
        g = cells[cells["metric"] == metric]
        within = int(((g["ratio"] - 1).abs() <= ledger.tolerance).sum())
        n_paper = int((pap["metric"] == metric).sum())
        r = g["paper_cm"].corr(g["run_cm"]) if len(g) > 2 else np.nan
        row = ledger.share("5", f"per-scenario mean {metric} (Fig. BarChartofAllDevice) within tolerance, cell by cell",
                           n_paper, n_paper, within, len(g), built="per_scenario", where=where)
        ledger.add(row.section, row.claim, f"the paper's {n_paper} cells", f"{row.run} (Pearson r {r:.2f})",
                   row.verdict, built="per_scenario", where=where)
    return ledger


def add_quoted(ledger, quoted, *, sections, where="quoted changes"):
    """The single-cell changes the paper quotes (:func:`xrlab.analysis.study.quoted_comparison` rows whose
    ``section`` is in ``sections``, scenario-level only: the overall-table quotes are
    :func:`add_overall`'s)."""
    kinds = {"pace": "speed", "environment": "environment", "device": "hl2"}
    for _, q in quoted[quoted["section"].isin(list(sections))].iterrows():
        if not isinstance(q["scenario"], str):
            continue
        pct = q["kind"] == "percent"
        what = (f"{q['device']} {q['metric']} {q['from_label']} → {q['to_label']}" if q["varied"] != "device" else
                f"{q['device']} {q['metric']} / {q['from_label']} {q['metric']}")
        ledger.value(q["section"], f"{what}, {q['scenario']} ({'% change' if pct else 'ratio'})", q["quoted"],
                     q["run_computed"], built=kinds.get(q["varied"], "per_scenario"), where=where,
                     baseline=0.0 if pct else 1.0, digits=0 if pct else 2, unit=" %" if pct else "×")
    return ledger


def add_effect_counts(ledger, paper_counts, run_counts, *, section, built, where):
    """``effect_counts`` frames (paper's table and this run) as share rows, one per metric."""
    m = paper_counts.merge(run_counts, on=["factor", "comparison", "metric"], suffixes=("_paper", "_run"))
    for _, r in m.iterrows():
        ledger.share(section, f"cells with {r['comparison']} ({r['metric']})", r["n_higher_paper"], r["n_cells_paper"],
                     r["n_higher_run"], r["n_cells_run"], built=built, where=where)
    return ledger


def _motion_means(sc, metric):
    return sc[sc["metric"] == metric].groupby(["device", "motion"])["value_cm"].mean().unstack()


def _pattern(sc, tolerance):
    """The motion-pattern statistics of sec. 5.2 on one per-scenario table: ``name -> (k, n)``."""
    out = {}
    ape, rpe = _motion_means(sc, "APE"), _motion_means(sc, "RPE")
    if "Rotate" in ape.columns and ape.shape[1] > 1:
        out["lowest APE in Rotate"] = (int((ape.idxmin(axis=1) == "Rotate").sum()), len(ape))
        ratio = (rpe / ape).dropna(how="all")
        out["highest RPE/APE in Rotate"] = (int((ratio.idxmax(axis=1) == "Rotate").sum()), len(ratio))
    for metric, t in (("RPE", rpe), ("APE", ape)):
        if {"Patrol", "Inspect"} <= set(t.columns):
            ok = t[["Patrol", "Inspect"]].dropna()
            out[f"Patrol mean {metric} > Inspect"] = (int((ok["Patrol"] > ok["Inspect"]).sum()), len(ok))
        v = sc[sc["metric"] == metric].groupby(["device", "motion"])["value_cm"].var().unstack()
        if {"Patrol", "Inspect"} <= set(v.columns):
            ok = v[["Patrol", "Inspect"]].dropna()
            out[f"Patrol variance of {metric} over its scenarios > Inspect"] = (
                int((ok["Patrol"] > ok["Inspect"]).sum()), len(ok))
    fr = sc[(sc["environment"] == "Feature-rich") & sc["motion"].isin(["Shift", "Inspect"])]
    w = fr.pivot_table(index=["device", "metric", "pace_bpm"], columns="motion", values="value_cm")
    if {"Shift", "Inspect"} <= set(w.columns):
        w = w[["Shift", "Inspect"]].dropna()
        close = (w["Shift"] - w["Inspect"]).abs() <= tolerance * w.mean(axis=1)
        out["Shift and Inspect within tolerance of each other (feature-rich)"] = (int(close.sum()), len(w))
    return out


def add_motion_pattern(ledger, run_scenarios, *, where="06_pattern_claims"):
    """Section 5.2's movement-pattern statements, as counts of devices (or device x metric x
    pace cells) on the paper's per-scenario table and on this run."""
    pap, run = _pattern(paper.per_scenario_table(), ledger.tolerance), _pattern(run_scenarios, ledger.tolerance)
    claims = {"lowest APE in Rotate": "head rotation: lowest APE (devices)",
              "highest RPE/APE in Rotate": "head rotation: RPE high relative to APE (devices)",
              "Patrol mean RPE > Inspect": "patrol: higher mean RPE than inspect (devices)",
              "Patrol mean APE > Inspect": "patrol: higher mean APE than inspect (devices)",
              "Patrol variance of RPE over its scenarios > Inspect": "patrol: higher variance of RPE than inspect "
                                                                      "(over its 4 scenarios, devices)",
              "Patrol variance of APE over its scenarios > Inspect": "patrol: higher variance of APE than inspect "
                                                                      "(over its 4 scenarios, devices)",
              "Shift and Inspect within tolerance of each other (feature-rich)":
                  "shift and inspect 'consistent' (feature-rich device x metric x pace cells within tolerance)"}
    for key, text in claims.items():
        pk, pn = pap.get(key, (0, 0))
        rk, rn = run.get(key, (np.nan, 0))
        ledger.share("5.2", text, pk, pn, rk, rn, built="speed" if "Rotate" in key else "motion", where=where)
        if key.startswith("Patrol") and pn:
            # the paper's wording against its own table: "higher" for most devices
            ledger.add("5.2", f"{text}, on the paper's own table", "most devices", f"{pk} of {pn}",
                       verdict_same(True, pk > pn / 2), built="none", where="paper's per-scenario table")
    return ledger


def _spearman_sign(x, y):
    d = pd.DataFrame({"x": x, "y": y}).dropna()
    if len(d) < 3 or d["x"].nunique() < 2 or d["y"].nunique() < 2:
        return None, np.nan
    r = d["x"].corr(d["y"], method="spearman")
    return ("negative" if r < 0 else "positive" if r > 0 else "zero"), r


def add_camera_claims(ledger, run_overall, *, where="05_rank_correlations"):
    """Section 5.1: more tracking cameras, lower overall error (Spearman sign over the six devices,
    on the paper's table and on this run)."""
    cams = paper.device_specs().set_index("device")["cameras"]
    for metric in paper.METRICS:
        pap = paper.overall_cm().query("metric == @metric").set_index("device")["value_cm"]
        p_sign, p_r = _spearman_sign(cams, pap)
        r_sign, r_r = _spearman_sign(cams, run_overall.query("metric == @metric").set_index("device")["value_cm"])
        ledger.same("5.1", f"more tracking cameras, lower overall {metric} (Spearman sign, 6 devices)", p_sign, r_sign,
                    built="cameras", where=where, paper_text=f"{p_sign} (its table: rho {p_r:.2f})",
                    run_text=f"{r_sign} (rho {r_r:.2f})" if r_sign else "n/a")

    return ledger


def add_featureless_claims(ledger, run_scenarios, *, where="07_featureless_ratio"):
    """Section 5.3: devices with fewer cameras are more sensitive to a featureless room (Spearman
    sign of cameras vs the featureless / feature-rich ratio of the mean error, six devices)."""
    cams = paper.device_specs().set_index("device")["cameras"]

    def fl_ratio(sc, metric):
        m = sc[sc["metric"] == metric].groupby(["device", "environment"])["value_cm"].mean().unstack()
        if not {"Featureless", "Feature-rich"} <= set(m.columns):
            return pd.Series(dtype=float)
        return m["Featureless"] / m["Feature-rich"]

    for metric in paper.METRICS:
        p_sign, p_r = _spearman_sign(cams, fl_ratio(paper.per_scenario_table(), metric))
        r_sign, r_r = _spearman_sign(cams, fl_ratio(run_scenarios, metric))
        ledger.same("5.3", f"fewer cameras, larger featureless / feature-rich {metric} ratio (Spearman sign)",
                    "negative", r_sign, built="cameras", where=where,
                    paper_text=f"negative (its table: rho {p_r:.2f})",
                    run_text=f"{r_sign} (rho {r_r:.2f})" if r_sign else "n/a")
    return ledger


def add_hl2_claims(ledger, run_scenarios, offsets, *, where="05_device_lag"):
    """Section 5.1 on the HoloLens 2: its poses lag (``offsets``: device -> median data-driven
    clock offset, s; negative = late) and it has the largest errors in head rotation (rank among
    the five headsets over the Rotate scenarios, on the paper's table and on this run)."""
    if len(offsets):
        most_late = min(offsets, key=lambda d: offsets[d])
        ledger.same("5.1", "HL2's poses lag the motion most (data-driven clock offset)", "HL2", most_late, built="hl2",
                    where=where, run_text=f"{most_late} ({1e3 * offsets[most_late]:.0f} ms; HL2 "
                                          f"{1e3 * offsets.get('HL2', np.nan):.0f} ms)")
    else:
        ledger.untestable("5.1", "HL2's poses lag the motion most (data-driven clock offset)", "HL2",
                          "no offset estimated", where=where)
    for metric in paper.METRICS:
        for source, sc in (("paper", paper.per_scenario_table()), ("run", run_scenarios)):
            rot = sc[(sc["motion"] == "Rotate") & (sc["metric"] == metric) & sc["device"].isin(_HEADSETS)]
            means = rot.groupby("device")["value_cm"].mean().sort_values(ascending=False)
            rank = int(list(means.index).index("HL2")) + 1 if "HL2" in means.index else None
            text = f"rank {rank} of {len(means)} ({', '.join(means.index)})" if rank else "n/a"
            if source == "paper":
                ledger.add("5.1", f"HL2 has the highest {metric} of the headsets in head rotation, on the paper's "
                           "own table", "rank 1", text, verdict_same(1, rank), built="none",
                           where="paper's per-scenario table")
            else:
                ledger.add("5.1", f"HL2 has the highest {metric} of the headsets in head rotation", "rank 1", text,
                           verdict_same(1, rank) if rank else "not testable here", built="hl2_motion",
                           where="06_motion_means")
    return ledger


def add_speed_by_environment(ledger, paper_changes, run_changes, *, where="07_speed_by_environment"):
    """Section 5.3: the harm of speed is larger in the featureless room (devices whose mean %
    change 50 -> 75 BPM is larger featureless than feature-rich)."""
    def count(ch, metric):
        m = ch[ch["metric"] == metric].groupby(["device", "environment"])["change_pct"].mean().unstack()
        if not {"Featureless", "Feature-rich"} <= set(m.columns):
            return np.nan, 0
        m = m[["Featureless", "Feature-rich"]].dropna()
        return int((m["Featureless"] > m["Feature-rich"]).sum()), len(m)

    for metric in ("RPE", "APE"):
        pk, pn = count(paper_changes, metric)
        rk, rn = count(run_changes, metric)
        ledger.share("5.3", f"speed hurts more in the featureless room ({metric}, devices)", pk, pn, rk, rn,
                     built="environment", where=where)
    return ledger


def add_correlation_claims(ledger, sign_table, averaged, pooled, *, where="08_signs"):
    """Section 5.4: per feature, "most devices" show the paper's sign; the AVP's correlations are
    the weakest; the MQ3 correlates more with image than with IMU features; the authors' pooled
    AVP r all below 0.15 in magnitude.

    ``sign_table``: :func:`xrlab.analysis.correlation.sign_summary`; ``averaged``: the authors' average
    (``device feature r_nanmean``, and ``nanmean_ci_low/high``: then the sign claims count the
    devices at both ends of those intervals); ``pooled``: pooled r (``device feature r``, and
    ``ci_low/ci_high``: then the |r| < 0.15 claim is judged at both ends of the intervals).
    The strength comparisons (mean |r| over features) have no interval and are judged by value.
    """
    groups = {f: g for f, _lab, g, _s in paper.CORRELATION_FEATURES}
    has_ci = {"nanmean_ci_low", "nanmean_ci_high"} <= set(averaged.columns)
    for _, s in sign_table.iterrows():
        k, n = int(s["devices_with_paper_sign"]), int(s["devices"])
        sign = "negative" if s["paper_sign"] < 0 else "positive"
        v = verdict_same(True, k > n / 2) if n else "not testable here"
        text = f"{k} of {n} devices" if n else "no device"
        if has_ci and n:
            # devices whose interval of the mean r lies wholly on the paper's side, or wholly on the other
            f = averaged[(averaged["feature"] == s["feature"]) & averaged["r_nanmean"].notna()]
            lo = f["nanmean_ci_low"].fillna(f["r_nanmean"]) * s["paper_sign"]
            hi = f["nanmean_ci_high"].fillna(f["r_nanmean"]) * s["paper_sign"]
            sure, against = int((np.minimum(lo, hi) > 0).sum()), int((np.maximum(lo, hi) < 0).sum())
            v = verdict_span(v, verdict_same(True, sure > n / 2), verdict_same(True, n - against > n / 2))
            text += f" ({sure} with all of the 95 % interval on that side, {against} with all of it on the other)"
        ledger.add("5.4", f"r(RPE, {s['label']}) {sign} for most devices", f"{sign} for most devices", text, v,
                   built="view", where=where)
    a = averaged.assign(abs_r=averaged["r_nanmean"].abs())
    strength = a.groupby("device")["abs_r"].mean()
    if len(strength) > 1:
        weakest = strength.idxmin()
        ledger.same("5.4", "AVP has the weakest correlations (mean |r| over the features)", "AVP", weakest,
                    built="view", where="08_strength",
                    run_text=f"{weakest} ({strength[weakest]:.3f}; AVP {strength.get('AVP', np.nan):.3f})")
    mq = a[a["device"] == "MQ3"]
    if len(mq):
        img = mq[mq["feature"].map(groups).isin(["image", "slam"])]["abs_r"].mean()
        imu = mq[mq["feature"].map(groups) == "imu"]["abs_r"].mean()
        ledger.same("5.4", "MQ3 correlates more with image than with IMU features (mean |r|)", True,
                    bool(img > imu) if np.isfinite(img) and np.isfinite(imu) else None, built="view",
                    where="08_strength", run_text=f"image {img:.3f}, IMU {imu:.3f}")
    avp = pooled[pooled["device"] == "AVP"]
    if len(avp):
        top = float(avp["r"].abs().max())
        paper_top = max(abs(v) for v in paper.AVP_POOLED_R.values())
        bounds, text = None, f"{'yes' if top < 0.15 else 'no'} (max {top:.3f})"
        if {"ci_low", "ci_high"} <= set(avp.columns):
            lo, hi = avp["ci_low"].fillna(avp["r"]), avp["ci_high"].fillna(avp["r"])
            nearest = np.where((lo <= 0) & (hi >= 0), 0.0, np.minimum(lo.abs(), hi.abs()))  # smallest |r| in each
            farthest = np.maximum(lo.abs(), hi.abs())
            bounds = (bool((nearest < 0.15).all()), bool((farthest < 0.15).all()))
            text = f"{'yes' if top < 0.15 else 'no'} (max {top:.3f}; of its 95 % interval {float(farthest.max()):.3f})"
        ledger.same("5.4", "AVP pooled |r| < 0.15 for every feature (authors' notebook)", True, bool(top < 0.15),
                    built="view", where="08_avp_pooled", paper_text=f"yes (max {paper_top:.3f})", run_text=text,
                    run_bounds=bounds)
    return ledger


def add_case_study(ledger, table, per_motion, *, where="09_agreement"):
    """Section 6: the R² of the target's error w.r.t. the AVP-derived truth against w.r.t. mocap,
    one row per mapping x granularity x metric judged by its interval (:func:`verdict_interval`),
    the conclusion R²(RPE) > R²(APE) at each (at both ends of the two intervals: ``inconclusive``
    when they overlap), and the per-motion underestimation of APE.

    ``table``: :func:`xrlab.analysis.casestudy.agreement_table` rows with a ``mapping`` column;
    ``per_motion``: ``motion metric mocap_cm avp_cm`` (one mapping).
    """
    for (mapping, gran), g in table.groupby(["mapping", "granularity"], sort=False):
        r2 = g.set_index("metric")
        for metric in ("RPE", "APE"):
            if metric not in r2.index:
                continue
            r = r2.loc[metric]
            ledger.value("6.3", f"R² {metric}, {mapping} mapping, per {gran}", paper.CASE_STUDY["r2"][metric],
                         r["r2_regression"], built="case_study" if metric == "APE" else "case_study_rpe",
                         where=f"{where} (n = {int(r['n'])})", digits=3, interval=(r["r2_ci_low"], r["r2_ci_high"]))
        if {"RPE", "APE"} <= set(r2.index):
            a, b = float(r2.loc["RPE", "r2_regression"]), float(r2.loc["APE", "r2_regression"])
            ci = _bounds(r2, "r2_regression", "r2_ci_low", "r2_ci_high")
            (a_lo, a_hi), (b_lo, b_hi) = ci["RPE"], ci["APE"]
            ledger.same("6.3", f"R² RPE > R² APE, {mapping} mapping, per {gran}", True, bool(a > b),
                        built="case_study", where=where, paper_text="yes ({RPE:.3f} > {APE:.3f})".format(**paper.CASE_STUDY["r2"]),
                        run_bounds=(bool(a_hi > b_lo), bool(a_lo > b_hi)),
                        run_text=f"{'yes' if a > b else 'no'} ({fmt_ci(a, a_lo, a_hi, 3)} vs {fmt_ci(b, b_lo, b_hi, 3)})")
    ape = per_motion[per_motion["metric"] == "APE"].set_index("motion")
    rel = (ape["avp_cm"] - ape["mocap_cm"]) / ape["mocap_cm"]
    for motion in ("Inspect", "Patrol"):
        if motion in rel.index:
            ledger.same("6.3", f"AVP-derived truth underestimates the APE in {motion}", True, bool(rel[motion] < 0),
                        built="case_study", where="09_per_motion", run_text=f"{100 * rel[motion]:+.0f} %")
    if {"Rotate", "Shift", "Inspect", "Patrol"} <= set(rel.index):
        near = rel[["Rotate", "Shift"]].abs().max() < rel[["Inspect", "Patrol"]].abs().min()
        ledger.same("6.3", "APE w.r.t. the AVP closer to mocap in Rotate and Shift than in Inspect and Patrol", True,
                    bool(near), built="case_study", where="09_per_motion",
                    run_text=", ".join(f"{m} {100 * rel[m]:+.0f} %" for m in paper.MOTIONS))
    return ledger


def add_tolerance_claims(ledger, run_overall, *, where="10_statement"):
    """Section 7: every headset's mean RPE within the VR tolerance and above the AR one, and the
    area -> drift conversion of Guan et al.'s figures (drift = radius of a circle of that area).

    With ``ci_low_cm``/``ci_high_cm`` in ``run_overall`` (``overall_table(..., ci=True)``) the
    two statements are judged at both ends of the headsets' intervals (``inconclusive`` when a
    tolerance falls inside one)."""
    sel = run_overall[(run_overall["metric"] == "RPE") & run_overall["device"].isin(_HEADSETS)].set_index("device")
    rpe = sel["value_cm"]
    ci = _bounds(sel)
    ar, vr = 100 * paper.AR_TOLERANCE_M, 100 * paper.VR_TOLERANCE_M
    ok = len(rpe) > 0
    lo = pd.Series({d: v[0] for d, v in ci.items()}) if ci and ok else None
    hi = pd.Series({d: v[1] for d, v in ci.items()}) if ci and ok else None
    within, above = bool((rpe <= vr).all()), bool((rpe > ar).all())
    ledger.same("7", "all five headsets' mean RPE within the VR tolerance (1.56 cm)", True, within if ok else None,
                built="overall", where=where,
                run_bounds=(bool((lo <= vr).all()), bool((hi <= vr).all())) if lo is not None else None,
                run_text=(f"{'yes' if within else 'no'} (max {rpe.max():.2f} cm"
                          + (f", top of its 95 % interval {hi.max():.2f} cm)" if hi is not None else ")")) if ok else "n/a")
    ledger.same("7", "all five headsets' mean RPE above the AR tolerance (0.32 cm)", True, above if ok else None,
                built="overall", where=where,
                run_bounds=(bool((hi > ar).all()), bool((lo > ar).all())) if lo is not None else None,
                run_text=(f"{'yes' if above else 'no'} (min {rpe.min():.2f} cm"
                          + (f", bottom of its 95 % interval {lo.min():.2f} cm)" if lo is not None else ")")) if ok else "n/a")
    for app, t in paper.TOLERANCES.items():
        area_mm2 = t["area_mean"] * (100.0 if t["area_unit"] == "cm^2" else 1.0)
        radius = math.sqrt(area_mm2 / math.pi)
        ledger.value("7", f"{app} tolerance {t['area_mean']} {t['area_unit']} ± {t['area_sd']} = "
                          f"{1e3 * t['drift_m']:.1f} mm drift (radius of that area)",
                     1e3 * t["drift_m"], radius, built="none", where="paper's numbers, sqrt(area / pi)", digits=2,
                     unit=" mm")
    return ledger
