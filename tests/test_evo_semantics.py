"""``xrlab ape``/``rpe --json`` give evo 1.38.1's n and statistics on files evo accepts but
xrlab's readers would normally tidy: repeated timestamps (different poses), unsorted stamps,
trailing comment junk -- on either side, so both the driving and the searched trajectory of
evo's association are exercised -- and on the real EuRoC estimates (as they are, and with four
repeated stamps written into one). evo runs at test time through its own file reader and
``associate_trajectories``, exactly as ``evo_ape tum`` / ``evo_rpe tum`` do.
"""

import copy
import json
import logging
import os

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from xrlab.cli import main

pytest.importorskip("evo")
from evo.core import metrics as evo_metrics  # noqa: E402
from evo.core import sync as evo_sync  # noqa: E402
from evo.tools import file_interface  # noqa: E402

pytestmark = pytest.mark.evo

RTOL = 1e-9
ATOL = 1e-15  # errors that are exactly 0 on one side and ~1e-17 on the other
KEYS = ("rmse", "mean", "median", "std", "min", "max", "sse")
EVO_REL = {"trans": evo_metrics.PoseRelation.translation_part,
           "angle_deg": evo_metrics.PoseRelation.rotation_angle_deg}
EVO_UNIT = {"f": evo_metrics.Unit.frames, "m": evo_metrics.Unit.meters}
EUROC = "euroc_vio"


def evo_stats(ref, est, kind, *, align=None, relation="trans", delta=1, unit="f"):
    """n and statistics as evo_ape/evo_rpe tum compute them (no plots, defaults otherwise)."""
    logging.getLogger("evo").setLevel(logging.ERROR)  # its "not sorted" warning is expected here
    a = file_interface.read_tum_trajectory_file(str(ref))
    b = file_interface.read_tum_trajectory_file(str(est))
    a, b = evo_sync.associate_trajectories(a, b, max_diff=0.01)
    if align:
        b = copy.deepcopy(b)
        b.align(a, correct_scale=align == "sim3")
    if kind == "ape":
        m = evo_metrics.APE(EVO_REL[relation])
    else:
        m = evo_metrics.RPE(EVO_REL[relation], delta, EVO_UNIT[unit], 0.1, False)
    m.process_data((a, b))
    d = m.get_all_statistics()
    d["n"] = len(m.error)
    return d


def xrlab_stats(capsys, ref, est, kind, *, align=None, relation="trans", delta=1, unit="f", extra=()):
    argv = [kind, str(ref), str(est), "--json", "--relation", relation, *extra]
    if align:
        argv += ["--align", align]
    if kind == "rpe":
        argv += ["--delta", str(delta), "--delta-unit", unit]
    code = main(argv)
    out, err = capsys.readouterr()
    assert code == 0, err
    return json.loads(out), err


def assert_same(x, ev, what):
    assert x["n"] == ev["n"], what
    for k in KEYS:
        np.testing.assert_allclose(x[k], ev[k], rtol=RTOL, atol=ATOL, err_msg=f"{what} {k}")


def write_tum(path, t, p, q, tail=""):
    with open(path, "w") as f:
        for k in range(len(t)):
            f.write(" ".join(repr(float(x)) for x in (t[k], *p[k], *q[k])) + "\n")
        f.write(tail)
    return path


@pytest.fixture(scope="module")
def cases(tmp_path_factory):
    """A 50 Hz reference and a noisy 25 Hz estimate, and copies with the oddities evo accepts."""
    d = tmp_path_factory.mktemp("evo_semantics")
    rng = np.random.default_rng(3)
    n = 300
    t = 100 + np.arange(n) * 0.02
    p = np.cumsum(rng.normal(scale=0.01, size=(n, 3)), axis=0)
    q = Rotation.from_rotvec(np.cumsum(rng.normal(scale=0.02, size=(n, 3)), axis=0)).as_quat()
    m = 120
    te = t[::2][:m] + rng.uniform(-0.004, 0.004, m)
    pe = p[::2][:m] + rng.normal(scale=0.02, size=(m, 3))
    qe = (Rotation.from_quat(q[::2][:m]) * Rotation.from_rotvec(rng.normal(scale=0.05, size=(m, 3)))).as_quat()
    tr = te.copy()
    tr[[10, 30, 50, 70]] = tr[[9, 29, 49, 69]]  # four repeated stamps, different poses
    tu = te.copy()
    tu[[20, 21]] = tu[[21, 20]]  # a swapped pair and a row far from its place
    tu[60], tu[40] = tu[40], tu[60]
    tg = t.copy()
    tg[[5, 50, 51]] = tg[[4, 49, 49]]  # the long side: repeats (a run of three) and a swap
    tg[100], tg[101] = tg[101], tg[100]
    return {
        "gt": write_tum(d / "gt.txt", t, p, q),
        "gt_odd": write_tum(d / "gt_odd.txt", tg, p, q),
        "repeated": write_tum(d / "repeated.txt", tr, pe, qe),
        "unsorted": write_tum(d / "unsorted.txt", tu, pe, qe),
        "junk": write_tum(d / "junk.txt", te, pe, qe, "# end of log\n#\n# 120 poses written\n"),
        "est": write_tum(d / "est.txt", te, pe, qe),
    }


PAIRS = [("gt", "repeated"), ("gt", "unsorted"), ("gt", "junk"), ("gt_odd", "est"), ("gt_odd", "repeated"),
         ("gt_odd", "unsorted"), ("repeated", "gt"), ("unsorted", "gt_odd"), ("unsorted", "repeated")]


@pytest.mark.parametrize("ref,est", PAIRS)
@pytest.mark.parametrize("align", [None, "se3"])
def test_ape_is_evo(capsys, cases, ref, est, align):
    for relation in ("trans", "angle_deg"):
        ev = evo_stats(cases[ref], cases[est], "ape", align=align, relation=relation)
        x, _ = xrlab_stats(capsys, cases[ref], cases[est], "ape", align=align, relation=relation)
        assert_same(x, ev, f"ape {relation} {ref}/{est} {align}")


@pytest.mark.parametrize("ref,est", PAIRS)
@pytest.mark.parametrize("delta,unit", [(1, "f"), (3, "f"), (0.05, "m")])
def test_rpe_is_evo(capsys, cases, ref, est, delta, unit):
    for relation in ("trans", "angle_deg"):
        ev = evo_stats(cases[ref], cases[est], "rpe", relation=relation, delta=delta, unit=unit)
        x, _ = xrlab_stats(capsys, cases[ref], cases[est], "rpe", relation=relation, delta=delta, unit=unit)
        assert_same(x, ev, f"rpe {relation} {delta}{unit} {ref}/{est}")


def test_load_report_says_what_is_odd(capsys, cases):
    _, err = xrlab_stats(capsys, cases["gt_odd"], cases["repeated"], "ape")
    assert "repeated_timestamp_kept: 4 (lines 11, 31, 51, 71)" in err
    assert "repeated_timestamp_kept: 3" in err and "unsorted_kept" in err


def test_stricter_options(capsys, cases):
    ev = evo_stats(cases["gt"], cases["repeated"], "ape")
    x, err = xrlab_stats(capsys, cases["gt"], cases["repeated"], "ape", extra=("--stamps", "sort"))
    assert x["n"] == ev["n"] - 4 and "refused duplicate_timestamp: 4" in err
    code = main(["ape", str(cases["gt"]), str(cases["repeated"]), "--stamps", "raise"])
    err = capsys.readouterr().err
    assert code == 2 and "repeated.txt:11" in err and "repeats an earlier timestamp" in err
    assert "Traceback" not in err
    code = main(["ape", str(cases["unsorted"]), str(cases["gt"]), "--stamps", "raise"])
    err = capsys.readouterr().err
    assert code == 2 and "unsorted.txt:22" in err and "earlier than a row above it" in err


def test_seconds_delta_refused_on_file_order(capsys, cases):
    """evo has no seconds unit; xrlab's needs time order, so an unsorted file kept as evo reads it is refused."""
    code = main(["rpe", str(cases["gt"]), str(cases["unsorted"]), "--delta", "0.1", "--delta-unit", "s"])
    err = capsys.readouterr().err
    assert code == 2 and "--stamps sort" in err
    assert main(["rpe", str(cases["gt"]), str(cases["unsorted"]), "--delta", "0.1", "--delta-unit", "s",
                 "--stamps", "sort", "--json"]) == 0
    capsys.readouterr()


# ------------------------------------------------------------------------- real EuRoC estimates
def euroc_pairs(real_dir):
    """(ground truth, estimate) for every estimate under euroc_vio (SOURCE.md says what pairs)."""
    root = os.path.join(real_dir, EUROC)
    out = []
    for dirpath, _, files in sorted(os.walk(os.path.join(root, "results"))):
        ests = sorted(f for f in files if f.startswith("stamped_") and "estimate" in f)
        if not ests:
            continue
        if "vislam" in dirpath:
            gt = os.path.join(dirpath.replace("vislam_ba", "vislam_rp"), "stamped_groundtruth.txt")
        else:
            seq = "MH_01_easy" if "MH_01" in dirpath else "V2_01_easy"
            gt = os.path.join(root, "groundtruth", f"{seq}.txt")
        out += [(gt, os.path.join(dirpath, e)) for e in ests]
    return out


def test_real_euroc_estimates_are_evo(capsys, real_dir):
    pairs = euroc_pairs(real_dir)
    assert len(pairs) == 16
    for gt, est in pairs:
        for kind, align in (("ape", "se3"), ("rpe", None)):
            ev = evo_stats(gt, est, kind, align=align)
            x, _ = xrlab_stats(capsys, gt, est, kind, align=align)
            assert_same(x, ev, f"{kind} {est}")


def test_real_euroc_estimate_with_repeated_stamps(capsys, real_dir, tmp_path):
    """The real files have no repeated stamp; four are written into a real estimate (each row
    takes its predecessor's stamp, keeping its own pose): evo keeps all rows, and so does xrlab."""
    gt = os.path.join(real_dir, EUROC, "groundtruth", "MH_01_easy.txt")
    src = os.path.join(real_dir, EUROC, "results/euroc_mono_stereo/laptop/vio_mono/laptop_vio_mono_MH_01",
                       "stamped_traj_estimate.txt")
    lines = open(src).read().splitlines()
    data = [k for k, s in enumerate(lines) if s and not s.startswith("#")]
    for k in (data[100], data[900], data[1700], data[2500]):
        prev = lines[k - 1].split(" ")
        lines[k] = " ".join([prev[0], *lines[k].split(" ")[1:]])
    est = tmp_path / "stamped_traj_estimate_repeated.txt"
    est.write_text("\n".join(lines) + "\n")
    for kind, align in (("ape", "se3"), ("ape", None), ("rpe", None)):
        ev = evo_stats(gt, est, kind, align=align)
        x, err = xrlab_stats(capsys, gt, est, kind, align=align)
        assert_same(x, ev, f"{kind} {align}")
        assert "repeated_timestamp_kept: 4" in err
    x, _ = xrlab_stats(capsys, gt, est, "ape", extra=("--stamps", "sort"))
    assert x["n"] == ev["n"] + 1 - 4  # rpe n = pairs - 1; the sorted read drops the four repeats


# ------------------------------------------------------------------------- association, index level
@settings(max_examples=200, deadline=None, derandomize=True)
@given(long_k=st.lists(st.integers(0, 40), min_size=1, max_size=60),
       short_k=st.lists(st.integers(-4, 84), min_size=1, max_size=40),
       max_diff=st.sampled_from([0.0, 0.0025, 0.005, 0.01, 0.03]), offset=st.sampled_from([0.0, 0.0025, -0.01]))
def test_nearest_indices_is_evo_on_any_order(long_k, short_k, max_diff, offset):
    """Unsorted and repeated stamps on both sides, ties included (stamps on a 5 ms grid, queries
    on a 2.5 ms grid): the index pairs equal evo's matching_time_indices (linear search when the
    long side is unsorted, binary search when it is sorted)."""
    from xrlab.core.associate import nearest_indices

    t_long = 100 + np.array(long_k) * 0.005
    t_short = 100 + np.array(short_k) * 0.0025
    logging.getLogger("evo").setLevel(logging.ERROR)
    ev_s, ev_l = evo_sync.matching_time_indices(t_short, t_long, max_diff, offset)
    xs, xl = nearest_indices(t_short, t_long + offset, max_diff=max_diff)
    assert xs.tolist() == ev_s and xl.tolist() == ev_l


# ------------------------------------------------------------------------- the readers' time_order
def test_time_order_policies_in_the_readers(tmp_path):
    from xrlab import io
    from xrlab.errors import FormatError, XrlabError
    from xrlab.core.trajectory import FILE_ORDER_KEY, REPEATED_TIMESTAMPS_KEY

    gt = tmp_path / "gt.csv"
    gt.write_text("#timestamp,px,py,pz,qw,qx,qy,qz\n" + "".join(
        f"{ns},{k},0,0,1,0,0,0\n" for k, ns in enumerate([10, 20, 20, 40, 30, 50])))
    tr, rep = io.read_with_report(gt, "euroc", time_order="file")
    assert tr.positions[:, 0].tolist() == [0, 1, 2, 3, 4, 5] and tr.meta[FILE_ORDER_KEY]
    assert rep.repaired == {"repeated_timestamp_kept": 1, "unsorted_kept": 1} and rep.refused == {}
    with pytest.raises(XrlabError, match="file order"):
        tr.interpolate([25e-9])
    tr, rep = io.read_with_report(gt, "euroc")
    assert tr.positions[:, 0].tolist() == [0, 1, 4, 3, 5] and rep.refused == {"duplicate_timestamp": 1}
    with pytest.raises(FormatError, match="repeats an earlier timestamp") as ei:
        io.read(gt, "euroc", time_order="raise")
    assert ei.value.line == 4
    rep_only = tmp_path / "rep.txt"
    rep_only.write_text("0 0 0 0 0 0 0 1\n1 1 0 0 0 0 0 1\n1 2 0 0 0 0 0 1\n")
    tr = io.read(rep_only, "tum", time_order="file")
    assert tr.meta[REPEATED_TIMESTAMPS_KEY] and FILE_ORDER_KEY not in tr.meta and len(tr) == 3
    assert FILE_ORDER_KEY not in io.read(rep_only, "tum").meta
    with pytest.raises(XrlabError, match="time_order must be one of"):
        io.read(rep_only, "tum", time_order="bogus")
