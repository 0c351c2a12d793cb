"""The sync server under abuse (malformed packets and a flood from a second process) and its CLI."""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from xrlab.netsync import protocol as P
from xrlab.netsync.protocol import ServerLimits, StreamConfig, SyncClient, SyncServer
from xrlab.config import checkout_root

from _sync_testlib import assert_ntp_within_its_bound

# A second process: phase "malformed" sends exactly N malformed datagrams (paced so that the
# kernel buffer does not overflow), phase "flood" sends as fast as it can for D seconds: garbage,
# oversized datagrams, broken sync packets, valid requests, and registrations under many names
# from many source ports (more than the server's table holds).
FLOODER = textwrap.dedent(r'''
    import json, random, socket, struct, sys, time
    host, port, phase, amount = sys.argv[1], int(sys.argv[2]), sys.argv[3], float(sys.argv[4])
    rng = random.Random(1234)
    socks = []
    for _ in range(48):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        s.setblocking(False)
        socks.append(s)
    good = struct.pack("<4sBBHII16sddd", b"XRTS", 1, 1, 0, 1, 2, b"flood", 1.0, 0.0, 0.0)
    def malformed(i):
        k = i % 10
        if k == 0: return bytes(rng.getrandbits(8) for _ in range(rng.randint(0, 120)))
        if k == 1: return b"XRTS" + bytes(rng.randint(0, 80))          # wrong size
        if k == 2: return good[:4] + bytes([7]) + good[5:]               # wrong version
        if k == 3: return good[:5] + bytes([99]) + good[6:]              # wrong kind
        if k == 4: return good[:5] + bytes([2]) + good[6:]               # a reply sent to the server
        if k == 5: return b"Device:999.1.1.1"                            # bad ip
        if k == 6: return "Gerät:127.0.0.1".encode("utf-8")              # not ASCII
        if k == 7: return b"x" * (2000 + 50 * (i % 100))                 # oversized
        if k == 8: return good[:32] + struct.pack("<d", float("inf")) + good[40:]  # non-finite
        return b""                                                       # empty datagram
    sent = {"malformed": 0, "registrations": 0, "requests": 0, "dropped_locally": 0}
    def send(data, s):
        try:
            s.sendto(data, (host, port))
            return True
        except (BlockingIOError, OSError):
            sent["dropped_locally"] += 1
            return False
    if phase == "malformed":
        for i in range(int(amount)):
            while not send(malformed(i), socks[i % len(socks)]):
                time.sleep(0.001)
            sent["malformed"] += 1
            if i % 50 == 49:
                time.sleep(0.002)
    else:
        end = time.monotonic() + amount
        i = 0
        while time.monotonic() < end:
            s = socks[i % len(socks)]
            k = i % 4
            if k == 0:
                if send(("Flood%d:127.0.0.1" % (i % 997)).encode(), s): sent["registrations"] += 1
            elif k == 1:
                if send(good, s): sent["requests"] += 1
            else:
                if send(malformed(i), s): sent["malformed"] += 1
            i += 1
    for s in socks:
        s.close()
    print(json.dumps(sent))
''')


def _flood(addr, phase, amount, timeout):
    out = subprocess.run([sys.executable, "-c", FLOODER, addr[0], str(addr[1]), phase, str(amount)],
                         capture_output=True, text=True, timeout=timeout, check=True)
    return json.loads(out.stdout)


def _settle(srv, timeout=10.0):
    """Wait until the server has read everything queued (its counter stops moving)."""
    last, t_end = -1, time.monotonic() + timeout
    while time.monotonic() < t_end:
        now = srv.stats().get("received", 0)
        if now == last:
            return now
        last = now
        time.sleep(0.2)
    return last


@pytest.mark.timeout(90)
def test_smoke_server_survives_malformed_packets_and_a_flood_from_another_process():
    """Real sockets, a second process. Generous bounds only (the kernel may drop datagrams when
    a loaded machine does not schedule the server): whatever arrives is counted once, the tables
    stay bounded, and the server still serves. The exact counts and bounds are asserted on an
    injected clock in tests/test_sync_server_clock.py."""
    true = 0.125
    max_clients, max_peers = 32, 64
    with SyncServer(port=0, stream=StreamConfig(reply_to="source", duration_s=0.5, interval_s=0.05), logger_address=None,
                    limits=ServerLimits(max_clients=max_clients, max_peers=max_peers, max_results=100,
                                        client_ttl_s=1.0)) as srv:
        with SyncClient(srv.address, clock=lambda: time.time() - true, name="before") as c:
            assert_ntp_within_its_bound(c.ntp_sync(n=10, interval=0.005), true)
        _settle(srv)  # the client's last datagram (its report) may still be queued: count it before the base
        base = srv.stats()

        # 2,000 malformed datagrams: every one read is counted under a reason, none served
        sent = _flood(srv.address, "malformed", 2_000, timeout=60)
        assert sent["malformed"] == 2_000
        _settle(srv)
        st = srv.stats()
        got = st["received"] - base["received"]
        refused = {k: st.get(k, 0) - base.get(k, 0) for k in
                   ("oversized", "malformed", "bad_size", "bad_version", "bad_kind", "bad_value")}
        assert 0 < got <= 2_000 and sum(refused.values()) == got, refused
        assert st.get("ntp_replies", 0) == base.get("ntp_replies", 0)
        assert st["clients"] == 0 and st.get("stream_packets", 0) == 0

        # 2 s flood with registrations under ~1000 names from 48 ports and valid requests
        sent = _flood(srv.address, "flood", 2.0, timeout=60)
        _settle(srv)
        st = srv.stats()
        print(f"\nflood: sent {sent}; server {st}")
        assert srv._thread.is_alive()
        assert st["received"] == sum(st.get(k, 0) for k in P.DISPOSITIONS)  # every datagram accounted for
        assert st["clients"] <= max_clients and st["peers"] <= max_peers
        assert st["heap"] <= 4 * max_clients + 64 and st["results"] <= 100

        # still serving a well-formed client, both exchanges
        with SyncClient(srv.address, clock=lambda: time.time() - true, name="after") as c:
            assert_ntp_within_its_bound(c.ntp_sync(n=20, interval=0.005), true)
            auth = c.authors_sync(averaging="all")
            assert auth.details["stop_received"] and -0.2 < auth.offset_s - true < 1e-3


def _start_cli(*args):
    env = dict(os.environ, PYTHONPATH=str(checkout_root()) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen([sys.executable, "-m", "xrlab", "sync-server", "--port", "0", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.PIPE, text=True, env=env)
    line = proc.stdout.readline()
    assert "listening on 127.0.0.1:" in line, (line, proc.stderr.read() if proc.poll() is not None else "")
    return proc, ("127.0.0.1", int(line.rsplit(":", 1)[1]))


@pytest.mark.timeout(60)
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_cli_sync_server_serves_logs_and_stops_cleanly(sig):
    proc, addr = _start_cli("--reply-to", "source", "--duration", "0.3", "--interval", "0.05", "--no-logger")
    try:
        with SyncClient(addr, clock=lambda: time.time() - 2.0, name="MetaQuest3") as c:
            assert_ntp_within_its_bound(c.ntp_sync(n=10, interval=0.005), 2.0)
            assert -0.2 < c.authors_sync(averaging="last_half").offset_s - 2.0 < 1e-3
        time.sleep(0.2)
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["stats"]["ntp_replies"] == 10 and summary["stats"]["streams_completed"] == 1
    assert {r["method"] for r in summary["results"]} == {"ntp", "authors-stream"}
    assert "MetaQuest3" in err and "synced" in err and "offset" in err  # each device's result is logged


@pytest.mark.timeout(30)
def test_cli_run_for_and_console():
    proc, addr = _start_cli("--run-for", "5", "--console", "--no-logger")
    try:
        proc.stdin.write("status\nquit\n")
        proc.stdin.flush()
        out, err = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    assert '"clients": []' in out
    assert json.loads(out.strip().splitlines()[-1])["stats"]["received"] == 0


@pytest.mark.timeout(30)
def test_cli_refuses_a_busy_port():
    with SyncServer(port=0, logger_address=None) as srv:
        from xrlab.cli import main

        assert main(["sync-server", "--port", str(srv.address[1])]) == 2


@pytest.mark.timeout(30)
def test_cli_sync_client_prints_json(capsys):
    from xrlab.cli import main

    with SyncServer(port=0, stream=StreamConfig(reply_to="source", duration_s=0.2, interval_s=0.05), logger_address=None) as srv:
        server = f"127.0.0.1:{srv.address[1]}"
        assert main(["sync-client", "--server", server, "-n", "8", "--interval", "0.005"]) == 0
        out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
        assert out["method"] == "lowest_delay_median" and out["received"] == 8
        assert abs(out["offset_s"]) <= out["rtt_s"] + 0.05  # generous: a loaded machine may starve either side
        assert main(["sync-client", "--server", server, "--method", "authors", "--averaging", "all"]) == 0
        out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
        assert out["method"] == "mean" and out["stop_received"] is True
