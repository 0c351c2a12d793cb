"""``xrlab reproduce``: generate the default dataset if needed, run the notebooks, write the report.

Steps: (1) if the data root holds no dataset, generate the default simulated one with
:func:`xrlab.sim.generate_dataset` (skip with ``--skip-generate``); (2) execute every
numbered notebook with :func:`xrlab.report.run_notebooks`; (3) print one timing line per
notebook and where ``summary.md`` is. Exit status 0 when every notebook ran, 1 when one failed
(the summary names the failing cell), 2 on bad input.
"""

from __future__ import annotations

import time
from pathlib import Path

from .. import config
from ..errors import XrlabError

#: written into the data root after a successful generation (also by xrlab.testing)
COMPLETE_MARKER = ".complete"


def has_dataset(root) -> bool:
    """True if ``root`` holds a dataset: the completion marker, or any entry that is not hidden
    and not a README."""
    root = Path(root)
    if not root.is_dir():
        return False
    if (root / COMPLETE_MARKER).exists():
        return True
    return any(not p.name.startswith(".") and not p.name.lower().startswith("readme") for p in root.iterdir())


def generate(root, seed=None):
    """Generate the default simulated dataset into ``root`` (imports the simulator lazily)."""
    try:
        from ..sim import generate_dataset
    except ImportError as exc:
        raise XrlabError(f"cannot generate the default dataset: xrlab.sim is not available ({exc}); "
                         f"put a dataset in {root} or pass --data DIR / --skip-generate") from None
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    kwargs = {} if seed is None else {"seed": int(seed)}
    generate_dataset(root, **kwargs)
    (root / COMPLETE_MARKER).write_text("ok\n")
    return root


def run(args):
    from ..report import run_notebooks

    data = Path(args.data) if args.data else config.data_root()
    out = Path(args.out) if args.out else config.reports_dir()
    notebooks = Path(args.notebooks) if args.notebooks else config.notebooks_dir()
    if not has_dataset(data):
        if args.skip_generate:
            print(f"xrlab reproduce: warning: no dataset in {data}; notebooks that need data will fail")
        else:
            print(f"generating the default dataset into {data}" + (f" (seed {args.seed})" if args.seed is not None
                                                                  else "") + " ...", flush=True)
            t0 = time.perf_counter()
            generate(data, seed=args.seed)
            print(f"[ok]     dataset  {time.perf_counter() - t0:.1f} s", flush=True)
    else:
        print(f"dataset: {data}")
    results = run_notebooks(notebooks, out, data_root=data, timeout=args.timeout,
                            progress=lambda line: print(line, flush=True))
    failed = [r for r in results if not r.ok]
    print(f"report: {out / 'summary.md'}  ({len(results)} notebooks, {len(failed)} failed, "
          f"{sum(r.seconds for r in results):.1f} s)")
    return 1 if failed else 0


def register(subparsers):
    p = subparsers.add_parser(
        "reproduce", help="run the numbered notebooks and write reports/ (HTML + summary.md)",
        description=__doc__.splitlines()[0])
    p.add_argument("--data", metavar="DIR", help="dataset root (default $XRLAB_DATA or data/default)")
    p.add_argument("--out", metavar="DIR", help="report folder (default $XRLAB_REPORTS or reports)")
    p.add_argument("--notebooks", metavar="DIR", help="folder of NN_*.ipynb (default notebooks)")
    p.add_argument("--seed", type=int, default=None, help="seed for generating the default dataset")
    p.add_argument("--skip-generate", action="store_true",
                   help="never generate a dataset, even when the data root is empty")
    p.add_argument("--timeout", type=float, default=600, help="seconds allowed per notebook cell (default 600)")
    p.set_defaults(func=run)
    return p
