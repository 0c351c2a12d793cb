"""Statistics over trials (xrlab.analysis.trials) and ``xrlab res --trials / --latex``."""

import json

import numpy as np
import pytest

from xrlab import io
from xrlab.analysis.trials import configuration_of, latex_table, trial_statistics, trials_table
from xrlab.cli import main
from xrlab.core.trajectory import Trajectory
from xrlab.errors import XrlabError


@pytest.mark.parametrize("name, config, trial", [
    ("runs/vio_MH01_2.zip", "vio_MH01", "2"), ("runs/vio-MH01-trial3.zip", "vio-MH01", "3"),
    ("a/b/orb_run12.zip", "orb", "12"), ("x/single.zip", "single", None), ("x/MH.01.zip", "MH", "01"),
])
def test_configuration_by_name(name, config, trial):
    assert configuration_of(name) == (config, trial)


def test_configuration_by_folder():
    assert configuration_of("runs/vio_MH01/0.zip", "folder") == ("vio_MH01", "0")


def test_statistics_match_numpy():
    v = [0.12, 0.1, 0.31, 0.2]
    s = trial_statistics(v)
    assert s["n_trials"] == 4 and s["mean"] == pytest.approx(np.mean(v)) and s["median"] == pytest.approx(0.16)
    assert s["sd"] == pytest.approx(np.std(v, ddof=1)) and (s["min"], s["max"]) == (0.1, 0.31)
    one = trial_statistics([0.5])
    assert one["sd"] is None and one["mean"] == 0.5
    assert trial_statistics([float("nan")])["n_trials"] == 0


def test_table_and_latex():
    rows = trials_table([("a_x", 0.1, "m"), ("b", 0.3, "m"), ("a_x", 0.2, "m")])
    assert [r["configuration"] for r in rows] == ["a_x", "b"] and rows[0]["n_trials"] == 2
    tex = latex_table(rows, caption="APE 50% & more", scale=100, unit="cm")
    assert r"a\_x & 2 & 15 $\pm$ 7.07 & 15 (10, 20) \\" in tex
    assert r"b & 1 & 30 & 30 (30, 30) \\" in tex
    assert r"(cm)" in tex and r"50\% \& more" in tex and tex.startswith(r"\begin{table}")
    with pytest.raises(XrlabError, match="different units"):
        trials_table([("a", 0.1, "m"), ("a", 5.0, "deg")])


def _runs(tmp_path):
    """Two configurations of three trials each, saved as xrlab ape result zips."""
    t = np.arange(0, 20, 0.05)
    q = np.tile([0, 0, 0, 1.0], (len(t), 1))
    ref = Trajectory(t, np.column_stack([np.sin(t), np.cos(t), 0.1 * t]), q)
    gt = io.write_tum(tmp_path / "gt.txt", ref)
    files = []
    for config, sigma in (("good", 0.01), ("bad", 0.05)):
        for k in range(3):
            rng = np.random.default_rng(k + (10 if config == "bad" else 0))
            est = io.write_tum(tmp_path / f"{config}_{k}.txt",
                               ref.replace(positions=ref.positions + rng.normal(scale=sigma, size=ref.positions.shape)))
            out = tmp_path / "runs" / f"{config}_{k}.zip"
            assert main(["ape", str(gt), str(est), "--save-results", str(out)]) == 0
            files.append(out)
    return files


def test_res_over_trials(tmp_path, capsys):
    files = _runs(tmp_path)
    capsys.readouterr()
    tex = tmp_path / "table.tex"
    assert main(["res", *map(str, files), "--trials", "--latex", str(tex), "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [(r["configuration"], r["n_trials"]) for r in rows] == [("good", 3), ("bad", 3)]
    assert 0.005 < rows[0]["mean"] < 0.03 < rows[1]["mean"] and rows[0]["unit"] == "m"
    assert rows[0]["min"] <= rows[0]["median"] <= rows[0]["max"]
    text = tex.read_text()
    assert "good & 3 &" in text and "bad & 3 &" in text
    assert main(["res", *map(str, files), "--trials", "--statistic", "max"]) == 0
    out = capsys.readouterr().out
    assert "good" in out and "n_trials" in out
