"""Run independent jobs on any ``concurrent.futures.Executor`` (a dask.distributed client's
``get_executor()`` included), in order, with a progress bar. No home-made scheduler."""

from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor

__all__ = ["map_jobs", "default_executor"]


def default_executor(n_jobs):
    """A local process pool sized to the machine, or None (run inline) for a single job or core."""
    workers = min(os.cpu_count() or 1, n_jobs)
    return ProcessPoolExecutor(max_workers=workers) if workers > 1 else None


def map_jobs(fn, jobs, *, executor=None, progress=True, desc="working"):
    """``[fn(*job) for job in jobs]``, on ``executor`` if given (else a local process pool, or
    inline when ``executor="inline"``); results in the order of ``jobs``.

    ``fn`` must be a module-level function (picklable) for process pools and clusters.
    """
    from tqdm import tqdm  # text bar: tqdm.auto warns (TqdmWarning) in kernels without ipywidgets

    jobs = list(jobs)
    own = False
    if executor is None:
        executor = default_executor(len(jobs))
        own = executor is not None
    elif executor == "inline":
        executor = None
    bar = tqdm(total=len(jobs), desc=desc, disable=not progress or len(jobs) < 2, leave=False)
    try:
        if executor is None:
            out = []
            for job in jobs:
                out.append(fn(*job))
                bar.update()
            return out
        if not hasattr(executor, "submit"):  # any concurrent.futures.Executor, or a look-alike
            raise TypeError(f"executor must be a concurrent.futures.Executor, got {type(executor).__name__}")
        futures = [executor.submit(fn, *job) for job in jobs]
        out = []
        for f in futures:
            out.append(f.result())
            bar.update()
        return out
    finally:
        bar.close()
        if own:
            executor.shutdown()
