"""Benchmark: xrlab against evo 1.38.1 on one synthetic 30-minute XR recording.

    python benchmarks/bench_vs_evo.py                  # full size (a few minutes: evo is slow)
    python benchmarks/bench_vs_evo.py --quick          # 1/10 of the poses, a smoke run
    python benchmarks/bench_vs_evo.py --scaling-only   # only the scaling table (no evo)
    python benchmarks/bench_vs_evo.py --check          # exit 1 when a floor below fails

Data: a head-motion trajectory (walking in a 4 m room, head bob, looking around) sampled as
a reference at 100 Hz for 32 min (192,000 poses, mocap-like 0.2 mm noise) and as an estimate
at 96 Hz for 30 min (172,800 poses, on the same clock with 1 ms jitter, 2 mm / 0.2 deg noise,
a slow drift, in another world frame), as in the issue.

Steps, each run by both tools on the same arrays and in the CLI's order (every step starts
from the previous step's output of the same tool):

1. association (nearest time, 0.01 s);
2. SE(3) alignment (Umeyama + applying it to every pose); xrlab also with its mirror check;
3. APE, translation;
4. RPE, 0.1 m, all pairs, point distance (the paper's setting) -- evo's search is O(N^2): the
   script first times evo on two prefixes, and if the predicted full run exceeds
   ``--evo-limit`` seconds it extrapolates with the measured exponent and says so;
5. RPE, 1 frame, translation;
6. (extra) RPE, 10 deg, all pairs, on a 2,000-pose prefix small enough for evo's O(N^2)
   angle search, and by xrlab on 20,000 poses (evo's time there extrapolated, and said so).

Time: best of up to 3 runs (1 run for steps slower than 2 s). Memory: the peak of
``tracemalloc`` (numpy's allocations included) above the level at the start of the step, in
a second, separate pass so that tracing does not distort the times. The table is printed and
written to ``benchmarks/results/bench_vs_evo.md``; it also says whether xrlab's association
chose the same pose pairs as evo's.

Scaling (``benchmarks/results/bench_scaling.md``): xrlab's path alone (association, SE(3)
alignment with the mirror check, APE, RPE 0.1 m all pairs) on N = 100k, 1M and 4M poses per
trajectory, each N in fresh subprocesses: step times, CPU time, and the peak RSS above the
inputs (the kernel's VmHWM, reset once the inputs are built), in bytes per pose.

``--check`` floors: xrlab faster than evo and lighter in every row both ran; association pairs
identical to evo's and at least 10x faster; the path's CPU time growing no faster than N log N
between the two largest sizes; peak at most 350 bytes per pose at the largest.
"""

from __future__ import annotations

import argparse
import copy
import datetime
import gc
import math
import os
import platform
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from xrlab.core import metrics as xm
from xrlab.core.align import align
from xrlab.core.associate import associate
from xrlab.core.trajectory import Trajectory

import evo
from evo.core import metrics as evo_metrics
from evo.core import sync as evo_sync
from evo.core.metrics import PoseRelation, Unit
from evo.core.trajectory import PoseTrajectory3D


# ------------------------------------------------------------------------------------ data
_MOTION_BLOCK = 1 << 18


class HeadMotion:
    """A smooth, random head motion, evaluated at any times (s)."""

    def __init__(self, seed):
        rng = np.random.default_rng(seed)
        self.fp = rng.uniform(0.003, 0.08, (3, 6))       # Hz, room walking
        self.ap = rng.uniform(0.1, 0.6, (3, 6)) / np.arange(1, 7)
        self.php = rng.uniform(0, 2 * np.pi, (3, 6))
        self.fr = rng.uniform(0.005, 0.3, (3, 5))        # Hz, looking around
        self.ar = np.array([[2.0], [0.35], [0.1]]) * rng.uniform(0.3, 1.0, (3, 5)) / np.arange(1, 6)
        self.phr = rng.uniform(0, 2 * np.pi, (3, 5))

    def __call__(self, t):
        t = np.asarray(t, float)
        if len(t) > _MOTION_BLOCK:  # row-wise, so blocks give the same values with bounded temporaries
            parts = [self(t[s:s + _MOTION_BLOCK]) for s in range(0, len(t), _MOTION_BLOCK)]
            return np.concatenate([a for a, _ in parts]), np.concatenate([b for _, b in parts])
        p = np.einsum("ak,nak->na", self.ap, np.sin(2 * np.pi * self.fp[None] * t[:, None, None] + self.php[None]))
        p[:, 0] = np.clip(p[:, 0], -2, 2)
        p[:, 1] = np.clip(p[:, 1], -2, 2)
        p[:, 2] = 1.65 + 0.1 * p[:, 2] + 0.01 * np.sin(2 * np.pi * 1.8 * t)   # standing height, bob
        ang = np.einsum("ak,nak->na", self.ar, np.sin(2 * np.pi * self.fr[None] * t[:, None, None] + self.phr[None]))
        # yaw about z (up), pitch, roll
        q = Rotation.from_euler("zyx", ang).as_quat()
        return p, q


def make_recording(n_ref, n_est, seed=0):
    rng = np.random.default_rng(seed)
    motion = HeadMotion(seed)
    t_ref = np.arange(n_ref) / 100.0 + rng.uniform(-2e-4, 2e-4, n_ref)
    p_ref, q_ref = motion(t_ref)
    p_ref = p_ref + rng.normal(0, 2e-4, p_ref.shape)
    t0 = 60.0 * (n_ref / 192_000)
    t_est = t0 + np.arange(n_est) / 96.0 + rng.uniform(-1e-3, 1e-3, n_est)
    p_est, q_est = motion(t_est)
    drift = np.cumsum(rng.normal(0, 1e-5, (n_est, 3)), axis=0)
    p_est = p_est + drift + rng.normal(0, 2e-3, p_est.shape)
    q_est = (Rotation.from_quat(q_est) * Rotation.from_rotvec(rng.normal(0, np.deg2rad(0.2), (n_est, 3)))).as_quat()
    ref = Trajectory(t_ref, p_ref, q_ref, name="mocap", frame="vicon")
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("zyx", [1.1, 0.02, -0.01]).as_matrix()
    T[:3, 3] = [0.7, -1.3, 0.2]
    est = Trajectory(t_est, p_est, q_est, name="hmd", frame="vicon").transform(T)
    return ref, est


def to_evo(tr):
    return PoseTrajectory3D(np.array(tr.positions), np.roll(tr.orientations, 1, axis=1), np.array(tr.timestamps))


# ------------------------------------------------------------------------------------ timing
def timed(fn, repeat=3):
    """(best seconds, result) over up to ``repeat`` runs (one run if the first takes > 2 s)."""
    best, out = math.inf, None
    for k in range(repeat):
        gc.collect()
        t = time.perf_counter()
        out = fn()
        dt = time.perf_counter() - t
        best = min(best, dt)
        if dt > 2.0:
            break
    return best, out


def peak_mb(fn):
    """Peak traced memory above the level at the start (MB), and the result."""
    gc.collect()
    tracemalloc.start()
    base = tracemalloc.get_traced_memory()[0]
    tracemalloc.reset_peak()
    out = fn()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return (peak - base) / 2**20, out


class Quiet:
    """Silence evo's progress printing (it writes percentages to stdout)."""

    def __enter__(self):
        self._fd = os.dup(1)
        self._null = os.open(os.devnull, os.O_WRONLY)
        sys.stdout.flush()
        os.dup2(self._null, 1)
        return self

    def __exit__(self, *exc):
        sys.stdout.flush()
        os.dup2(self._fd, 1)
        os.close(self._null)
        os.close(self._fd)


# ------------------------------------------------------------------------------------ steps
def xr_steps():
    def assoc(s):
        return associate(s["ref"], s["est"], max_diff=0.01)

    def al(s):
        return align(s["r"], s["e"], method="se3", check_handedness=False)[0]

    def al_checked(s):
        return align(s["r"], s["e"], method="se3")[0]

    return {
        "association": assoc,
        "se3": al,
        "se3_checked": al_checked,
        "ape": lambda s: xm.ape(s["r"], s["ea"], relation="trans"),
        "rpe_m": lambda s: xm.rpe(s["r"], s["ea"], delta=0.1, delta_unit="m", all_pairs=True, relation="point_distance"),
        "rpe_f": lambda s: xm.rpe(s["r"], s["ea"], delta=1, delta_unit="f", relation="trans"),
    }


def evo_rpe(a, b, rel, delta, unit, all_pairs):
    m = evo_metrics.RPE(rel, delta, unit, 0.1, all_pairs)
    with Quiet():
        m.process_data((a, b))
    return m


def evo_steps():
    def assoc(s):
        return evo_sync.associate_trajectories(s["ref"], s["est"], max_diff=0.01)

    def al(s):
        b = s["e_copy"]()
        b.align(s["r"])
        return b

    def ape(s):
        m = evo_metrics.APE(PoseRelation.translation_part)
        m.process_data((s["r"], s["ea"]))
        return m

    return {
        "association": assoc,
        "se3": al,
        "ape": ape,
        "rpe_m": lambda s: evo_rpe(s["r"], s["ea"], PoseRelation.point_distance, 0.1, Unit.meters, True),
        "rpe_f": lambda s: evo_rpe(s["r"], s["ea"], PoseRelation.translation_part, 1, Unit.frames, False),
    }


def evo_prefix(s, n):
    a, b = copy.deepcopy(s["r"]), copy.deepcopy(s["ea"])
    a.reduce_to_ids(np.arange(n))
    b.reduce_to_ids(np.arange(n))
    _ = b.poses_se3  # computed (and cached) in the full pipeline by the alignment step
    return {"r": a, "ea": b}


def run_tool(tool, ref, est, measure_memory, evo_limit, log):
    """Time (or measure the memory of) every step of one tool. Returns {step: (value, note)}."""
    steps = xr_steps() if tool == "xrlab" else evo_steps()
    s = {"ref": ref, "est": est} if tool == "xrlab" else {"ref": to_evo(ref), "est": to_evo(est)}
    out = {}
    measure = peak_mb if measure_memory else timed

    def do(name, fn):
        val, res = measure(lambda: fn(s))
        out[name] = (val, "")
        log(f"  {tool:<5} {name:<12} {'%.1f MB' % val if measure_memory else '%.4f s' % val}")
        return res

    s["r"], s["e"] = do("association", steps["association"])
    if tool == "evo":
        s["e_copy"] = lambda: copy.deepcopy(s["e"])
        s["ea"] = do("se3", steps["se3"])
    else:
        s["ea"] = do("se3", steps["se3"])
        do("se3_checked", steps["se3_checked"])
    do("ape", steps["ape"])
    if tool == "evo":
        n = len(s["r"].timestamps)
        # O(N^2): predict from two prefixes before committing to the full run
        n1, n2 = min(n, 10_000), min(n, 20_000)
        t1 = timed(lambda: steps["rpe_m"](evo_prefix(s, n1)), 1)[0] if n1 < n else None
        t2 = timed(lambda: steps["rpe_m"](evo_prefix(s, n2)), 1)[0] if n2 < n else None
        if t1 and t2:
            expo = max(1.0, min(2.0, math.log(t2 / t1) / math.log(n2 / n1)))
            pred = t2 * (n / n2) ** expo
            log(f"  evo   rpe_m prefix {n1}: {t1:.2f} s, {n2}: {t2:.2f} s -> exponent {expo:.2f}, "
                f"predicted {pred:.0f} s for {n}")
            if pred > evo_limit:
                pre = evo_prefix(s, n2)
                val = peak_mb(lambda: steps["rpe_m"](pre))[0] if measure_memory else pred
                note = (f"evo not run on all {n} poses: {'memory of' if measure_memory else 'time extrapolated from'} "
                        f"the {n2}-pose prefix{'' if measure_memory else f' with measured exponent {expo:.2f}'}")
                out["rpe_m"] = (val, note)
                log(f"  evo   rpe_m        {val:.1f} ({note})")
            else:
                do("rpe_m", steps["rpe_m"])
        else:
            do("rpe_m", steps["rpe_m"])
    else:
        do("rpe_m", steps["rpe_m"])
    do("rpe_f", steps["rpe_f"])
    return out, s


def angle_rows(s_xr, s_evo, n_small, n_large, measure_memory, log):
    """RPE 10 deg all pairs (translation) on prefixes of the associated, aligned poses.

    Returns rows ``(n, xrlab value, evo value or None, n_pairs, note)``: on ``n_small`` poses
    both tools run (evo also on ``n_small // 2`` to measure its exponent); on ``n_large`` only
    xrlab runs and evo's time is extrapolated with that exponent.
    """
    measure = peak_mb if measure_memory else timed

    def xr(n):
        return measure(lambda: xm.rpe(s_xr["r"][:n], s_xr["ea"][:n], delta=10.0, delta_unit="deg", all_pairs=True))

    def ev(n):
        pre = evo_prefix(s_evo, n)
        return measure(lambda: evo_rpe(pre["r"], pre["ea"], PoseRelation.translation_part, 10.0, Unit.degrees, True))

    rows = []
    vx, res = xr(n_small)
    ve, m = ev(n_small)
    if len(m.error) != len(res.errors):
        raise SystemExit(f"10 deg all pairs: evo found {len(m.error)} pairs, xrlab {len(res.errors)}")
    rows.append((n_small, vx, ve, len(res.errors), ""))
    u = "MB" if measure_memory else "s"
    log(f"  10 deg all pairs, {n_small} poses: xrlab {vx:.4f} {u}, evo {ve:.4f} {u} ({len(res.errors)} pairs, same count)")
    vx, res = xr(n_large)
    if measure_memory:
        rows.append((n_large, vx, None, len(res.errors), ""))
    else:
        t_half = ev(n_small // 2)[0]
        expo = max(1.0, min(2.0, math.log(ve / t_half) / math.log(2.0)))
        pred = ve * (n_large / n_small) ** expo
        note = (f"evo not run on {n_large} poses: time extrapolated from its {n_small // 2}- and "
                f"{n_small}-pose runs ({t_half:.2f} s, {ve:.2f} s; exponent {expo:.2f})")
        rows.append((n_large, vx, pred, len(res.errors), note))
        log(f"  10 deg all pairs, {n_large} poses: xrlab {vx:.4f}; {note}: {pred:.0f} s")
    return rows


# ------------------------------------------------------------------------------------ scaling
RESULTS = Path(__file__).parent / "results"
#: --check: smallest accepted speed-up over evo per row (issue 11: association >= 10x)
SPEEDUP_FLOORS = {"association": 10.0}
SCALING_SIZES = (100_000, 1_000_000, 4_000_000)
SCALING_STEPS = ("associate", "align", "ape", "rpe")
PEAK_BUDGET = 350.0  # bytes per pose at the largest size (issue 11)
SCALING_RUNS = 3  # runs of the whole path per size (best time; memory from the first)
MMAP_THRESHOLD = 1 << 16  # bytes: MALLOC_MMAP_THRESHOLD_ of the scaling subprocesses


def xr_path(ref, est, step_peaks=None):
    """xrlab's CLI path on one pair, each step timed once: nearest-time association (0.01 s),
    SE(3) alignment with the mirror check (``align``'s default, as ``xrlab ape -a se3``), APE
    translation, RPE 0.1 m all pairs point distance. Returns ``({step: seconds}, state)``; the
    state holds every step's output, as a caller keeps them. ``step_peaks`` (a dict) receives
    each step's peak RSS (bytes, above the RSS at the start of the path)."""
    steps, s, times = xr_steps(), {"ref": ref, "est": est}, {}
    base = _reset_rss_peak() if step_peaks is not None else None
    for name, key, out in (("associate", "association", ("r", "e")), ("align", "se3_checked", ("ea",)),
                           ("ape", "ape", ("ape",)), ("rpe", "rpe_m", ("rpe",))):
        if base is not None:
            _reset_rss_peak()
        t = time.perf_counter()
        res = steps[key](s)
        times[name] = time.perf_counter() - t
        if base is not None:
            step_peaks[name] = 1024 * _rss_kib("VmHWM") - base
        s.update(zip(out, res) if len(out) > 1 else [(out[0], res)])
    return times, s


def _rss_kib(field):
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(field + ":"):
                return int(line.split()[1])
    raise OSError(f"/proc/self/status has no {field}")


def _reset_rss_peak():
    """Reset the kernel's peak-RSS counter (VmHWM) to the current RSS (Linux >= 4.0); return
    the current RSS in bytes."""
    with open("/proc/self/clear_refs", "w") as f:
        f.write("5")
    return 1024 * _rss_kib("VmRSS")


def scaling_child(n):
    """One size in this (fresh) process: print a JSON line with the best step times and CPU time
    over :data:`SCALING_RUNS` runs of the whole path, and the first run's peak RSS above the RSS
    with the inputs built."""
    import json

    w_ref, w_est = make_recording(2000, 2000, seed=1)
    xr_path(w_ref, w_est)  # imports and first-call costs, not measured
    del w_ref, w_est
    ref, est = make_recording(n, n)
    gc.collect()
    base = _reset_rss_peak()
    best, peak, out = None, None, {}
    step_peaks = {}
    for k in range(SCALING_RUNS):
        cpu = os.times()
        times, s = xr_path(ref, est, step_peaks if peak is None else None)
        end = os.times()
        cpu = end.user + end.system - cpu.user - cpu.system
        if peak is None:
            peak = max(step_peaks.values())
            out = {"n": n, "pairs": len(s["r"]), "rpe_pairs": len(s["rpe"].errors), "step_peaks": step_peaks}
        del s
        gc.collect()
        times["total"] = sum(times.values())
        times["cpu"] = cpu
        best = times if best is None else {key: min(best[key], v) for key, v in times.items()}
    out.update(times=best, runs=SCALING_RUNS, peak_bytes=peak, base_bytes=base,
               input_bytes=int(sum(a.nbytes for tr in (ref, est)
                                   for a in (tr.timestamps, tr.positions, tr.orientations))))
    print(json.dumps(out), flush=True)


def _child(n, env):
    import json
    import subprocess

    proc = subprocess.run([sys.executable, __file__, "--scaling-child", str(n)], capture_output=True, text=True,
                          env=env)
    if proc.returncode:
        raise SystemExit(f"scaling run for N={n} failed:\n{proc.stderr}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def run_scaling(sizes, log):
    """Each size in two fresh subprocesses (so that one size's memory never counts for another):
    one with glibc's default allocator (``times``: what a user gets) and one where every
    allocation of :data:`MMAP_THRESHOLD` bytes or more gets its own pages, returned when freed
    (``MALLOC_MMAP_THRESHOLD_``): there RSS follows the live memory at every N, and the
    allocator works the same way at every N (``peak_bytes``, ``fixed``: its times)."""
    rows = []
    for n in sizes:
        row = _child(n, dict(os.environ))
        fixed = _child(n, {**os.environ, "MALLOC_MMAP_THRESHOLD_": str(MMAP_THRESHOLD)})
        row.update(peak_bytes=fixed["peak_bytes"], step_peaks=fixed["step_peaks"], fixed=fixed["times"])
        log(f"  N={n}: " + ", ".join(f"{k} {v:.3f} s" for k, v in row["times"].items())
            + f"; fixed mmap threshold: cpu {row['fixed']['cpu']:.3f} s, peak {row['peak_bytes'] / 2**20:.0f} MB = "
            f"{row['peak_bytes'] / n:.0f} B/pose (peak per step "
            + ", ".join(f"{k} {v / n:.0f}" for k, v in row["step_peaks"].items()) + " B/pose)")
        rows.append(row)
    return rows


def _nlogn(n):
    return n * math.log(n)


#: the growth check's allowance over N log N between the two largest sizes: repeated runs of the
#: same code on this 2-core machine gave 0.86 (under load) to 1.02 (idle), and a 4M-pose working
#: set is far beyond the caches. 1.10 still fails growth like N^1.15 or worse (ratio >= 1.11 from
#: 1M to 4M; the path before issue 11, 1.5 s -> 9.0 s, had 1.36).
GROWTH_TOLERANCE = 1.10


def _growth(a, b, key, times="times"):
    """``(T(N2) / T(N1)) / (N2 ln N2 / (N1 ln N1))``: <= 1 when T grows no faster than N log N."""
    return (b[times][key] / a[times][key]) / (_nlogn(b["n"]) / _nlogn(a["n"]))


def scaling_checks(rows):
    """``(growth ratio, peak bytes per pose at the largest N, failures)``; the growth ratio
    (:func:`_growth`) is that of the path's CPU time between the two largest sizes with the
    allocator working the same way at both (the fixed mmap threshold; CPU time: less sensitive
    than wall time to the other jobs on a shared machine)."""
    rows = sorted(rows, key=lambda r: r["n"])
    fails = []
    ratio = None
    if len(rows) >= 2:
        ratio = _growth(rows[-2], rows[-1], "cpu", "fixed")
        if ratio > GROWTH_TOLERANCE:
            fails.append(f"CPU time grows faster than N log N from N={rows[-2]['n']} to {rows[-1]['n']} "
                         f"(ratio {ratio:.2f} > {GROWTH_TOLERANCE})")
    bpp = rows[-1]["peak_bytes"] / rows[-1]["n"]
    if bpp > PEAK_BUDGET:
        fails.append(f"peak {bpp:.0f} B/pose > {PEAK_BUDGET:.0f} at N={rows[-1]['n']}")
    return ratio, bpp, fails


def scaling_table(rows, cmd):
    rows = sorted(rows, key=lambda r: r["n"])
    ratio, bpp, fails = scaling_checks(rows)
    lines = [
        "# xrlab hot path: scaling with the number of poses",
        "",
        f"Command: `{cmd}`  ",
        f"Date: {datetime.datetime.now().isoformat(timespec='seconds')}; Python {platform.python_version()}, "
        f"numpy {np.__version__}; {platform.machine()}, {os.cpu_count()} CPUs (shared).  ",
        "Data: the synthetic head motion of `bench_vs_evo.md`, N poses per trajectory: reference N poses at "
        "100 Hz, estimate N poses at 96 Hz starting 60 s x N / 192,000 later (so part of it has no partner).  ",
        "Path (xrlab's CLI order, every step on the previous one's output, all outputs kept): nearest-time "
        "association (0.01 s), SE(3) alignment with the mirror check (`align`'s default), APE translation, "
        "RPE 0.1 m all pairs (point distance).",
        "",
        "| N poses per trajectory | pairs | associate [s] | align [s] | APE [s] | RPE 0.1 m all pairs [s] | "
        "total [s] | CPU [s] | CPU, fixed mmap threshold [s] | CPU fixed / (N ln N) [ns] | "
        "peak RSS above inputs [MB] | peak [bytes per pose] |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        t, f = r["times"], r["fixed"]
        lines.append(f"| {r['n']:,} | {r['pairs']:,} | " + " | ".join(f"{t[k]:.3f}" for k in SCALING_STEPS)
                     + f" | {t['total']:.3f} | {t['cpu']:.2f} | {f['cpu']:.2f} | {1e9 * f['cpu'] / _nlogn(r['n']):.1f} | "
                     f"{r['peak_bytes'] / 2**20:.0f} | {r['peak_bytes'] / r['n']:.0f} |")
    a = rows[-2] if len(rows) >= 2 else None
    lines += [""]
    if ratio is not None:
        b = rows[-1]
        lines.append(f"Growth from N = {a['n']:,} to {b['n']:,} (N ln N x{_nlogn(b['n']) / _nlogn(a['n']):.2f}): "
                     f"CPU time with the fixed mmap threshold x{b['fixed']['cpu'] / a['fixed']['cpu']:.2f}, ratio "
                     f"{ratio:.2f} ({'<= 1: no faster than N log N' if ratio <= 1 else f'N log N within the check allowance of {GROWTH_TOLERANCE}' if ratio <= GROWTH_TOLERANCE else '> allowance: faster than N log N'}); "
                     f"with glibc's default allocator: CPU time ratio {_growth(a, b, 'cpu'):.2f}, wall time ratio "
                     f"{_growth(a, b, 'total'):.2f} (between these sizes the large arrays cross its adaptive "
                     "32 MB mmap threshold: at 1M poses freed memory is reused, at 4M every large array gets "
                     "fresh, zeroed pages).  ")
    lines += [
        f"Peak at N = {rows[-1]['n']:,}: {bpp:.0f} bytes per pose ({'within' if bpp <= PEAK_BUDGET else 'above'} "
        f"the budget of {PEAK_BUDGET:.0f}).  ",
        "",
        f"Each N runs in two fresh subprocesses (`--scaling-child N`), one with glibc's default allocator (the "
        "step times, total and CPU columns) and one with a fixed mmap threshold (the CPU-fixed and memory "
        f"columns). Time: best of {SCALING_RUNS} runs of the whole path, per step (wall time) and for the path's "
        "CPU time (user + system, `os.times`); the growth check uses the CPU time with the fixed threshold, "
        "where the allocator works alike at every N and the other jobs of a shared machine disturb it less than "
        "wall time. Peak RSS: the kernel's "
        "peak resident set (VmHWM), reset through `/proc/self/clear_refs` once the inputs are built, minus the "
        "resident set at that moment, during the first run; so it counts everything the path allocates "
        "(numpy buffers, Python objects, library workspaces) and not the inputs "
        f"({rows[-1]['input_bytes'] / rows[-1]['n']:.0f} bytes per pose for both trajectories), measured with "
        f"`MALLOC_MMAP_THRESHOLD_={MMAP_THRESHOLD}` (glibc): every array of 64 KiB or more gets its own pages "
        "and returns them when freed, so RSS follows the live memory at every N (glibc's default threshold adapts "
        "up to 32 MB and lets the small sizes reuse freed memory unseen)."
        " Bytes per pose: that peak divided by N.",
    ]
    return "\n".join(lines), fails


# ------------------------------------------------------------------------------------ main
ROWS = [
    ("association", "association (nearest, 0.01 s)"),
    ("se3", "SE(3) alignment (Umeyama + apply)"),
    ("se3_checked", "  xrlab with its mirror check"),
    ("ape", "APE translation"),
    ("rpe_m", "RPE 0.1 m all pairs, point distance (paper)"),
    ("rpe_f", "RPE 1 frame, translation"),
]


def compare_with_evo(args, log):
    """The xrlab-vs-evo table at the README's sizes. Returns ``(table, failures of --check)``."""
    n_ref, n_est = (19_200, 17_280) if args.quick else (192_000, 172_800)
    n_angle = args.angle_prefix or (600 if args.quick else 2000)
    n_angle_large = 10 * n_angle
    cmd = "python benchmarks/bench_vs_evo.py" + (" --quick" if args.quick else "")
    log(f"# {cmd}: reference {n_ref} poses at 100 Hz, estimate {n_est} at 96 Hz")
    ref, est = make_recording(n_ref, n_est)

    # warm-up (imports, caches) on a small copy, not timed
    w_ref, w_est = make_recording(2000, 1800, seed=1)
    with Quiet():
        run_tool("xrlab", w_ref, w_est, False, args.evo_limit, lambda m: None)
        run_tool("evo", w_ref, w_est, False, args.evo_limit, lambda m: None)

    log("timing:")
    t_xr, s_xr = run_tool("xrlab", ref, est, False, args.evo_limit, log)
    t_evo, s_evo = run_tool("evo", ref, est, False, args.evo_limit, log)
    same = same_pairs(s_xr, s_evo)
    log(f"  association pairs identical to evo's: {same}")
    ang_t = angle_rows(s_xr, s_evo, n_angle, n_angle_large, False, log)
    m_xr = m_evo = ang_m = None
    if not args.no_memory:
        log("memory (tracemalloc):")
        m_xr, _ = run_tool("xrlab", ref, est, True, args.evo_limit, log)
        m_evo, _ = run_tool("evo", ref, est, True, args.evo_limit, log)
        ang_m = angle_rows(s_xr, s_evo, n_angle, n_angle_large, True, log)

    # ------------------------------------------------------------------ table
    n_pairs = len(s_xr["r"])
    lines = [
        f"# xrlab vs evo {evo.__version__}",
        "",
        f"Command: `{cmd}`  ",
        f"Date: {datetime.datetime.now().isoformat(timespec='seconds')}; Python {platform.python_version()}, "
        f"numpy {np.__version__}; {platform.machine()}, {os.cpu_count()} CPUs (shared).  ",
        f"Data: synthetic head motion, reference {n_ref} poses at 100 Hz, estimate {n_est} poses at 96 Hz; "
        f"{n_pairs} associated pairs, {'the same pose pairs as' if same else 'NOT the same pose pairs as'} evo's "
        "(checked: the matched timestamps, unique in each input, equal element for element).",
        "",
        "| step | xrlab time [s] | evo time [s] | speed-up | xrlab peak [MB] | evo peak [MB] |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    notes = []
    for key, label in ROWS:
        tx = t_xr.get(key, (None, ""))[0]
        src = "se3" if key == "se3_checked" else key
        te, note = t_evo.get(src, (None, ""))
        mx = m_xr.get(key, (None, ""))[0] if m_xr else None
        me = m_evo.get(src, (None, ""))[0] if m_evo else None
        mnote = m_evo.get(src, (None, ""))[1] if m_evo else ""
        star = ""
        if note or mnote:
            notes.append(f"{label.strip()}: {note or mnote}")
            star = f" [{len(notes)}]"
        f = lambda v, d: "-" if v is None else f"{v:.{d}f}"  # noqa: E731
        ratio = f"{te / tx:.1f}x" if (tx and te) else "-"
        lines.append(f"| {label} | {f(tx, 4)} | {f(te, 3)}{star} | {ratio} | {f(mx, 1)} | {f(me, 1)} |")
    for k, (n, vx, ve, npairs, note) in enumerate(ang_t):
        star = ""
        if note:
            notes.append(f"RPE 10 deg all pairs, {n} poses: {note}")
            star = f" [{len(notes)}]"
        mx = f"{ang_m[k][1]:.1f}" if ang_m else "-"
        me = f"{ang_m[k][2]:.1f}" if ang_m and ang_m[k][2] is not None else "-"
        lines.append(f"| RPE 10 deg all pairs, first {n} poses ({npairs} pairs) | {vx:.4f} | {ve:.3f}{star} | "
                     f"{ve / vx:.1f}x | {mx} | {me} |")
    lines.append("")
    for k, n in enumerate(notes, 1):
        lines.append(f"[{k}] {n}  ")
    lines += [
        "",
        "Time: best of up to 3 runs (1 run above 2 s). Peak: tracemalloc peak above the level at the start of the "
        "step (numpy buffers included), measured in a separate pass. Each step starts from the same tool's "
        "previous output (evo's alignment works on a deep copy made outside the timing). The mirror-check row "
        "is xrlab's default `align()` (it adds a handedness test evo does not do); the SE(3) row is the same "
        "Umeyama + apply work as evo's `align`.",
    ]
    table = "\n".join(lines)
    fails = []
    if not same:
        fails.append("association: xrlab's pairs differ from evo's")
    for key, label in ROWS:
        src = "se3" if key == "se3_checked" else key
        tx, te = t_xr.get(key, (None,))[0], t_evo.get(src, (None,))[0]
        if tx and te and tx >= te:
            fails.append(f"{label.strip()}: xrlab {tx:.4f} s >= evo {te:.4f} s")
        floor = SPEEDUP_FLOORS.get(key)
        if floor and tx and te and te / tx < floor:
            fails.append(f"{label.strip()}: {te / tx:.1f}x evo, below the floor of {floor:g}x")
        if m_xr and m_evo:
            mx, me = m_xr.get(key, (None,))[0], m_evo.get(src, (None,))[0]
            if mx is not None and me is not None and mx >= me:
                fails.append(f"{label.strip()}: xrlab peak {mx:.1f} MB >= evo {me:.1f} MB")
    for n, vx, ve, _, _ in ang_t:
        if ve is not None and vx >= ve:
            fails.append(f"RPE 10 deg all pairs, {n} poses: xrlab {vx:.4f} s >= evo {ve:.4f} s")
    return table, fails


def same_pairs(s_xr, s_evo):
    """Whether both tools' associations chose the same pose pairs: the matched timestamps (unique
    within each input, so equal timestamps are equal indices) equal element for element."""
    return all(np.array_equal(np.asarray(a.timestamps), np.asarray(b.timestamps))
               for a, b in ((s_xr["r"], s_evo["r"]), (s_xr["e"], s_evo["e"])))


def _write(text, path):
    print()
    print(text)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text + "\n")
    print(f"\nwritten to {out}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="1/10 of the poses (smoke run)")
    ap.add_argument("--evo-limit", type=float, default=600.0,
                    help="seconds: extrapolate evo's O(N^2) all-pairs search beyond this (default 600)")
    ap.add_argument("--angle-prefix", type=int, default=None,
                    help="poses for the 10 deg all-pairs row run by both tools (default 2000; xrlab also on 10x)")
    ap.add_argument("--no-memory", action="store_true", help="skip the tracemalloc pass")
    ap.add_argument("--out", default=str(RESULTS / "bench_vs_evo.md"))
    ap.add_argument("--check", action="store_true", help="exit 1 unless xrlab is faster than evo and uses less peak "
                    "memory in every row both ran (the README's claims), its association pairs are evo's and at "
                    f"least {SPEEDUP_FLOORS['association']:g}x faster, and the scaling run grows no faster than "
                    f"N log N and peaks within {PEAK_BUDGET:g} bytes per pose")
    ap.add_argument("--scaling-sizes", default=None,
                    help="comma-separated poses per trajectory for the scaling table (default "
                    f"{','.join(str(n) for n in SCALING_SIZES)}; with --quick 1/10 of them)")
    ap.add_argument("--no-scaling", action="store_true", help="skip the scaling table")
    ap.add_argument("--scaling-only", action="store_true", help="only the scaling table (no evo runs)")
    ap.add_argument("--scaling-out", default=str(RESULTS / "bench_scaling.md"))
    ap.add_argument("--scaling-child", type=int, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.scaling_child:
        scaling_child(args.scaling_child)
        return 0
    log = lambda m: print(m, flush=True)  # noqa: E731
    fails = []
    if not args.scaling_only:
        table, f = compare_with_evo(args, log)
        _write(table, args.out)
        fails += f
    if not args.no_scaling:
        sizes = ([int(x) for x in args.scaling_sizes.split(",")] if args.scaling_sizes
                 else [n // 10 if args.quick else n for n in SCALING_SIZES])
        cmd = "python benchmarks/bench_vs_evo.py" + (" --quick" if args.quick else "") + \
            (" --scaling-only" if args.scaling_only else "") + \
            (f" --scaling-sizes {args.scaling_sizes}" if args.scaling_sizes else "")
        log("scaling (each size in a fresh process):")
        table, f = scaling_table(run_scaling(sizes, log), cmd)
        _write(table, args.scaling_out)
        fails += f
    if args.check:
        print("check: " + ("; ".join(fails) if fails else "every floor holds"))
        return 1 if fails else 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
