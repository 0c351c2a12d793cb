"""The package's architecture contract (issue 11), checked on the source with ``ast`` (nothing is imported).

Layers, lowest first; a module may import its own layer and the ones below it:

    base      xrlab.errors, xrlab.config                 stdlib only
    core      xrlab.core.*                               + numpy, scipy (pandas only inside a
                                                         function that returns a table)
    io        xrlab.io.*                                 + pandas, rosbags, yaml
    analysis  xrlab.analysis.*                           + statsmodels, cv2
    plots     xrlab.plots.*                              + matplotlib, seaborn
    sim       xrlab.sim.*                                + cv2
    report    xrlab.report.*                             anything
    cli       xrlab.cli.*, xrlab.__main__                anything

``xrlab.netsync`` (the optional UDP protocol) imports base and core only and is imported by the cli
only; ``xrlab.testing`` is imported by nothing in the package; the top-level ``xrlab`` re-exports a
few core/io names and is imported (for ``__version__``) from the report and cli layers only.
Progress bars (tqdm) only in the job runner, the report and the cli.

Also: no import cycle (function-local imports counted), at most 15 function-local ``xrlab``
imports, each with its reason in a comment, no function over 120 lines, no public function or
class defined in two modules, and no public function that takes the estimate before the reference.
The ``test_checker_*`` tests feed each rule a small package that breaks it, so the rules can fail.
"""

from __future__ import annotations

import ast
import sys
from dataclasses import dataclass, field
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

LAYERS = ["base", "core", "io", "analysis", "plots", "sim", "report", "cli"]
#: third-party top-level packages each layer may import (stdlib is always allowed); a layer may
#: also use what the layers below it may
THIRD_PARTY = {
    "base": set(),
    "core": {"numpy", "scipy"},
    "io": {"pandas", "rosbags", "yaml"},
    "analysis": {"pandas", "statsmodels", "cv2", "tqdm", "threadpoolctl"},
    "plots": {"matplotlib", "seaborn"},
    "sim": {"cv2"},
    "report": None,   # anything
    "cli": None,
}
#: the only modules that may draw progress bars
TQDM_OK = ("xrlab.analysis.jobs", "xrlab.report", "xrlab.cli")
MAX_LOCAL_IMPORTS = 15
MAX_FUNCTION_LINES = 120
REF_NAMES = {"ref", "reference", "gt", "ground_truth", "traj_ref", "ref_traj"}
EST_NAMES = {"est", "estimate", "traj_est", "est_traj", "dev", "device"}


def layer_of(module: str) -> str | None:
    """The layer of a dotted module name, or None for the special parts (netsync, testing, xrlab)."""
    parts = module.split(".")
    if module in ("xrlab.errors", "xrlab.config"):
        return "base"
    if len(parts) == 1 or parts[1] in ("netsync", "testing"):
        return None
    if parts[1] == "__main__":
        return "cli"
    return parts[1] if parts[1] in LAYERS else "unknown"


@dataclass
class Module:
    name: str
    path: Path
    is_pkg: bool
    tree: ast.Module
    lines: list[str]


@dataclass
class Import:
    source: str          # importing module
    target: str          # imported xrlab module (most specific existing one) or a third-party top name
    line: int
    local: bool          # inside a function
    text: str = ""
    reason: str = ""     # comment on the import's line(s) or the line above


@dataclass
class Package:
    modules: dict[str, Module]
    imports: list[Import] = field(default_factory=list)


def load(root: Path, package: str = "xrlab") -> Package:
    """Parse every module under ``root/package`` and collect its imports (top-level and local)."""
    mods = {}
    for path in sorted((root / package).rglob("*.py")):
        parts = list(path.relative_to(root).with_suffix("").parts)
        is_pkg = parts[-1] == "__init__"
        if is_pkg:
            parts = parts[:-1]
        src = path.read_text(encoding="utf-8")
        mods[".".join(parts)] = Module(".".join(parts), path, is_pkg, ast.parse(src), src.splitlines())
    pkg = Package(mods)
    for mod in mods.values():
        _collect(pkg, mod, mod.tree, local=False, package=package)
    return pkg


def _resolve(mod: Module, node: ast.ImportFrom) -> str:
    if not node.level:
        return node.module or ""
    base = mod.name.split(".")
    if not mod.is_pkg:
        base = base[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _reason(mod: Module, node: ast.stmt) -> str:
    text = [mod.lines[i] for i in range(node.lineno - 1, node.end_lineno)]
    above = mod.lines[node.lineno - 2].strip() if node.lineno >= 2 else ""
    comments = [t.split("#", 1)[1].strip() for t in text if "#" in t]
    if above.startswith("#"):
        comments.append(above.lstrip("#").strip())
    return "; ".join(c for c in comments if c and not c.startswith("noqa"))


def _collect(pkg: Package, mod: Module, node: ast.AST, *, local: bool, package: str) -> None:
    for child in ast.iter_child_nodes(node):
        if isinstance(child, ast.If) and "TYPE_CHECKING" in ast.unparse(child.test):
            continue  # annotations only: never executed
        if isinstance(child, (ast.Import, ast.ImportFrom)):
            targets = []
            if isinstance(child, ast.Import):
                targets = [a.name for a in child.names]
            else:
                base = _resolve(mod, child)
                for a in child.names:
                    sub = f"{base}.{a.name}"
                    targets.append(sub if sub in pkg.modules else base)
            for t in targets:
                if t.split(".")[0] == package:
                    while t not in pkg.modules and "." in t:
                        t = t.rsplit(".", 1)[0]
                else:
                    t = t.split(".")[0]
                pkg.imports.append(Import(mod.name, t, child.lineno, local,
                                          mod.lines[child.lineno - 1].strip(), _reason(mod, child)))
        inner = local or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
        _collect(pkg, mod, child, local=inner, package=package)


def _internal(pkg: Package):
    return [i for i in pkg.imports if i.target in pkg.modules and i.target != i.source]


# ------------------------------------------------------------------------------------------
# the rules: each returns a list of violations (strings)
# ------------------------------------------------------------------------------------------

def layer_violations(pkg: Package) -> list[str]:
    bad = []
    for imp in _internal(pkg):
        src, dst = layer_of(imp.source), layer_of(imp.target)
        where = f"{imp.source}:{imp.line} imports {imp.target}"
        if "unknown" in (src, dst):
            bad.append(f"{where}: module outside every layer")
        elif imp.target.startswith("xrlab.testing") and not imp.source.startswith("xrlab.testing"):
            bad.append(f"{where}: nothing in the package may import xrlab.testing")
        elif imp.target.startswith("xrlab.netsync") and not (
                imp.source.startswith("xrlab.netsync") or layer_of(imp.source) == "cli"):
            bad.append(f"{where}: only the cli may import xrlab.netsync")
        elif imp.source.startswith("xrlab.netsync") and dst not in ("base", "core", None):
            bad.append(f"{where}: xrlab.netsync may import only base and core")
        elif imp.target == "xrlab" and src not in ("report", "cli", None):
            bad.append(f"{where}: only the report and cli layers import the top-level package")
        elif src is not None and dst is not None and LAYERS.index(dst) > LAYERS.index(src):
            bad.append(f"{where}: layer {src} may not import the higher layer {dst}")
    return bad


def third_party_violations(pkg: Package) -> list[str]:
    stdlib = set(sys.stdlib_module_names) | {"__future__"}
    bad = []
    for imp in pkg.imports:
        if imp.target in pkg.modules or imp.target.split(".")[0] in ("xrlab",) or imp.target in stdlib:
            continue
        top = imp.target.split(".")[0]
        if top == "tqdm" and not imp.source.startswith(TQDM_OK):
            bad.append(f"{imp.source}:{imp.line} imports tqdm: progress bars only in {', '.join(TQDM_OK)}")
            continue
        layer = layer_of(imp.source)
        if imp.source.startswith("xrlab.netsync"):
            layer = "core"
        if layer is None:
            continue
        allowed = set()
        for below in LAYERS[: LAYERS.index(layer) + 1]:
            if THIRD_PARTY[below] is None:
                allowed = None
                break
            allowed |= THIRD_PARTY[below]
        if layer == "core" and top == "pandas" and imp.local:
            continue  # a core function that returns a table imports pandas when it is called
        if allowed is not None and top not in allowed:
            bad.append(f"{imp.source}:{imp.line} imports {top}: not allowed in layer {layer}")
    return bad


def cycles(pkg: Package) -> list[list[str]]:
    """Strongly connected components (size > 1) of the module graph, local imports included; a
    submodule import also executes its package's ``__init__``, which is counted as an edge."""
    graph = {m: set() for m in pkg.modules}
    for imp in _internal(pkg):
        graph[imp.source].add(imp.target)
        parent = imp.target.rsplit(".", 1)[0]
        while parent in pkg.modules and parent != imp.source and not imp.source.startswith(parent + "."):
            graph[imp.source].add(parent)
            parent = parent.rsplit(".", 1)[0]
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):  # Tarjan, iterative enough for a package of ~100 modules
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    return out


def local_imports(pkg: Package) -> list[Import]:
    """Function-local import statements of xrlab modules (one per statement)."""
    seen, out = set(), []
    for i in pkg.imports:
        if i.local and i.target in pkg.modules and (i.source, i.line) not in seen:
            seen.add((i.source, i.line))
            out.append(i)
    return out


def long_functions(pkg: Package, limit: int = MAX_FUNCTION_LINES) -> list[str]:
    bad = []
    for mod in pkg.modules.values():
        for node in ast.walk(mod.tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > limit:
                    bad.append(f"{mod.name}.{node.name}: {n} lines (line {node.lineno})")
    return bad


def duplicate_public_names(pkg: Package) -> dict[str, list[str]]:
    where: dict[str, list[str]] = {}
    for mod in pkg.modules.values():
        for node in mod.tree.body:
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)) and not node.name.startswith("_"):
                where.setdefault(node.name, []).append(mod.name)
    return {k: v for k, v in where.items() if len(v) > 1}


def estimate_first(pkg: Package) -> list[str]:
    bad = []
    for mod in pkg.modules.values():
        for node in ast.walk(mod.tree):
            if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) or node.name.startswith("_"):
                continue
            args = [a.arg for a in node.args.posonlyargs + node.args.args + node.args.kwonlyargs]
            ref = [i for i, a in enumerate(args) if a in REF_NAMES]
            est = [i for i, a in enumerate(args) if a in EST_NAMES]
            if ref and est and min(est) < min(ref):
                bad.append(f"{mod.name}.{node.name}({', '.join(args)})")
    return bad


# ------------------------------------------------------------------------------------------
# the contract on xrlab itself
# ------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def xrlab_pkg():
    return load(ROOT)


def test_every_module_is_in_a_layer(xrlab_pkg):
    unknown = [m for m in xrlab_pkg.modules if layer_of(m) == "unknown"]
    assert not unknown, f"modules outside every layer: {unknown}"


def test_imports_flow_down_the_layers(xrlab_pkg):
    assert not layer_violations(xrlab_pkg), "\n".join(layer_violations(xrlab_pkg))


def test_third_party_imports_per_layer(xrlab_pkg):
    assert not third_party_violations(xrlab_pkg), "\n".join(third_party_violations(xrlab_pkg))


def test_no_import_cycle_counting_local_imports(xrlab_pkg):
    assert not cycles(xrlab_pkg), cycles(xrlab_pkg)


def test_few_function_local_imports_each_with_a_reason(xrlab_pkg):
    local = local_imports(xrlab_pkg)
    listing = "\n".join(f"{i.source}:{i.line} {i.text}  # {i.reason}" for i in local)
    assert len(local) <= MAX_LOCAL_IMPORTS, f"{len(local)} function-local xrlab imports:\n{listing}"
    unexplained = [f"{i.source}:{i.line} {i.text}" for i in local if not i.reason]
    assert not unexplained, "function-local imports without a reason comment:\n" + "\n".join(unexplained)


def test_no_function_over_120_lines(xrlab_pkg):
    assert not long_functions(xrlab_pkg), "\n".join(long_functions(xrlab_pkg))


def test_one_definition_per_public_name(xrlab_pkg):
    assert not duplicate_public_names(xrlab_pkg), duplicate_public_names(xrlab_pkg)


def test_reference_before_estimate(xrlab_pkg):
    assert not estimate_first(xrlab_pkg), "\n".join(estimate_first(xrlab_pkg))


def test_top_level_names_are_few():
    tree = ast.parse((ROOT / "xrlab" / "__init__.py").read_text(encoding="utf-8"))
    names = next(ast.literal_eval(n.value) for n in tree.body
                 if isinstance(n, ast.Assign) and getattr(n.targets[0], "id", "") == "__all__")
    assert 8 <= len(names) <= 17, names  # "about 15" (issue 11): nine functions and classes, eight errors


# ------------------------------------------------------------------------------------------
# the checker can fail: a small package that breaks every rule once
# ------------------------------------------------------------------------------------------

BROKEN = {
    "xrlab/__init__.py": "",
    "xrlab/errors.py": "",
    "xrlab/core/__init__.py": "",
    "xrlab/core/a.py": (
        "import pandas\n"                              # third party not allowed in core
        "from xrlab.analysis import b\n"               # upward import
        "def align(est, ref):\n"                       # estimate first
        "    from xrlab.core import c\n"               # local import, no reason
        "    return 1\n"),
    "xrlab/core/c.py": "def f():\n    from xrlab.core import a  # local import: test\n" + "    x = 1\n" * 125,
    "xrlab/analysis/__init__.py": "",
    "xrlab/analysis/b.py": "import tqdm\nfrom xrlab.netsync import p\ndef align(ref, est):\n    pass\n",
    "xrlab/netsync/__init__.py": "",
    "xrlab/netsync/p.py": "from xrlab.testing import t\n",
    "xrlab/testing/__init__.py": "",
    "xrlab/testing/t.py": "",
}


@pytest.fixture
def broken(tmp_path):
    for rel, text in BROKEN.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text)
    return load(tmp_path)


def test_checker_finds_upward_netsync_and_testing_imports(broken):
    text = "\n".join(layer_violations(broken))
    assert "xrlab.core.a:2 imports xrlab.analysis.b: layer core may not import the higher layer analysis" in text
    assert "only the cli may import xrlab.netsync" in text
    assert "nothing in the package may import xrlab.testing" in text


def test_checker_finds_third_party_and_tqdm(broken):
    text = "\n".join(third_party_violations(broken))
    assert "xrlab.core.a:1 imports pandas: not allowed in layer core" in text
    assert "xrlab.analysis.b:1 imports tqdm" in text


def test_checker_finds_local_cycle_long_function_and_reasonless_import(broken):
    assert ["xrlab.core.a", "xrlab.core.c"] in cycles(broken)
    assert [f.split(":")[0] for f in long_functions(broken)] == ["xrlab.core.c.f"]
    local = local_imports(broken)
    assert {(i.source, bool(i.reason)) for i in local} == {("xrlab.core.a", False), ("xrlab.core.c", True)}


def test_checker_finds_duplicates_and_estimate_first(broken):
    assert duplicate_public_names(broken) == {"align": ["xrlab.analysis.b", "xrlab.core.a"]}
    assert estimate_first(broken) == ["xrlab.core.a.align(est, ref)"]
