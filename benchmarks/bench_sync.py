"""Benchmark: clock offsets, protocol (through an impaired relay) and data-driven.

    python benchmarks/bench_sync.py [--quick] [--check] [--out benchmarks/results/bench_sync.md]

Tables:

1. **Protocol accuracy**: the NTP-style exchange (lowest-delay median) against the authors'
   stream (last-half mean, AVP; mean of all, Unity) through :class:`xrlab.netsync.relay.UdpRelay`
   on loopback, for several path impairments, over several seeds. Error = estimate - truth
   (ms; ``t_reference = t_device + offset``). The README prints this table's loopback figures
   (measured once: they grow with the machine's load) beside the simulated exchange that
   ``tests/test_readme_sync_claims.py`` holds. ``--check`` exits 1 when a run contradicts
   what load cannot change (:func:`check_protocol`).
2. **Server throughput**: NTP-style requests answered per second on loopback (one client
   sending back-to-back).
3. **Data-driven offset**: :func:`xrlab.core.offset.estimate_time_offset` on synthetic
   100 Hz vs 72 Hz trajectories of growing length: wall time and error, with and without the
   rotation-fit refinement.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from xrlab.core.offset import estimate_time_offset
from xrlab.netsync.protocol import StreamConfig, SyncClient, SyncServer
from xrlab.netsync.relay import PathImpairment, UdpRelay
from xrlab.core.trajectory import Trajectory


def protocol_table(seeds, n_ntp=300, raw=None):
    cases = [
        ("5 ms each way, +-3 ms, 10 % loss", dict(delay=0.005, jitter=0.003, loss=0.1), dict(delay=0.005, jitter=0.003, loss=0.1)),
        ("5 ms each way, no jitter", dict(delay=0.005), dict(delay=0.005)),
        ("2 ms up / 8 ms down", dict(delay=0.002, jitter=0.0005), dict(delay=0.008, jitter=0.0005)),
        ("12 ms each way, +-10 ms, 20 % loss, 10 % reorder", dict(delay=0.012, jitter=0.01, loss=0.2, reorder=0.1),
         dict(delay=0.012, jitter=0.01, loss=0.2, reorder=0.1)),
    ]
    rows = []
    true = 7.5
    clock = lambda: time.time() - true  # noqa: E731
    for label, up, down in cases:
        errs = {"ntp": [], "avp": [], "unity": []}
        rtts = []
        for seed in seeds:
            with SyncServer(port=0, stream=StreamConfig(reply_to="source", duration_s=2.0, interval_s=0.05),
                            logger_address=None) as srv, \
                    UdpRelay(srv.address, up=PathImpairment(**up), down=PathImpairment(**down), seed=seed) as rel:
                with SyncClient(rel.address, clock=clock, name="bench") as c:
                    e = c.ntp_sync(n=n_ntp, interval=0.005, k=6, timeout=0.5)
                    errs["ntp"].append(e.offset_s - true)
                    rtts.append(e.rtt_s)
                    a = c.authors_sync(averaging="last_half")
                    errs["avp"].append(a.offset_s - true)
                    diffs = a.details["diffs_s"]
                    errs["unity"].append(float(np.mean(diffs)) - true)
        if raw is not None:
            raw[label] = {k: np.array(v) for k, v in errs.items()}
        f = lambda v: f"{np.mean(v) * 1e3:+.3f} (max abs {np.max(np.abs(v)) * 1e3:.3f})"  # noqa: E731
        rows.append((label, f(errs["ntp"]), f(errs["avp"]), f(errs["unity"]), f"{np.median(rtts) * 1e3:.2f}"))
    return rows


def check_protocol(raw):
    """What scheduling latency on a loaded machine does not change; returns the failures.

    On average over the seeds (as the table prints): the NTP-style exchange within 0.5 ms of its
    theory (0 on the symmetric paths, half the asymmetry, -3 ms, on the 2 / 8 ms path), and the
    authors' stream off by at least its downlink delay (5 / 8 ms) less 0.5 ms (latency only adds
    delay). Single seeds on a busy machine stray further (seen: 1.1 ms on the asymmetric path at
    a load average of 7.5 on 2 CPUs).
    """
    fails = []
    theory = {"5 ms each way, +-3 ms, 10 % loss": (0.0, 5.0), "5 ms each way, no jitter": (0.0, 5.0),
              "2 ms up / 8 ms down": (-3.0, 8.0)}
    for label, (ntp_ms, down_ms) in theory.items():
        mean = raw[label]["ntp"].mean() * 1e3
        if abs(mean - ntp_ms) > 0.5:
            fails.append(f"{label}: NTP-style mean error {mean:+.3f} ms, more than 0.5 ms from {ntp_ms:+.1f} ms")
        for who in ("avp", "unity"):
            mean = raw[label][who].mean() * 1e3
            if mean > -(down_ms - 0.5):
                fails.append(f"{label}: authors' {who} error {mean:+.3f} ms, less than the {down_ms:.0f} ms downlink")
    return fails


def throughput(n=5000):
    with SyncServer(port=0, logger_address=None) as srv, SyncClient(srv.address) as c:
        t0 = time.perf_counter()
        e = c.ntp_sync(n=n, interval=0.0, k=8, timeout=0.5)
        dt = time.perf_counter() - t0
        return n, e.details["received"], dt, e.details["received"] / dt


def synthetic_pair(duration, offset, seed=0):
    rng = np.random.default_rng(seed)
    f = rng.uniform(0.05, 0.8, (3, 6))
    a = rng.uniform(0.2, 1.0, (3, 6)) * 0.25
    ph = rng.uniform(0, 2 * np.pi, (3, 6))

    def rot(t):
        return Rotation.from_rotvec(np.stack([(a[i] * np.sin(2 * np.pi * f[i] * t[:, None] + ph[i])).sum(1)
                                              for i in range(3)], 1))

    tr = np.arange(0, duration, 0.01)
    td = np.sort(np.arange(0.5, duration - 0.5, 1 / 72) + rng.uniform(-0.002, 0.002, int(np.ceil((duration - 1) * 72))))
    X = Rotation.from_rotvec([0.3, -1.2, 0.5])
    noise = Rotation.from_rotvec(rng.normal(0, 0.002, (len(td), 3)))
    ref = Trajectory(tr + 1.7e9, np.zeros((len(tr), 3)), rot(tr).as_quat())
    dev = Trajectory(td - offset + 1.7e9, np.zeros((len(td), 3)), (rot(td) * X * noise).as_quat())
    return ref, dev


def offset_table(durations):
    rows = []
    for d in durations:
        ref, dev = synthetic_pair(d, 3.21)
        for refine in (False, True):
            t0 = time.perf_counter()
            r = estimate_time_offset(ref, dev, refine=refine)
            dt = time.perf_counter() - t0
            rows.append((f"{d:.0f} s", len(ref), len(dev), "yes" if refine else "no", f"{dt:.2f}",
                         f"{(r.offset_s - 3.21) * 1e3:+.4f}", f"{r.uncertainty_s * 1e3:.4f}"))
    return rows


def table(header, rows):
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer seeds and shorter runs")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--check", action="store_true", help="exit 1 when the protocol table contradicts the README's "
                    "claims that load cannot change (see check_protocol)")
    args = ap.parse_args()
    seeds = [1, 2] if args.quick else [1, 2, 3, 4, 5]
    durations = [60, 600] if args.quick else [60, 600, 3600]
    # the loopback figures grow with the load (thread wake-up latency adds to every delay): say it
    load = ", ".join(f"{v:.1f}" for v in os.getloadavg())
    parts = [f"# bench_sync ({platform.node()}, {platform.processor() or platform.machine()}, "
             f"Python {platform.python_version()}; load average {load} at the start, {os.cpu_count()} CPUs)", ""]
    raw = {}
    parts += ["## Protocol offset error through the relay (ms; mean over seeds, max abs)", "",
              table(["path", "NTP-style lowest-delay median", "authors' AVP (last half)",
                     "authors' Unity (all)", "median RTT ms"], protocol_table(seeds, raw=raw)), ""]
    n, got, dt, rate = throughput(2000 if args.quick else 5000)
    parts += ["## Server throughput (loopback, one client back-to-back)", "",
              table(["requests", "replies", "seconds", "replies/s"], [(n, got, f"{dt:.2f}", f"{rate:.0f}")]), ""]
    parts += ["## estimate_time_offset, 100 Hz vs 72 Hz synthetic (true offset 3.21 s + epoch)", "",
              table(["duration", "n ref", "n dev", "refine", "seconds", "error ms", "uncertainty ms"],
                    offset_table(durations)), ""]
    text = "\n".join(parts)
    print(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text + "\n")
    if args.check:
        fails = check_protocol(raw)
        print("check: " + ("; ".join(fails) if fails else "the protocol table agrees with the README's claims"))
        return 1 if fails else 0
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
