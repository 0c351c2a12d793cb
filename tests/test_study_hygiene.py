"""The sound way drops motion-capture dropouts from the ground truth and says so: a simulated
recording whose MQ3 ground-truth file got 30 rows of zero pose (a logger during an occlusion)
scores within 5 % of the clean file's APE, and the file is named with its counts in the
result frames' attrs, on stderr and in ``xrlab study --json``."""

from __future__ import annotations

import dataclasses
import json
import shutil

import pytest

from xrlab.analysis import extrinsics, study
from xrlab.cli import main

REC = "S1_Rotation_Featurerich_50"
ZERO_ROWS = 30


@pytest.fixture(scope="module")
def pair(small_dataset, tmp_path_factory):
    """(clean root, dirty root, the dirty file's name): two copies with the same calibration.json,
    the dirty one with 30 consecutive MQ3 ground-truth rows set to ``t 0 0 0 0 0 0 1``."""
    base = tmp_path_factory.mktemp("hygiene")
    clean, dirty = base / "clean", base / "dirty"
    shutil.copytree(small_dataset, clean)
    ext, source = extrinsics.ensure_calibration(clean, executor="serial", progress=False, work=base / "work")
    extrinsics.write_calibration(clean, ext, source)
    shutil.copytree(clean, dirty)
    gt = next((dirty / REC / "data0" / "gt").glob("MetaQuest3_*.csv"))
    lines = gt.read_text().splitlines()
    start = len(lines) // 2
    for i in range(start, start + ZERO_ROWS):
        lines[i] = lines[i].split()[0] + " 0 0 0 0 0 0 1"
    gt.write_text("\n".join(lines) + "\n")
    return clean, dirty, gt.name


def _ape(result, way, device="MQ3"):
    s = result.scores
    row = s[(s.way == way) & (s.device == device) & (s.metric == "APE") & (s.statistic == "mean")]
    assert len(row) == 1
    return float(row.value_m.iloc[0])


def test_a_dropout_moves_the_sound_ape_less_than_5_percent_and_is_named(pair, tmp_path):
    clean, dirty, name = pair
    kw = dict(executor="serial", progress=False)
    before = study.score_dataset(clean, work=tmp_path / "a", **kw)
    after = study.score_dataset(dirty, work=tmp_path / "b", **kw)
    assert _ape(after, "sound") == pytest.approx(_ape(before, "sound"), rel=0.05)
    # the dropout matters where it is kept (the authors' own way drops it too: their 6 m/s speed rule)
    assert _ape(after, "authors_fixed") > 1.5 * _ape(before, "authors_fixed")
    assert _ape(after, "authors") == pytest.approx(_ape(before, "authors"), rel=0.05)
    assert before.scores.attrs["cleaned"] == []
    for df in (after.scores, after.errors, after.log):
        (entry,) = df.attrs["cleaned"]
        assert entry["recording"] == REC and entry["device"] == "MQ3" and entry["way"] == "sound"
        assert entry["file"] == f"gt/{name}" and entry["n_dropped"] == ZERO_ROWS
        assert entry["rows"] == {"zero": ZERO_ROWS, "frozen": 0, "jump": 0}
        # 30 rows at 100 Hz in a 10 s recording
        assert entry["share_of_time"] == pytest.approx(ZERO_ROWS / entry["n_rows"], rel=0.1)
    log = after.log[(after.log.device == "MQ3") & (after.log.way == "sound")].iloc[0]
    assert log["ref_dropped_zero"] == ZERO_ROWS and log["ref_file"] == f"gt/{name}"
    table = study.overall_table(after.scores, way="sound")
    assert [e["file"] for e in table.attrs["cleaned"]] == [f"gt/{name}"]
    assert study.overall_table(after.scores, way="authors").attrs["cleaned"] == []


def test_without_the_cleaning_the_sound_ape_moves(pair, tmp_path, monkeypatch):
    """The guard of the test above: the same files with ``clean_reference`` off."""
    clean, dirty, _ = pair
    monkeypatch.setitem(study.WAYS, "sound", dataclasses.replace(study.SOUND, clean_reference=False))
    kw = dict(ways=("sound",), executor="serial", progress=False)
    before = study.score_dataset(clean, work=tmp_path / "a", **kw)
    after = study.score_dataset(dirty, work=tmp_path / "b", **kw)
    assert _ape(after, "sound") > 1.5 * _ape(before, "sound")
    assert after.scores.attrs["cleaned"] == []


def test_study_cli_names_the_cleaned_file(pair, tmp_path, capsys):
    _, dirty, name = pair
    assert main(["study", str(dirty), "--json", "--jobs", "serial", "--work", str(tmp_path / "w")]) == 0
    out = capsys.readouterr()
    doc = json.loads(out.out)
    (entry,) = doc["cleaned"]
    assert entry["file"] == f"gt/{name}" and entry["rows"]["zero"] == ZERO_ROWS and entry["way"] == "sound"
    assert doc["not_scored"] == []
    lines = [line for line in out.err.splitlines() if line.startswith("cleaned:")]
    assert len(lines) == 1
    assert lines[0].startswith(f"cleaned: {REC} MQ3 gt/{name} (sound): dropped {ZERO_ROWS} of ")
    assert f"rows (zero {ZERO_ROWS}), " in lines[0] and "% of its time" in lines[0]


def test_the_cleaned_files_survive_the_cache(pair, tmp_path):
    _, dirty, name = pair
    first = study.load_or_score(dirty, ways=("sound",), executor="serial", progress=False, work=tmp_path)
    again = study.load_or_score(dirty, ways=("sound",), executor="serial", progress=False, work=tmp_path)
    assert again.log.attrs["cache"]["status"] == "hit"
    assert again.scores.attrs["cleaned"] == first.scores.attrs["cleaned"] != []
    assert again.scores.attrs["cleaned"][0]["file"] == f"gt/{name}"
