"""A UDP forwarder that impairs the path between sync clients and a server (tests, benchmarks).

Clients talk to the relay as if it were the server; each client address gets its own upstream
socket, so the server sees one source per client and its replies find their way back. Each
datagram is, per direction and with a seeded random generator, dropped (``loss``), delayed
(``delay`` + uniform ``+-jitter``), held back further (``reorder`` probability, ``reorder_s``
extra) or duplicated. The delays are real (one ``select`` loop in a thread, a heap of due
deliveries), so the protocol under test measures them with its own clocks.
"""

from __future__ import annotations

import collections
import heapq
import select
import socket
import threading
import time

import numpy as np

__all__ = ["UdpRelay", "PathImpairment"]


class PathImpairment:
    """Impairment of one direction: ``delay`` s, ``jitter`` s (uniform +-), ``loss``,
    ``reorder`` (probability of an extra ``reorder_s`` s) and ``duplicate`` probabilities."""

    def __init__(self, delay=0.0, jitter=0.0, loss=0.0, reorder=0.0, reorder_s=0.01, duplicate=0.0):
        for name, p in (("loss", loss), ("reorder", reorder), ("duplicate", duplicate)):
            if not 0.0 <= p <= 1.0:
                raise ValueError(f"{name} must be a probability, got {p}")
        if delay < 0 or jitter < 0 or reorder_s < 0:
            raise ValueError("delay, jitter and reorder_s must be >= 0 seconds")
        self.delay, self.jitter, self.loss = float(delay), float(jitter), float(loss)
        self.reorder, self.reorder_s, self.duplicate = float(reorder), float(reorder_s), float(duplicate)

    def __repr__(self):
        return (f"PathImpairment(delay={self.delay}, jitter={self.jitter}, loss={self.loss}, "
                f"reorder={self.reorder}, duplicate={self.duplicate})")


class UdpRelay:
    """Forward UDP between clients and ``upstream``, impairing both directions.

    Parameters
    ----------
    upstream : (str, int)
        The real server.
    up, down : PathImpairment
        Client -> server and server -> client impairments.
    bind : str
        Loopback by default.
    port : int
        0 picks a free port (see :attr:`address`).
    seed : int
        Seed of the random impairments.
    max_sessions : int
        Bound of the client table (least recently used is dropped).
    max_pending : int
        Bound of datagrams in flight; beyond it they are dropped and counted.
    monotonic : callable
        ``monotonic() -> float`` seconds, the clock of the delivery schedule (default
        :func:`time.monotonic`; tests inject one to check the schedule without waiting).

    Examples
    --------
    >>> with UdpRelay(("127.0.0.1", 9), up=PathImpairment(0.005), down=PathImpairment(0.005)) as r:
    ...     r.address[0]
    '127.0.0.1'
    """

    def __init__(self, upstream, *, up=None, down=None, bind="127.0.0.1", port=0, seed=0, max_sessions=64,
                 max_pending=10000, monotonic=time.monotonic):
        self.upstream = (upstream[0], int(upstream[1]))
        self.up = up or PathImpairment()
        self.down = down or PathImpairment()
        self.bind = bind
        self._monotonic = monotonic
        self.max_sessions = int(max_sessions)
        self.max_pending = int(max_pending)
        self._rng = np.random.default_rng(seed)
        self._listen = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._listen.bind((bind, int(port)))
        self._listen.setblocking(False)
        self._wake_r, self._wake_w = socket.socketpair()
        self._sessions = collections.OrderedDict()  # client addr -> upstream socket
        self._by_sock = {}  # upstream socket -> client addr
        self._heap = []
        self._n = 0
        self._stop = threading.Event()
        self._thread = None
        self.counters = collections.Counter()
        self.lateness_sum = 0.0  # s, how much later than scheduled datagrams left (thread wake-up)
        self.lateness_max = 0.0

    @property
    def mean_lateness(self):
        """Mean extra delay the relay itself added beyond the configured one, seconds."""
        n = self.counters["forwarded"]
        return self.lateness_sum / n if n else 0.0

    @property
    def address(self):
        return self._listen.getsockname()

    def start(self):
        if self._thread is None:
            self._thread = threading.Thread(target=self._loop, name="xrlab-udp-relay", daemon=True)
            self._thread.start()
        return self

    def stop(self):
        self._stop.set()
        try:
            self._wake_w.send(b"x")
        except OSError:
            pass
        if self._thread is not None:
            self._thread.join(5.0)

    def close(self):
        self.stop()
        for s in [self._listen, self._wake_r, self._wake_w, *self._by_sock]:
            s.close()
        self._by_sock.clear()
        self._sessions.clear()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.close()

    def _schedule(self, imp, direction, sock, data, dest):
        c = self.counters
        c[f"{direction}_received"] += 1
        r = self._rng.random(3)
        if r[0] < imp.loss:
            c[f"{direction}_dropped"] += 1
            return
        copies = 2 if r[1] < imp.duplicate else 1
        now = self._monotonic()
        for _ in range(copies):
            d = imp.delay + (self._rng.uniform(-imp.jitter, imp.jitter) if imp.jitter else 0.0)
            if r[2] < imp.reorder:
                d += imp.reorder_s
                c[f"{direction}_reordered"] += 1
            if len(self._heap) >= self.max_pending:
                c["pending_full"] += 1
                return
            self._n += 1
            heapq.heappush(self._heap, (now + max(0.0, d), self._n, sock, data, dest))
        if copies == 2:
            c[f"{direction}_duplicated"] += 1

    def _session(self, addr):
        s = self._sessions.get(addr)
        if s is None:
            if len(self._sessions) >= self.max_sessions:
                old_addr, old = self._sessions.popitem(last=False)
                del self._by_sock[old]
                old.close()
                self.counters["sessions_dropped"] += 1
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind((self.bind, 0))
            s.setblocking(False)
            self._sessions[addr] = s
            self._by_sock[s] = addr
        self._sessions.move_to_end(addr)
        return s

    def _loop(self):
        while not self._stop.is_set():
            timeout = 0.2 if not self._heap else max(0.0, min(0.2, self._heap[0][0] - self._monotonic()))
            socks = [self._listen, self._wake_r, *self._by_sock]
            try:
                readable, _, _ = select.select(socks, [], [], timeout)
            except (OSError, ValueError):
                continue
            for s in readable:
                if s is self._wake_r:
                    self._wake_r.recv(64)
                    continue
                for _ in range(256):
                    try:
                        data, addr = s.recvfrom(65536)
                    except (BlockingIOError, InterruptedError):
                        break
                    except OSError:
                        self.counters["recv_errors"] += 1
                        break
                    if s is self._listen:
                        self._schedule(self.up, "up", self._session(addr), data, self.upstream)
                    elif s in self._by_sock:
                        self._schedule(self.down, "down", self._listen, data, self._by_sock[s])
            now = self._monotonic()
            while self._heap and self._heap[0][0] <= now:
                due, _, sock, data, dest = heapq.heappop(self._heap)
                try:
                    sock.sendto(data, dest)
                    self.counters["forwarded"] += 1
                    late = self._monotonic() - due
                    self.lateness_sum += late
                    self.lateness_max = max(self.lateness_max, late)
                except OSError:  # a session socket closed meanwhile, or ICMP
                    self.counters["send_errors"] += 1
