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


def orbit_state_from_estimate(estimate: OrbitEstimate) -> OrbitState:
    """Return the GCRF orbit of an estimate: state (m, m/s), covariance, its own C_r A/m.

    ``srp_cr_area_to_mass`` (m^2/kg) > 0 becomes ``OrbitState.cr_area_to_mass`` (predictions
    then use it instead of their configured ``cr * area / mass``); 0, what an estimator
    older than the field leaves in it, gives None (the configured value). Convergence is
    the caller's to check.

    Raises
    ------
    ValueError
        For an empty ``object_id``, a bad stamp, a non-finite state, an invalid covariance
        (``prediction.CovarianceError``) or a non-finite or negative
        ``srp_cr_area_to_mass``.

    """
    if not estimate.object_id:
        raise ValueError("empty object_id")
    c = estimate.cartesian
    state = np.array([c.position.x, c.position.y, c.position.z,
                      c.velocity.x, c.velocity.y, c.velocity.z])  # fmt: skip
    if not np.all(np.isfinite(state)):
        raise ValueError("non-finite state")
    srp = estimate.srp_cr_area_to_mass
    if not (math.isfinite(srp) and srp >= 0.0):
        raise ValueError(f"srp_cr_area_to_mass must be finite and >= 0 m^2/kg: {srp!r}")
    return OrbitState(epoch_from_stamp(estimate.header.stamp), state,
                      checked_covariance(estimate.covariance_cartesian),
                      srp if srp > 0.0 else None)  # fmt: skip
