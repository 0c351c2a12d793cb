"""Helpers shared by the real-socket sync tests."""

import numpy as np


def assert_ntp_within_its_bound(est, true, slack=1e-4):
    """An NTP-style estimate is within half the largest round trip it kept of the true offset.

    Each exchange's offset error is half the asymmetry of its two one-way delays, at most half
    its round trip, so the median of the kept exchanges is within half the largest kept round
    trip: a bound that holds however loaded the machine is (``slack`` s for clock reads). The
    precision on a known path is asserted on an injected clock (test_sync_server_clock.py).
    """
    bound = float(np.max(est.details["kept_delays_s"])) / 2 + slack
    err = est.offset_s - true
    assert abs(err) <= bound, f"offset error {err * 1e3:+.3f} ms beyond the bound {bound * 1e3:.3f} ms ({est})"
    return err
