"""``xrlab sync-server`` and ``xrlab sync-client``: the UDP time-sync protocol from the shell.

The server speaks both the authors' protocol (registration ``"<Name>:<ip>"``, a stream of
8-byte timestamps, ``"Stop Sync"``) and the NTP-style four-timestamp exchange on one port; see
:mod:`xrlab.netsync.protocol`. It binds loopback unless told otherwise, prints
``listening on HOST:PORT`` on stdout once bound, logs each device's result on stderr, and on
SIGINT/SIGTERM (or ``--run-for`` seconds, or ``quit`` on the console) stops and prints a JSON
summary of its counters.
"""

from __future__ import annotations

import json
import logging
import signal
import sys
import threading
import time

from xrlab.errors import SyncError
from xrlab.netsync import protocol as P
from xrlab.cli._args import host_port as _hostport
from xrlab.cli._args import nonneg_float, port, positive_float, positive_int

CLOCKS = {"system": time.time, "monotonic": time.monotonic}


def add_sync_parsers(subparsers):
    p = subparsers.add_parser(
        "sync-server", help="serve the reference clock over UDP (authors' stream and NTP-style)",
        description=__doc__.splitlines()[0],
    )
    p.add_argument("--bind", default="127.0.0.1", help="address to bind (default loopback; 0.0.0.0 for a LAN)")
    p.add_argument("--port", type=port, default=P.DEFAULT_SERVER_PORT, help="UDP port (default %(default)s; 0 = any free)")
    p.add_argument("--device-port", type=port, default=P.DEFAULT_DEVICE_PORT,
                   help="devices' port for the authors' stream with --reply-to message (default %(default)s)")
    p.add_argument("--reply-to", choices=["message", "source"], default="message",
                   help="stream to the ip in the registration at --device-port (the authors'), or to the "
                        "datagram's source address (default %(default)s)")
    p.add_argument("--allow-foreign-ip", action="store_true",
                   help="accept registrations naming an ip other than their source (off: no reflection)")
    p.add_argument("--duration", type=positive_float, default=P.AUTHORS_STREAM_DURATION_S,
                   help="length of the timestamp stream per device, s (default %(default)s)")
    p.add_argument("--interval", type=positive_float, default=P.AUTHORS_STREAM_INTERVAL_S,
                   help="period of the timestamp stream, s (default %(default)s)")
    p.add_argument("--stop-repeats", type=positive_int, default=1, help="times 'Stop Sync' is sent (default 1, as the authors)")
    p.add_argument("--clock", choices=sorted(CLOCKS), default="system", help="the clock served (default system)")
    p.add_argument("--logger", type=_hostport, default=("127.0.0.1", P.DEFAULT_LOGGER_PORT), metavar="HOST:PORT",
                   help="where Start/End Collection go (default 127.0.0.1:%d)" % P.DEFAULT_LOGGER_PORT)
    p.add_argument("--no-logger", action="store_true", help="send no Start/End Collection messages")
    p.add_argument("--max-clients", type=positive_int, default=256, help="bound of the registration table")
    p.add_argument("--client-ttl", type=positive_float, default=60.0, help="forget finished/idle clients after this many s")
    p.add_argument("--run-for", type=nonneg_float, default=None, metavar="SECONDS", help="stop after this long")
    p.add_argument("--console", action="store_true",
                   help="read commands on stdin: begin, end, status, quit (the authors' server console)")
    p.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    p.set_defaults(func=_serve)

    c = subparsers.add_parser("sync-client", help="measure this host's clock offset to a sync server",
                              description="Query a sync server; prints the offset as JSON "
                                          "(t_reference = t_device + offset_s).")
    c.add_argument("--server", type=_hostport, default=("127.0.0.1", P.DEFAULT_SERVER_PORT), metavar="HOST:PORT")
    c.add_argument("--method", choices=["ntp", "authors"], default="ntp")
    c.add_argument("--name", default="xrlab", help="device name (default %(default)s)")
    c.add_argument("--bind", type=_hostport, default=("127.0.0.1", 0), metavar="HOST:PORT",
                   help="local address (the authors' devices use port 8888)")
    c.add_argument("-n", type=positive_int, default=32, help="NTP-style exchanges (default %(default)s)")
    c.add_argument("--interval", type=nonneg_float, default=0.05, help="s between NTP-style requests")
    c.add_argument("-k", type=positive_int, default=8, help="lowest-delay samples kept (default %(default)s)")
    c.add_argument("--averaging", choices=["last_half", "all", "median", "trimmed_mean"], default="last_half",
                   help="authors' method: last_half (AVP) or all (Unity)")
    c.add_argument("--timeout", type=positive_float, default=30.0, help="seconds to wait for the server")
    c.set_defaults(func=_client)


def _serve(args):
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO, stream=sys.stderr,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")
    try:
        stream = P.StreamConfig(device_port=args.device_port, reply_to=args.reply_to,
                                allow_foreign_ip=args.allow_foreign_ip, duration_s=args.duration,
                                interval_s=args.interval, stop_repeats=args.stop_repeats)
        limits = P.ServerLimits(max_clients=args.max_clients, client_ttl_s=args.client_ttl)
        server = P.SyncServer(args.bind, args.port, stream=stream, limits=limits, clock=CLOCKS[args.clock],
                              logger_address=None if args.no_logger else args.logger)
    except OSError as exc:  # address in use, not this host's, unresolvable name
        raise SyncError(f"cannot listen on {args.bind}:{args.port}: {exc.strerror or exc}; pick another "
                        "--bind/--port (--port 0 takes any free port)") from None
    host, port = server.address
    print(f"xrlab sync-server: listening on {host}:{port}", flush=True)

    def _stop(signum, frame):
        server.stop(timeout=0)

    old = {s: signal.signal(s, _stop) for s in (signal.SIGINT, signal.SIGTERM)}
    timer = None
    if args.run_for is not None:
        timer = threading.Timer(args.run_for, server.stop, kwargs=dict(timeout=0))
        timer.daemon = True
        timer.start()
    if args.console:
        threading.Thread(target=_console, args=(server,), daemon=True).start()
    try:
        server.serve_forever()
    finally:
        if timer is not None:
            timer.cancel()
        for s, h in old.items():
            signal.signal(s, h)
        stats = server.stats()
        results = list(server.results)
        server.close()
    print(json.dumps(dict(stats=stats, results=results), default=str), flush=True)
    return 0


def _console(server):
    for line in sys.stdin:
        cmd = line.strip().lower()
        try:
            if cmd == "begin":
                print("started:", server.begin_collection(), flush=True)
            elif cmd == "end":
                print("stopped devices:", server.end_collection(), flush=True)
            elif cmd == "status":
                print(json.dumps(dict(stats=server.stats(), clients=server.clients()), default=str), flush=True)
            elif cmd in ("quit", "exit"):
                break
            elif cmd:
                print("commands: begin, end, status, quit", flush=True)
        except SyncError as exc:
            print(f"error: {exc}", flush=True)
    server.stop(timeout=0)


def _client(args):
    with P.SyncClient(args.server, bind=args.bind, name=args.name) as c:
        if args.method == "ntp":
            est = c.ntp_sync(n=args.n, interval=args.interval, k=args.k)
        else:
            est = c.authors_sync(averaging=args.averaging, timeout=args.timeout)
    out = dict(offset_s=est.offset_s, uncertainty_s=est.uncertainty_s, n_samples=est.n,
               method=est.method, rtt_s=est.rtt_s)
    for key in ("min_delay_s", "max_error_bound_s", "stop_received", "sent", "received"):
        if key in est.details:
            out[key] = est.details[key]
    print(json.dumps(out), flush=True)
    return 0
