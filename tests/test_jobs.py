"""xrlab.analysis.jobs.map_jobs (the one job runner) and the CLI's --jobs / --scheduler."""

from __future__ import annotations

import json
import os
import sys
from concurrent.futures import ThreadPoolExecutor

import pandas as pd
import pytest

from xrlab import config
from xrlab.analysis import study
from xrlab.analysis.jobs import SERIAL, map_jobs
from xrlab.cli import _executor, main
from xrlab.errors import ArgumentError, XrlabError
from xrlab.testing import ensure_test_dataset


def _square_or_fail(x):
    if x == 3:
        raise KeyError(f"no {x}")
    return x * x


def _pid_and_mark(x):
    return os.getpid(), os.environ.get("XRLAB_TEST_JOB_SETUP")


def _mark_process():
    os.environ["XRLAB_TEST_JOB_SETUP"] = "done"


@pytest.mark.parametrize("executor", [None, SERIAL, 1, 2, "threads"])
def test_results_in_job_order_whatever_the_executor(executor):
    jobs = [(x,) for x in (5, 0, 4, 2, 1)]
    if executor == "threads":
        with ThreadPoolExecutor(3) as ex:
            got = map_jobs(_square_or_fail, jobs, executor=ex, progress=False)
            assert not ex._shutdown  # a given executor is the caller's: not shut down
    else:
        got = map_jobs(_square_or_fail, jobs, executor=executor, progress=False)
    assert got == [25, 0, 16, 4, 1]


@pytest.mark.parametrize("executor", [SERIAL, 2])
def test_a_failing_job_raises_its_exception_naming_the_job(executor):
    with pytest.raises(KeyError, match="no 3") as info:
        map_jobs(_square_or_fail, [(1,), (3,), (2,)], executor=executor, progress=False)
    assert any("job 2 of 3: _square_or_fail(3,)" in n for n in info.value.__notes__)


def test_serial_runs_here_and_an_int_in_that_many_processes():
    here = map_jobs(_pid_and_mark, [(i,) for i in range(4)], executor=SERIAL, progress=False,
                    setup=_mark_process)
    assert {p for p, _ in here} == {os.getpid()}
    assert {m for _, m in here} == {None}  # setup is for worker processes built here, not this one
    pooled = map_jobs(_pid_and_mark, [(i,) for i in range(6)], executor=2, progress=False, setup=_mark_process)
    pids = {p for p, _ in pooled}
    assert os.getpid() not in pids and 1 <= len(pids) <= 2
    assert {m for _, m in pooled} == {"done"}  # setup ran in every worker process


@pytest.mark.parametrize("bad", ["inline", 0, -2, 1.5, True, object()])
def test_other_executor_values_are_refused(bad):
    with pytest.raises(ArgumentError, match="executor: must be None, 'serial', a positive int"):
        map_jobs(_square_or_fail, [(1,), (2,)], executor=bad, progress=False)


def test_no_jobs_give_no_results():
    assert map_jobs(_square_or_fail, [], executor=2, progress=False) == []


# ------------------------------------------------------------------------------------ the CLI
def test_scheduler_without_distributed_is_exit_2_saying_what_to_install(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import fails
    assert main(["study", str(tmp_path), "--scheduler", "tcp://127.0.0.1:8786", "--no-progress"]) == 2
    assert "pip install distributed" in capsys.readouterr().err


def test_an_unreachable_scheduler_is_exit_2_naming_it(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(_executor, "CONNECT_TIMEOUT_S", 1)
    assert main(["study", str(tmp_path), "--scheduler", "tcp://127.0.0.1:9", "--no-progress"]) == 2
    assert "--scheduler tcp://127.0.0.1:9: cannot connect" in capsys.readouterr().err


def test_open_executor_gives_the_jobs_value():
    class Args:
        jobs, scheduler = 3, None

    with _executor.open_executor(Args) as ex:
        assert ex == 3


# ------------------------------------------------------------------------- a dask cluster
def _blas_threads(job):
    from threadpoolctl import threadpool_info

    return sorted({i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"})


@pytest.mark.parametrize("executor", [SERIAL, 2])
def test_every_job_runs_on_one_blas_thread_and_the_callers_limit_comes_back(executor):
    """The thread count decides a threaded BLAS's summation order: every job gets one thread."""
    import numpy  # noqa: F401  (loads numpy's BLAS before the counts are read)
    import scipy.linalg  # noqa: F401  (and scipy's)
    from threadpoolctl import threadpool_info, threadpool_limits

    with threadpool_limits(2):
        before = [i["num_threads"] for i in threadpool_info()]
        assert map_jobs(_blas_threads, [(i,) for i in range(6)], executor=executor, progress=False) == [[1]] * 6
        assert [i["num_threads"] for i in threadpool_info()] == before


def test_threads_share_the_limit_their_caller_holds():
    """Threads of one process share OpenBLAS's pool: one_native_thread around the run holds it."""
    from xrlab.analysis.jobs import one_native_thread

    with one_native_thread(), ThreadPoolExecutor(3) as ex:
        assert map_jobs(_blas_threads, [(i,) for i in range(6)], executor=ex, progress=False) == [[1]] * 6


@pytest.mark.timeout(240)
def test_a_two_process_cluster_scores_as_serial_to_the_bit(tmp_path, capsys):
    """study.load_or_score and `xrlab study --scheduler` on a 2-worker LocalCluster(processes=True)
    against serial runs in this process, each on a cache of its own: every score, per-pose error
    and log value equal to the bit, and the CLI's JSON byte for byte.

    The serial runs hold this process at two BLAS threads, as a user's shell does on a 2-core
    machine (the workers' nannies set one): without :func:`xrlab.analysis.jobs.one_native_thread`
    the calibration's least squares differ in the last bits (RPE means in the 16th digit)."""
    import distributed  # pinned in requirements.txt: missing is an error, not a skip
    from threadpoolctl import threadpool_limits

    root = ensure_test_dataset()
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl, \
            distributed.Client(cl) as client:
        remote = study.load_or_score(root, executor=client.get_executor(), progress=False, work=tmp_path / "cluster")
        assert remote.log.attrs["cache"]["status"] == "miss"
        assert len(client.scheduler_info()["workers"]) == 2
        assert main(["study", str(root), "--json", "--scheduler", cl.scheduler_address,
                     "--work", str(tmp_path / "cli-cluster")]) == 0
        cluster_out = capsys.readouterr().out
    with threadpool_limits(2):
        serial = study.load_or_score(root, executor=SERIAL, progress=False, work=tmp_path / "serial")
        assert serial.log.attrs["cache"]["status"] == "miss"
        assert main(["study", str(root), "--json", "--jobs", "serial", "--work", str(tmp_path / "cli-serial")]) == 0
        serial_out = capsys.readouterr().out
    for a, b in ((serial.scores, remote.scores), (serial.errors, remote.errors), (serial.log, remote.log)):
        pd.testing.assert_frame_equal(a, b, check_exact=True)
    assert serial_out == cluster_out and json.loads(serial_out)["sound"]


def test_reproduce_scores_first_on_the_executor_it_is_given(tmp_path, monkeypatch, capsys):
    """`xrlab reproduce --jobs N` scores the study before the notebooks, into the cache they read."""
    from xrlab.report import notebooks as report_notebooks

    seen = []

    def run_notebooks(notebooks, out, data_root=None, timeout=None, progress=None):
        # what a notebook does: the cached study, with its defaults
        seen.append(study.load_or_score(data_root, progress=False).log.attrs["cache"]["status"])
        return []

    calls = []
    real = study.load_or_score

    def load_or_score(root, **kw):
        calls.append(kw.get("executor"))
        return real(root, **kw)

    monkeypatch.setattr(report_notebooks, "run_notebooks", run_notebooks)
    monkeypatch.setattr(study, "load_or_score", load_or_score)
    monkeypatch.setenv(config.CACHE_ENV, str(tmp_path / "work"))  # reproduce --work sets it: restored after
    root = ensure_test_dataset()
    code = main(["reproduce", "--data", str(root), "--out", str(tmp_path / "rep"), "--notebooks", str(tmp_path),
                 "--skip-generate", "--jobs", "serial", "--work", str(tmp_path / "work")])
    assert code == 0
    assert calls[0] == SERIAL and seen == ["hit"]
    assert "[ok]     scoring" in capsys.readouterr().out


def test_xrlab_errors_from_open_executor_are_xrlab_errors(monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)

    class Args:
        jobs, scheduler = None, "tcp://127.0.0.1:8786"

    with pytest.raises(XrlabError, match="pip install distributed"):
        with _executor.open_executor(Args):
            pass
