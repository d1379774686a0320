"""Stamp <-> epoch and estimate -> orbit conversions (the single place ROS enters the core)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from builtin_interfaces.msg import Time

from geosync_msgs.msg import OrbitEstimate
from geosync_propagator.conversions import (
    SRP_NEGATIVE_SIGMAS,
    SRP_PRODUCT_FLOOR,
    SrpProductError,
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


def _estimate(srp: float, sigma: float = 0.0) -> OrbitEstimate:
    msg = OrbitEstimate(object_id="TDRS-8", srp_cr_area_to_mass=srp,
                        srp_cr_area_to_mass_sigma=sigma)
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


@pytest.mark.parametrize("srp, sigma", [(-0.01, 0.0), (-0.031, 0.01), (math.nan, 0.01),
                                        (math.inf, 0.01), (0.05, math.nan), (0.05, -0.01)])
def test_invalid_srp_product_is_refused(srp, sigma):
    # -0.031 +- 0.01 is 3.1 sigma below zero: a true product >= 0 gives that with p < 1e-3
    with pytest.raises(SrpProductError, match="srp_cr_area_to_mass") as raised:
        orbit_state_from_estimate(_estimate(srp, sigma))
    assert (raised.value.value, raised.value.sigma) == pytest.approx((srp, sigma),
                                                                      nan_ok=True)


@pytest.mark.parametrize("srp", [-0.0299, -1e-6, 0.0])
def test_a_fitted_product_consistent_with_zero_is_predicted_without_srp(srp):
    # sigma 0.01 m^2/kg: -0.0299 is within SRP_NEGATIVE_SIGMAS (3) sigmas of zero; a fitted
    # 0 with a sigma is a fit too (not the old estimator's 0 +- 0)
    assert SRP_NEGATIVE_SIGMAS == 3.0
    assert orbit_state_from_estimate(_estimate(srp, 0.01)).cr_area_to_mass == SRP_PRODUCT_FLOOR


def test_estimate_without_id_or_with_a_bad_state_is_refused():
    nameless = _estimate(0.0)
    nameless.object_id = ""
    with pytest.raises(ValueError, match="empty object_id"):
        orbit_state_from_estimate(nameless)
    bad = _estimate(0.0)
    bad.cartesian.position.z = math.nan
    with pytest.raises(ValueError, match="non-finite state"):
        orbit_state_from_estimate(bad)
