"""Messages <-> core: the one place where ROS stamps become core epochs and back.

Also where an ``OrbitEstimate`` becomes a core ``OrbitState`` (the propagator and the
association node both predict from it).

A ``builtin_interfaces/Time`` in a geosync message is UTC (POSIX seconds + nanoseconds, leap
seconds not counted). The core works with :class:`~geosync_propagator.core.timescales.Epoch`,
which carries its time scale; nothing else in geosync does arithmetic on ROS time.
"""

from __future__ import annotations

import math

import numpy as np
from builtin_interfaces.msg import Time

from geosync_msgs.msg import OrbitEstimate
from geosync_propagator.core.constants import NANOSECONDS_PER_SECOND
from geosync_propagator.core.prediction import OrbitState, checked_covariance
from geosync_propagator.core.timescales import Epoch


def epoch_from_stamp(stamp: Time) -> Epoch:
    """Return the epoch of a UTC stamp; a stamp with ``nanosec >= 1e9`` is a ``ValueError``."""
    if not 0 <= stamp.nanosec < NANOSECONDS_PER_SECOND:
        raise ValueError(f"stamp nanosec {stamp.nanosec} is outside [0, 1e9)")
    return Epoch.from_utc_posix(stamp.sec, stamp.nanosec)


def stamp_from_epoch(epoch: Epoch) -> Time:
    """Return the UTC stamp of ``epoch`` (rounded to the nanosecond)."""
    sec, nanosec = epoch.posix_utc()
    return Time(sec=sec, nanosec=nanosec)


#: A fitted C_r A/m below zero by more than this many of its sigmas is refused (module doc).
SRP_NEGATIVE_SIGMAS = 3.0
#: m^2/kg, the product a fitted value consistent with zero (or below it) is predicted with:
#: the prediction core needs a positive one. Its SRP acceleration (4.56e-6 N/m^2 at 1 au) is
#: 4.6e-15 m/s^2, which moves an orbit a t^2 / 2 = 0.07 mm in two days, far below any
#: estimate's position sigma: the prediction is that of no SRP at all.
SRP_PRODUCT_FLOOR = 1e-9


class SrpProductError(ValueError):
    """An estimate's ``srp_cr_area_to_mass`` that no prediction may use (value, sigma)."""

    def __init__(self, message: str, value: float, sigma: float) -> None:
        super().__init__(message)
        self.value, self.sigma = value, sigma


def srp_product(value: float, sigma: float) -> float | None:
    """Return the C_r A/m (m^2/kg) to predict an estimate with, None for the configured one.

    ``value`` > 0 is used as it is. 0 (what an estimator older than the field leaves, with
    sigma 0) gives None. A negative fitted value (the estimator's ``solve_cr`` on a poorly
    observed object) is physically impossible but statistically expected when the true
    product is small: with ``value >= -SRP_NEGATIVE_SIGMAS * sigma`` (3 sigma: a true
    product >= 0 gives less with probability < 0.13 %) it is accepted and predicted with
    :data:`SRP_PRODUCT_FLOOR` (zero SRP, the physical bound nearest the fitted value; the
    prediction core refuses a product <= 0). Further below zero the fit is inconsistent
    with any physical SRP and the estimate is refused.

    Raises
    ------
    SrpProductError
        For a non-finite value or sigma, a negative sigma, or a value significantly
        negative.

    """
    if not (math.isfinite(value) and math.isfinite(sigma) and sigma >= 0.0):
        raise SrpProductError(f"srp_cr_area_to_mass must be finite with a finite sigma >= 0 "
                              f"m^2/kg: {value!r} +- {sigma!r}", value, sigma)  # fmt: skip
    if value > 0.0:
        return value
    if value == 0.0 and sigma == 0.0:
        return None
    if value < -SRP_NEGATIVE_SIGMAS * sigma:
        raise SrpProductError(f"srp_cr_area_to_mass {value!r} +- {sigma!r} m^2/kg is more "
                              f"than {SRP_NEGATIVE_SIGMAS:g} sigma below zero (no physical "
                              "SRP fits it)", value, sigma)  # fmt: skip
    return SRP_PRODUCT_FLOOR


def orbit_state_from_estimate(estimate: OrbitEstimate) -> OrbitState:
    """Return the GCRF orbit of an estimate: state (m, m/s), covariance, its own C_r A/m.

    ``srp_cr_area_to_mass`` (m^2/kg, its 1-sigma in ``srp_cr_area_to_mass_sigma``) becomes
    ``OrbitState.cr_area_to_mass`` through :func:`srp_product` (predictions then use it
    instead of their configured ``cr * area / mass``; None: the configured one). The
    propagator node and the association node both read estimates here, so they apply one
    rule. Convergence is the caller's to check.

    Raises
    ------
    ValueError
        For an empty ``object_id``, a bad stamp, a non-finite state, an invalid covariance
        (``prediction.CovarianceError``) or an unusable ``srp_cr_area_to_mass``
        (:class:`SrpProductError`).

    """
    if not estimate.object_id:
        raise ValueError("empty object_id")
    c = estimate.cartesian
    state = np.array([c.position.x, c.position.y, c.position.z,
                      c.velocity.x, c.velocity.y, c.velocity.z])  # fmt: skip
    if not np.all(np.isfinite(state)):
        raise ValueError("non-finite state")
    srp = srp_product(estimate.srp_cr_area_to_mass, estimate.srp_cr_area_to_mass_sigma)
    return OrbitState(epoch_from_stamp(estimate.header.stamp), state,
                      checked_covariance(estimate.covariance_cartesian), srp)
