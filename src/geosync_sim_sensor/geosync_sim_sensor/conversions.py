"""Core records <-> geosync messages: the only place the sensor package builds messages."""

from __future__ import annotations

from geosync_msgs.msg import AngularObservation, SensorSite, Tracklet
from geosync_sim_sensor.core.records import (
    ANGLE_TYPE_CODES,
    ObservationRecord,
    SiteRecord,
    TrackletRecord,
    angle_type_name,
)


def observation_to_msg(obs: ObservationRecord) -> AngularObservation:
    """Return the ``AngularObservation`` of ``obs`` (stamp = the reception time, UTC)."""
    msg = AngularObservation()
    msg.header.stamp.sec, msg.header.stamp.nanosec = obs.stamp_sec, obs.stamp_nanosec
    msg.header.frame_id = obs.frame_id
    msg.object_id, msg.site_id = obs.object_id, obs.site_id
    msg.azimuth, msg.elevation = obs.azimuth, obs.elevation
    msg.sigma_azimuth, msg.sigma_elevation = obs.sigma_azimuth, obs.sigma_elevation
    msg.angle_type = ANGLE_TYPE_CODES[obs.angle_type]
    msg.reduction = obs.reduction
    msg.right_ascension, msg.declination = obs.right_ascension, obs.declination
    msg.sigma_right_ascension = obs.sigma_right_ascension
    msg.sigma_declination = obs.sigma_declination
    return msg


def msg_to_observation(msg: AngularObservation) -> ObservationRecord:
    """Return the record of ``msg`` (every field)."""
    return ObservationRecord(msg.header.stamp.sec, msg.header.stamp.nanosec, msg.object_id,
                             msg.site_id, msg.azimuth, msg.elevation, msg.sigma_azimuth,
                             msg.sigma_elevation, msg.header.frame_id,
                             angle_type_name(msg.angle_type), msg.reduction,
                             msg.right_ascension, msg.declination, msg.sigma_right_ascension,
                             msg.sigma_declination)  # fmt: skip


def tracklet_to_msg(tracklet: TrackletRecord) -> Tracklet:
    """Return the ``Tracklet`` of ``tracklet`` (stamp and frame of its first observation)."""
    msg = Tracklet()
    first = tracklet.observations[0]
    msg.header.stamp.sec, msg.header.stamp.nanosec = first.stamp_sec, first.stamp_nanosec
    msg.header.frame_id = first.frame_id
    msg.tracklet_id, msg.object_id = tracklet.tracklet_id, tracklet.object_id
    msg.site_id = tracklet.site_id
    msg.observations = [observation_to_msg(o) for o in tracklet.observations]
    return msg


def site_to_msg(site: SiteRecord) -> SensorSite:
    """Return the ``SensorSite`` of ``site`` (an unstamped site gets stamp 0)."""
    msg = SensorSite()
    msg.header.stamp.sec = site.stamp_sec if site.stamp_sec is not None else 0
    msg.header.stamp.nanosec = site.stamp_nanosec if site.stamp_sec is not None else 0
    msg.header.frame_id = site.frame_id
    msg.site_id = site.site_id
    msg.latitude, msg.longitude, msg.height = site.latitude, site.longitude, site.height
    msg.elevation_mask = site.elevation_mask
    return msg


def msg_to_site(msg: SensorSite) -> SiteRecord:
    """Return the record of ``msg`` (every field)."""
    return SiteRecord(msg.site_id, msg.latitude, msg.longitude, msg.height, msg.elevation_mask,
                      msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id)
