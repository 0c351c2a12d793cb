"""The reproduce machinery: saving from notebooks, executing notebooks, the summary, the CLI."""

import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import nbformat  # noqa: E402
import pandas as pd  # noqa: E402
import pytest  # noqa: E402

from xrlab import config, report  # noqa: E402
from xrlab.cli import main  # noqa: E402
from xrlab.report import notebooks as report_notebooks  # noqa: E402
from xrlab.cli import reproduce_cmd  # noqa: E402
from xrlab.errors import XrlabError  # noqa: E402


def _notebook(path, *cells, parameters=None):
    nb = nbformat.v4.new_notebook()
    nb.metadata["kernelspec"] = {"name": "some-other-kernel", "display_name": "x", "language": "python"}
    if parameters is not None:
        c = nbformat.v4.new_code_cell(parameters)
        c.metadata["tags"] = ["parameters"]
        nb.cells.append(c)
    nb.cells += [nbformat.v4.new_markdown_cell(s[3:]) if s.startswith("md:") else nbformat.v4.new_code_cell(s)
                 for s in cells]
    nbformat.write(nb, path)
    return path


# ---------------------------------------------------------------- config and saving helpers

def test_config_reads_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("XRLAB_DATA", str(tmp_path / "d"))
    monkeypatch.setenv("XRLAB_REPORTS", str(tmp_path / "r"))
    assert config.data_root() == tmp_path / "d"
    assert config.reports_dir() == tmp_path / "r"
    monkeypatch.delenv("XRLAB_DATA")
    monkeypatch.delenv("XRLAB_REPORTS")
    root = config.checkout_root()
    assert root is not None and (root / "pyproject.toml").is_file()   # tests run from the checkout
    assert config.data_root() == root / "data" / "default"
    assert config.reports_dir() == root / "reports"
    assert config.notebooks_dir() == root / "notebooks"


def test_save_figure_and_table_write_files_and_registrations(monkeypatch, tmp_path):
    monkeypatch.setenv("XRLAB_REPORTS", str(tmp_path))
    monkeypatch.setenv("XRLAB_NOTEBOOK", "07_demo")
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    png = report.save_figure(fig, "line", caption="a line")
    plt.close(fig)
    assert png == tmp_path / "figures" / "line.png" and png.read_bytes()[:4] == b"\x89PNG"
    df = pd.DataFrame({"device": ["AVP", "HL2"], "value_cm": [0.52, 1.43]})
    csv = report.save_table(df, "overall", caption="Overall (cm)", paper_vs_run=True)
    assert pd.read_csv(csv).equals(df)
    meta = json.loads(csv.with_suffix(".json").read_text())
    assert meta["paper_vs_run"] is True and meta["notebook"] == "07_demo" and meta["caption"] == "Overall (cm)"
    assert meta["rows"] == 2 and meta["columns"] == ["device", "value_cm"]
    for bad in ["", "a b", "../x", "x.csv", "/abs"]:
        with pytest.raises(XrlabError):
            report.save_table(df, bad)
    with pytest.raises(XrlabError, match="DataFrame"):
        report.save_table([1, 2], "x")


def test_markdown_table_formats_and_truncates():
    df = pd.DataFrame({"device": ["AVP", "a|b"], "value_cm": [0.516666, float("nan")], "n": [1, 2]})
    md = report.markdown_table(df)
    lines = md.splitlines()
    assert lines[0] == "| device | value_cm | n |"
    assert lines[1] == "|---|---:|---:|"
    assert lines[2] == "| AVP | 0.5167 | 1 |"
    assert lines[3] == "| a\\|b |  | 2 |"
    assert "1 more rows not shown" in report.markdown_table(df, max_rows=1)


def test_inject_parameters_after_the_tagged_cell(tmp_path):
    nb = nbformat.read(_notebook(tmp_path / "01_x.ipynb", "print(seed)", parameters="seed = 0"), as_version=4)
    at = report_notebooks._inject_parameters(nb, {"seed": 7, "name": "a'b"})
    assert at == 1
    assert nb.cells[1].metadata["tags"] == ["injected-parameters"]
    assert "seed = 7" in nb.cells[1].source and "name = \"a'b\"" in nb.cells[1].source
    with pytest.raises(XrlabError):
        report_notebooks._inject_parameters(nb, {"not valid": 1})


def test_find_notebooks_only_numbered_sorted(tmp_path):
    for n in ["10_b.ipynb", "02_a.ipynb", "scratch.ipynb", "1_x.ipynb", "03_c.txt"]:
        (tmp_path / n).write_text("{}")
    assert [p.name for p in report.find_notebooks(tmp_path)] == ["02_a.ipynb", "10_b.ipynb"]
    with pytest.raises(XrlabError, match="does not exist"):
        report.find_notebooks(tmp_path / "missing")


# ---------------------------------------------------------------- executing notebooks (kernels)

@pytest.mark.timeout(180)
def test_run_notebooks_end_to_end(tmp_path):
    nbdir, out, data = tmp_path / "nb", tmp_path / "reports", tmp_path / "data"
    nbdir.mkdir()
    data.mkdir()
    (out / "tables").mkdir(parents=True)
    (out / "tables" / "stale.csv").write_text("a\n1\n")          # from an earlier run: cleaned away
    (out / "tables" / "stale.json").write_text('{"file": "stale.csv", "name": "stale", "paper_vs_run": true}')
    _notebook(
        nbdir / "01_ok.ipynb",
        "md:# A tiny notebook",
        "import os, matplotlib, pandas as pd, matplotlib.pyplot as plt\n"
        "from xrlab import report, config\n"
        "fig, ax = plt.subplots(); ax.plot([0, 1], [0, 1]); ax.set_xlabel('x (m)')\n"
        "report.save_figure(fig, 'tiny_line', caption='a tiny line')\n"
        "df = pd.DataFrame({'device': ['AVP', 'HL2'], 'paper_cm': [0.52, 1.43], 'run_cm': [0.5, scale]})\n"
        "report.save_table(df, 'tiny_overall', caption='Tiny paper vs run (cm)', paper_vs_run=True)\n"
        "report.save_table(pd.DataFrame({'k': [1]}), 'tiny_other')\n"
        "env = pd.DataFrame({'data': [str(config.data_root())], 'backend': [matplotlib.get_backend()],\n"
        "                    'cwd': [os.getcwd()], 'scale': [scale]})\n"
        "report.save_table(env, 'tiny_env')\n"
        "fig",
        parameters="scale = 1.0",
    )
    _notebook(
        nbdir / "02_fails.ipynb",
        "x = 1",
        "md:some words",
        "raise ValueError('boom in the third cell')",
        "print('never')",
    )
    results = report.run_notebooks(nbdir, out, data_root=data, parameters={"scale": 2.5}, timeout=60)
    assert [r.name for r in results] == ["01_ok", "02_fails"]
    ok, bad = results
    assert ok.ok and ok.failed_cell is None and ok.seconds > 0
    assert sorted(ok.figures) == ["tiny_line"] and sorted(ok.tables) == ["tiny_env", "tiny_other", "tiny_overall"]
    assert not bad.ok and bad.failed_cell == 3 and "raise ValueError" in bad.failed_source
    assert "ValueError" in bad.error and "boom" in bad.error
    # HTML for both (the failed one up to its failing cell), with the inline figure embedded
    html, failed_html = (out / "01_ok.html").read_text(), (out / "02_fails.html").read_text()
    assert html.count("data:image/png;base64") > failed_html.count("data:image/png;base64")
    assert "boom in the third cell" in failed_html
    # what the kernel saw: the data root, an inline (non-GUI) backend, the notebook folder, the parameter
    env = pd.read_csv(out / "tables" / "tiny_env.csv").iloc[0]
    assert Path(env["data"]) == data.resolve()
    assert "inline" in env["backend"]
    assert Path(env["cwd"]) == nbdir.resolve()
    assert env["scale"] == 2.5
    assert (out / "figures" / "tiny_line.png").is_file()
    assert not (out / "tables" / "stale.csv").exists()
    # the summary
    md = (out / "summary.md").read_text()
    assert "**1 of 2 notebooks FAILED**" in md
    assert "| 01_ok | ok |" in md and "| 02_fails | FAILED |" in md
    assert "**02_fails**: cell 3" in md and "ValueError: boom" in md
    assert "### Tiny paper vs run (cm)" in md
    assert "| device | paper_cm | run_cm |" in md and "| HL2 | 1.43 | 2.5 |" in md
    assert "tables/tiny_other.csv" in md and "stale" not in md
    assert "![a tiny line](figures/tiny_line.png)" in md


def test_run_notebooks_without_notebooks(tmp_path):
    with pytest.raises(XrlabError, match="no numbered notebooks"):
        report.run_notebooks(tmp_path, tmp_path / "out")


# ---------------------------------------------------------------- the CLI (no kernels)

@pytest.fixture
def fake_run(monkeypatch):
    calls = {}

    def run_notebooks(notebooks, out, data_root=None, timeout=None, progress=None):
        calls.update(notebooks=notebooks, out=out, data=data_root, timeout=timeout)
        r = report.NotebookResult(name="00_quickstart", path=Path(notebooks) / "00_quickstart.ipynb", ok=True,
                                  seconds=1.25)
        progress(r.describe())
        return [r] + calls.get("extra", [])

    monkeypatch.setattr(report_notebooks, "run_notebooks", run_notebooks)
    return calls


@pytest.fixture
def fake_sim(monkeypatch):
    made = []
    import xrlab.sim

    def generate_dataset(path, seed=0, executor=None):
        made.append((Path(path), seed))
        (Path(path) / "S1_scenario").mkdir(parents=True, exist_ok=True)

    monkeypatch.setattr(xrlab.sim, "generate_dataset", generate_dataset)
    return made


def test_cli_generates_when_empty_then_runs(tmp_path, fake_run, fake_sim, capsys):
    data = tmp_path / "data"
    code = main(["reproduce", "--data", str(data), "--out", str(tmp_path / "rep"),
                 "--notebooks", str(tmp_path), "--seed", "3", "--timeout", "30"])
    assert code == 0
    assert fake_sim == [(data, 3)]
    assert (data / reproduce_cmd.COMPLETE_MARKER).exists()
    assert fake_run["data"] == data and fake_run["timeout"] == 30
    text = capsys.readouterr().out
    assert "[ok]     00_quickstart  1.2 s" in text or "[ok]     00_quickstart  1.3 s" in text
    assert str(tmp_path / "rep" / "summary.md") in text
    # second time: the dataset exists, nothing is generated
    assert main(["reproduce", "--data", str(data), "--out", str(tmp_path / "rep"),
                 "--notebooks", str(tmp_path)]) == 0
    assert len(fake_sim) == 1


def test_cli_skip_generate_and_failure_exit_code(tmp_path, fake_run, fake_sim, capsys):
    fake_run["extra"] = [report.NotebookResult(name="01_x", path=tmp_path / "01_x.ipynb", ok=False, failed_cell=2,
                                               error="KeyError: 'a'")]
    code = main(["reproduce", "--data", str(tmp_path / "empty"), "--out", str(tmp_path / "rep"),
                 "--notebooks", str(tmp_path), "--skip-generate"])
    assert code == 1
    assert fake_sim == []
    assert "no dataset" in capsys.readouterr().out


def test_cli_reports_a_missing_simulator(tmp_path, fake_run, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "xrlab.sim", None)   # import fails
    code = main(["reproduce", "--data", str(tmp_path / "empty"), "--notebooks", str(tmp_path)])
    assert code == 2
    assert "xrlab.sim is not available" in capsys.readouterr().err


def test_has_dataset(tmp_path):
    assert not reproduce_cmd.has_dataset(tmp_path / "nope")
    (tmp_path / "README.md").write_text("x")
    (tmp_path / ".hidden").write_text("x")
    assert not reproduce_cmd.has_dataset(tmp_path)
    (tmp_path / "S1_Side_Featurerich_50").mkdir()
    assert reproduce_cmd.has_dataset(tmp_path)


@pytest.mark.timeout(120)
def test_a_cell_timeout_is_reported_against_its_cell(tmp_path):
    _notebook(tmp_path / "01_slow.ipynb", "x = 1", "import time\ntime.sleep(30)")
    (res,) = report.run_notebooks(tmp_path, tmp_path / "out", data_root=tmp_path, timeout=1)
    assert not res.ok and res.failed_cell == 2 and res.failed_source == "import time"
    assert res.error.startswith("CellTimeoutError: A cell timed out")
    assert (tmp_path / "out" / "01_slow.html").is_file()


def test_cli_regenerates_a_dataset_it_made_with_another_simulator(tmp_path, fake_run, fake_sim, capsys):
    import json

    data = tmp_path / "data"
    args = ["reproduce", "--data", str(data), "--out", str(tmp_path / "rep"), "--notebooks", str(tmp_path)]
    assert main(args + ["--seed", "3"]) == 0
    assert len(fake_sim) == 1
    # same simulator: kept
    assert main(args) == 0
    assert len(fake_sim) == 1
    # made by another simulator version: regenerated with its own seed
    (data / "xrlab_sim.json").write_text(json.dumps({"seed": 3}))
    (data / reproduce_cmd.COMPLETE_MARKER).write_text("0123456789abcdef\n")
    assert main(args) == 0
    assert fake_sim[-1] == (data, 3) and len(fake_sim) == 2
    assert "another version of the simulator" in capsys.readouterr().out
    # a dataset without the marker (the authors', your own) is never regenerated
    (data / reproduce_cmd.COMPLETE_MARKER).unlink()
    assert main(args) == 0
    assert len(fake_sim) == 2


def test_summary_lists_sidecars_it_cannot_use(tmp_path):
    out = tmp_path / "rep"
    report.save_table(pd.DataFrame({"a": [1]}), "04_kept", out_dir=out, caption="kept")
    report.save_table(pd.DataFrame({"a": [2]}), "04_gone", out_dir=out)
    (out / "tables" / "04_gone.csv").unlink()
    (out / "tables" / "04_broken.json").write_text("{not json")
    md = report.write_summary(out, []).read_text()
    assert "tables/04_kept.csv" in md
    assert "## Not listed" in md and "`tables/04_gone.json`: its file '04_gone.csv' is missing" in md
    assert "`tables/04_broken.json`: unreadable (JSONDecodeError" in md
