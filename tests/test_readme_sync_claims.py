"""The README's clock-offset accuracy claims (the Speed table's two sync rows), reproduced
deterministically and held to their printed digits.

``benchmarks/bench_sync.py`` measures them through the real loopback relay, where the threads'
wake-up latency adds to the configured delays and grows with the machine's load (its
``--check`` holds what that cannot change). Here the same exchanges run on the relay's own
impairment model, without sockets or scheduling: each datagram dropped with ``loss``, delayed by
``delay + U(-jitter, jitter)`` (:class:`xrlab.netsync.relay.PathImpairment`, drawn like
``UdpRelay._schedule``), 300 NTP-style exchanges 5 ms apart scored by xrlab's own
:func:`~xrlab.netsync.protocol.ntp_offsets` and :func:`~xrlab.netsync.protocol.offset_lowest_delay`
(``k=6``, as the benchmark), and the authors' 2 s stream at 20 Hz averaged by
:func:`~xrlab.netsync.protocol.offset_last_half_mean` (AVP) and
:func:`~xrlab.netsync.protocol.offset_mean` (Unity), over the benchmark's seeds 1-5.

Measured: symmetric path, NTP-style errors -0.231 .. +0.133 ms (max abs 0.231), authors'
-4.61 .. -5.39 ms; asymmetric path (2 ms up, 8 ms down), NTP-style -2.978 .. -3.018 ms, authors'
-7.90 .. -8.05 ms. The README's digits (0.005 ms, 0.05 ms) are the tolerance: any change of the
estimators' selection or averaging moves them.
"""

import re

import numpy as np

from xrlab.netsync import protocol as P
from xrlab.netsync.relay import PathImpairment
from xrlab.testing.readme import assert_printed, numbers, row_with

SECTION = "Speed (measured here, 2 shared cores)"
SEEDS = (1, 2, 3, 4, 5)  # bench_sync.py's
TRUE_OFFSET_S = 7.5  # t_reference = t_device + offset


def _one_way(rng, imp, n):
    """Delays (s) and delivered flags of ``n`` datagrams through ``imp``."""
    r = rng.random((n, 3))
    d = imp.delay + (rng.uniform(-imp.jitter, imp.jitter, n) if imp.jitter else 0.0)
    d = np.maximum(0.0, d + np.where(r[:, 2] < imp.reorder, imp.reorder_s, 0.0))
    return d, r[:, 0] >= imp.loss


def _errors(up, down, seed, n=300, interval=0.005, k=6, n_stream=40):
    """(NTP-style, authors' AVP, authors' Unity) offset errors (s) of one simulated session."""
    rng = np.random.default_rng(seed)
    T = 1000.0 + interval * np.arange(n)  # server (reference) clock at each request's arrival
    d_up, ok_up = _one_way(rng, up, n)
    d_down, ok_down = _one_way(rng, down, n)
    ok = ok_up & ok_down
    t1 = T - d_up - TRUE_OFFSET_S  # device clock = reference - offset
    t2 = t3 = T
    t4 = T + d_down - TRUE_OFFSET_S
    off, delay = P.ntp_offsets(t1[ok], t2[ok], t3[ok], t4[ok])
    ntp = P.offset_lowest_delay(off, delay, k)
    d_s, ok_s = _one_way(rng, down, n_stream)
    diffs = (TRUE_OFFSET_S - d_s)[ok_s]  # server_ts - local receive time
    return (ntp.offset_s - TRUE_OFFSET_S, P.offset_last_half_mean(diffs).offset_s - TRUE_OFFSET_S,
            P.offset_mean(diffs).offset_s - TRUE_OFFSET_S)


def _run(up, down):
    return np.array([_errors(PathImpairment(**up), PathImpairment(**down), s) for s in SEEDS]) * 1e3  # ms


def _cells(first_cell):
    row = row_with(SECTION, first_cell)
    return row["xrlab"], row["baseline"]


def test_symmetric_path_row():
    ours, theirs = _cells("round-trip-corrected UDP exchange")
    m = re.match(r"max error (\S+) ms \(simulated exchange", ours)
    a = re.match(r"authors' protocol: (\S+) to (\S+) ms \(simulated\)", theirs)
    assert m and a, f"README row changed shape: {ours!r} / {theirs!r}"
    imp = dict(delay=0.005, jitter=0.003, loss=0.1)
    e = _run(imp, imp)
    print(f"\nsymmetric: NTP-style {e[:, 0].round(3)} ms, authors' AVP {e[:, 1].round(2)}, Unity {e[:, 2].round(2)} ms")
    assert_printed(np.abs(e[:, 0]).max(), numbers(m.group(1))[0], "NTP-style max error (ms)")
    hi, lo = numbers(a.group(1))[0], numbers(a.group(2))[0]
    assert_printed(e[:, 1:].max(), hi, "authors' least negative error (ms)")
    assert_printed(e[:, 1:].min(), lo, "authors' most negative error (ms)")
    # without jitter both are exact: the NTP-style exchange 0, the authors' the one-way delay
    exact = _run(dict(delay=0.005), dict(delay=0.005))
    np.testing.assert_allclose(exact, np.tile([0.0, -5.0, -5.0], (len(SEEDS), 1)), atol=1e-9)


def test_asymmetric_path_row():
    ours, theirs = _cells("2 ms up / 8 ms down")
    m = re.match(r"(\S+) ms \(theory: half the asymmetry", ours)
    a = re.match(r"authors': (\S+) to (\S+) ms \(simulated\)", theirs)
    assert m and a, f"README row changed shape: {ours!r} / {theirs!r}"
    e = _run(dict(delay=0.002, jitter=0.0005), dict(delay=0.008, jitter=0.0005))
    print(f"\nasymmetric: NTP-style {e[:, 0].round(4)} ms, authors' AVP {e[:, 1].round(3)}, Unity {e[:, 2].round(3)} ms")
    for v in e[:, 0]:  # every seed, not only the mean: (2 - 8) / 2 ms
        assert_printed(v, numbers(m.group(1))[0], "NTP-style error on the asymmetric path (ms)")
    assert np.abs(e[:, 0] + 3.0).max() < 0.025  # the +-0.5 ms jitter leaves 0.018 ms at most
    assert_printed(e[:, 1:].max(), numbers(a.group(1))[0], "authors' least negative error (ms)")
    assert_printed(e[:, 1:].min(), numbers(a.group(2))[0], "authors' most negative error (ms)")

