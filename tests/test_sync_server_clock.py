"""The sync server and the impairing relay on an injected clock: schedules, counters and bounds
asserted exactly, without sockets carrying the traffic and without waiting.

The server's socket is replaced by :class:`FakeSocket` (an inbox of datagrams, a list of what
was sent); :meth:`SyncServer.poll` runs one turn of its loop at the time the test sets. The
real-socket behaviour is covered by tests/test_sync_protocol.py and the smoke test in
tests/test_sync_protocol_flood.py, with generous bounds.
"""

import collections
import struct

import numpy as np
import pytest

from xrlab.netsync import protocol as P
from xrlab.netsync.protocol import ServerLimits, StreamConfig, SyncPacket, SyncServer
from xrlab.netsync.relay import PathImpairment, UdpRelay

EPOCH = 1_706_706_000.0  # the served reference clock is EPOCH + the injected monotonic time


class FakeClock:
    """``clock() -> t``; the test sets ``t`` (seconds)."""

    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


class FakeSocket:
    """Stands in for the server's UDP socket: ``recvfrom`` pops the inbox (truncating to the
    buffer size, as the kernel does), ``sendto`` records; the real socket is only closed."""

    def __init__(self, real):
        self._real = real
        self.inbox = collections.deque()
        self.sent = []

    def recvfrom(self, n):
        if not self.inbox:
            raise BlockingIOError
        data, addr = self.inbox.popleft()
        return data[:n], addr

    def sendto(self, data, addr):
        self.sent.append((bytes(data), addr))
        return len(data)

    def getsockname(self):
        return self._real.getsockname()

    def close(self):
        self._real.close()


@pytest.fixture
def make_server():
    made = []

    def make(limits=ServerLimits(), **stream):
        """A server on fake clocks and a fake socket; ``stream`` are :class:`StreamConfig` fields
        (``reply_to`` "source" unless given), no logger."""
        clock = FakeClock()
        stream.setdefault("reply_to", "source")
        srv = SyncServer(port=0, stream=StreamConfig(**stream), logger_address=None, limits=limits,
                         clock=lambda: EPOCH + clock.t, monotonic=clock)
        sock = FakeSocket(srv._sock)
        srv._sock = sock
        made.append(srv)
        return srv, clock, sock

    yield make
    for srv in made:
        srv.close()


def run_until(srv, clock, t_end, step):
    """Poll at ``k * step`` (exact multiples, no accumulated rounding) up to ``t_end``."""
    k0 = int(round(clock.t / step))
    for k in range(k0, int(round(t_end / step)) + 1):
        clock.t = k * step
        srv.poll()


DEV = ("127.0.0.1", 40001)


# --------------------------------------------------------------------------- the authors' stream
def test_authors_schedule_80_timestamps_every_100ms_then_one_stop():
    """The authors' exact schedule on the default settings: 80 timestamps 0.1 s apart, each the
    reference time at which it left, then one "Stop Sync", then nothing."""
    srv = SyncServer(port=0, stream=StreamConfig(reply_to="source"), logger_address=None, monotonic=(clock := FakeClock()),
                     clock=lambda: EPOCH + clock.t)
    sock = FakeSocket(srv._sock)
    srv._sock = sock
    try:
        sock.inbox.append((P.registration_message("AppleVisionPro", "127.0.0.1"), DEV))
        run_until(srv, clock, 10.0, 1 / 64)
        to_dev = [d for d, a in sock.sent if a == DEV]
        assert to_dev[-1] == P.STOP_SYNC and to_dev.count(P.STOP_SYNC) == 1
        ts = np.array([P.parse_timestamp(d) for d in to_dev[:-1]])
        assert len(ts) == 80
        # due at k * 0.1 s after the registration, sent at the first poll at or after it
        due = EPOCH + 0.1 * np.arange(80)
        assert np.all(ts >= due - 1e-9) and np.all(ts < due + 1 / 64)
        st = srv.stats()
        assert st["stream_packets"] == 80 and st["streams_completed"] == 1 and st["stream_slots_skipped"] == 0
        assert srv.clients()[0]["status"] == "synced"
        res, = [r for r in srv.results if r["method"] == "authors-stream"]
        assert res["packets"] == 80 and res["duration_s"] == pytest.approx(8.0, abs=1 / 64)
        run_until(srv, clock, 20.0, 0.5)  # and nothing after the stop
        assert len(sock.sent) == 81
    finally:
        srv.close()


def test_registration_repeats_and_resync(make_server):
    srv, clock, sock = make_server(duration_s=0.5, interval_s=0.125)
    reg = P.registration_message("MagicLeap2", "127.0.0.1")
    sock.inbox.extend([(reg, DEV)] * 3)  # the device beacons until the first timestamp
    srv.poll()
    st = srv.stats()
    assert st["registrations"] == 1 and st["duplicate_registrations"] == 2 and st["received"] == 3
    run_until(srv, clock, 1.0, 1 / 64)
    assert [d for d, _ in sock.sent].count(P.STOP_SYNC) == 1 and srv.stats()["stream_packets"] == 4
    sock.inbox.append((reg, DEV))  # registers again once synced: a new stream
    run_until(srv, clock, 2.0, 1 / 64)
    st = srv.stats()
    assert st["resyncs"] == 1 and st["stream_packets"] == 8 and st["streams_completed"] == 2


def test_an_overloaded_loop_skips_missed_slots_instead_of_bursting(make_server):
    srv, clock, sock = make_server(duration_s=1.0, interval_s=0.125)
    sock.inbox.append((P.registration_message("HoloLens2", "127.0.0.1"), DEV))
    srv.poll()  # t = 0: registered, slot 0 sent
    clock.t = 0.5  # the loop was stalled for 0.5 s
    srv.poll()
    st = srv.stats()
    # one late slot is sent, the ones the stall missed are skipped, and the slot now due is sent
    assert st["stream_packets"] == 3 and st["stream_slots_skipped"] == 2
    run_until(srv, clock, 2.0, 1 / 64)
    st = srv.stats()
    assert st["stream_packets"] + st["stream_slots_skipped"] == 8 and st["streams_completed"] == 1
    assert len(sock.sent) == st["stream_packets"] + 1


def test_finished_registrations_and_idle_peers_expire_after_the_ttl(make_server):
    srv, clock, sock = make_server(duration_s=0.25, interval_s=0.125, limits=ServerLimits(client_ttl_s=2.0))
    sock.inbox.append((P.registration_message("Quest3", "127.0.0.1"), DEV))
    sock.inbox.append((SyncPacket(P.KIND_REQUEST, 0, 7, "Quest3", 1.0).pack(), ("127.0.0.1", 40002)))
    run_until(srv, clock, 1.0, 0.125)
    assert srv.stats()["clients"] == 1 and srv.stats()["peers"] == 1
    run_until(srv, clock, 2.75, 0.125)  # last seen at 0.25 s: not yet 2 s idle at the sweeps so far
    assert srv.stats()["clients"] == 1
    run_until(srv, clock, 4.5, 0.125)
    st = srv.stats()
    assert st["clients"] == 0 and st["peers"] == 0 and st["expired"] == 1


def test_ntp_reply_echoes_and_stamps_on_the_reference_clock(make_server):
    srv, clock, sock = make_server()
    clock.t = 3.5
    req = SyncPacket(P.KIND_REQUEST, 41, 0xDEADBEEF, "Quest3", 123.25).pack()
    sock.inbox.append((req, ("127.0.0.1", 40003)))
    srv.poll()
    (data, addr), = sock.sent
    rep = SyncPacket.unpack(data)
    assert addr == ("127.0.0.1", 40003)
    assert (rep.kind, rep.sequence, rep.session, rep.name, rep.t1) == (P.KIND_REPLY, 41, 0xDEADBEEF, "Quest3", 123.25)
    assert rep.t2 == rep.t3 == EPOCH + 3.5
    # a report is logged as a result, not answered
    sock.inbox.append((SyncPacket(P.KIND_REPORT, 42, 0xDEADBEEF, "Quest3", 0.125, 1e-4, 2e-3).pack(), addr))
    srv.poll()
    assert len(sock.sent) == 1
    r = srv.results[-1]
    assert (r["method"], r["name"], r["offset_s"], r["uncertainty_s"], r["rtt_s"]) == ("ntp", "Quest3", 0.125, 1e-4, 2e-3)


# --------------------------------------------------------------------------- abuse, counted exactly
GOOD = SyncPacket(P.KIND_REQUEST, 1, 2, "flood", 1.0).pack()
MALFORMED = [  # (datagram, the counter it must be filed under)
    (b"\x00\x01\x02garbage", "malformed"),
    (P.PACKET_MAGIC + bytes(20), "bad_size"),
    (GOOD[:4] + bytes([7]) + GOOD[5:], "bad_version"),
    (GOOD[:5] + bytes([99]) + GOOD[6:], "bad_kind"),
    (GOOD[:5] + bytes([P.KIND_REPLY]) + GOOD[6:], "bad_kind"),  # a reply sent to the server
    (b"Device:999.1.1.1", "malformed"),  # bad ip
    ("Gerät:127.0.0.1".encode("utf-8"), "malformed"),  # not ASCII
    (b"x" * 3000, "oversized"),
    (GOOD[:32] + struct.pack("<d", float("inf")) + GOOD[40:], "bad_value"),
    (b"", "malformed"),  # empty datagram
]


def test_10000_malformed_datagrams_each_counted_under_its_reason_none_served(make_server):
    srv, clock, sock = make_server()
    want = collections.Counter()
    for i in range(10_000):
        data, reason = MALFORMED[i % len(MALFORMED)]
        sock.inbox.append((data, ("127.0.0.1", 50000 + i % 48)))
        want[reason] += 1
    while sock.inbox:
        srv.poll()
        clock.t += 0.001
    st = srv.stats()
    assert st["received"] == 10_000
    assert {k: st[k] for k in want} == dict(want)
    assert st["received"] == sum(st[k] for k in P.DISPOSITIONS)
    assert sock.sent == [] and st["ntp_replies"] == 0 and st["clients"] == 0 and st["peers"] == 0


def test_a_flood_keeps_every_table_bounded_and_every_datagram_accounted(make_server):
    """40,000 datagrams from 96 source ports (registrations under ~1000 names, valid requests,
    malformed ones) at 10 kHz: after every turn of the loop the tables are within their bounds;
    at the end every datagram is counted once and every request answered."""
    max_clients, max_peers, max_results = 32, 64, 100
    srv, clock, sock = make_server(duration_s=0.5, interval_s=0.05, limits=ServerLimits(
        max_clients=max_clients, max_peers=max_peers, max_results=max_results, client_ttl_s=1.0))
    n, sent = 40_000, collections.Counter()
    for i in range(n):
        addr = ("127.0.0.1", 50000 + (i // 4) % 96)  # each kind from all 96 ports
        k = i % 4
        if k == 0:
            sock.inbox.append((f"Flood{i % 997}:127.0.0.1".encode(), addr))
            sent["registrations"] += 1
        elif k == 1:
            sock.inbox.append((SyncPacket(P.KIND_REQUEST, i, 2, "flood", 1.0).pack(), addr))
            sent["requests"] += 1
        else:
            sock.inbox.append((MALFORMED[i % len(MALFORMED)][0], addr))
        if i % 64 == 63:
            clock.t = (i + 1) * 1e-4
            srv.poll()
            st = srv.stats()
            assert st["clients"] <= max_clients and st["peers"] <= max_peers, st
            assert st["heap"] <= 4 * max_clients + 64 and st["results"] <= max_results, st
    run_until(srv, clock, clock.t + 3.0, 0.01)  # let every stream finish
    st = srv.stats()
    assert st["received"] == n == sum(st[k] for k in P.DISPOSITIONS)
    assert st["ntp_requests"] == st["ntp_replies"] == sent["requests"]
    assert st["registrations"] + st["duplicate_registrations"] == sent["registrations"]
    assert st["evicted"] > 0 and st["peers_evicted"] > 0 and st["log_suppressed"] > 0
    # nothing is queued in user space: every send is a reply, a timestamp or a stop
    stops = sum(d == P.STOP_SYNC for d, _ in sock.sent)
    assert len(sock.sent) == st["ntp_replies"] + st["stream_packets"] + stops
    assert stops == st["streams_completed"]
    # still serving: a new client's request is answered
    sock.sent.clear()
    sock.inbox.append((SyncPacket(P.KIND_REQUEST, 5, 9, "after", 2.0).pack(), ("127.0.0.1", 60000)))
    srv.poll()
    (data, addr), = sock.sent
    assert addr == ("127.0.0.1", 60000) and SyncPacket.unpack(data).t1 == 2.0


def test_log_is_rate_limited_per_second(make_server):
    srv, clock, sock = make_server(limits=ServerLimits(log_rate=20, max_clients=1000))
    sock.inbox.extend((P.registration_message(f"D{i}", "127.0.0.1"), ("127.0.0.1", 41000 + i)) for i in range(100))
    srv.poll()
    assert srv.stats()["registrations"] == 100 and srv.stats()["log_suppressed"] == 80
    clock.t = 1.0  # a new second: logging again
    sock.inbox.append((P.registration_message("Late", "127.0.0.1"), ("127.0.0.1", 42000)))
    srv.poll()
    assert srv.stats()["log_suppressed"] == 80


# --------------------------------------------------------------------------- the relay's schedule
def _relay(up=None, down=None, seed=1):
    clock = FakeClock()
    relay = UdpRelay(("127.0.0.1", 9), up=up, down=down, seed=seed, monotonic=clock)
    return relay, clock


def _delay(relay, clock, imp, direction):
    """One datagram through ``imp``: its delay (s) or None if dropped (duplicates ignored)."""
    before = len(relay._heap)
    relay._schedule(imp, direction, None, b"x", ("127.0.0.1", 9))
    if len(relay._heap) == before:
        return None
    entries = [relay._heap.pop() for _ in range(len(relay._heap) - before)]
    return min(e[0] for e in entries) - clock.t


def test_relay_schedule_delays_losses_reorders_duplicates():
    imp = PathImpairment(delay=0.005, jitter=0.003, loss=0.10, reorder=0.05, reorder_s=0.01, duplicate=0.02)
    relay, clock = _relay(up=imp)
    try:
        clock.t = 50.0
        n = 10_000
        for _ in range(n):
            relay._schedule(imp, "up", None, b"x", ("127.0.0.1", 9))
        c = relay.counters
        d = np.array([e[0] for e in relay._heap]) - clock.t
        assert c["up_received"] == n
        assert len(d) == n - c["up_dropped"] + c["up_duplicated"]
        plain = (d >= 0.002 - 1e-12) & (d <= 0.008 + 1e-12)
        late = (d >= 0.012 - 1e-12) & (d <= 0.018 + 1e-12)
        assert np.all(plain | late) and late.sum() == c["up_reordered"]
        # the seeded draws (fixed, so these cannot flake) are near the configured rates
        assert c["up_dropped"] / n == pytest.approx(0.10, abs=0.012)
        assert c["up_reordered"] / len(d) == pytest.approx(0.05, abs=0.01)
        assert c["up_duplicated"] / n == pytest.approx(0.02 * 0.9, abs=0.005)
        assert d[plain].mean() == pytest.approx(0.005, abs=1e-4)
    finally:
        relay.close()


def test_relay_refuses_beyond_max_pending():
    relay = UdpRelay(("127.0.0.1", 9), up=PathImpairment(delay=1.0), max_pending=10, monotonic=FakeClock())
    try:
        for _ in range(15):
            relay._schedule(relay.up, "up", None, b"x", ("127.0.0.1", 9))
        assert len(relay._heap) == 10 and relay.counters["pending_full"] == 5
    finally:
        relay.close()


def _exchange(up, down, true, n, seed=1, server_turnaround=20e-6):
    """NTP-style and authors' exchanges over the relay's delay model, in arithmetic: request i
    leaves the device at reference time 0.005 i; ``t_reference = t_device + true``."""
    relay, clock = _relay(up=up, down=down, seed=seed)
    try:
        rows, diffs = [], []
        for i in range(n):
            T = 0.005 * i
            clock.t = T
            d_up = _delay(relay, clock, up, "up")
            if d_up is None:
                continue
            t2 = T + d_up
            t3 = t2 + server_turnaround
            clock.t = t3
            d_down = _delay(relay, clock, down, "down")
            if d_down is None:
                continue
            rows.append((T - true, t2, t3, t3 + d_down - true))
            diffs.append(t3 - (t3 + d_down - true))  # the authors': server_ts - local_now
        a = np.array(rows)
        off, delay = P.ntp_offsets(a[:, 0], a[:, 1], a[:, 2], a[:, 3])
        return P.offset_lowest_delay(off, delay, 6), P.offset_last_half_mean(diffs), len(a)
    finally:
        relay.close()


def test_ntp_within_half_a_ms_through_delay_jitter_loss_the_authors_off_by_the_one_way_delay():
    true = 12.345
    path = dict(delay=0.005, jitter=0.003, loss=0.10, reorder=0.05, reorder_s=0.01)
    ntp, auth, received = _exchange(PathImpairment(**path), PathImpairment(**path), true, 400)
    assert 0.75 * 400 < received < 0.87 * 400  # (1 - 0.1)^2 = 81 % get through both ways
    assert abs(ntp.offset_s - true) <= 0.5e-3
    # the authors' stream: biased by the mean one-way delay (5 ms, 5 % of it 10 ms later)
    assert auth.offset_s - true == pytest.approx(-(0.005 + 0.05 * 0.01), abs=0.5e-3)
    assert abs(auth.offset_s - true) > 7 * abs(ntp.offset_s - true)
    # the worst case NTP cannot rule out: half the lowest round trip, at least (5 - 3) ms
    assert ntp.details["max_error_bound_s"] > 1.9e-3


def test_asymmetric_delay_biases_ntp_by_half_the_asymmetry():
    true = -0.5
    up, down = PathImpairment(delay=0.002, jitter=0.0005), PathImpairment(delay=0.008, jitter=0.0005)
    ntp, auth, received = _exchange(up, down, true, 200)
    assert received == 200
    # offset = true + (d_up - d_down) / 2 = true - 3 ms: NTP cannot see the asymmetry
    assert ntp.offset_s - true == pytest.approx(-3e-3, abs=0.3e-3)
    assert auth.offset_s - true == pytest.approx(-8e-3, abs=0.2e-3)  # the downlink delay
