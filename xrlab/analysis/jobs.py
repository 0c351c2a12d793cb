"""Run independent jobs, in order, with a progress bar: the one place where xrlab builds worker
pools. No home-made scheduler.

Every function of xrlab that runs many independent jobs (scoring recordings, calibrating devices,
computing image features, simulating recordings) takes one ``executor=`` argument and hands it to
:func:`map_jobs`:

- ``None``: the default for this machine, a local pool of one process per CPU (never more
  processes than jobs; in this process when there is only one job or one CPU);
- ``"serial"``: in this process, in order;
- an ``int`` ``n``: a local pool of ``n`` worker processes (``1``: in this process);
- any :class:`concurrent.futures.Executor`: a ``ThreadPoolExecutor``, a ``ProcessPoolExecutor``
  of your own, a ``dask.distributed.Client(...).get_executor()`` (a cluster). It is not shut
  down.

Results are the same whatever the executor, to the last bit on one machine: each job is a pure
function of its arguments, and every job runs with its native thread pools (BLAS, OpenMP) limited
to one thread (:mod:`threadpoolctl`), in this process as in a pool or on a cluster. A threaded BLAS
splits its sums by thread count: the calibration's least squares came out 1e-17 different in
the extrinsic with two threads (this process, by default one per core) than with one (a dask
worker, whose nanny sets ``OPENBLAS_NUM_THREADS=1``), and the study's scores up to 2.2e-15
relative. Machines with another CPU may still differ in the last bits (the BLAS picks its
kernels by CPU).
"""

from __future__ import annotations

import multiprocessing
import numbers
import os
import reprlib
from concurrent.futures import Executor, ProcessPoolExecutor, as_completed

from threadpoolctl import threadpool_limits
from tqdm import tqdm  # text bar: tqdm.auto warns (TqdmWarning) in kernels without ipywidgets

from xrlab.errors import ArgumentError

__all__ = ["map_jobs", "SERIAL", "one_native_thread"]

#: the ``executor`` value that runs every job in this process, in order
SERIAL = "serial"

_REPR = reprlib.Repr()
_REPR.maxother = _REPR.maxstring = 80


_ACCEPTED = f"must be None, {SERIAL!r}, a positive int (worker processes) or a concurrent.futures.Executor"


def _resolve(executor, n_jobs, setup):
    """(executor to submit to or None for this process, whether map_jobs owns it)."""
    if isinstance(executor, Executor):
        return executor, False
    if isinstance(executor, str) and executor == SERIAL:
        return None, False
    if executor is None:
        workers = os.cpu_count() or 1
    elif isinstance(executor, numbers.Integral) and not isinstance(executor, bool) and executor >= 1:
        workers = int(executor)
    else:
        raise ArgumentError("executor", f"{_ACCEPTED}; got {executor!r}")
    workers = min(workers, n_jobs)
    if workers <= 1:
        return None, False
    pool = ProcessPoolExecutor(max_workers=workers, initializer=setup, mp_context=_context())
    return pool, True


#: modules the fork server imports once, so that its workers start with them loaded
_PRELOAD = ["xrlab.analysis.study", "xrlab.analysis.extrinsics", "xrlab.analysis.features.extract"]


def _context():
    """The start method of xrlab's pools: a fork server. Forking the caller itself can deadlock
    when it holds OpenCV / BLAS thread pools; the server is a fresh single-threaded process, and
    forking it is as fast as fork after its first start (spawn re-imports xrlab in every worker).
    A script that runs jobs this way needs the usual ``if __name__ == "__main__":`` guard."""
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(_PRELOAD)
    return ctx


def one_native_thread():
    """A context in which native thread pools (BLAS, OpenMP) run one thread, the caller's limits
    restored after it (:func:`threadpoolctl.threadpool_limits`). What every job of
    :func:`map_jobs` runs in.

    OpenBLAS's pool is process-wide and threadpoolctl lets one thread set it at a time: jobs in
    the threads of one process (a ``ThreadPoolExecutor``, a dask worker with ``--nthreads`` above
    1) share whatever that thread set, so hold the limit yourself around such a run
    (``with one_native_thread(): map_jobs(...)``) for results equal to a serial run's bits.
    """
    return threadpool_limits(limits=1)


def _run_job(fn, *job):
    """``fn(*job)`` on one native thread (module level: it travels to pools and clusters)."""
    with one_native_thread():
        return fn(*job)


def _name(fn, job, i, n):
    return f"job {i + 1} of {n}: {getattr(fn, '__qualname__', fn)}{_REPR.repr(tuple(job))}"


def map_jobs(fn, jobs, *, executor=None, progress=True, desc="working", setup=None):
    """``[fn(*job) for job in jobs]`` on ``executor`` (see the module docstring); results in the
    order of ``jobs``.

    Parameters
    ----------
    fn : callable
        A module-level function (picklable), for process pools and clusters.
    jobs : iterable of tuple
        The positional arguments of each call (picklable).
    executor : None, "serial", int or concurrent.futures.Executor
        Where to run them (module docstring).
    progress : bool
        A tqdm bar over jobs (not shown for fewer than two jobs).
    desc : str
        The bar's label.
    setup : callable, optional
        A module-level function run once in each worker process of a pool built here
        (``executor`` None or an int), e.g. to limit a library's threads there. It is not run for
        ``"serial"`` (this process is yours) nor in an executor you pass (configure it yourself).

    Raises
    ------
    Exception
        The first failing job's exception (in job order), unchanged in type, with a note naming
        the job (``exc.__notes__``); the jobs not started yet are cancelled.
    """
    jobs = [tuple(j) for j in jobs]
    n = len(jobs)
    ex, own = _resolve(executor, n, setup)
    bar = tqdm(total=n, desc=desc, disable=not progress or n < 2, leave=False)
    try:
        if ex is None:
            return [_call_serial(fn, job, i, n, bar) for i, job in enumerate(jobs)]
        return _call_pooled(ex, fn, jobs, bar)
    finally:
        bar.close()
        if own:
            ex.shutdown(wait=True, cancel_futures=True)


def _call_serial(fn, job, i, n, bar):
    try:
        out = _run_job(fn, *job)
    except Exception as exc:
        exc.add_note(_name(fn, job, i, n))
        raise
    bar.update()
    return out


def _call_pooled(ex, fn, jobs, bar):
    n = len(jobs)
    futures = [ex.submit(_run_job, fn, *job) for job in jobs]
    for f in as_completed(futures):
        if f.exception() is not None:
            break
        bar.update()
    else:
        return [f.result() for f in futures]
    for f in futures:
        f.cancel()
    # report the first failure in job order among those that have finished
    i = min(i for i, f in enumerate(futures) if f.done() and not f.cancelled() and f.exception() is not None)
    exc = futures[i].exception()
    exc.add_note(_name(fn, jobs[i], i, n))
    raise exc
