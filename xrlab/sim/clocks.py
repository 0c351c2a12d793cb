"""Device clocks and the authors' UDP time-sync protocol (reference-testbed §2), simulated.

Clock model (seconds; ``t`` is true time on the mocap (ROS) clock): a device's local clock reads
``l(t) = l_0 + (t - t_sync) (1 + drift)``; the protocol yields an ``offset`` and the device writes
``t_written = l(t_capture) + offset``. What that leaves, the **residual** ``r(t) = t_written -
t_capture``, the sign of an offset, how the pose latency enters it and so the offset a
data-driven estimator should find (``truth.json``'s ``time_offset_s``) are defined once in
:mod:`xrlab.core.conventions` (``SYNC_RESIDUAL``, ``TIME_OFFSET``, ``LATENCY``, ``TRUE_OFFSET``).

Protocol (as the code does it, not as the paper says): the server streams its "current time"
every 0.1 s for 8 s. That time is the stamp of the latest Vicon ``wand`` message, which is
``vicon_latency`` old when it reaches the server and quantised to the 100 Hz mocap frames, so
it lags true time by ``vicon_latency + U(0, 10 ms)``. Each packet takes a one-way delay (mean
5.21 ms, half the paper's 10.42 ms RTT, gamma-distributed jitter). On receipt the device
computes ``diff = server_ts - local_now``; the AVP averages the last half of the diffs, the
Unity apps all of them. Unity reads ``Time.timeAsDouble`` (the *frame-start* time) from its
receive thread, so its ``local_now`` is up to one frame early -- a bias of about half a frame
in the other direction. No round-trip compensation, so the residual is a few ms to ~15 ms.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ClockModel", "simulate_sync", "ONE_WAY_DELAY_S"]

ONE_WAY_DELAY_S = 0.00521  # half the paper's 10.42 ms mean UDP round trip


@dataclass(frozen=True)
class ClockModel:
    """What the sync protocol left on one device.

    ``residual_at_sync`` (s) and ``drift`` (s/s) give ``r(t) = residual_at_sync + drift (t - t_sync)``.
    """

    t_sync: float
    residual_at_sync: float
    drift: float
    offset: float
    n_packets: int
    meta: dict

    def residual(self, t):
        """``t_written - t_true`` (s) at true times ``t``."""
        return self.residual_at_sync + self.drift * (np.asarray(t, dtype=np.float64) - self.t_sync)

    def written(self, t):
        """The timestamps the device writes for captures at true times ``t`` (mocap clock)."""
        t = np.asarray(t, dtype=np.float64)
        return t + self.residual(t)


def simulate_sync(rng, *, api, t_sync, frame_period=None, drift_ppm_sd=15.0, vicon_latency=0.0015,
                  duration=8.0, interval=0.1, local_origin=None):
    """Run the UDP offset protocol once for a device and return its :class:`ClockModel`.

    Parameters
    ----------
    rng : numpy.random.Generator
    api : {"arkit", "unity"}
        Selects the averaging (AVP: last half, Unity: all) and the Unity frame-time read.
    t_sync : float
        True (mocap) time at the start of the sync stream, s.
    frame_period : float, optional
        Unity render period (s); the receive thread's ``Time.timeAsDouble`` is the start of
        the current frame.
    drift_ppm_sd : float
        Standard deviation of the device clock's rate error, parts per million.
    local_origin : float, optional
        The device clock's reading at ``t_sync`` (epoch seconds for the AVP's ``Date()``,
        seconds since app start for Unity). Drawn when not given.
    """
    drift = float(rng.normal(0.0, drift_ppm_sd * 1e-6))
    if local_origin is None:
        local_origin = t_sync + rng.normal(0, 0.3) if api == "arkit" else rng.uniform(30.0, 300.0)
    n = int(round(duration / interval))
    T = t_sync + np.arange(n) * interval + rng.normal(0, 2e-4, n)  # server send times (true)
    stale = vicon_latency + rng.uniform(0.0, 0.01, n)
    server_ts = T - stale
    k = 2.0  # gamma shape: delays >= 0 with a tail
    delay = 0.0005 + rng.gamma(k, (ONE_WAY_DELAY_S - 0.0005) / k, n)
    arrival = T + delay
    local_now = local_origin + (arrival - t_sync) * (1.0 + drift)
    if api == "unity":
        fp = frame_period or 1 / 60
        local_now = local_now - rng.uniform(0.0, fp, n)  # frame-start time, read late
    diffs = server_ts - local_now
    offset = float(diffs[n // 2:].mean() if api == "arkit" else diffs.mean())
    # residual at t_sync: l(t_sync) + offset - t_sync
    r0 = float(local_origin + offset - t_sync)
    return ClockModel(t_sync=float(t_sync), residual_at_sync=r0, drift=drift, offset=offset,
                      n_packets=n, meta={"api": api, "mean_delay_s": float(delay.mean()),
                                         "mean_staleness_s": float(stale.mean())})
