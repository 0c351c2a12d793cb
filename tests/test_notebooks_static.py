"""Static checks of the numbered notebooks (no kernel; the nbmake run executes them).

What every ``notebooks/NN_*.ipynb`` must satisfy (design.md, "Notebooks are thin"):

- valid nbformat 4 with a ``python3`` kernelspec;
- the first code cell is tagged ``parameters`` (papermill's convention, which
  :func:`xrlab.report.run_notebooks` injects after) and holds only assignments of literals;
- nothing executed is committed: no outputs, ``execution_count`` null;
- no absolute paths, no ``os.chdir``, no IPython magics or shell escapes, no reading of
  ``XRLAB_DATA`` (the data root comes from :func:`xrlab.config.data_root` only);
- every import is ``xrlab``, the standard library, numpy, pandas, matplotlib or seaborn;
- every cell can be copied alone into a fresh notebook: it uses only names it imports or binds
  itself, builtins, and the *data* names (not the imports) bound by the parameters cell and by
  earlier cells tagged ``load`` (the cells that read the dataset or run an expensive
  experiment whose result later cells share);
- figures and tables are saved under names that start with the notebook's number
  (``report.save_figure(fig, "04_overall")``).
"""

from __future__ import annotations

import ast
import builtins
import re
import sys
from pathlib import Path

import nbformat
import pytest

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"
EXPECTED = [
    "00_quickstart", "01_testbed_and_dataset", "02_time_synchronization", "03_extrinsic_calibration",
    "04_overall_accuracy", "05_device_specifications", "06_motion_and_speed", "07_environment",
    "08_correlation_analysis", "09_avp_as_ground_truth", "10_perceptual_thresholds", "11_real_headsets",
    "12_beyond_the_paper", "13_glasses_and_slam_measures",
]
ALLOWED_THIRD_PARTY = {"xrlab", "numpy", "pandas", "matplotlib", "seaborn"}
SHARED_TAGS = {"parameters", "load"}
_ABSOLUTE = re.compile(r"^(/[A-Za-z0-9_.]|[A-Za-z]:[\\/]|~[\\/])")


def _notebooks():
    return sorted(p for p in NOTEBOOKS.glob("*.ipynb") if re.match(r"^\d\d_", p.name))


def _read(path):
    nb = nbformat.read(path, as_version=4)
    nbformat.validate(nb)
    return nb


def _code_cells(nb):
    return [c for c in nb.cells if c.cell_type == "code"]


def _tags(cell):
    return set(cell.get("metadata", {}).get("tags", []))


def _parse(cell, path, index):
    try:
        return ast.parse(cell.source)
    except SyntaxError as exc:  # magics (%, !) end up here too
        pytest.fail(f"{path.name}: code cell {index} is not plain Python (magics are not allowed): {exc}")


def _bound_and_used(tree):
    """Names a cell binds (split into imports and others) and names it reads."""
    imported, bound, used = set(), set(), set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Name):
            (used if isinstance(node.ctx, ast.Load) else bound).add(node.id)
        elif isinstance(node, ast.arg):
            bound.add(node.arg)
        elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            bound.add(node.name)
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            for alias in node.names:
                imported.add(alias.asname or alias.name.split(".")[0])
        elif isinstance(node, ast.ExceptHandler) and node.name:
            bound.add(node.name)
    return imported, bound, used


def _modules(tree):
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, node.lineno
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                yield "." * node.level + (node.module or ""), node.lineno
            else:
                yield node.module, node.lineno


def test_the_numbered_notebooks_are_all_there():
    names = [p.stem for p in _notebooks()]
    assert names == EXPECTED


@pytest.fixture(params=_notebooks(), ids=lambda p: p.stem)
def notebook(request):
    return request.param, _read(request.param)


def test_kernelspec_and_parameters_cell_first(notebook):
    path, nb = notebook
    assert nb.metadata.get("kernelspec", {}).get("name") == "python3", f"{path.name}: kernelspec must be python3"
    code = _code_cells(nb)
    assert code, f"{path.name}: no code cell"
    assert "parameters" in _tags(code[0]), f"{path.name}: the first code cell must be tagged 'parameters'"
    assert sum("parameters" in _tags(c) for c in code) == 1, f"{path.name}: one 'parameters' cell only"
    assert nb.cells[0].cell_type == "markdown", f"{path.name}: start with a Markdown cell saying what it reproduces"
    # papermill-style parameters: plain assignments of literals (so they can be overridden)
    tree = _parse(code[0], path, 0)
    for stmt in tree.body:
        assert isinstance(stmt, ast.Assign), f"{path.name}: parameters cell line {stmt.lineno}: only assignments"
        try:
            ast.literal_eval(stmt.value)
        except ValueError:
            pytest.fail(f"{path.name}: parameters cell line {stmt.lineno}: the value must be a literal")


def test_no_outputs_committed(notebook):
    path, nb = notebook
    for i, c in enumerate(_code_cells(nb)):
        assert c.get("outputs") == [], f"{path.name}: code cell {i} has outputs; clear them before committing"
        assert c.get("execution_count") is None, f"{path.name}: code cell {i} has an execution count"


def test_no_absolute_paths_chdir_or_environment_reads(notebook):
    path, nb = notebook
    for i, c in enumerate(_code_cells(nb)):
        tree = _parse(c, path, i)
        for node in ast.walk(tree):
            if isinstance(node, ast.Constant) and isinstance(node.value, str):
                assert not _ABSOLUTE.match(node.value), \
                    f"{path.name}: code cell {i} line {node.lineno}: absolute path {node.value!r}"
                assert "XRLAB_DATA" not in node.value, \
                    f"{path.name}: code cell {i}: read the data root with xrlab.config.data_root(), not $XRLAB_DATA"
            if isinstance(node, ast.Attribute) and node.attr in ("chdir", "environ"):
                pytest.fail(f"{path.name}: code cell {i} line {node.lineno}: no os.{node.attr} in notebooks")
            if isinstance(node, ast.Name) and node.id in ("chdir", "environ"):
                pytest.fail(f"{path.name}: code cell {i} line {node.lineno}: no {node.id} in notebooks")


def test_imports_are_xrlab_stdlib_or_the_plotting_stack(notebook):
    path, nb = notebook
    stdlib = set(sys.stdlib_module_names)
    for i, c in enumerate(_code_cells(nb)):
        for module, line in _modules(_parse(c, path, i)):
            top = module.split(".")[0]
            assert top and (top in ALLOWED_THIRD_PARTY or top in stdlib), \
                f"{path.name}: code cell {i} line {line}: import of {module!r} (allowed: xrlab, the standard " \
                f"library, {', '.join(sorted(ALLOWED_THIRD_PARTY - {'xrlab'}))})"


def test_every_cell_stands_alone(notebook):
    path, nb = notebook
    shared = set()  # data names bound by the parameters cell and earlier 'load' cells
    known = set(dir(builtins))
    for i, c in enumerate(_code_cells(nb)):
        imported, bound, used = _bound_and_used(_parse(c, path, i))
        free = used - imported - bound - known - shared
        assert not free, (f"{path.name}: code cell {i} uses {sorted(free)}, defined neither in the cell nor as "
                          "data by the parameters/'load' cells (import modules in every cell that uses them)")
        if _tags(c) & SHARED_TAGS:
            shared |= bound


def test_saved_names_start_with_the_notebook_number(notebook):
    path, nb = notebook
    prefix = path.stem[:3]
    for i, c in enumerate(_code_cells(nb)):
        for node in ast.walk(_parse(c, path, i)):
            if isinstance(node, ast.Call) and getattr(node.func, "attr", None) in ("save_figure", "save_table"):
                assert len(node.args) >= 2, f"{path.name}: code cell {i}: pass the name as the second argument"
                name = node.args[1]
                if isinstance(name, ast.Constant):
                    assert str(name.value).startswith(prefix), \
                        f"{path.name}: code cell {i}: saved name {name.value!r} must start with {prefix!r}"
                elif isinstance(name, ast.JoinedStr):
                    head = name.values[0]
                    assert isinstance(head, ast.Constant) and str(head.value).startswith(prefix), \
                        f"{path.name}: code cell {i}: saved name must start with {prefix!r}"
