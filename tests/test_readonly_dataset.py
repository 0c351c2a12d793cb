"""The dataset folder is read-only input: ``xrlab study`` on a read-only copy of a simulated
dataset, run as a non-root user sees it (root's DAC override dropped with ``setpriv``), exits 0
with the same numbers as on a writable copy and leaves the folder unchanged; derived files go
to the cache folder; an unwritable cache folder is one warning, not a failure; bad ``--work``
values are one message and exit 2."""

import hashlib
import json
import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import pytest

import xrlab
from _close import assert_nested_close

REPO = Path(xrlab.__file__).resolve().parents[1]
#: drops what lets root ignore file permissions (the DAC override), as for an ordinary user
DROP = ["setpriv", "--bounding-set=-dac_override,-dac_read_search", "--inh-caps=-all", "--"]


@pytest.fixture(scope="module")
def as_user():
    """The command prefix that makes file permissions apply to this process's children."""
    if os.geteuid() != 0:
        return []
    if shutil.which("setpriv") is None:
        pytest.skip("running as root and setpriv (util-linux) is not installed: cannot drop the DAC "
                    "override, so a read-only folder would still be writable")
    return DROP


def _xrlab(prefix, *args, cache):
    env = {**os.environ, "XRLAB_CACHE": str(cache), "PYTHONPATH": str(REPO), "OPENBLAS_NUM_THREADS": "1"}
    return subprocess.run([*prefix, sys.executable, "-m", "xrlab", *map(str, args)], capture_output=True,
                          text=True, env=env, timeout=300)


def _tree_digest(root):
    """Names, modes, sizes, modification times and bytes of everything under root."""
    h = hashlib.sha256()
    for p in sorted(Path(root).rglob("*")):
        st = p.lstat()
        h.update(f"{p.relative_to(root)}\0{st.st_mode}\0{st.st_size}\0{st.st_mtime_ns}\n".encode())
        if p.is_file():
            h.update(p.read_bytes())
    return h.hexdigest()


def _chmod_tree(root, writable):
    for p in [Path(root), *Path(root).rglob("*")]:
        mode = p.stat().st_mode
        os.chmod(p, mode | stat.S_IWUSR if writable else mode & ~(stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH))


@pytest.fixture
def copies(small_dataset, tmp_path):
    """(writable copy, read-only copy) of the small dataset; permissions restored afterwards."""
    rw, ro = tmp_path / "rw", tmp_path / "ro"
    shutil.copytree(small_dataset, rw)
    shutil.copytree(small_dataset, ro)
    _chmod_tree(ro, writable=False)
    yield rw, ro
    _chmod_tree(ro, writable=True)


@pytest.mark.timeout(600)
def test_read_only_dataset_scores_the_same_and_is_unchanged(copies, tmp_path, as_user):
    rw, ro = copies
    # the check can fail: this process really cannot write into the read-only copy
    probe = subprocess.run([*as_user, sys.executable, "-c", f"open({str(ro / 'probe')!r}, 'w')"],
                           capture_output=True, text=True)
    assert probe.returncode != 0 and "Permission denied" in probe.stderr
    before = _tree_digest(ro)

    writable = _xrlab(as_user, "study", rw, "--json", "--jobs", "serial", cache=tmp_path / "cache-rw")
    assert writable.returncode == 0, writable.stderr
    readonly = _xrlab(as_user, "study", ro, "--json", "--jobs", "serial", cache=tmp_path / "cache-ro")
    assert readonly.returncode == 0, readonly.stderr
    assert "Traceback" not in readonly.stderr and "warning" not in readonly.stderr
    assert_nested_close(json.loads(readonly.stdout), json.loads(writable.stdout))  # scored again: to rounding
    assert _tree_digest(ro) == before
    # nothing derived in either dataset; the calibration and the scores went to the cache folder
    assert not (rw / "calibration.json").exists() and not (rw / ".xrlab-cache").exists()
    assert {p.parent.name for p in (tmp_path / "cache-ro").rglob("*") if p.is_file()} == {"calibration", "study"}

    # a read-only cache folder too: one warning, the same numbers, exit 0
    cache = tmp_path / "cache-locked"
    cache.mkdir()
    _chmod_tree(cache, writable=False)
    try:
        locked = _xrlab(as_user, "study", ro, "--json", "--jobs", "serial", cache=cache)
    finally:
        _chmod_tree(cache, writable=True)
    assert locked.returncode == 0, locked.stderr
    warnings = [line for line in locked.stderr.splitlines() if "warning" in line]
    assert len(warnings) == 1 and "not written" in warnings[0], locked.stderr
    assert "Traceback" not in locked.stderr
    assert_nested_close(json.loads(locked.stdout), json.loads(writable.stdout))
    assert _tree_digest(ro) == before and not list(cache.iterdir())

    # writing into the dataset only on request; refused with one message on a read-only one
    asked = _xrlab(as_user, "study", ro, "--json", "--jobs", "serial", "--write-calibration", cache=tmp_path / "cache-ro")
    assert asked.returncode == 2 and "Traceback" not in asked.stderr
    assert "--write-calibration: cannot write" in asked.stderr
    assert_nested_close(json.loads(asked.stdout), json.loads(writable.stdout))  # the scores were printed first
    assert _tree_digest(ro) == before
    asked = _xrlab(as_user, "study", rw, "--json", "--jobs", "serial", "--write-calibration", cache=tmp_path / "cache-rw")
    assert asked.returncode == 0 and (rw / "calibration.json").is_file()


def _one_error(res, *needles):
    assert res.returncode == 2, (res.returncode, res.stderr)
    assert "Traceback" not in res.stderr
    lines = [line for line in res.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, res.stderr
    for n in needles:
        assert n in lines[0], lines[0]


@pytest.mark.parametrize("command", [["study", "{data}", "--json"],
                                     ["reproduce", "--data", "{data}", "--skip-generate", "--out", "{tmp}/out"]])
def test_bad_work_folder_is_one_message(command, small_dataset, tmp_path, as_user):
    args = [a.format(data=small_dataset, tmp=tmp_path) for a in command]
    a_file = tmp_path / "a-file"
    a_file.write_text("x")
    _one_error(_xrlab([], *args, "--work", a_file, cache=tmp_path / "c"), "--work", "is a file, not a folder")
    _one_error(_xrlab([], *args, "--work", a_file / "sub", cache=tmp_path / "c"), "--work", "cannot write there")
    locked = tmp_path / "locked"
    locked.mkdir()
    _chmod_tree(locked, writable=False)
    try:
        _one_error(_xrlab(as_user, *args, "--work", locked, cache=tmp_path / "c"), "--work", "cannot write there")
    finally:
        _chmod_tree(locked, writable=True)
    assert not (tmp_path / "out").exists()  # refused before any work
