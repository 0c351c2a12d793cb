"""Nothing is dropped silently: a device log missing beside its motion-capture file, a log
truncated to garbage and a misnamed recording folder are each named, with why, on stderr, in
``xrlab study --json`` and in the attrs of the scored frames and tables; the rest is scored
(exit 0)."""

import json
import shutil

import pytest

from xrlab.analysis import study
from xrlab.cli import main

REC = "S1_Rotation_Featurerich_50"


@pytest.fixture
def damaged(small_dataset, tmp_path, monkeypatch):
    """A copy with the MQ3 log deleted, the XR2U log truncated to garbage and a misnamed recording."""
    root = tmp_path / "data"
    shutil.copytree(small_dataset, root)
    monkeypatch.setenv("XRLAB_CACHE", str(tmp_path / "cache"))
    xr = root / REC / "data0" / "xr"
    next(xr.glob("MetaQuest3_*.csv")).unlink()
    xreal = next(xr.glob("XReal2Ultra_*.csv"))
    xreal.write_bytes(xreal.read_bytes()[:40] + b"\xff\xfe\x00garbage")
    shutil.copytree(root / REC, root / "S1_Rotaton_Featurerich_75")  # "Rotaton": does not parse
    return root, xreal


def _reasons(entries, device):
    return {e["way"]: e["reason"] for e in entries if e["recording"] == REC and e["device"] == device}


def _check_entries(entries, xreal):
    mq3, xr2u = _reasons(entries, "MQ3"), _reasons(entries, "XR2U")
    assert set(mq3) == set(xr2u) == {"authors", "authors_fixed", "sound"}
    assert all("no device log for MQ3" in r and "gt/MetaQuest3_" in r for r in mq3.values())
    assert all(xreal.name in r for r in xr2u.values())
    misnamed = [e for e in entries if e["recording"] == "S1_Rotaton_Featurerich_75"]
    assert len(misnamed) == 1 and misnamed[0]["device"] is None and "Rotaton" in misnamed[0]["reason"]
    assert len(entries) == 7


def test_study_cli_names_every_omission(damaged, capsys):
    root, xreal = damaged
    assert main(["study", str(root), "--json", "--jobs", "serial"]) == 0  # the other devices were scored
    out = capsys.readouterr()
    doc = json.loads(out.out)
    assert set(doc["authors"]) == set(doc["authors_fixed"]) == set(doc["sound"]) == {"AVP", "ORB3"}
    _check_entries(doc["not_scored"], xreal)
    lines = [line for line in out.err.splitlines() if line.startswith("not scored:")]
    assert any(f"{REC} MQ3 (authors, authors_fixed, sound): no device log for MQ3" in line for line in lines)
    assert any(f"{REC} XR2U (authors, authors_fixed, sound)" in line and xreal.name in line for line in lines)
    assert any("S1_Rotaton_Featurerich_75" in line for line in lines)
    assert "Traceback" not in out.err


def test_frames_and_tables_carry_the_omissions(damaged):
    root, xreal = damaged
    res = study.load_or_score(root, executor="serial", progress=False)
    for df in (res.scores, res.errors, res.log):
        _check_entries(df.attrs["not_scored"], xreal)
    log = res.log.set_index(["device", "way"])
    assert not log.loc[("MQ3", "authors"), "scored"] and log.loc[("AVP", "authors"), "scored"]
    for way in ("authors", "authors_fixed", "sound"):
        table = study.overall_table(res.scores, way=way)
        assert set(table["device"]) == {"AVP", "ORB3"}
        named = table.attrs["not_scored"]
        assert {e["way"] for e in named} == {way, None} and len(named) == 3
    # the omissions survive the cache
    again = study.load_or_score(root, executor="serial", progress=False)
    assert again.log.attrs["cache"]["status"] == "hit"
    assert again.scores.attrs["not_scored"] == res.scores.attrs["not_scored"]


def test_missing_ground_truth_is_named(small_dataset, tmp_path, monkeypatch):
    root = tmp_path / "data"
    shutil.copytree(small_dataset, root)
    monkeypatch.setenv("XRLAB_CACHE", str(tmp_path / "cache"))
    next((root / REC / "data0" / "gt").glob("XReal2Ultra_*.csv")).unlink()
    res = study.score_dataset(root, ways=("authors",), executor="serial", progress=False)
    (entry,) = res.scores.attrs["not_scored"]
    assert entry["device"] == "XR2U" and entry["way"] == "authors"
    assert "no ground-truth file for XR2U" in entry["reason"] and "xr/XReal2Ultra_" in entry["reason"]
    assert "XR2U" not in set(res.scores["device"])


def test_two_logs_of_one_device_are_named_not_guessed_between(small_dataset, tmp_path, monkeypatch, capsys):
    """A second MQ3 session in xr/: MQ3 is not scored in that recording (both files and the fix
    named on stderr and in the JSON), the other devices are; a Calib_<Device> run with two logs
    stops the derived calibration (exit 2, the same message)."""
    root = tmp_path / "data"
    shutil.copytree(small_dataset, root)
    monkeypatch.setenv("XRLAB_CACHE", str(tmp_path / "cache"))
    xr = root / REC / "data0" / "xr"
    first = next(xr.glob("MetaQuest3_*.csv"))
    second = xr / "MetaQuest3_2025_02_20_15_30.csv"
    shutil.copy(first, second)
    assert main(["study", str(root), "--json", "--jobs", "serial", "--no-progress"]) == 0
    out = capsys.readouterr()
    doc = json.loads(out.out)
    reasons = _reasons(doc["not_scored"], "MQ3")
    assert set(reasons) == {"authors", "authors_fixed", "sound"} and len(doc["not_scored"]) == 3
    for r in reasons.values():
        assert f"2 device logs for MQ3 in xr/ ({first.name}, {second.name})" in r and "move the other(s)" in r
    assert "MQ3" not in doc["authors"] and {"AVP", "XR2U", "ORB3"} <= set(doc["authors"])
    assert any(line.startswith(f"not scored: {REC} MQ3 (authors, authors_fixed, sound): ") and second.name in line
               for line in out.err.splitlines())
    second.unlink()
    calib_xr = root / "Calib_MetaQuest3" / "data0" / "xr"
    shutil.copy(next(calib_xr.glob("MetaQuest3_*.csv")), calib_xr / "MetaQuest3_2025_02_20_18_00.csv")
    assert main(["study", str(root), "--jobs", "serial", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "2 device logs for MQ3 in xr/" in err and "MetaQuest3_2025_02_20_18_00.csv" in err
    assert "Traceback" not in err
