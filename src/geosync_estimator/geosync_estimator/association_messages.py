"""The association node's messages: decisions built, tracklets converted and relabelled.

:func:`first_decision` builds a tracklet's first ``Association`` (ASSIGNED, NEW or
AMBIGUOUS, from ``core.association``'s decision), :func:`later_decision` a NEW tracklet's
second one (INITIATED, MATCHED, CLUTTER), :func:`relabelled` the tracklet forwarded on
``tracklets``; :func:`all_new` decides tracklets when there is no catalogue at all.
Stamps are UTC (``geosync_propagator.conversions``).
"""

from __future__ import annotations

import math

from geosync_estimator.core.association import DOF, attributables
from geosync_estimator.core.association import Association as Decision
from geosync_msgs.msg import Association, Tracklet
from geosync_propagator.conversions import stamp_from_epoch
from geosync_sim_sensor.conversions import msg_to_observation
from geosync_sim_sensor.core.records import TrackletRecord


def tracklet_record(msg: Tracklet) -> TrackletRecord:
    """Return the core record of a ``Tracklet`` message (its observations converted)."""
    observations = tuple(msg_to_observation(o) for o in msg.observations)
    return TrackletRecord(msg.tracklet_id, msg.object_id, msg.site_id, observations)


def all_new(records: list[TrackletRecord]) -> list[Decision]:
    """Return NEW decisions of valid tracklets when there is no catalogue (no candidate)."""
    return [Decision(r.tracklet_id, r.site_id, epoch, Association.NEW, "", math.nan, "",
                     math.nan, 0)
            for r, epoch in zip(records, attributables(records).epochs, strict=True)]


def first_decision(msg: Tracklet, result: Decision, gate: float) -> Association:
    """Return the first ``Association`` of ``msg`` (ASSIGNED, NEW or AMBIGUOUS: ``result``).

    ``gate`` is the chi-square gate on d^2 (``DOF`` = 4 degrees of freedom).
    """
    out = Association()
    out.header.stamp = stamp_from_epoch(result.epoch)
    out.header.frame_id = msg.header.frame_id
    out.tracklet_id, out.site_id = msg.tracklet_id, msg.site_id
    out.tracklet_stamp = msg.header.stamp
    out.decision, out.object_id = result.decision, result.object_id
    out.statistic, out.dof, out.gate = result.statistic, DOF, gate
    out.runner_up_id = result.runner_up_id
    out.runner_up_statistic = result.runner_up_statistic
    out.candidates = result.candidates
    return out


def later_decision(first: Association, decision: str, object_id: str, statistic: float,
                   dof: int, gate: float) -> Association:  # fmt: skip
    """Return the second ``Association`` of a NEW tracklet (INITIATED, MATCHED or CLUTTER).

    INITIATED: ``statistic`` the confirming fit's chi-square per degree of freedom, ``dof``
    its degrees of freedom (2 N - 6), ``gate`` its gate divided by ``dof``; MATCHED: the
    match test's d^2, 6, its gate; CLUTTER: NaN, 0, NaN.
    """
    out = Association()
    out.header = first.header
    out.tracklet_id, out.site_id = first.tracklet_id, first.site_id
    out.tracklet_stamp = first.tracklet_stamp
    out.decision, out.object_id = decision, object_id
    out.statistic, out.dof, out.gate = statistic, dof, gate
    out.runner_up_id, out.runner_up_statistic = "", math.nan
    return out


def relabelled(msg: Tracklet, object_id: str) -> Tracklet:
    """Return ``msg`` with ``object_id`` set on it and on its observations (in place)."""
    msg.object_id = object_id
    for obs in msg.observations:
        obs.object_id = object_id
    return msg
