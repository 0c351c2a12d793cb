"""The UDP time-sync protocol of the authors' testbed (reference-testbed.md section 2).

An optional part: :mod:`~xrlab.netsync.protocol` (server, client, packets, NTP-style
estimators) and :mod:`~xrlab.netsync.relay` (an impairing UDP relay for tests). Only
:mod:`xrlab.cli` (``xrlab sync-server``, ``xrlab sync-client``) imports it; it imports only
:mod:`xrlab.errors` and :mod:`xrlab.core` (its estimates are :class:`xrlab.core.offset.TimeOffset`).
"""
