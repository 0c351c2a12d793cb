"""UDP time-sync protocol (xrlab.netsync.protocol): messages, estimators, loopback and an impaired relay.

Clock convention in these tests: the server serves ``time.time``; a device's clock is
``time.time() - true_offset``, so ``t_reference = t_device + true_offset``.

The tests here use real sockets and threads, so their bounds on measured offsets are generous
(a loaded machine adds scheduling delay); the exact schedules, counters and error bounds are
asserted on an injected clock in tests/test_sync_server_clock.py.
"""

import collections
import pickle
import socket
import struct
import threading
import time

import numpy as np
import pytest

from xrlab.core.offset import TimeOffset
from xrlab.errors import PacketError, SyncError, XrlabError
from xrlab.netsync import protocol as P
from xrlab.netsync.protocol import ServerLimits, StreamConfig, SyncClient, SyncPacket, SyncServer
from xrlab.netsync.relay import PathImpairment, UdpRelay

from _sync_testlib import assert_ntp_within_its_bound


def device_clock(true_offset):
    return lambda: time.time() - true_offset


# --------------------------------------------------------------------------- messages
def test_authors_message_formats():
    assert P.registration_message("AppleVisionPro", "10.197.1.2") == b"AppleVisionPro:10.197.1.2"
    assert P.parse_registration(b"MagicLeap2:10.197.190.79") == ("MagicLeap2", "10.197.190.79")
    assert P.timestamp_message(1706706034.25) == struct.pack("<d", 1706706034.25)  # 8 bytes, little-endian
    assert P.parse_timestamp(struct.pack("<d", 12.5)) == 12.5
    msg = P.start_collection_message(["AppleVisionPro", "SensorCollector", "MagicLeap2"])
    assert msg == b"Start Collection: ['AppleVisionPro', 'MagicLeap2']"
    assert P.STOP_SYNC == b"Stop Sync" and P.STOP_COLLECTION == b"Stop Collection"
    assert P.END_COLLECTION == b"End Collection"
    assert (P.DEFAULT_SERVER_PORT, P.DEFAULT_DEVICE_PORT, P.DEFAULT_LOGGER_PORT) == (6666, 8888, 10000)
    assert (P.AUTHORS_STREAM_DURATION_S, P.AUTHORS_STREAM_INTERVAL_S, P.AUTHORS_BEACON_INTERVAL_S) == (8.0, 0.1, 1.0)


@pytest.mark.parametrize("bad", [b"", b"hello", b"Name:", b"Name:300.1.2.3", b":1.2.3.4", b"a b:1.2.3.4",
                                 b"\xff\xfe:1.2.3.4", b"N" * 200 + b":1.2.3.4", b"Stop Sync"])
def test_parse_registration_rejects(bad):
    with pytest.raises(ValueError):
        P.parse_registration(bad)


def test_packet_roundtrip_and_rejections():
    p = SyncPacket(P.KIND_REQUEST, 7, 0xDEADBEEF, "Quest3", 1.5, 2.5, 3.5)
    raw = p.pack()
    assert len(raw) == P.PACKET_SIZE == 56
    assert raw[:4] == b"XRTS" and raw[4] == 1
    assert SyncPacket.unpack(raw) == p
    cases = {
        "bad_size": raw[:-1],
        "bad_version": raw[:4] + bytes([9]) + raw[5:],
        "bad_kind": raw[:5] + bytes([42]) + raw[6:],
        "bad_magic": b"XXXX" + raw[4:],
        "bad_value": raw[:32] + struct.pack("<d", float("nan")) + raw[40:],
    }
    for reason, data in cases.items():
        with pytest.raises(PacketError) as ei:
            SyncPacket.unpack(data)
        assert ei.value.reason == reason
        back = pickle.loads(pickle.dumps(ei.value))  # an XrlabError, intact across processes
        assert isinstance(back, XrlabError) and back.reason == reason and str(back) == str(ei.value)


# --------------------------------------------------------------------------- estimators
def test_ntp_formula_and_asymmetry():
    off, d_up, d_down, proc = 5.0, 0.002, 0.008, 0.0003
    t1 = np.array([100.0, 101.0])
    t2 = t1 + off + d_up
    t3 = t2 + proc
    t4 = t3 - off + d_down
    o, d = P.ntp_offsets(t1, t2, t3, t4)
    np.testing.assert_allclose(o, off + (d_up - d_down) / 2, atol=1e-9)
    np.testing.assert_allclose(d, d_up + d_down, atol=1e-9)


def test_authors_estimators():
    diffs = np.array([10.0, 1.0, 2.0, 3.0, 4.0])  # odd count: Swift suffix(from: count/2) = last 3
    assert P.offset_last_half_mean(diffs).offset_s == pytest.approx(3.0)
    assert P.offset_last_half_mean(diffs).n == 3
    assert P.offset_mean(diffs).offset_s == pytest.approx(4.0)
    assert P.offset_median(diffs).offset_s == pytest.approx(3.0)
    assert P.offset_trimmed_mean(diffs, 0.2).offset_s == pytest.approx(3.0)
    with pytest.raises(SyncError):
        P.offset_mean([])
    with pytest.raises(SyncError):
        P.offset_trimmed_mean(diffs, 0.6)


def test_lowest_delay_estimator_ignores_queued_samples():
    rng = np.random.default_rng(0)
    true = 0.25
    delay = 0.010 + rng.exponential(0.01, 200)  # queueing adds delay ...
    extra = delay - 0.010
    down = extra * rng.uniform(0.6, 1.0, 200)  # ... mostly on the downlink (a busy device)
    offsets = true + ((extra - down) - down) / 2  # each sample's asymmetry error
    est = P.offset_lowest_delay(offsets, delay, k=8)
    assert abs(est.offset_s - true) < 5e-4
    assert abs(P.offset_mean(offsets).offset_s - true) > 1e-3  # a plain mean is pulled away
    assert est.details["max_error_bound_s"] == pytest.approx(delay.min() / 2)
    assert est.method == "lowest_delay_median" and est.n == 8
    assert isinstance(est, TimeOffset) and est.correlation_peak is None
    np.testing.assert_array_equal(est.apply([1.0, 2.5]), np.array([1.0, 2.5]) + est.offset_s)
    with pytest.raises(SyncError):
        P.offset_lowest_delay([1.0, 2.0], [0.1])


# --------------------------------------------------------------------------- loopback
class _FlakySocket:
    """A client socket whose next received datagram is lost to an OSError (as an ICMP
    "port unreachable" surfaces), and whose ``fail_send``-th sendto raises OSError."""

    def __init__(self, sock, *, fail_recv=0, fail_send=None):
        self._s, self.fail_recv, self.fail_send, self.sends = sock, fail_recv, fail_send, 0

    def __getattr__(self, name):
        return getattr(self._s, name)

    def recvfrom(self, n):
        data = self._s.recvfrom(n)
        if self.fail_recv:
            self.fail_recv -= 1
            raise ConnectionRefusedError("port unreachable")
        return data

    def sendto(self, data, addr):
        self.sends += 1
        if self.sends == self.fail_send:
            raise OSError("network is unreachable")
        return self._s.sendto(data, addr)


@pytest.mark.timeout(10)
def test_client_counts_receive_errors_instead_of_reading_them_as_empty_packets():
    with SyncClient(("127.0.0.1", 9)) as c, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        c._sock = _FlakySocket(c._sock, fail_recv=1)
        s.sendto(b"x" * 40, c.address)
        counts = collections.Counter()
        assert c._recv(2.0, counts) == (None, None, None)
        assert counts == {"recv_errors": 1}


@pytest.mark.timeout(30)
def test_ntp_sync_counts_a_report_it_could_not_send():
    with SyncServer(port=0) as srv, SyncClient(srv.address, name="Quest3") as c:
        c._sock = _FlakySocket(c._sock, fail_send=6)  # 5 requests, then the report
        est = c.ntp_sync(n=5, interval=0.02)
        assert est.details["received"] == 5 and est.details["n_report_send_errors"] == 1
        assert "n_send_errors" not in est.details
        time.sleep(0.1)
        assert srv.stats()["reports"] == 0


@pytest.mark.timeout(30)
def test_ntp_on_loopback_recovers_injected_offset():
    true = 3.25
    with SyncServer(port=0) as srv, SyncClient(srv.address, clock=device_clock(true), name="Quest3") as c:
        est = c.ntp_sync(n=30, interval=0.005)
        assert_ntp_within_its_bound(est, true)
        assert est.rtt_s is not None and 0 <= est.rtt_s < 1.0
        assert est.details["received"] == 30
        _wait(lambda: srv.stats()["reports"] == 1)  # the report is the client's last datagram
        rep = [r for r in srv.results if r["method"] == "ntp"]
        assert rep and rep[-1]["name"] == "Quest3" and rep[-1]["offset_s"] == pytest.approx(est.offset_s)
        st = srv.stats()
        assert st["ntp_requests"] == st["ntp_replies"] == 30 and st["reports"] == 1
        assert st["received"] == sum(st.get(k, 0) for k in P.DISPOSITIONS)


@pytest.mark.timeout(30)
def test_authors_exact_addressing_to_device_port():
    # reply_to="message": the stream goes to (ip in the registration, device_port), as the authors'
    dev_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    dev_sock.bind(("127.0.0.1", 0))
    device_port = dev_sock.getsockname()[1]
    dev_sock.close()
    true = -0.75
    with SyncServer(port=0, stream=StreamConfig(device_port=device_port, reply_to="message", duration_s=0.6,
                                                  interval_s=0.05), logger_address=None) as srv:
        with SyncClient(srv.address, clock=device_clock(true), bind=("127.0.0.1", device_port),
                        name="AppleVisionPro") as c:
            est = c.authors_sync(averaging="last_half")
        assert est.method == "last_half_mean" and est.details["stop_received"]
        assert len(est.details["diffs_s"]) == 12  # 0.6 s / 0.05 s
        assert est.n == 6
        assert -0.2 < est.offset_s - true <= 1e-3  # loopback: biased by the (small) one-way delay
        assert srv.clients()[0]["status"] == "synced"


@pytest.mark.timeout(30)
def test_registration_naming_another_host_is_refused():
    with SyncServer(port=0, stream=StreamConfig(device_port=9, reply_to="message"), logger_address=None) as srv:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.sendto(b"Evil:10.1.2.3", srv.address)
        s.close()
        _wait(lambda: srv.stats().get("ip_mismatch", 0) == 1)
        assert srv.stats()["clients"] == 0 and srv.stats().get("stream_packets", 0) == 0


# the authors' exact 8 s / 0.1 s schedule: tests/test_sync_server_clock.py (injected clock)


@pytest.mark.timeout(40)
def test_many_clients_at_once():
    offsets = [0.1 * i - 0.3 for i in range(6)]
    results, errors = {}, []

    def run(i, kind):
        try:
            with SyncClient(srv.address, clock=device_clock(offsets[i]), name=f"dev{i}") as c:
                results[i] = (c.ntp_sync(n=40, interval=0.01) if kind == "ntp"
                              else c.authors_sync(averaging="all"))
        except Exception as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    with SyncServer(port=0, stream=StreamConfig(reply_to="source", duration_s=1.0, interval_s=0.05),
                    logger_address=None) as srv:
        threads = [threading.Thread(target=run, args=(i, "ntp" if i % 2 else "authors")) for i in range(6)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(20)
        assert not errors, errors
        assert len(results) == 6
        for i, est in results.items():
            if i % 2:  # NTP-style
                assert_ntp_within_its_bound(est, offsets[i])
            else:  # the authors': behind by the one-way delay
                assert -0.2 < est.offset_s - offsets[i] < 1e-3, (i, est)
        st = srv.stats()
        assert st["streams_completed"] == 3 and st["ntp_replies"] == 120


@pytest.mark.timeout(30)
def test_collection_control_messages():
    logger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    logger.bind(("127.0.0.1", 0))
    logger.settimeout(2.0)
    try:
        with SyncServer(port=0, stream=StreamConfig(reply_to="source", duration_s=0.2, interval_s=0.05),
                        logger_address=logger.getsockname()) as srv:
            with SyncClient(srv.address, name="AppleVisionPro") as a, SyncClient(srv.address, name="SensorCollector") as s:
                a.authors_sync()
                s.authors_sync()
                _wait(lambda: srv.stats().get("streams_completed", 0) == 2)
                assert srv.begin_collection() == ["AppleVisionPro", "SensorCollector"]
                assert logger.recv(1024) == b"Start Collection: ['AppleVisionPro']"
                assert srv.end_collection() == 2
                assert a.wait_for(P.STOP_COLLECTION, timeout=2.0)
                assert s.wait_for(P.STOP_COLLECTION, timeout=2.0)
                assert logger.recv(1024) == b"End Collection"
            # begin refuses while a device is still streaming
            with SyncClient(srv.address, name="Late") as late:
                late._sock.sendto(P.registration_message("Late", "127.0.0.1"), srv.address)
                _wait(lambda: any(c["status"] == "streaming" for c in srv.clients()))
                with pytest.raises(SyncError, match="still syncing"):
                    srv.begin_collection()
    finally:
        logger.close()


@pytest.mark.timeout(20)
def test_client_errors_are_clear():
    # nothing listening: no reply at all
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    dead = s.getsockname()
    s.close()
    with SyncClient(dead) as c:
        with pytest.raises(SyncError, match="no reply"):
            c.ntp_sync(n=3, interval=0.01, timeout=0.2)
        with pytest.raises(SyncError, match="no timestamp"):
            c.authors_sync(timeout=0.3, beacon_interval=0.1)
    with pytest.raises(SyncError, match="reply_to"):
        StreamConfig(reply_to="nowhere")


# --------------------------------------------------------------------------- through the relay
def _relay_run(up, down, true, *, n=400, interval=0.005, k=6, authors=True, seed=1):
    with SyncServer(port=0, stream=StreamConfig(reply_to="source", duration_s=2.0, interval_s=0.05),
                    logger_address=None) as srv, \
            UdpRelay(srv.address, up=up, down=down, seed=seed) as relay:
        with SyncClient(relay.address, clock=device_clock(true), name="Quest3") as c:
            ntp = c.ntp_sync(n=n, interval=interval, k=k, timeout=0.5)
        auth = None
        if authors:
            with SyncClient(relay.address, clock=device_clock(true), name="AppleVisionPro") as c:
                auth = c.authors_sync(averaging="last_half")
        counters = dict(relay.counters, mean_lateness_ms=relay.mean_lateness * 1e3,
                        max_lateness_ms=relay.lateness_max * 1e3)
        return ntp, auth, counters


@pytest.mark.timeout(60)
def test_relay_smoke_real_sockets_ntp_beats_the_authors_stream():
    """Through the real relay (5 ms +- 3 ms, 10 % loss each way): the impairments happen and
    the NTP-style estimate is far better than the authors'. Generous bounds (a loaded machine
    only adds delay); the exact figures are in test_sync_server_clock.py."""
    true = 12.345
    path = dict(delay=0.005, jitter=0.003, loss=0.10, reorder=0.05, reorder_s=0.01)
    ntp, auth, counters = _relay_run(PathImpairment(**path), PathImpairment(**path), true)
    err_ntp = ntp.offset_s - true
    err_auth = auth.offset_s - true
    print(f"\nrelay 5 ms +-3 ms 10% loss: NTP-style error {err_ntp * 1e3:+.3f} ms (rtt {ntp.rtt_s * 1e3:.2f} ms, "
          f"{ntp.details['received']}/{ntp.details['sent']} replies); authors' AVP error {err_auth * 1e3:+.3f} ms "
          f"({auth.n} samples); relay {counters}")
    assert counters["up_dropped"] > 0 and counters["down_dropped"] > 0 and counters["up_reordered"] > 0
    assert 0.6 * 400 < ntp.details["received"] < 0.95 * 400
    assert ntp.rtt_s > 0.004  # the relay never delivers early: at least (5 - 3) ms each way
    assert_ntp_within_its_bound(ntp, true)
    assert -0.2 < err_auth < -2e-3  # at least the smallest one-way delay, the device seeming behind


def _wait(cond, timeout=10.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.01)
    raise AssertionError("condition not met in time")
