"""UDP time synchronisation of XR devices to a reference host (the mocap server).

Two exchanges share one server socket:

**The authors' protocol** (XR Reality Check testbed, reproduced exactly; see
``docs/reference-testbed.md`` section 2):

1. The device sends the ASCII registration ``"<Name>:<ip>"`` (e.g. ``b"AppleVisionPro:10.0.0.7"``)
   to the server port (6666) every 1 s until the first timestamp arrives.
2. The server answers by streaming its clock, one 8-byte little-endian double
   (``struct.pack('<d', ts)``, seconds) every 0.1 s for 8 s to the device port (8888), then
   the ASCII ``"Stop Sync"``. Later it sends ``"Stop Collection"`` to every device.
3. To the logger port (10000) it sends ``"Start Collection: ['AppleVisionPro', ...]"`` (the
   Python list repr of the registered names without ``SensorCollector``) and ``"End Collection"``.
4. The device computes, per packet, ``diff = server_ts - local_now`` and, on ``"Stop Sync"``,
   averages them: the Apple Vision Pro app takes the mean of the *last half*, the Unity apps
   the mean of *all* of them. There is no round-trip compensation, so the result is biased by
   the one-way delay (``diff = offset - d_down``).

**An NTP-style exchange** that measures the round trip: the client sends a request stamped
``t1`` (client clock); the server stamps its receive time ``t2`` and send time ``t3``; the
client stamps the reply's arrival ``t4``. Then::

    offset = ((t2 - t1) + (t3 - t4)) / 2        delay = (t4 - t1) - (t3 - t2)

Only an *asymmetry* of the two one-way delays biases ``offset`` (by half of it, at most half
the delay); queueing and scheduling only add delay, so the samples with the lowest delay are the
best, and their median is a robust estimate (:func:`offset_lowest_delay`).

Packet format of the NTP-style exchange (little-endian, fixed 56 bytes; anything else is
refused and counted)::

    offset size field
    0      4    magic b"XRTS"
    4      1    version (1)
    5      1    kind: 1 request, 2 reply, 3 report (client -> server: its final result)
    6      2    flags (0; reserved)
    8      4    sequence number (u32), echoed in the reply
    12     4    session id (u32, random per client run), echoed in the reply
    16     16   device name, ASCII, NUL padded
    32     8    t1: client send time (request and reply); offset_s in a report
    40     8    t2: server receive time (reply); uncertainty_s in a report
    48     8    t3: server send time (reply); rtt_s in a report

Sign convention (everywhere in xrlab): ``t_reference = t_device + offset_s`` (with what a pose
latency and the sync's residual do to it: :mod:`xrlab.core.conventions`).
"""

from __future__ import annotations

import collections
import heapq
import ipaddress
import logging
import os
import re
import select
import socket
import struct
import threading
import time
from dataclasses import dataclass, replace

import numpy as np

from xrlab.core.offset import TimeOffset
from xrlab.errors import PacketError, SyncError

__all__ = [
    "DEFAULT_SERVER_PORT",
    "DEFAULT_DEVICE_PORT",
    "DEFAULT_LOGGER_PORT",
    "AUTHORS_STREAM_DURATION_S",
    "AUTHORS_STREAM_INTERVAL_S",
    "AUTHORS_BEACON_INTERVAL_S",
    "STOP_SYNC",
    "STOP_COLLECTION",
    "END_COLLECTION",
    "PACKET_MAGIC",
    "PACKET_VERSION",
    "PACKET_SIZE",
    "KIND_REQUEST",
    "KIND_REPLY",
    "KIND_REPORT",
    "SyncPacket",
    "registration_message",
    "parse_registration",
    "timestamp_message",
    "parse_timestamp",
    "start_collection_message",
    "ntp_offsets",
    "offset_mean",
    "offset_last_half_mean",
    "offset_median",
    "offset_trimmed_mean",
    "offset_lowest_delay",
    "DISPOSITIONS",
    "StreamConfig",
    "ServerLimits",
    "SyncServer",
    "SyncClient",
]

log = logging.getLogger("xrlab.netsync")

DEFAULT_SERVER_PORT = 6666
DEFAULT_DEVICE_PORT = 8888
DEFAULT_LOGGER_PORT = 10000
AUTHORS_STREAM_DURATION_S = 8.0
AUTHORS_STREAM_INTERVAL_S = 0.1
AUTHORS_BEACON_INTERVAL_S = 1.0
STOP_SYNC = b"Stop Sync"
STOP_COLLECTION = b"Stop Collection"
END_COLLECTION = b"End Collection"
SENSOR_COLLECTOR = "SensorCollector"

PACKET_MAGIC = b"XRTS"
PACKET_VERSION = 1
KIND_REQUEST, KIND_REPLY, KIND_REPORT = 1, 2, 3
_PACKET = struct.Struct("<4sBBHII16sddd")
PACKET_SIZE = _PACKET.size  # 56
_TS = struct.Struct("<d")
_NAME_RE = re.compile(r"^[A-Za-z0-9_.\-]{1,64}$")


# --------------------------------------------------------------------------- messages
@dataclass(frozen=True)
class SyncPacket:
    """One packet of the NTP-style exchange (see the module docstring for the layout)."""

    kind: int
    sequence: int
    session: int
    name: str = ""
    t1: float = 0.0
    t2: float = 0.0
    t3: float = 0.0
    flags: int = 0

    def pack(self) -> bytes:
        name = self.name.encode("ascii", "replace")[:16]
        return _PACKET.pack(PACKET_MAGIC, PACKET_VERSION, self.kind, self.flags, self.sequence & 0xFFFFFFFF,
                            self.session & 0xFFFFFFFF, name, self.t1, self.t2, self.t3)

    @classmethod
    def unpack(cls, data: bytes) -> "SyncPacket":
        """Parse and validate; raises :class:`PacketError` (``bad_size``, ``bad_magic``,
        ``bad_version``, ``bad_kind``, ``bad_value``)."""
        if len(data) != PACKET_SIZE:
            raise PacketError("bad_size", f"sync packet of {len(data)} bytes, expected {PACKET_SIZE}")
        magic, ver, kind, flags, seq, sess, name, t1, t2, t3 = _PACKET.unpack(data)
        if magic != PACKET_MAGIC:
            raise PacketError("bad_magic", f"magic {magic!r}, expected {PACKET_MAGIC!r}")
        if ver != PACKET_VERSION:
            raise PacketError("bad_version", f"version {ver}, expected {PACKET_VERSION}")
        if kind not in (KIND_REQUEST, KIND_REPLY, KIND_REPORT):
            raise PacketError("bad_kind", f"kind {kind}")
        if not (np.isfinite(t1) and np.isfinite(t2) and np.isfinite(t3)):
            raise PacketError("bad_value", "non-finite timestamp")
        return cls(kind, seq, sess, name.rstrip(b"\0").decode("ascii", "replace"), t1, t2, t3, flags)


def registration_message(name: str, ip: str) -> bytes:
    """The authors' device registration ``b"<Name>:<ip>"`` (ASCII)."""
    if not _NAME_RE.match(name):
        raise SyncError(f"device name {name!r}: use 1-64 characters of A-Z a-z 0-9 _ . -")
    ipaddress.IPv4Address(ip)
    return f"{name}:{ip}".encode("ascii")


def parse_registration(data: bytes):
    """``(name, ip)`` from a registration datagram; raises ValueError if it is not one."""
    if len(data) > 128:
        raise ValueError("registration too long")
    text = data.decode("ascii")  # UnicodeDecodeError is a ValueError
    name, sep, ip = text.partition(":")
    if not sep or not _NAME_RE.match(name):
        raise ValueError(f"not a registration: {text[:40]!r}")
    ipaddress.IPv4Address(ip.strip())
    return name, ip.strip()


def timestamp_message(ts: float) -> bytes:
    """The authors' server timestamp: 8-byte little-endian double, seconds."""
    return _TS.pack(ts)


def parse_timestamp(data: bytes) -> float:
    if len(data) != 8:
        raise ValueError(f"timestamp datagram of {len(data)} bytes, expected 8")
    return _TS.unpack(data)[0]


def start_collection_message(names) -> bytes:
    """``b"Start Collection: ['AppleVisionPro', ...]"`` without ``SensorCollector`` (authors' logger message)."""
    return ("Start Collection: " + repr([n for n in names if n != SENSOR_COLLECTOR])).encode("ascii")


# --------------------------------------------------------------------------- estimators
def _network_offset(offset_s, uncertainty_s, n, method, rtt_s=None, details=None) -> TimeOffset:
    """A :class:`~xrlab.core.offset.TimeOffset` measured over the network (no correlation peak)."""
    return TimeOffset(offset_s=offset_s, uncertainty_s=uncertainty_s, method=method, correlation_peak=None, n=n,
                      details={} if details is None else details, rtt_s=rtt_s)


def _as_samples(x, what="offset samples"):
    a = np.asarray(x, dtype=np.float64).reshape(-1)
    if len(a) == 0:
        raise SyncError(f"no {what}: the exchange produced no usable packet")
    if not np.all(np.isfinite(a)):
        raise SyncError(f"{int((~np.isfinite(a)).sum())} non-finite {what}")
    return a


def _sem(a):
    return float(np.std(a, ddof=1) / np.sqrt(len(a))) if len(a) > 1 else float("inf")


def ntp_offsets(t1, t2, t3, t4):
    """Per-exchange offset and round-trip delay (s) from the four timestamps.

    ``t1`` client send, ``t2`` server receive, ``t3`` server send, ``t4`` client receive
    (client times on the device clock, server times on the reference clock).

    Returns
    -------
    offset : ndarray
        ``((t2 - t1) + (t3 - t4)) / 2`` (``t_reference = t_device + offset``).
    delay : ndarray
        ``(t4 - t1) - (t3 - t2)``, the network round trip without the server's processing.
    """
    t1, t2, t3, t4 = (np.asarray(a, dtype=np.float64) for a in (t1, t2, t3, t4))
    return ((t2 - t1) + (t3 - t4)) / 2.0, (t4 - t1) - (t3 - t2)


def offset_mean(diffs) -> TimeOffset:
    """The authors' Unity estimator: mean of all ``diff = server_ts - local_now`` (s)."""
    a = _as_samples(diffs)
    return _network_offset(float(a.mean()), _sem(a), len(a), "mean")


def offset_last_half_mean(diffs) -> TimeOffset:
    """The authors' Apple Vision Pro estimator: mean of the last half (``diffs[n // 2:]``)."""
    a = _as_samples(diffs)
    b = a[len(a) // 2:]
    return _network_offset(float(b.mean()), _sem(b), len(b), "last_half_mean")


def _median_sem(a):
    """Standard error of the median of ``a``: ``1.2533 * 1.4826 MAD / sqrt(n)`` (normal samples)."""
    mad = 1.4826 * np.median(np.abs(a - np.median(a)))
    return float(1.2533 * mad / np.sqrt(len(a)))


def offset_median(diffs) -> TimeOffset:
    """Median of the offset samples; uncertainty ``1.2533 * 1.4826 MAD / sqrt(n)``."""
    a = _as_samples(diffs)
    return _network_offset(float(np.median(a)), _median_sem(a), len(a), "median")


def offset_trimmed_mean(diffs, proportion=0.1) -> TimeOffset:
    """Mean after cutting ``proportion`` of the samples at each end."""
    a = _as_samples(diffs)
    if not 0 <= proportion < 0.5:
        raise SyncError(f"proportion must be in [0, 0.5), got {proportion}")
    k = int(proportion * len(a))  # as scipy.stats.trim_mean
    b = np.sort(a)[k: len(a) - k]
    return _network_offset(float(b.mean()), _sem(b), len(b), "trimmed_mean")


def offset_lowest_delay(offsets, delays, k=8) -> TimeOffset:
    """Median offset of the ``k`` exchanges with the lowest round-trip delay (NTP-style).

    Parameters
    ----------
    offsets, delays : array_like
        From :func:`ntp_offsets`, seconds.
    k : int
        Number of lowest-delay samples kept (all, if fewer).

    Returns
    -------
    TimeOffset
        ``rtt_s`` is the median delay of all samples; ``details`` has ``min_delay_s`` and
        ``max_error_bound_s = min_delay_s / 2`` (the worst case of a fully asymmetric path).
    """
    o = _as_samples(offsets)
    d = _as_samples(delays, "delay samples")
    if len(o) != len(d):
        raise SyncError(f"{len(o)} offsets but {len(d)} delays")
    k = max(1, min(int(k), len(o)))
    idx = np.argsort(d, kind="stable")[:k]
    sel = o[idx]
    unc = _median_sem(sel) if k > 1 else float(d[idx[0]] / 2)
    return _network_offset(float(np.median(sel)), unc, k, "lowest_delay_median", float(np.median(d)),
                          dict(min_delay_s=float(d.min()), max_error_bound_s=float(d.min() / 2),
                               kept_delays_s=d[idx], n_exchanges=len(o)))


_AVERAGING = {"last_half": offset_last_half_mean, "avp": offset_last_half_mean, "all": offset_mean,
              "unity": offset_mean, "median": offset_median, "trimmed_mean": offset_trimmed_mean}


# --------------------------------------------------------------------------- server
@dataclass
class _Client:
    name: str
    ip: str
    dest: tuple
    registered: float  # monotonic
    last_seen: float
    gen: int
    n_total: int
    status: str = "streaming"
    sent: int = 0
    slot: int = 0


#: every datagram the server receives is counted under exactly one of these (see SyncServer.stats)
DISPOSITIONS = ("ntp_requests", "reports", "registrations", "duplicate_registrations", "ip_mismatch",
                "oversized", "malformed", "bad_size", "bad_magic", "bad_version", "bad_kind", "bad_value")
_ACTIONS = ("ntp_replies", "stream_packets", "streams_completed", "evicted", "expired", "resyncs",
            "peers_evicted", "send_errors", "recv_errors", "stream_slots_skipped")


@dataclass(frozen=True)
class StreamConfig:
    """The authors' timestamp stream, as :class:`SyncServer` serves it.

    Attributes
    ----------
    device_port : int
        Where the stream goes with ``reply_to="message"`` (the authors' 8888).
    reply_to : {"message", "source"}
        ``"message"``: stream to ``(ip in the registration, device_port)``, as the authors do
        (the ip must equal the datagram's source ip unless ``allow_foreign_ip``, so the server
        cannot be used to flood a third host); ``"source"``: stream to the registration's source
        address (through NAT, relays, or with ephemeral device ports).
    allow_foreign_ip : bool
        Accept registrations naming an ip other than their source (with ``"message"``).
    duration_s, interval_s : float
        Seconds: length of one device's stream and the period of its packets (the authors' 8 s
        and 0.1 s).
    stop_repeats : int
        How many times ``"Stop Sync"`` is sent (the authors send it once).
    """

    device_port: int = DEFAULT_DEVICE_PORT
    reply_to: str = "message"
    allow_foreign_ip: bool = False
    duration_s: float = AUTHORS_STREAM_DURATION_S
    interval_s: float = AUTHORS_STREAM_INTERVAL_S
    stop_repeats: int = 1

    def __post_init__(self):
        if self.reply_to not in ("message", "source"):
            raise SyncError(f"reply_to must be 'message' or 'source', got {self.reply_to!r}")
        if not (self.interval_s > 0 and self.duration_s >= 0):
            raise SyncError("stream interval_s must be > 0 and duration_s >= 0 seconds")
        for name, kind in (("device_port", int), ("duration_s", float), ("interval_s", float),
                           ("stop_repeats", int)):
            object.__setattr__(self, name, kind(getattr(self, name)))


@dataclass(frozen=True)
class ServerLimits:
    """The bounds that keep every table and the log of :class:`SyncServer` finite.

    Attributes
    ----------
    max_clients : int
        Bound of the registration table; when full, the least recently seen entry is evicted.
    client_ttl_s : float
        Seconds after which finished registrations and idle NTP peers are forgotten.
    max_peers, max_results : int
        Bounds of the NTP peer table and of the results log.
    max_packet : int
        Bytes; larger datagrams are counted as ``oversized`` and ignored.
    recv_batch : int
        Datagrams read per turn of the loop before the due stream packets are sent.
    log_rate : int
        At most this many log messages per second (the rest are counted as ``log_suppressed``).
    """

    max_clients: int = 256
    client_ttl_s: float = 60.0
    max_peers: int = 1024
    max_results: int = 1024
    max_packet: int = 1024
    recv_batch: int = 256
    log_rate: int = 20

    def __post_init__(self):
        if self.max_clients < 1 or self.max_peers < 1:
            raise SyncError("max_clients and max_peers must be >= 1")
        for name in ("max_clients", "max_peers", "max_results", "max_packet", "recv_batch", "log_rate"):
            object.__setattr__(self, name, int(getattr(self, name)))
        object.__setattr__(self, "client_ttl_s", float(self.client_ttl_s))


class SyncServer:
    """UDP time-sync server: the authors' timestamp stream and NTP-style replies on one port.

    Parameters
    ----------
    bind : str
        Address to bind; loopback by default (pass ``"0.0.0.0"`` to serve a real network).
    port : int
        UDP port (the authors' 6666; 0 picks a free one, see :attr:`address`).
    stream : StreamConfig
        The authors' timestamp stream: where it goes, how long, how often.
    logger_address : (str, int) or None
        Where ``"Start Collection: [...]"`` / ``"End Collection"`` go (the authors' ViconLogger on
        10000); None sends neither.
    limits : ServerLimits
        Bounds of the tables, the datagram size and the log rate.
    clock : callable
        ``clock() -> float`` seconds: the reference clock whose time is served (default
        :func:`time.time`). Tests inject offsets on the client side.
    monotonic : callable
        ``monotonic() -> float`` seconds: the clock that schedules the streams and ages the
        tables (default :func:`time.monotonic`; tests drive it by hand with :meth:`poll`).

    Notes
    -----
    One thread runs :meth:`serve_forever` (or :meth:`start` spawns it): a ``select`` loop that
    answers NTP requests as they arrive and sends every stream packet when it is due. All state
    is bounded (:class:`ServerLimits`; the due-heap is compacted); nothing is queued in user
    space, bursts beyond the kernel buffer are dropped by the kernel.
    Every datagram is either served or counted under a reason (:meth:`stats`).
    """

    def __init__(self, bind="127.0.0.1", port=DEFAULT_SERVER_PORT, *, stream=StreamConfig(),
                 logger_address=("127.0.0.1", DEFAULT_LOGGER_PORT), limits=ServerLimits(), clock=time.time,
                 monotonic=time.monotonic):
        self.stream = stream
        self.limits = limits
        self.logger_address = logger_address
        self.clock = clock
        self._monotonic = monotonic
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
            self._sock.bind((bind, int(port)))
        except OSError as exc:
            self._sock.close()
            raise SyncError(f"cannot bind UDP {bind}:{port}: {exc}") from exc
        self._sock.setblocking(False)
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread = None
        self._closed = False
        self._clients: collections.OrderedDict = collections.OrderedDict()
        self._peers: collections.OrderedDict = collections.OrderedDict()
        self._heap = []
        self._gen = 0
        self._seq = 0
        self.results = collections.deque(maxlen=limits.max_results)
        self.counters = collections.Counter()
        self._last_sweep = self._monotonic()
        self._log_window, self._log_count, self._log_suppressed = self._monotonic(), 0, 0

    # ------------------------------------------------------------ lifecycle
    @property
    def address(self):
        """``(host, port)`` the server is bound to."""
        return self._sock.getsockname()

    def start(self):
        """Serve in a daemon thread; returns self."""
        if self._thread is not None:
            return self
        self._thread = threading.Thread(target=self.serve_forever, name="xrlab-sync-server", daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout=5.0):
        """Stop serving (safe from any thread or a signal handler) and wait for the loop."""
        self._stop.set()
        try:
            self._wake_w.send(b"x")
        except OSError:
            pass
        t = self._thread
        if t is not None and t is not threading.current_thread():
            t.join(timeout)

    def close(self):
        """Stop and close the sockets."""
        self.stop()
        if not self._closed:
            self._closed = True
            for s in (self._sock, self._wake_r, self._wake_w):
                s.close()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.close()

    def serve_forever(self):
        """Run the loop in the calling thread until :meth:`stop`."""
        log.info("sync server on %s:%d (reply_to=%s)", *self.address, self.stream.reply_to)
        while not self._stop.is_set():
            timeout = self._timeout()
            try:
                readable, _, _ = select.select([self._sock, self._wake_r], [], [], timeout)
            except (OSError, ValueError):
                if self._stop.is_set():
                    break
                raise
            if self._wake_r in readable:
                try:
                    self._wake_r.recv(64)
                except OSError:
                    pass
            self.poll(self._sock in readable)
        log.info("sync server stopped: %s", dict(self.counters))

    def poll(self, readable=True):
        """One turn of the loop without waiting: read what is queued (if ``readable``), send what
        is due, and once a second forget expired entries. :meth:`serve_forever` calls it after
        each ``select``; a test can call it directly, with an injected ``monotonic`` clock."""
        if readable:
            self._drain()
        self._run_due()
        now = self._monotonic()
        if now - self._last_sweep > 1.0:
            self._sweep(now)

    def _log(self, level, msg, *args):
        """Log at most ``log_rate`` messages per second (a flood must not flood the log too)."""
        now = self._monotonic()
        if now - self._log_window >= 1.0:
            if self._log_suppressed:
                log.warning("%d log messages suppressed in the last second", self._log_suppressed)
            self._log_window, self._log_count, self._log_suppressed = now, 0, 0
        if self._log_count < self.limits.log_rate:
            self._log_count += 1
            log.log(level, msg, *args)
        else:
            self._log_suppressed += 1
            self.counters["log_suppressed"] += 1

    # ------------------------------------------------------------ introspection
    def stats(self):
        """Counters and table sizes (a snapshot).

        ``received`` equals the sum of the :data:`DISPOSITIONS` counters; ``ntp_replies``,
        ``stream_packets``, ``streams_completed``, ``evicted``, ``expired``, ``send_errors`` etc.
        count what the server did.
        """
        with self._lock:
            s = dict.fromkeys(("received",) + DISPOSITIONS + _ACTIONS, 0)
            s.update(self.counters)
            s.update(clients=len(self._clients), peers=len(self._peers), heap=len(self._heap),
                     results=len(self.results))
        return s

    def clients(self):
        """The registration table as a list of dicts (a snapshot)."""
        with self._lock:
            return [dict(name=c.name, ip=c.ip, dest=c.dest, status=c.status, sent=c.sent)
                    for c in self._clients.values()]

    # ------------------------------------------------------------ internals
    def _timeout(self):
        with self._lock:
            if not self._heap:
                return 0.25
            return min(0.25, max(0.0, self._heap[0][0] - self._monotonic()))

    def _drain(self):
        for _ in range(self.limits.recv_batch):
            try:
                data, addr = self._sock.recvfrom(self.limits.max_packet + 1)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # e.g. an ICMP error surfaced on the socket
                with self._lock:
                    self.counters["recv_errors"] += 1
                continue
            t_recv = self.clock()
            with self._lock:
                self.counters["received"] += 1
                self._handle(data, addr, t_recv)

    def _send(self, data, addr):
        try:
            self._sock.sendto(data, addr)
            return True
        except OSError:
            self.counters["send_errors"] += 1
            return False

    def _handle(self, data, addr, t_recv):
        c = self.counters
        if len(data) > self.limits.max_packet:
            c["oversized"] += 1
            return
        if data[:4] == PACKET_MAGIC:
            try:
                pkt = SyncPacket.unpack(data)
            except PacketError as exc:
                c[exc.reason] += 1
                return
            if pkt.kind == KIND_REQUEST:
                c["ntp_requests"] += 1
                reply = SyncPacket(KIND_REPLY, pkt.sequence, pkt.session, pkt.name, pkt.t1, t_recv, 0.0)
                # t3 as late as possible: pack everything else first
                head = reply.pack()[:48]
                if self._send(head + _TS.pack(self.clock()), addr):
                    c["ntp_replies"] += 1
                self._touch_peer(addr, pkt.name)
            elif pkt.kind == KIND_REPORT:
                c["reports"] += 1
                res = dict(name=pkt.name, address=addr, method="ntp", session=pkt.session, offset_s=pkt.t1,
                           uncertainty_s=pkt.t2, rtt_s=pkt.t3, reference_time=t_recv)
                self.results.append(res)
                self._log(logging.INFO, "device %s at %s:%d: offset %+.6f s +- %.6f s (rtt %.6f s, NTP-style)",
                         pkt.name, addr[0], addr[1], pkt.t1, pkt.t2, pkt.t3)
            else:
                c["bad_kind"] += 1  # a reply sent to the server
            return
        try:
            name, ip = parse_registration(data)
        except ValueError:
            c["malformed"] += 1
            return
        self._register(name, ip, addr)

    def _touch_peer(self, addr, name):
        now = self._monotonic()
        p = self._peers.get(addr)
        if p is None:
            if len(self._peers) >= self.limits.max_peers:
                self._peers.popitem(last=False)
                self.counters["peers_evicted"] += 1
            p = self._peers[addr] = dict(name=name, requests=0, first_seen=now)
        p["requests"] += 1
        p["last_seen"] = now
        self._peers.move_to_end(addr)

    def _register(self, name, ip, addr):
        c = self.counters
        if self.stream.reply_to == "message":
            if ip != addr[0] and not self.stream.allow_foreign_ip:
                c["ip_mismatch"] += 1
                return
            dest = (ip, self.stream.device_port)
        else:
            dest = addr
        key = (name, dest)
        now = self._monotonic()
        entry = self._clients.get(key)
        if entry is not None:
            entry.last_seen = now
            self._clients.move_to_end(key)
            if entry.status == "streaming":
                c["duplicate_registrations"] += 1
                return
            c["resyncs"] += 1  # a finished device registers again: a new sync
        else:
            if len(self._clients) >= self.limits.max_clients:
                self._sweep(now)
            if len(self._clients) >= self.limits.max_clients:
                old_key, old = self._clients.popitem(last=False)  # least recently seen
                c["evicted"] += 1
                self._log(logging.WARNING, "client table full (%d): evicted %s", self.limits.max_clients, old_key)
        c["registrations"] += 1
        self._gen += 1
        n_total = max(0, int(np.ceil(self.stream.duration_s / self.stream.interval_s - 1e-9)))
        entry = _Client(name, ip, dest, now, now, self._gen, n_total)
        self._clients[key] = entry
        self._clients.move_to_end(key)
        self._push(now, key, entry.gen)
        self._log(logging.INFO, "registered %s at %s:%d; streaming %.1f s every %.3f s", name, dest[0], dest[1],
                 self.stream.duration_s, self.stream.interval_s)

    def _push(self, due, key, gen):
        self._seq += 1
        heapq.heappush(self._heap, (due, self._seq, key, gen))
        if len(self._heap) > 4 * self.limits.max_clients + 64:  # drop entries of evicted clients
            self._heap = [h for h in self._heap if (e := self._clients.get(h[2])) is not None and e.gen == h[3]]
            heapq.heapify(self._heap)

    def _run_due(self):
        with self._lock:
            now = self._monotonic()
            while self._heap and self._heap[0][0] <= now:
                due, _, key, gen = heapq.heappop(self._heap)
                entry = self._clients.get(key)
                if entry is None or entry.gen != gen or entry.status != "streaming":
                    continue
                if entry.slot >= entry.n_total:
                    for _ in range(max(1, self.stream.stop_repeats)):
                        self._send(STOP_SYNC, entry.dest)
                    entry.status = "synced"
                    entry.last_seen = now
                    self.counters["streams_completed"] += 1
                    res = dict(name=entry.name, address=entry.dest, method="authors-stream", packets=entry.sent,
                               status="synced", duration_s=now - entry.registered)
                    self.results.append(res)
                    self._log(logging.INFO, "device %s at %s:%d synced (%d timestamps sent; not acknowledged by the device)",
                             entry.name, entry.dest[0], entry.dest[1], entry.sent)
                    continue
                if self._send(timestamp_message(self.clock()), entry.dest):
                    entry.sent += 1
                    self.counters["stream_packets"] += 1
                entry.slot += 1
                # slots on a fixed schedule from the registration (no drift); if the loop fell
                # behind (overload), the missed slots are skipped rather than sent in a burst
                nxt = entry.registered + entry.slot * self.stream.interval_s
                if nxt < now - self.stream.interval_s:
                    skip = int((now - nxt) / self.stream.interval_s)
                    entry.slot = min(entry.slot + skip, entry.n_total)
                    self.counters["stream_slots_skipped"] += skip
                    nxt = entry.registered + entry.slot * self.stream.interval_s
                self._push(nxt, key, gen)

    def _sweep(self, now):
        self._last_sweep = now
        with self._lock:
            for key in [k for k, e in self._clients.items()
                        if e.status != "streaming" and now - e.last_seen > self.limits.client_ttl_s]:
                del self._clients[key]
                self.counters["expired"] += 1
            for addr in [a for a, p in self._peers.items() if now - p["last_seen"] > self.limits.client_ttl_s]:
                del self._peers[addr]

    # ------------------------------------------------------------ collection control (authors' console)
    def begin_collection(self, *, require_all_synced=True):
        """Send ``"Start Collection: [...]"`` to the logger; returns the names.

        Like the authors' ``begin`` command it needs every registered device to be ``synced``
        (a status set by the server when its stream ends, not acknowledged by the device).
        """
        with self._lock:
            pending = [c.name for c in self._clients.values() if c.status == "streaming"]
            if require_all_synced and pending:
                raise SyncError(f"devices still syncing: {pending}; wait for their streams to finish")
            names = list(dict.fromkeys(c.name for c in self._clients.values() if c.status == "synced"))
        with self._lock:
            if self.logger_address is not None:
                self._send(start_collection_message(names), self.logger_address)
            self.counters["collections_started"] += 1
        log.info("collection started: %s", names)
        return names

    def end_collection(self):
        """Send ``"Stop Collection"`` to every device, then ``"End Collection"`` to the logger."""
        with self._lock:
            dests = [c.dest for c in self._clients.values()]
            for d in dests:
                self._send(STOP_COLLECTION, d)
            if self.logger_address is not None:
                self._send(END_COLLECTION, self.logger_address)
            self.counters["collections_ended"] += 1
        log.info("collection ended (%d devices told)", len(dests))
        return len(dests)


# --------------------------------------------------------------------------- client
class SyncClient:
    """Device-side client of :class:`SyncServer` (both exchanges).

    Parameters
    ----------
    server : (str, int)
        Server address.
    clock : callable
        The device clock, ``clock() -> float`` seconds (default :func:`time.time`).
    bind : (str, int)
        Local address; port 0 picks a free one. The authors' devices listen on 8888.
    name : str
        Device name sent in registrations and packets (e.g. ``"AppleVisionPro"``).
    """

    def __init__(self, server=("127.0.0.1", DEFAULT_SERVER_PORT), *, clock=time.time, bind=("127.0.0.1", 0),
                 name="xrlab"):
        self.server = (server[0], int(server[1]))
        self.clock = clock
        self.name = name
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.bind(bind)
        except OSError as exc:
            self._sock.close()
            raise SyncError(f"cannot bind UDP {bind}: {exc}") from exc
        self._sock.setblocking(False)

    @property
    def address(self):
        return self._sock.getsockname()

    def close(self):
        self._sock.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _recv(self, timeout, counts=None):
        """``(data, addr, t_local)``, or ``(None, None, None)`` on timeout or a receive error
        (ICMP port unreachable etc.), which is counted in ``counts["recv_errors"]``."""
        r, _, _ = select.select([self._sock], [], [], max(0.0, timeout))
        if not r:
            return None, None, None
        try:
            data, addr = self._sock.recvfrom(4096)
        except (BlockingIOError, InterruptedError):
            return None, None, None
        except OSError:  # ICMP port unreachable etc.: not a packet, so not "malformed" or "ignored"
            if counts is not None:
                counts["recv_errors"] += 1
            return None, None, None
        return data, addr, self.clock()

    # ------------------------------------------------------------ NTP-style
    def ntp_sync(self, n=32, interval=0.05, *, timeout=1.0, k=8, report=True) -> TimeOffset:
        """Offset by ``n`` four-timestamp exchanges, ``interval`` s apart.

        Requests are sent on schedule without waiting for replies; each reply is matched to its
        request by sequence number, session id and the echoed ``t1`` (late, duplicated and
        foreign packets are counted and ignored); a request without reply after ``timeout`` s
        is lost. The estimate is :func:`offset_lowest_delay` with ``k``. With ``report`` the
        result is sent to the server, which logs it. ``details["n_<reason>"]`` counts what went
        wrong (``lost``, ``malformed``, ``foreign``, ``late_or_duplicate``, ``send_errors``,
        ``recv_errors``, ``report_send_errors``; a reason that never happened is absent).

        Raises
        ------
        SyncError
            No reply at all.
        """
        session = int.from_bytes(os.urandom(4), "little")
        outstanding = {}  # seq -> (t1, monotonic send time)
        samples = []
        counts = collections.Counter()
        seq = 0
        start = time.monotonic()
        next_send = start
        while True:
            now = time.monotonic()
            for s in [s for s, (_, ts) in outstanding.items() if now - ts > timeout]:
                del outstanding[s]
                counts["lost"] += 1
            if seq >= n and not outstanding:
                break
            if seq < n and now >= next_send:
                self._drain_replies(outstanding, samples, counts, session)  # keep the socket buffer empty
                t1 = self.clock()
                pkt = SyncPacket(KIND_REQUEST, seq, session, self.name, t1).pack()
                try:
                    self._sock.sendto(pkt, self.server)
                    outstanding[seq] = (t1, now)
                except OSError:
                    counts["send_errors"] += 1
                seq += 1
                next_send += interval
                continue
            wait = (next_send - now) if seq < n else min(ts for _, ts in outstanding.values()) + timeout - now
            data, _, t4 = self._recv(wait, counts)
            if data is not None:
                self._accept_reply(data, t4, outstanding, samples, counts, session)
        if not samples:
            raise SyncError(f"no reply from the sync server at {self.server[0]}:{self.server[1]} to {n} requests "
                            f"({dict(counts)}); is it running, and is the port reachable?")
        a = np.array(samples)
        off, delay = ntp_offsets(a[:, 0], a[:, 1], a[:, 2], a[:, 3])
        est = offset_lowest_delay(off, delay, k)
        if report:
            rep = SyncPacket(KIND_REPORT, seq, session, self.name, est.offset_s, est.uncertainty_s, est.rtt_s)
            try:
                self._sock.sendto(rep.pack(), self.server)
            except OSError:  # the estimate stands; the server just does not log it
                counts["report_send_errors"] += 1
        details = dict(est.details, samples=a, offsets_s=off, delays_s=delay, sent=seq, received=len(a),
                       **{f"n_{k_}": v for k_, v in counts.items()})
        return replace(est, details=details)

    def _accept_reply(self, data, t4, outstanding, samples, counts, session):
        try:
            p = SyncPacket.unpack(data)
        except PacketError:
            counts["malformed"] += 1
            return
        if p.kind != KIND_REPLY or p.session != session:
            counts["foreign"] += 1
            return
        rec = outstanding.get(p.sequence)
        if rec is None or rec[0] != p.t1:
            counts["late_or_duplicate"] += 1
            return
        del outstanding[p.sequence]
        samples.append((p.t1, p.t2, p.t3, t4))

    def _drain_replies(self, outstanding, samples, counts, session):
        while True:
            try:
                data, _ = self._sock.recvfrom(4096)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # ICMP port unreachable surfaced on the socket, or closed
                counts["recv_errors"] += 1
                return
            self._accept_reply(data, self.clock(), outstanding, samples, counts, session)

    # ------------------------------------------------------------ the authors' protocol
    def authors_sync(self, *, ip=None, averaging="last_half", beacon_interval=AUTHORS_BEACON_INTERVAL_S,
                     timeout=30.0, idle_timeout=2.0) -> TimeOffset:
        """The authors' device side: register, collect ``server_ts - local_now``, average on ``"Stop Sync"``.

        Parameters
        ----------
        ip : str, optional
            The ip put in the registration (default: this socket's address).
        averaging : {"last_half", "all", "median", "trimmed_mean"}
            ``"last_half"`` is the Apple Vision Pro app, ``"all"`` the Unity apps.
        beacon_interval : float
            Registration repeat period until the first timestamp (the authors' 1 s).
        timeout : float
            Give up (SyncError) if no timestamp arrives within this many seconds.
        idle_timeout : float
            Once the stream has started, finish without ``"Stop Sync"`` after this long with no
            packet (the authors' apps would wait forever; ``details["stop_received"]`` says
            which happened).
        """
        if averaging not in _AVERAGING:
            raise SyncError(f"averaging must be one of {sorted(_AVERAGING)}, got {averaging!r}")
        reg = registration_message(self.name, ip or self.address[0])
        diffs = []
        counts = collections.Counter()
        start = time.monotonic()
        next_beacon = start
        last_packet = None
        stop = False
        while True:
            now = time.monotonic()
            if not diffs and now >= next_beacon:
                try:
                    self._sock.sendto(reg, self.server)
                    counts["beacons"] += 1
                except OSError:
                    counts["send_errors"] += 1
                next_beacon += beacon_interval
            if not diffs and now - start > timeout:
                raise SyncError(f"no timestamp from the sync server at {self.server[0]}:{self.server[1]} within "
                                f"{timeout} s ({counts['beacons']} registrations sent)")
            if diffs and now - last_packet > idle_timeout:
                break
            wait = (next_beacon - now) if not diffs else (last_packet + idle_timeout - now)
            data, _, t_local = self._recv(min(wait, 0.25), counts)
            if data is None:
                continue
            if len(data) == 8:
                ts = parse_timestamp(data)
                if np.isfinite(ts):
                    diffs.append(ts - t_local)
                    last_packet = time.monotonic()
                else:
                    counts["bad_timestamps"] += 1
            elif data == STOP_SYNC:
                if diffs:
                    stop = True
                    break
                counts["early_stop"] += 1
            else:
                counts["ignored"] += 1
        est = _AVERAGING[averaging](diffs)
        details = dict(diffs_s=np.array(diffs), stop_received=stop, **{f"n_{k}": v for k, v in counts.items()})
        return replace(est, details=details)

    def wait_for(self, message=STOP_COLLECTION, timeout=10.0):
        """Wait for an ASCII control message (e.g. ``"Stop Collection"``); True if it came."""
        end = time.monotonic() + timeout
        while (left := end - time.monotonic()) > 0:
            data, _, _ = self._recv(left)
            if data == message:
                return True
        return False
