"""The ``make reproduce`` machinery: run the numbered notebooks, collect their figures and tables.

A notebook saves what the report should show through two helpers, which work the same in
JupyterLab and under :func:`run_notebooks`:

* :func:`save_figure` ``(fig, name)`` -> ``<reports>/figures/<name>.png``
* :func:`save_table` ``(df, name, caption=None, paper_vs_run=False)`` ->
  ``<reports>/tables/<name>.csv``; tables flagged ``paper_vs_run`` are printed in the summary.

``<reports>`` is :func:`xrlab.config.reports_dir` (``$XRLAB_REPORTS``, default
``<checkout>/reports``), and a notebook reads its data from :func:`xrlab.config.data_root`
(``$XRLAB_DATA``, default ``<checkout>/data/default``). Each saved file gets a small JSON
side-car (``<name>.json``: caption, flag, notebook, time), which is how the registrations of
separately running kernels reach the summary.

:func:`run_notebooks` executes every ``NN_*.ipynb`` in order in a fresh ``python3`` kernel of
the running interpreter (nbconvert's ExecutePreprocessor), with ``XRLAB_DATA``,
``XRLAB_REPORTS`` and ``XRLAB_NOTEBOOK`` set, writes ``<reports>/<name>.html``, collects the
notebooks' claims-ledger rows (``tables/NN_claims.csv``, :mod:`xrlab.report.claims`) into
``<reports>/claims.csv``, and then writes ``<reports>/summary.md``: the ledger's counts (verdict x
by construction), every claim that disagrees and every inconclusive one, one line per notebook
(status, time, the failing cell), every ``paper_vs_run`` table as Markdown, and the list of figures.

The kernels are started with ``KernelManager.transport_encryption = "auto"`` (:data:`KERNEL_CONFIG`):
the local TCP channels get CurveZMQ keys where pyzmq and the kernelspec support them, which is
also what keeps ipykernel (7.x) from warning "Kernel is running over TCP without encryption" at
every start.

Examples
--------
In a notebook::

    from xrlab import paper, plots, report
    fig = plots.overall_comparison(run_df)
    report.save_figure(fig, "overall_comparison", caption="Paper vs this run")
    report.save_table(paper.compare_with_paper(run_df), "overall", caption="Overall (cm)",
                      paper_vs_run=True)
"""

from __future__ import annotations

import json
import os
import re
import sys
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import pandas as pd

from xrlab import __version__, config
from xrlab.errors import XrlabError
from xrlab.report.claims import LEDGER_FILE, RULES_TEXT, counts_markdown, read_ledger, write_ledger
from xrlab.report.tables import format_cell, markdown_table

__all__ = [
    "NotebookResult",
    "find_notebooks",
    "run_notebooks",
    "write_summary",
]

_NOTEBOOK = re.compile(r"^\d\d_.*\.ipynb$")
#: the matplotlib backend notebooks get under run_notebooks (figures appear in the HTML);
#: not a GUI backend
INLINE_BACKEND = "module://matplotlib_inline.backend_inline"
#: traitlets configuration of the kernels run_notebooks starts: CurveZMQ keys for the kernel's
#: TCP sockets when the kernelspec declares support (ipykernel >= 7 warns at every start over
#: plain TCP; "auto" falls back to plain TCP, silently, where encryption is not available)
KERNEL_CONFIG = {"KernelManager": {"transport_encryption": "auto"}}


# ------------------------------------------------------------------------------------------
# saving from notebooks
# ------------------------------------------------------------------------------------------











def _registered(folder, skipped=None):
    """The sidecars of the saved tables or figures in ``folder``; an unreadable sidecar, or one
    whose file is gone, is appended to ``skipped`` as ``(path, reason)``."""
    items = []
    for meta_path in sorted(Path(folder).glob("*.json")):
        try:
            meta = json.loads(meta_path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            if skipped is not None:
                skipped.append((meta_path, f"unreadable ({type(exc).__name__}: {exc})"))
            continue
        if (meta_path.parent / meta.get("file", "")).is_file():
            items.append(meta)
        elif skipped is not None:
            skipped.append((meta_path, f"its file {meta.get('file', '')!r} is missing"))
    return items


# ------------------------------------------------------------------------------------------
# running notebooks
# ------------------------------------------------------------------------------------------

@dataclass
class NotebookResult:
    """What happened to one notebook.

    Attributes
    ----------
    name : str
        Notebook stem (``"01_overall"``).
    path : pathlib.Path
        The source notebook.
    html : pathlib.Path or None
        The executed notebook as HTML (also written when it failed, up to the failing cell).
    ok : bool
    seconds : float
        Wall time of the execution.
    failed_cell : int or None
        1-based index of the failing cell among all cells of the source notebook (an injected
        parameters cell is not counted).
    failed_source : str or None
        The first line of that cell's source.
    error : str or None
        Exception name and message (the cell's traceback is in the HTML).
    figures, tables : list of str
        Names registered by this notebook.
    """

    name: str
    path: Path
    html: Path | None = None
    ok: bool = False
    seconds: float = 0.0
    failed_cell: int | None = None
    failed_source: str | None = None
    error: str | None = None
    figures: list = field(default_factory=list)
    tables: list = field(default_factory=list)

    def describe(self) -> str:
        """One line: ``[ok] 01_overall  12.3 s`` or ``[FAILED] ... cell 4 (...): KeyError: ...``."""
        if self.ok:
            return f"[ok]     {self.name}  {self.seconds:.1f} s"
        where = f"cell {self.failed_cell}" if self.failed_cell else "before the first cell"
        src = f" `{self.failed_source}`" if self.failed_source else ""
        return f"[FAILED] {self.name}  {self.seconds:.1f} s  {where}{src}: {self.error}"


def find_notebooks(notebook_dir=None):
    """The numbered notebooks ``NN_*.ipynb`` in ``notebook_dir``, sorted by name."""
    d = Path(notebook_dir) if notebook_dir is not None else config.notebooks_dir()
    if not d.is_dir():
        raise XrlabError(f"notebook folder {d} does not exist; pass --notebooks DIR")
    return sorted(p for p in d.iterdir() if p.is_file() and _NOTEBOOK.match(p.name))


@contextmanager
def _environ(updates):
    old = {k: os.environ.get(k) for k in updates}
    os.environ.update({k: str(v) for k, v in updates.items()})
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _inject_parameters(nb, parameters):
    """Insert a cell assigning ``parameters`` after the cell tagged ``parameters`` (papermill's
    convention; at the top when there is none). Returns the inserted index or None."""
    import nbformat

    if not parameters:
        return None
    for k in parameters:
        if not str(k).isidentifier():
            raise XrlabError(f"parameter name {k!r} is not a Python identifier")
    src = "# Parameters injected by xrlab.report.run_notebooks\n" + "".join(
        f"{k} = {v!r}\n" for k, v in parameters.items())
    cell = nbformat.v4.new_code_cell(src)
    cell.metadata["tags"] = ["injected-parameters"]
    at = 0
    for i, c in enumerate(nb.cells):
        if "parameters" in c.get("metadata", {}).get("tags", []):
            at = i + 1
            break
    nb.cells.insert(at, cell)
    return at


def _kernel_config():
    """:data:`KERNEL_CONFIG` as a traitlets ``Config``; "auto" is only offered by jupyter_client
    versions that have the trait and when pyzmq has CurveZMQ (else an empty config)."""
    from traitlets.config import Config

    try:
        import zmq
        from jupyter_client.manager import KernelManager
    except ImportError:  # pragma: no cover - nbconvert brings both
        return Config()
    if "transport_encryption" not in KernelManager.class_trait_names() or not zmq.has("curve"):
        return Config()
    return Config(KERNEL_CONFIG)


def _kernel_env(data, out, name):
    env = {config.DATA_ENV: str(data), config.REPORTS_ENV: str(out), config.NOTEBOOK_ENV: name,
           "MPLBACKEND": INLINE_BACKEND}
    # the kernel must import the same xrlab as this process, installed or not
    pkg_parent = str(Path(__file__).resolve().parents[1])
    paths = [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]
    if pkg_parent not in paths:
        env["PYTHONPATH"] = os.pathsep.join([pkg_parent] + paths)
    return env


def _clean(out):
    for sub, exts in (("figures", (".png", ".json")), ("tables", (".csv", ".json"))):
        for p in (out / sub).glob("*"):
            if p.is_file() and p.suffix in exts:
                p.unlink()


def run_notebooks(notebook_dir=None, out_dir=None, data_root=None, parameters=None, timeout=600, *,
                  kernel_name="python3", clean=True, progress=None):
    """Execute the numbered notebooks top to bottom and write the HTML report and ``summary.md``.

    Parameters
    ----------
    notebook_dir : path, optional
        Folder of ``NN_*.ipynb`` (default :func:`xrlab.config.notebooks_dir`). Each runs with
        its own folder as working directory.
    out_dir : path, optional
        Report folder (default :func:`xrlab.config.reports_dir`): ``<name>.html``,
        ``figures/``, ``tables/``, ``summary.md``.
    data_root : path, optional
        Dataset root passed to the notebooks as ``$XRLAB_DATA`` (default
        :func:`xrlab.config.data_root`).
    parameters : dict, optional
        Values injected after each notebook's ``parameters`` cell (``name = repr(value)``).
    timeout : float
        Seconds allowed per cell.
    kernel_name : str
        Jupyter kernel; ``python3`` is the running interpreter's ipykernel.
    clean : bool
        Remove the previous run's figures and tables from ``out_dir`` first, so the summary
        lists only what this run produced.
    progress : callable, optional
        Called with one line of text per notebook as it starts and ends (e.g. ``print``).

    Returns
    -------
    list of NotebookResult
        In execution order. A failed notebook does not stop the others; check ``ok``.

    Raises
    ------
    XrlabError
        If the folder holds no numbered notebook.
    """
    import nbformat
    from nbconvert import HTMLExporter
    from nbconvert.preprocessors import ExecutePreprocessor

    notebooks = find_notebooks(notebook_dir)
    if not notebooks:
        raise XrlabError(f"no numbered notebooks (NN_*.ipynb) in {notebook_dir or config.notebooks_dir()}")
    out = (Path(out_dir) if out_dir is not None else config.reports_dir()).resolve()
    data = Path(data_root if data_root is not None else config.data_root()).resolve()
    out.mkdir(parents=True, exist_ok=True)
    if clean:
        _clean(out)
    say = progress or (lambda line: None)
    results = []
    started = datetime.now(timezone.utc)
    for path in notebooks:
        name = path.stem
        res = NotebookResult(name=name, path=path)
        say(f"[run]    {name} ...")
        nb = nbformat.read(path, as_version=4)
        injected = _inject_parameters(nb, parameters)
        current = {"index": None}
        ep = ExecutePreprocessor(timeout=timeout, kernel_name=kernel_name, allow_errors=False, config=_kernel_config(),
                                 on_cell_start=lambda cell, cell_index: current.update(index=cell_index))
        t0 = time.perf_counter()
        try:
            with _environ(_kernel_env(data, out, name)):
                ep.preprocess(nb, {"metadata": {"path": str(path.parent.resolve())}})
            res.ok = True
        except Exception as exc:  # noqa: BLE001 - any failure (cell error, timeout, dead or missing
            # kernel) is recorded against this notebook and reported; the others still run
            res.ok = False
            res.error = _error_text(exc)
            idx = current["index"]
            if idx is not None:
                cell = nb.cells[idx]
                res.failed_source = (cell.source.strip().splitlines() or [""])[0][:100]
                if injected is not None and idx == injected:
                    res.failed_cell, res.failed_source = None, "injected parameters"
                else:
                    res.failed_cell = idx + 1 - (1 if injected is not None and idx > injected else 0)
        res.seconds = time.perf_counter() - t0
        try:
            body, _ = HTMLExporter().from_notebook_node(nb)
            res.html = out / f"{name}.html"
            res.html.write_text(body, encoding="utf-8")
        except Exception as exc:  # noqa: BLE001 - a failed export must not hide the run's result
            res.error = (res.error + "; " if res.error else "") + f"HTML export failed: {_error_text(exc)}"
        res.figures = [m["name"] for m in _registered(out / "figures") if m.get("notebook") == name]
        res.tables = [m["name"] for m in _registered(out / "tables") if m.get("notebook") == name]
        say(res.describe())
        results.append(res)
    write_ledger(out, notebooks=[r.name for r in results])
    write_summary(out, results, data_root=data, started=started)
    return results


def _error_text(exc):
    ename = getattr(exc, "ename", None)
    evalue = getattr(exc, "evalue", None)
    if ename:
        return f"{ename}: {evalue}".strip()
    text = [line.strip() for line in str(exc).splitlines() if line.strip()]
    return f"{type(exc).__name__}: {text[0] if text else ''}"


# ------------------------------------------------------------------------------------------
# summary.md
# ------------------------------------------------------------------------------------------





def _ledger_lines(out):
    """The summary's opening: the claims ledger's counts, every claim that disagrees and every one that is
    inconclusive."""
    path = Path(out) / LEDGER_FILE
    lines = ["## The paper's claims against this run", ""]
    if not path.is_file():
        return lines + ["*No claims ledger (`claims.csv`) was written.*", ""]
    try:
        ledger, tol = read_ledger(path)
    except (OSError, ValueError, pd.errors.ParserError) as exc:
        return lines + [f"*could not read `{LEDGER_FILE}`: {exc}*", ""]
    rules = RULES_TEXT.format(pct=f"{100 * tol:g}") if tol is not None else "the tolerance is in its header"
    lines += [f"[`{LEDGER_FILE}`]({LEDGER_FILE}): {len(ledger)} claims of the paper checked by the notebooks "
              f"({rules}). "
              "`by construction`: yes where the simulator was fitted or built to make the claim hold, partly "
              "where hand-set ingredients push it that way.", "", counts_markdown(ledger), ""]
    for verdict, title, none in (("disagrees", "Disagrees", "*No claim disagrees.*"),
                                 ("inconclusive", "Inconclusive (the interval reaches both inside and outside)",
                                  "*No claim is inconclusive.*")):
        rows = ledger[ledger["verdict"] == verdict]
        lines += [f"### {title} ({len(rows)})", ""]
        if rows.empty:
            lines.append(none)
        for r in rows.itertuples(index=False):
            built = f"; by construction: {r.by_construction}" if r.by_construction != "no" else ""
            lines.append(f"- §{format_cell(r.section)} {format_cell(r.claim)}: paper {format_cell(r.paper)}, this run "
                         f"{format_cell(r.run)} ({format_cell(r.where)}{built})")
        lines.append("")
    return lines


def write_summary(out_dir, results, *, data_root=None, started=None):
    """Write ``<out_dir>/summary.md`` from the results and the registered tables and figures.

    Every table saved with ``paper_vs_run=True`` is printed (generated from its CSV, with its
    caption); the other tables are linked; every figure is listed with its caption and embedded
    as an image link. Returns the path written.
    """
    out = Path(out_dir)
    results = list(results)
    order = {r.name: i for i, r in enumerate(results)}

    def _key(meta):
        return (order.get(meta.get("notebook"), len(order)), meta.get("saved_at", 0.0), meta.get("name", ""))

    skipped = []
    tables = sorted(_registered(out / "tables", skipped), key=_key)
    figures = sorted(_registered(out / "figures", skipped), key=_key)
    n_fail = sum(not r.ok for r in results)
    lines = ["# xrlab reproduction report", ""]
    when = (started or datetime.now(timezone.utc)).strftime("%Y-%m-%d %H:%M UTC")
    lines += [f"- run: {when}, xrlab {__version__}, Python {sys.version.split()[0]}"]
    if data_root is not None:
        lines += [f"- data: `{data_root}`"]
    status = "all notebooks ran" if n_fail == 0 else f"**{n_fail} of {len(results)} notebooks FAILED**"
    lines += [f"- {status}; total {sum(r.seconds for r in results):.1f} s", ""]
    lines += _ledger_lines(out)
    lines += ["## Notebooks", "",
              "| notebook | status | time (s) | report | figures | tables |", "|---|---|---:|---|---:|---:|"]
    for r in results:
        html = f"[{r.html.name}]({r.html.name})" if r.html else ""
        st = "ok" if r.ok else "FAILED"
        lines.append(f"| {r.name} | {st} | {r.seconds:.1f} | {html} | {len(r.figures)} | {len(r.tables)} |")
    failed = [r for r in results if not r.ok]
    if failed:
        lines += ["", "## Failures", ""]
        for r in failed:
            where = f"cell {r.failed_cell}" if r.failed_cell else "before the first cell"
            src = f" (`{format_cell(r.failed_source)}`)" if r.failed_source else ""
            lines.append(f"- **{r.name}**: {where}{src}: {format_cell(r.error)}; see "
                         f"[{r.html.name if r.html else r.name}]({r.html.name if r.html else ''})")
    shown = [m for m in tables if m.get("paper_vs_run")]
    lines += ["", "## Paper vs this run", ""]
    if not shown:
        lines.append("*No table was saved with `paper_vs_run=True`.*")
    for m in shown:
        title = m.get("caption") or m["name"]
        src = f" ({m['notebook']})" if m.get("notebook") else ""
        lines += [f"### {title}", "", f"`tables/{m['file']}`{src}", ""]
        try:
            df = pd.read_csv(out / "tables" / m["file"])
            lines += [markdown_table(df), ""]
        except (OSError, ValueError, pd.errors.ParserError) as exc:
            lines += [f"*could not read the table: {exc}*", ""]
    other = [m for m in tables if not m.get("paper_vs_run")]
    if other:
        lines += ["## Other tables", ""]
        lines += [f"- [`tables/{m['file']}`](tables/{m['file']})" + (f": {m['caption']}" if m.get("caption") else "")
                  + (f" ({m['notebook']})" if m.get("notebook") else "") for m in other]
        lines.append("")
    lines += ["## Figures", ""]
    if not figures:
        lines.append("*No figure was saved.*")
    for m in figures:
        cap = m.get("caption") or m["name"]
        nbk = f" ({m['notebook']})" if m.get("notebook") else ""
        lines += [f"**{format_cell(cap)}**{nbk}: `figures/{m['file']}`", "", f"![{format_cell(cap)}](figures/{m['file']})", ""]
    if skipped:
        lines += ["## Not listed", ""]
        lines += [f"- `{p.parent.name}/{p.name}`: {reason}" for p, reason in skipped]
        lines.append("")
    path = out / "summary.md"
    path.write_text("\n".join(lines).rstrip() + "\n", encoding="utf-8")
    return path
