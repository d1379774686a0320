"""Stamp <-> epoch and estimate -> orbit conversions (the single place ROS enters the core)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from builtin_interfaces.msg import Time

from geosync_msgs.msg import OrbitEstimate
from geosync_propagator.conversions import (
    epoch_from_stamp,
    orbit_state_from_estimate,
    stamp_from_epoch,
)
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


def _estimate(srp: float) -> OrbitEstimate:
    msg = OrbitEstimate(object_id="TDRS-8", srp_cr_area_to_mass=srp)
    msg.header.stamp = Time(sec=1_120_262_400, nanosec=0)
    c = msg.cartesian
    c.position.x, c.position.y, c.velocity.y = 4.2164e7, 1.0e3, 3074.7
    msg.covariance_cartesian = np.diag([1e4, 1e4, 1e4, 1e-4, 1e-4, 1e-4]).ravel().tolist()
    return msg


def test_orbit_state_carries_the_estimates_srp_product():
    orbit = orbit_state_from_estimate(_estimate(0.05))
    assert orbit.cr_area_to_mass == 0.05  # the float64 of the message, unchanged
    assert orbit.state.tolist() == [4.2164e7, 1.0e3, 0.0, 0.0, 3074.7, 0.0]
    assert orbit.covariance is not None and orbit.covariance[0, 0] == 1e4
    assert orbit.epoch - Epoch.from_utc_iso("2005-07-02T00:00:00Z") == pytest.approx(0.0,
                                                                                   abs=1e-9)


def test_zero_srp_product_falls_back_to_the_configured_one():
    # 0 is what an estimator older than the field leaves in the message
    assert orbit_state_from_estimate(_estimate(0.0)).cr_area_to_mass is None


@pytest.mark.parametrize("srp", [-0.01, math.nan, math.inf])
def test_invalid_srp_product_is_refused(srp):
    with pytest.raises(ValueError, match="srp_cr_area_to_mass"):
        orbit_state_from_estimate(_estimate(srp))


def test_estimate_without_id_or_with_a_bad_state_is_refused():
    nameless = _estimate(0.0)
    nameless.object_id = ""
    with pytest.raises(ValueError, match="empty object_id"):
        orbit_state_from_estimate(nameless)
    bad = _estimate(0.0)
    bad.cartesian.position.z = math.nan
    with pytest.raises(ValueError, match="non-finite state"):
        orbit_state_from_estimate(bad)
