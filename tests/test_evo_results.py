"""Result zips travel both ways: xrlab's are read by the pinned evo (load_res_file, evo_res) and
xrlab reads evo's own (written by evo's API here); malformed or malicious zips are refused."""

import copy
import csv
import io
import json
import os
import subprocess
import sys
import zipfile

import numpy as np
import pytest

from xrlab.cli import main
from xrlab.errors import FormatError, XrlabError
from xrlab.io import write_tum
from xrlab.io.evo_results import EVO_STAT_KEYS, load_results, save_results
from xrlab.core.trajectory import Trajectory

EVO_RES = os.path.join(os.path.dirname(sys.executable), "evo_res")


def _pair(tmp_path):
    """A 40 s reference at 100 Hz and a noisy, offset, rotated estimate at 50 Hz, as TUM files."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(3)
    t = np.arange(0, 40, 0.01)
    pos = np.column_stack([np.cos(0.3 * t) * 2, np.sin(0.45 * t), 0.2 * np.sin(0.7 * t) + 1.5])
    q = Rotation.from_euler("zyx", np.column_stack([0.3 * t, 0.1 * np.sin(t), 0.05 * t]) % 6.28).as_quat()
    ref = Trajectory(t, pos, q, name="gt")
    k = np.arange(0, len(t), 2)
    R = Rotation.from_euler("z", 0.4).as_matrix()
    p_est = (pos[k] + rng.normal(0, 0.01, (len(k), 3))) @ R.T + [0.3, -0.2, 0.1]
    q_est = (Rotation.from_matrix(R) * Rotation.from_quat(q[k]) * Rotation.from_rotvec(rng.normal(0, 0.01, (len(k), 3)))).as_quat()
    est = Trajectory(t[k] + 0.001, p_est, q_est, name="headset")
    return write_tum(tmp_path / "gt.tum", ref), write_tum(tmp_path / "headset.tum", est)


def _evo_result(gt, est, kind, align):
    """evo's own result object for the same files (evo's read, sync, metric, result)."""
    from evo.core import metrics, sync
    from evo.main_ape import ape
    from evo.main_rpe import rpe
    from evo.tools import file_interface

    a = file_interface.read_tum_trajectory_file(str(gt))
    b = file_interface.read_tum_trajectory_file(str(est))
    a, b = sync.associate_trajectories(a, b, max_diff=0.01)
    a.name, b.name = "gt", "headset"
    if kind == "ape":
        return ape(copy.deepcopy(a), copy.deepcopy(b), metrics.PoseRelation.translation_part, align=align)
    return rpe(copy.deepcopy(a), copy.deepcopy(b), metrics.PoseRelation.translation_part, delta=1.0,
               delta_unit=metrics.Unit.meters, align=align, support_loop=True)


def _xrlab_zip(tmp_path, gt, est, kind, capsys):
    out = tmp_path / f"xrlab_{kind}.zip"
    argv = [kind, str(gt), str(est), "--align", "se3", "--save-results", str(out), "--json"]
    if kind == "rpe":
        argv += ["--delta", "1", "--delta-unit", "m"]
    assert main(argv) == 0
    stats = json.loads(capsys.readouterr().out)
    return out, stats


@pytest.mark.parametrize("kind", ["ape", "rpe"])
def test_xrlab_zip_loads_in_evo_equal_to_evos_own(tmp_path, capsys, kind):
    from evo.tools import file_interface

    gt, est = _pair(tmp_path)
    out, stats = _xrlab_zip(tmp_path, gt, est, kind, capsys)
    mine = file_interface.load_res_file(str(out), load_trajectories=True)
    theirs = _evo_result(gt, est, kind, align=True)
    # statistics: xrlab's printed ones, and evo's computation on the same files
    for k in EVO_STAT_KEYS:
        assert mine.stats[k] == pytest.approx(stats[k], rel=1e-12, abs=0)
        assert mine.stats[k] == pytest.approx(theirs.stats[k], rel=1e-9, abs=1e-15), k
    assert set(mine.stats) == set(theirs.stats)
    assert len(mine.np_arrays["error_array"]) == stats["n"]
    # every array evo writes, with evo's values
    assert set(mine.np_arrays) == set(theirs.np_arrays)
    for name, arr in theirs.np_arrays.items():
        np.testing.assert_allclose(mine.np_arrays[name], arr, rtol=1e-9, atol=1e-9, err_msg=name)
    assert {k: mine.info[k] for k in ("title", "ref_name", "est_name", "label")} == theirs.info
    # the trajectories (associated and aligned; RPE: reduced to the pairs' end poses, as evo)
    assert set(mine.trajectories) == set(theirs.trajectories) == {"gt", "headset"}
    for name in ("gt", "headset"):
        np.testing.assert_allclose(mine.trajectories[name].positions_xyz, theirs.trajectories[name].positions_xyz,
                                   atol=1e-9)
        np.testing.assert_array_equal(mine.trajectories[name].timestamps, theirs.trajectories[name].timestamps)


def _run_evo_res(tmp_path, *zips):
    env = dict(os.environ, HOME=str(tmp_path), MPLBACKEND="Agg")  # evo writes ~/.evo/settings.json
    table = tmp_path / "table.csv"
    p = subprocess.run([EVO_RES, *map(str, zips), "--no_warnings", "--save_table", str(table)],
                       capture_output=True, text=True, env=env, timeout=300)
    assert p.returncode == 0, p.stderr
    return p.stdout + p.stderr, table


def test_evo_res_prints_xrlab_statistics(tmp_path, capsys):
    if not os.path.exists(EVO_RES):
        pytest.skip(f"evo_res console script not found beside {sys.executable}")
    from evo.tools import file_interface

    gt, est = _pair(tmp_path)
    out, stats = _xrlab_zip(tmp_path, gt, est, "ape", capsys)
    evo_zip = tmp_path / "evo_ape.zip"
    res = _evo_result(gt, est, "ape", align=True)
    res.info["est_name"] = "headset_evo"  # evo_res wants unique run names
    file_interface.save_res_file(str(evo_zip), res)
    text, table = _run_evo_res(tmp_path, out, evo_zip)
    assert "APE w.r.t. translation part (m)" in text
    # the printed table (6 decimals) holds xrlab's values on the xrlab row
    row = next(line for line in text.splitlines() if line.startswith("headset "))
    printed = [float(v) for v in row.split()[1:]]
    header = next(line for line in text.splitlines() if line.split()[:2] == ["rmse", "mean"]).split()
    for name, v in zip(header, printed):
        assert v == pytest.approx(stats[name], rel=0, abs=5.01e-7), name  # pandas prints 6 decimals
    # the saved table: exact
    with open(table) as f:
        rows = list(csv.reader(f))
    cols = rows[0]
    got = {r[0]: dict(zip(cols[1:], map(float, r[1:]))) for r in rows[1:]}
    assert set(got) == {"headset", "headset_evo"}
    for k in EVO_STAT_KEYS:
        assert got["headset"][k] == pytest.approx(stats[k], rel=1e-12)
        assert got["headset_evo"][k] == pytest.approx(stats[k], rel=1e-9)


@pytest.mark.parametrize("kind", ["ape", "rpe"])
def test_xrlab_reads_evos_own_zip(tmp_path, capsys, kind):
    from evo.tools import file_interface

    gt, est = _pair(tmp_path)
    res = _evo_result(gt, est, kind, align=True)
    path = tmp_path / "evo.zip"
    file_interface.save_res_file(str(path), res)
    got = load_results(path)
    _, stats = _xrlab_zip(tmp_path, gt, est, kind, capsys)
    for k in EVO_STAT_KEYS:
        assert got.stats[k] == res.stats[k]
        assert got.stats[k] == pytest.approx(stats[k], rel=1e-9, abs=1e-15)
    assert got.n == stats["n"]
    assert got.info == res.info
    for name, arr in res.np_arrays.items():
        np.testing.assert_array_equal(got.arrays[name], arr)
    for name, tr in res.trajectories.items():
        np.testing.assert_allclose(got.trajectories[name].positions, tr.positions_xyz, rtol=0, atol=1e-12)
        np.testing.assert_allclose(got.trajectories[name].timestamps, tr.timestamps, rtol=0, atol=1e-6)
    # and xrlab res tabulates it beside xrlab's own zip
    mine, _ = _xrlab_zip(tmp_path, gt, est, kind, capsys)
    assert main(["res", str(path), str(mine), "--json", "--use-filenames"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert {r["run"] for r in rows} == {"evo.zip", mine.name}
    for r in rows:
        if r["statistic"] != "n":
            assert r["value"] == pytest.approx(stats[r["statistic"]], rel=1e-9, abs=1e-15)
    assert [r["statistic"] for r in rows[:8]] == ["n", "rmse", "mean", "median", "std", "min", "max", "sse"]


def test_round_trip_in_memory(tmp_path):
    from xrlab.core.metrics import ape

    t = np.arange(10.0)
    ref = Trajectory(t, np.column_stack([t, t * 0, t * 0]), np.tile([0, 0, 0, 1.0], (10, 1)), name="/a/ref topic")
    est = ref.replace(positions=ref.positions + 0.01 * np.arange(10)[:, None], name="est")
    res = ape(ref, est)
    path = save_results(tmp_path / "r.zip", res, ref=ref, est=est, extra_info={"device": "MQ3"})
    back = load_results(path)
    assert back.stats == {k: res.stats[k] for k in EVO_STAT_KEYS}
    np.testing.assert_array_equal(back.errors, res.errors)
    assert back.info["device"] == "MQ3" and back.info["xrlab_kind"] == "ape"
    assert set(back.trajectories) == {"a_ref_topic", "est"}  # a topic is not a zip member name
    np.testing.assert_array_equal(back.trajectories["est"].positions, est.positions)
    with pytest.raises(XrlabError, match=r"\.zip"):
        save_results(tmp_path / "r.json", res)


def _zip(path, members):
    with zipfile.ZipFile(path, "w") as z:
        for name, data in members.items():
            z.writestr(name, data)
    return path


def _npy(a, **kw):
    b = io.BytesIO()
    np.save(b, a, **kw)
    return b.getvalue()


GOOD = {"info.json": json.dumps({"title": "APE", "est_name": "x", "ref_name": "y", "label": "APE (m)"}),
        "stats.json": json.dumps({k: 1.0 for k in EVO_STAT_KEYS}),
        "error_array.npy": _npy(np.ones(3))}


@pytest.mark.parametrize("extra,match", [
    ({"../evil.npy": _npy(np.ones(2))}, "unexpected member"),
    ({"/abs.npy": _npy(np.ones(2))}, "unexpected member"),
    ({"sub/x.npy": _npy(np.ones(2))}, "unexpected member"),
    ({"payload.pkl": b"\x80\x04."}, "unexpected member"),
    ({"other.json": "{}"}, "unexpected JSON member"),
    ({"objects.npy": _npy(np.array([{"a": 1}], dtype=object), allow_pickle=True)}, "pickle"),
    ({"text.npy": b"not numpy"}, "not a numpy"),
    ({"strings.npy": _npy(np.array(["a", "b"]))}, "dtype"),
    ({"bad.tum": "1 2 3\n"}, "8 numbers"),
], ids=["dotdot", "absolute", "folder", "pickle-file", "json", "object-array", "garbage", "strings", "tum"])
def test_malicious_or_broken_members_are_refused(tmp_path, extra, match):
    path = _zip(tmp_path / "r.zip", {**GOOD, **extra})
    with pytest.raises(FormatError, match=match):
        load_results(path)


def test_not_a_result_file(tmp_path):
    assert load_results(_zip(tmp_path / "ok.zip", GOOD)).n == 3
    with pytest.raises(FormatError, match="info.json"):
        load_results(_zip(tmp_path / "a.zip", {"error_array.npy": _npy(np.ones(2))}))
    (tmp_path / "b.zip").write_text("plain text")
    with pytest.raises(FormatError, match="not a zip"):
        load_results(tmp_path / "b.zip")
    with pytest.raises(FormatError, match="not a number"):
        load_results(_zip(tmp_path / "c.zip", {**GOOD, "stats.json": json.dumps({"rmse": "big"})}))
    with pytest.raises(FormatError, match="no such file"):
        load_results(tmp_path / "missing.zip")
