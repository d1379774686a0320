"""``geosync_msgs/OrbitEstimate`` messages of a fit, for every node that publishes estimates.

:func:`estimate_message` builds the message of a converged or failed fit (both state
representations, covariances, fit statistics and the SRP fields); :func:`estimate_base` the
header and window part shared with a failure. The estimator publishes one per fitted window;
the association node one per object it initiates.

Units: GCRF m, m/s; covariances row-major 6x6; times UTC.
"""

from __future__ import annotations

import numpy as np

from geosync_estimator.core.batch import FitResult
from geosync_msgs.msg import OrbitEstimate
from geosync_propagator.conversions import stamp_from_epoch
from geosync_propagator.core.forces import ForceModel
from geosync_propagator.core.frames import greenwich_sidereal_angle
from geosync_propagator.core.timescales import Epoch

from .maneuver_messages import fill_srp


def estimate_base(object_id: str, start: Epoch, end: Epoch, epoch: Epoch,
                  space: str) -> OrbitEstimate:  # fmt: skip
    """Return the header (``epoch``, "gcrf"), id, method and window [start, end] of one."""
    msg = OrbitEstimate()
    msg.header.stamp = stamp_from_epoch(epoch)
    msg.header.frame_id = "gcrf"
    msg.object_id = object_id
    msg.method = space
    msg.window_start = stamp_from_epoch(start)
    msg.window_end = stamp_from_epoch(end)
    msg.gap_since_previous = float("nan")  # no previous estimate (until told otherwise)
    return msg


def estimate_message(object_id: str, start: Epoch, end: Epoch, result: FitResult,
                     force: ForceModel, cr: float, area: float,
                     mass: float) -> OrbitEstimate:  # fmt: skip
    """Return the message of ``result`` over [start, end] (status and text: the caller's).

    ``force`` supplies the EOP policy and GM of the hybrid part (and area/mass for a solved
    C_r); ``cr``, ``area`` (m^2), ``mass`` (kg) the SRP product of a fit that solved no C_r
    (:func:`fill_srp`): the C_r its force model used (the estimator's: its prior's, else the
    configured one).
    """
    msg = estimate_base(object_id, start, end, result.epoch, result.method)
    msg.hybrid.header = msg.header
    y = [float(v) for v in result.hybrid]
    (msg.hybrid.longitude, msg.hybrid.delta_a, msg.hybrid.ex, msg.hybrid.ey,
     msg.hybrid.q1, msg.hybrid.q2) = y  # fmt: skip
    msg.hybrid.greenwich_angle = float(
        greenwich_sidereal_angle(result.epoch, eop_policy=force.eop_policy))
    msg.hybrid.gm = float(force.mu)
    msg.cartesian.header = msg.header
    x = [float(v) for v in result.cartesian]
    c = msg.cartesian
    c.position.x, c.position.y, c.position.z = x[:3]
    c.velocity.x, c.velocity.y, c.velocity.z = x[3:]
    msg.covariance_hybrid = np.asarray(result.covariance_hybrid, float).ravel().tolist()
    msg.covariance_cartesian = np.asarray(result.covariance_cartesian, float).ravel().tolist()
    msg.observations_used = result.observations_used
    msg.observations_rejected = result.observations_rejected
    msg.iterations = int(result.iterations)
    msg.residual_rms = float(result.rms_rad)
    msg.condition_number = float(result.condition_number)
    fill_srp(msg, result, force, cr, area, mass)
    return msg
