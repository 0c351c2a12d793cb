"""``xrlab drift --save-results / --save-plot``: the per-segment t_err (%) as an evo result zip."""

import json

import numpy as np
import pytest

from xrlab.cli import main
from xrlab.io.evo_results import load_results


def _write_tum(path, t, p):
    q = np.tile([0.0, 0.0, 0.0, 1.0], (len(t), 1))
    np.savetxt(path, np.column_stack([t, p, q]), fmt="%.9f")


@pytest.fixture()
def pair(tmp_path):
    t = np.arange(0.0, 40.0, 0.05)
    p = np.column_stack([np.cos(0.3 * t), np.sin(0.3 * t), 0.1 * np.sin(t)])  # ~12 m of path
    rng = np.random.default_rng(3)
    e = p * 1.01 + rng.normal(0.0, 0.002, p.shape)  # 1 % scale drift
    ref, est = tmp_path / "gt.txt", tmp_path / "est.txt"
    _write_tum(ref, t, p)
    _write_tum(est, t, e)
    return ref, est


def test_saved_drift_zip_holds_the_printed_statistics(pair, tmp_path, capsys):
    ref, est = pair
    z, png = tmp_path / "d.zip", tmp_path / "d.png"
    assert main(["drift", str(ref), str(est), "--lengths", "1,2", "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert main(["drift", str(ref), str(est), "--lengths", "1,2", "--save-results", str(z),
                 "--save-plot", str(png)]) == 0
    res = load_results(z)
    err = res.arrays["error_array"]
    assert len(err) == printed["n"] > 0
    np.testing.assert_allclose(res.stats["mean"], printed["t_err_pct"], rtol=1e-12)
    np.testing.assert_allclose(res.stats["rmse"], np.sqrt(np.mean(err ** 2)), rtol=1e-12)
    assert np.all(np.diff(res.arrays["timestamps"]) >= 0)  # time order, not grouped by length
    assert png.stat().st_size > 10_000


@pytest.mark.evo
def test_evo_reads_xrlab_drift_zip(pair, tmp_path):
    from evo.tools import file_interface

    ref, est = pair
    z = tmp_path / "d.zip"
    assert main(["drift", str(ref), str(est), "--lengths", "1", "--save-results", str(z)]) == 0
    r = file_interface.load_res_file(str(z))
    mine = load_results(z)
    for k in ("rmse", "mean", "median", "std", "min", "max", "sse"):
        assert r.stats[k] == pytest.approx(mine.stats[k], rel=1e-12)
    assert "drift" in r.info["title"]


def test_save_plot_with_no_segment_is_refused(pair, tmp_path, capsys):
    ref, est = pair
    assert main(["drift", str(ref), str(est), "--lengths", "1000", "--save-plot", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err
    assert "error:" in err and "Traceback" not in err
