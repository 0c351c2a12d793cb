"""xrlab.analysis.study.load_or_score and xrlab.analysis.cache: a hit while nothing changed; a miss, with the
reason, when a data file, the arguments, the calibration or any file of the xrlab source
change, or when the entry was tampered with; entries are data only and live outside the
dataset; the frames and their attrs survive the round trip exactly."""

import os
import shutil
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import xrlab
from xrlab.analysis import cache, study
from xrlab.errors import CacheWarning


@pytest.fixture
def fake(tmp_path, monkeypatch):
    """A dataset folder, its own cache folder, and a scorer that counts its calls (no real scoring)."""
    root = tmp_path / "data"
    (root / "S1_Rotation_Featurerich_50" / "data0" / "gt").mkdir(parents=True)
    f = root / "S1_Rotation_Featurerich_50" / "data0" / "gt" / "MetaQuest3_x.csv"
    f.write_text("1 0 0 0 0 0 0 1\n")
    (root / "calibration.json").write_text("{}\n")
    monkeypatch.setenv("XRLAB_CACHE", str(tmp_path / "cache"))
    calls = []

    def score(root, extrinsics, **kw):
        calls.append(kw)
        log = pd.DataFrame({"recording": ["r"], "problem": [""], "scored": [True]})
        log.attrs["not_scored"] = [{"recording": "x", "device": "MQ3", "way": "authors", "reason": "why"}]
        return study.StudyResult(pd.DataFrame({"n": [len(calls)]}), pd.DataFrame(), log)

    monkeypatch.setattr(study, "_score", score)
    monkeypatch.setattr(study, "ensure_calibration", lambda root, **kw: ({}, "test"))
    return root, f, calls, tmp_path / "cache"


def test_second_call_is_a_hit_and_nothing_is_written_into_the_dataset(fake):
    root, _, calls, where = fake
    before = sorted(p.relative_to(root) for p in root.rglob("*"))
    a = study.load_or_score(root, progress=False)
    b = study.load_or_score(root, progress=False)
    assert len(calls) == 1
    assert a.log.attrs["cache"]["status"] == "miss" and b.log.attrs["cache"]["status"] == "hit"
    assert a.log.attrs["cache"]["reason"] == "no cache entry" and a.log.attrs["cache"]["written"]
    assert b.scores["n"].tolist() == [1]
    assert b.log.attrs["not_scored"] == a.log.attrs["not_scored"] != []
    assert Path(b.log.attrs["cache"]["path"]).parent == where / "study"
    assert sorted(p.relative_to(root) for p in root.rglob("*")) == before


def test_changed_file_arguments_code_or_calibration_rescore(fake, monkeypatch):
    root, f, calls, _ = fake
    study.load_or_score(root, progress=False)
    st = f.stat()
    os.utime(f, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    changed = study.load_or_score(root, progress=False)
    assert changed.scores["n"].tolist() == [2] and changed.log.attrs["cache"]["reason"] == "stale: data changed"
    assert study.load_or_score(root, ways=("authors",), progress=False).scores["n"].tolist() == [3]
    assert study.load_or_score(root, progress=False).log.attrs["cache"]["status"] == "hit"
    # stale code: any change of the package hash (every file under xrlab/) invalidates the entry
    monkeypatch.setattr(cache, "package_hash", lambda package_dir=None: "0" * 16)
    new_code = study.load_or_score(root, progress=False)
    assert new_code.scores["n"].tolist() == [4] and new_code.log.attrs["cache"]["reason"] == "stale: code changed"
    monkeypatch.setattr(study, "ensure_calibration", lambda root, **kw: ({}, "another calibration"))
    new_cal = study.load_or_score(root, progress=False)
    assert new_cal.log.attrs["cache"]["reason"] == "stale: calibration changed"
    refreshed = study.load_or_score(root, progress=False, refresh=True)
    assert refreshed.scores["n"].tolist() == [6] and refreshed.log.attrs["cache"]["reason"] == "refresh asked for"


def test_package_hash_covers_every_source_and_data_file(tmp_path):
    pkg = tmp_path / "xrlab"
    shutil.copytree(Path(xrlab.__file__).parent, pkg, ignore=shutil.ignore_patterns("__pycache__"))
    h0 = cache.package_hash(pkg)
    assert h0 == cache.package_hash(pkg)
    (pkg / "__pycache__").mkdir(exist_ok=True)
    (pkg / "__pycache__" / "x.cpython-312.pyc").write_bytes(b"compiled")
    assert cache.package_hash(pkg) == h0  # byte code is not source
    # the modules the old hand-written list missed, and a data file
    seen = {h0}
    for rel in ("core/offset.py", "core/frames.py", "core/calib/closed_form.py", "analysis/paper.py"):
        with open(pkg / rel, "a") as fh:
            fh.write("\n# changed\n")
        seen.add(cache.package_hash(pkg))
    data = next(p for p in pkg.rglob("*.json"))
    data.write_text(data.read_text() + " ")
    seen.add(cache.package_hash(pkg))
    assert len(seen) == 6


def test_corrupt_or_tampered_entry_is_recomputed(fake):
    root, _, calls, where = fake
    study.load_or_score(root, progress=False)
    entry = next((where / "study").glob("*.npz"))
    entry.write_bytes(b"not an npz")
    info = study.load_or_score(root, progress=False).log.attrs["cache"]
    assert info["status"] == "miss" and info["reason"].startswith("unreadable entry")
    assert len(calls) == 2
    # tampered: a value changed, the stamp and layout kept
    with np.load(entry, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    col = next(k for k in arrays if k.startswith("scores/"))
    arrays[col] = arrays[col] + 1
    np.savez(entry, **arrays)
    info = study.load_or_score(root, progress=False).log.attrs["cache"]
    assert info["status"] == "miss" and "digest" in info["reason"]
    assert len(calls) == 3
    assert study.load_or_score(root, progress=False).log.attrs["cache"]["status"] == "hit"


def test_unwritable_cache_warns_and_returns_the_result(fake, monkeypatch, tmp_path):
    root, _, calls, _ = fake
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    monkeypatch.setenv("XRLAB_CACHE", str(blocker / "cache"))
    with pytest.warns(CacheWarning, match="not written"):
        res = study.load_or_score(root, progress=False)
    assert res.scores["n"].tolist() == [1] and res.log.attrs["cache"]["written"] is False
    assert not list(root.rglob(".xrlab-cache"))


def test_explicit_work_folder_is_used_and_checked(fake, tmp_path):
    root, _, calls, _ = fake
    res = study.load_or_score(root, progress=False, work=tmp_path / "work")
    assert Path(res.log.attrs["cache"]["path"]).parent == tmp_path / "work" / "study"
    (tmp_path / "file").write_text("x")
    with pytest.raises(xrlab.XrlabError, match="is a file, not a folder"):
        study.load_or_score(root, progress=False, work=tmp_path / "file")


def test_frames_and_attrs_round_trip_exactly(tmp_path):
    df = pd.DataFrame({
        "s": pd.array(["a", None, "b", "a"], dtype="str"),
        "o": pd.Series(["x", None, np.nan, 3], dtype=object),
        "i": np.array([1, 2, 3, 2**40], dtype=np.int64),
        "f": [0.1, np.nan, -np.inf, 1e-300],
        "b": [True, False, True, True],
        "c": pd.Categorical(["lo", "hi", "lo", "hi"], categories=["lo", "hi"], ordered=True),
        "n": pd.array([1, None, 3, 4], dtype="Int64"),
    }).set_axis([10, 11, 13, 12])
    df.attrs = {"not_scored": [{"recording": "r", "device": None, "way": "sound", "reason": "why"}],
                "t": (1, 2.5), "arr": np.arange(3.0), 7: "int key"}
    empty = pd.DataFrame(columns=["device", "value_m"])
    stamp = {"k": 1}
    assert cache.save_frames(tmp_path / "e.npz", {"df": df, "empty": empty}, stamp)
    frames, reason = cache.load_frames(tmp_path / "e.npz", stamp)
    assert reason == ""
    pd.testing.assert_frame_equal(frames["df"], df, check_exact=True)
    assert frames["df"]["o"].iloc[1] is None and np.isnan(frames["df"]["o"].iloc[2])
    pd.testing.assert_frame_equal(frames["empty"], empty)
    got = frames["df"].attrs
    assert got["not_scored"] == df.attrs["not_scored"] and got["t"] == (1, 2.5) and got[7] == "int key"
    np.testing.assert_array_equal(got["arr"], df.attrs["arr"])
    assert cache.load_frames(tmp_path / "e.npz", {"k": 2}) == (None, "stale: k changed")
    # a value that is not data is refused (warning), never pickled
    bad = pd.DataFrame({"x": [object()]})
    with pytest.warns(CacheWarning, match="cannot store"):
        assert not cache.save_frames(tmp_path / "bad.npz", {"bad": bad}, stamp)
    assert not (tmp_path / "bad.npz").exists()


def test_missing_root_is_a_clear_error(tmp_path):
    with pytest.raises(xrlab.XrlabError, match="not a folder"):
        study.load_or_score(tmp_path / "nowhere")


def test_json_entries_are_checked(tmp_path):
    p = tmp_path / "c.json"
    assert cache.load_json(p, {"a": 1}) == (None, "no cache entry")
    assert cache.save_json(p, {"devices": {"x": [1.0, 2.0]}, "t": (1, 2)}, {"a": 1})
    assert cache.load_json(p, {"a": 1}) == ({"devices": {"x": [1.0, 2.0]}, "t": (1, 2)}, "")
    assert cache.load_json(p, {"a": 2})[1] == "stale: a changed"
    p.write_bytes(b"\x80\x04 pickle?")
    assert cache.load_json(p, {"a": 1})[1].startswith("unreadable entry")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert cache.save_json(tmp_path / "sub" / "d.json", [1], {})


def test_kinds_are_part_of_the_key(fake):
    """Another set of recording kinds is another entry: the scenario-only scores are never
    returned for a call that asked for the case study as well (a key without kinds would)."""
    root, _, calls, _ = fake
    scen = study.load_or_score(root, kinds=("scenario",), progress=False)
    both = study.load_or_score(root, kinds=("scenario", "case_study"), progress=False)
    assert both.log.attrs["cache"]["status"] == "miss" and both.scores["n"].tolist() == [2]
    assert [c["kinds"] for c in calls] == [("scenario",), ("scenario", "case_study")]
    assert both.log.attrs["cache"]["path"] != scen.log.attrs["cache"]["path"]
    again = study.load_or_score(root, kinds=("scenario",), progress=False)
    assert again.log.attrs["cache"]["status"] == "hit" and again.scores["n"].tolist() == [1]


def test_changed_settings_of_a_way_rescore(fake, monkeypatch):
    """The key holds every field of each way's ScoringSettings, not only its name: a notebook that
    changes ``study.WAYS["authors"]`` gets scores made with its settings, and the old entry back
    when it restores them."""
    import dataclasses

    root, _, calls, _ = fake
    first = study.load_or_score(root, ways=("authors",), progress=False)
    monkeypatch.setitem(study.WAYS, "authors", dataclasses.replace(study.AUTHORS, max_diff_s=0.02))
    changed = study.load_or_score(root, ways=("authors",), progress=False)
    assert changed.log.attrs["cache"]["status"] == "miss" and changed.scores["n"].tolist() == [2]
    assert changed.log.attrs["cache"]["path"] != first.log.attrs["cache"]["path"]
    # a field ScoringSettings does not have today counts as well (the key is asdict of the settings)
    Extended = dataclasses.make_dataclass("Extended", [("speed_limit_m_s", float, 6.0)],
                                          bases=(study.ScoringSettings,), frozen=True)
    monkeypatch.setitem(study.WAYS, "authors", Extended("authors"))
    a = study.load_or_score(root, ways=("authors",), progress=False)
    monkeypatch.setitem(study.WAYS, "authors", Extended("authors", speed_limit_m_s=2.75))
    b = study.load_or_score(root, ways=("authors",), progress=False)
    assert (a.log.attrs["cache"]["status"], b.log.attrs["cache"]["status"]) == ("miss", "miss")
    assert b.scores["n"].tolist() == [4]
    assert study.load_or_score(root, ways=("authors",), progress=False).log.attrs["cache"]["status"] == "hit"
    monkeypatch.setitem(study.WAYS, "authors", study.AUTHORS)
    back = study.load_or_score(root, ways=("authors",), progress=False)
    assert back.log.attrs["cache"]["status"] == "hit" and back.scores["n"].tolist() == [1]


def test_settings_of_any_json_type_keep_the_entry_valid(fake, monkeypatch):
    """A settings field that JSON does not keep as it is (a tuple) still gives a hit the second time:
    the stamp is compared as JSON values."""
    import dataclasses

    root, _, calls, _ = fake
    Extended = dataclasses.make_dataclass("Extended", [("rules", tuple, ("speed", "zero"))],
                                          bases=(study.ScoringSettings,), frozen=True)
    monkeypatch.setitem(study.WAYS, "authors", Extended("authors"))
    study.load_or_score(root, ways=("authors",), progress=False)
    assert study.load_or_score(root, ways=("authors",), progress=False).log.attrs["cache"]["status"] == "hit"
    assert len(calls) == 1


def test_scoring_jobs_carry_the_settings_not_the_way_names(tmp_path, monkeypatch):
    """The workers score with the settings of the caller's WAYS: a process pool's or dask's
    workers import their own xrlab, where a notebook's change to WAYS does not exist."""
    import dataclasses

    seen = {}

    class Stop(Exception):
        pass

    def capture(fn, jobs, **kw):
        seen["fn"], seen["jobs"] = fn, list(jobs)
        raise Stop

    changed = dataclasses.replace(study.AUTHORS, max_diff_s=0.02)
    monkeypatch.setitem(study.WAYS, "authors", changed)
    monkeypatch.setattr(study, "map_jobs", capture)
    rec = type("Rec", (), {"kind": "scenario", "name": "S1_Rotation_Featurerich_50"})()
    monkeypatch.setattr(study._io, "discover", lambda root: [rec])
    with pytest.raises(Stop):
        study._score(tmp_path, {}, ways=("authors", "sound"), kinds=("scenario",), keep_errors=(), executor="serial",
                     progress=False)
    (job,) = seen["jobs"]
    assert job[2] == (changed, study.SOUND)
    # and the job scores with exactly those settings
    got = {}
    monkeypatch.setattr(study, "score_recording", lambda rec, ex, ways, keep, **kw: got.setdefault("ways", ways))
    seen["fn"](*job)
    assert got["ways"] == [changed, study.SOUND]
