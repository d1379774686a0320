"""``sim_sensor_node``: a simulated telescope publishing observations of a scenario.

At start-up the node simulates its scenario (:func:`geosync_sim_sensor.core.simulator.
simulate`: DOP853 full-force truth, the estimator's measurement model, constraints, noise),
publishes every site once on ``sensor_sites`` (latched) and then the ``AngularObservation``s
on ``observations`` in stamp order, paced by ``rate``: 1 = real time (the scenario's time gaps
as they are, from the first observation on), > 1 accelerated, 0 = as fast as possible. With
``publish_clock`` the scenario time is published on ``/clock``, so ``use_sim_time`` nodes
(the estimator) run on scenario time, also at ``rate: 0``.

The scenario comes either from ``scenario_file`` (a geosync scenario YAML, see
``config/default_scenario.yaml``; it may hold several sites and objects and gaps) or, if that
is empty, from the parameters ``site.*``, ``object.*``, ``schedule.*``, ``noise.*`` and
``model.*`` (one site and one object; the same keys and defaults as the scenario file, with
``schedule.start: ""`` for "the object epoch" and ``schedule.night_length_h: 0.0`` for "whole
nights"), which a ROS params file can set as nested mappings (``config/sim_sensor.yaml``).
Bad scenario values are refused at start-up (exit code 2) naming the key. An RA/Dec sensor
(``measurement: RADEC``, ``reduction``, ``frame``, ``noise.*_right_ascension_*`` /
``*_declination_*``) is set up in a scenario file only.

Unlabelled mode (``detections: {labelled: false}`` in the scenario file, or the parameter
``detections.labelled: false``): the node publishes ``Tracklet``s with an empty object id
on ``tracklets`` (a survey sensor's output), one per track, instead of single observations;
clutter (``detections.false_per_hour``) comes as tracklets too. Labelled, it publishes
``AngularObservation``s as before (clutter observations then carry an empty object id).

Playback parameters: see :mod:`geosync_sim_sensor.timed_playback` (exit_when_done defaults
to false: the node stays up, its sites latched, until stopped).
"""

from __future__ import annotations

from dataclasses import fields
from functools import partial
from typing import Any

from geosync_msgs.msg import AngularObservation, SensorSite, Tracklet
from geosync_propagator.ros_common import (
    LATCHED_QOS,
    OBSERVATION_QOS,
    OBSERVATIONS_TOPIC,
    SENSOR_SITES_TOPIC,
    TRACKLET_QOS,
    TRACKLETS_TOPIC,
)
from geosync_sim_sensor.conversions import observation_to_msg, site_to_msg, tracklet_to_msg
from geosync_sim_sensor.core.scenario import (
    DetectionsSpec,
    ModelSpec,
    NoiseSpec,
    ObjectSpec,
    Scenario,
    ScheduleSpec,
    SiteSpec,
    load_scenario,
    scenario_from_dict,
)
from geosync_sim_sensor.core.simulator import simulate
from geosync_sim_sensor.timed_playback import Event, TimedPlaybackNode, run_playback_node

#: Parameter prefix -> (scenario section, spec class, is a list section).
_SECTIONS = {
    "site": ("sites", SiteSpec, True),
    "object": ("objects", ObjectSpec, True),
    "schedule": ("schedule", ScheduleSpec, False),
    "noise": ("noise", NoiseSpec, False),
    "model": ("model", ModelSpec, False),
    "detections": ("detections", DetectionsSpec, False),
}
#: ROS parameters cannot be null: these stand for the scenario's None.
_NONE_AS = {"schedule.start": "", "schedule.night_length_h": 0.0}
#: Only in scenario files: the gaps, an object's burns and stationkeeping, and (until
#: config/sim_sensor.yaml lists them) the RA/Dec measurement keys of a site and their noise.
_NOT_PARAMETERS = {"schedule.gaps", "object.maneuvers", "object.stationkeeping",
                   "site.measurement", "site.reduction", "site.frame",
                   "noise.sigma_right_ascension_arcsec", "noise.sigma_declination_arcsec",
                   "noise.bias_right_ascension_arcsec", "noise.bias_declination_arcsec"}


class SimSensorNode(TimedPlaybackNode):
    """Simulates its scenario and publishes sites and observations (module docstring)."""

    def __init__(self, **node_options: object) -> None:
        super().__init__("sim_sensor", exit_when_done=False, **node_options)
        scenario_file = self.declare_checked(
            "scenario_file", "", "geosync scenario YAML; empty = the scenario parameters")
        from_parameters = self._scenario_parameters()
        try:
            scenario = load_scenario(scenario_file) if scenario_file else scenario_from_dict(
                from_parameters)
        except OSError as error:
            raise ValueError(f"scenario_file: {error}") from None
        sim = simulate(scenario)
        sites = self.create_publisher(SensorSite, SENSOR_SITES_TOPIC, LATCHED_QOS)
        # Sites first (a stable sort keeps them ahead of observations with the same stamp).
        events = [Event(site.stamp_ns, sites.topic_name, partial(sites.publish,
                                                                 site_to_msg(site)))
                  for site in sim.sites]
        if scenario.detections.labelled:
            observations = self.create_publisher(AngularObservation, OBSERVATIONS_TOPIC,
                                                 self.writer_qos(OBSERVATION_QOS))
            events += [Event(obs.stamp_ns, observations.topic_name,
                             partial(observations.publish, observation_to_msg(obs)), 1)
                       for obs in sim.observations]
        else:
            observations = self.create_publisher(Tracklet, TRACKLETS_TOPIC,
                                                 self.writer_qos(TRACKLET_QOS))
            events += [Event(t.stamp_ns, observations.topic_name,
                             partial(observations.publish, tracklet_to_msg(t)),
                             len(t.observations))
                       for t in sim.tracklets]
        self.scenario = scenario
        self.get_logger().info(
            f"simulated {len(sim.observations)} observations "
            f"({'labelled' if scenario.detections.labelled else 'unlabelled, as tracklets'}) of "
            f"{[o.id for o in scenario.objects]} from "
            f"{[s.id for s in scenario.sites]}"
            f"{' (' + scenario_file + ')' if scenario_file else ''}; publishing at rate "
            f"{self.rate if self.rate > 0 else 'as fast as possible'}")
        self.start_playback(events, [sites, observations])

    def _scenario_parameters(self) -> dict[str, Any]:
        """Declare ``<section>.<key>`` for every scenario key; return the scenario mapping."""
        defaults = Scenario()
        data: dict[str, Any] = {}
        for prefix, (section, spec, is_list) in _SECTIONS.items():
            default_spec = getattr(defaults, section)[0] if is_list else getattr(defaults,
                                                                               section)
            values = {}
            for f in fields(spec):
                name = f"{prefix}.{f.name}"
                if name in _NOT_PARAMETERS:
                    continue
                default = getattr(default_spec, f.name)
                if default is None:
                    default = _NONE_AS[name]
                value = self.declare_checked(name, default, f"scenario {section}.{f.name} "
                                             "(see config/default_scenario.yaml)")
                values[f.name] = _none_if_unset(name, value)
            data[section] = [values] if is_list else values
        return data


def _none_if_unset(name: str, value: Any) -> Any:
    """Map the parameter stand-ins of ``_NONE_AS`` back to the scenario's None."""
    if name == "schedule.start":
        return value or None
    if name == "schedule.night_length_h":
        return value if value > 0.0 else None
    return value


def main(args: list[str] | None = None) -> int:
    """Console-script entry point (``ros2 run geosync_sim_sensor sim_sensor_node``)."""
    return run_playback_node(SimSensorNode, args)
