"""Stamp <-> epoch conversions (the single place ROS time enters the core)."""

from __future__ import annotations

import pytest
from builtin_interfaces.msg import Time

from geosync_propagator.conversions import epoch_from_stamp, stamp_from_epoch
from geosync_propagator.core.timescales import Epoch


def test_stamp_round_trip_to_the_nanosecond():
    stamp = Time(sec=1_120_262_400, nanosec=123_456_789)  # 2005-07-02T00:00:00.123456789Z
    epoch = epoch_from_stamp(stamp)
    assert epoch.utc_iso(decimals=6).startswith("2005-07-02T00:00:00.123457")
    back = stamp_from_epoch(epoch)
    assert (back.sec, back.nanosec) == (stamp.sec, stamp.nanosec)


def test_stamp_is_read_as_utc_posix_time():
    epoch = epoch_from_stamp(Time(sec=1_120_262_400, nanosec=0))
    assert epoch - Epoch.from_utc_iso("2005-07-02T00:00:00Z") == pytest.approx(0.0, abs=1e-9)


def test_invalid_nanoseconds_are_rejected():
    with pytest.raises(ValueError, match="nanosec"):
        epoch_from_stamp(Time(sec=0, nanosec=1_000_000_000))
