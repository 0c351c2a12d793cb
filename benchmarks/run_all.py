"""Run every benchmark in this folder, one after another, and collect their result tables.

Usage: ``python benchmarks/run_all.py [--quick]`` (``make bench``). Each ``bench_*.py`` script
prints its own table and writes ``benchmarks/results/<name>.md``; this script runs them in a
fresh interpreter each (so peak-memory figures are per benchmark), with ``--check`` where the
script has one (its exit status says whether the README's claims held), concatenates the result
files into ``benchmarks/results/ALL.md`` and, for a full run, compares the README's Speed table
with them (``readme_numbers.py``: which README figures to update).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="pass --quick to the benchmarks that have it")
    ap.add_argument("names", nargs="*", help="only these benchmarks (e.g. bench_vs_evo)")
    args = ap.parse_args(argv)
    scripts = sorted(HERE.glob("bench_*.py"))
    if args.names:
        scripts = [s for s in scripts if s.stem in args.names]
    failed = []
    for s in scripts:
        cmd = [sys.executable, str(s)]
        if args.quick and "--quick" in s.read_text():
            cmd.append("--quick")
        if "--check" in s.read_text():
            cmd.append("--check")
        print(f"\n=== {s.stem}: {' '.join(cmd[1:])}", flush=True)
        t0 = time.perf_counter()
        rc = subprocess.call(cmd)
        print(f"=== {s.stem}: exit {rc}, {time.perf_counter() - t0:.1f} s", flush=True)
        if rc:
            failed.append(s.stem)
    results = sorted((HERE / "results").glob("bench_*.md"))
    (HERE / "results" / "ALL.md").write_text("\n\n".join(p.read_text() for p in results))
    if not args.quick and not args.names:
        print("\n=== readme_numbers: the README's Speed table against these results", flush=True)
        if subprocess.call([sys.executable, str(HERE / "readme_numbers.py")]):
            failed.append("readme_numbers")
    if failed:
        print(f"failed: {', '.join(failed)}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
