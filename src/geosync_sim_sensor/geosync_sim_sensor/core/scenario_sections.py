"""Scenario sections of issue [4/4]: burns, a stationkeeping policy and the detection mode.

``objects[k].maneuvers``
    A list of impulsive burns ``{utc: UTC ISO 8601, dv_ric_mps: [r, i, c]}``: the velocity
    change in m/s along the radial, in-track and cross-track axes of the **pre-burn** state
    (``frames.ric_matrix``: R = r/|r|, C = r x v / |r x v|, I = C x R, GCRF). Strictly
    increasing times, |dv| <= 1 km/s, after the object's epoch and inside the scenario span
    (checked by ``scenario.scenario_from_dict``, which knows the span).
``objects[k].stationkeeping``
    ``{longitude_deg, box_deg: 0.05, inclination_max_deg: 0.05, check_hour_utc: 12.0}``
    (``null`` = uncontrolled): the planner of :mod:`.stationkeeping` keeps the mean geographic
    longitude within ``longitude_deg +- box_deg`` (east-west burns) and, unless
    ``inclination_max_deg`` is null, the inclination to the true equator below it
    (north-south burns), checking once a day at ``check_hour_utc``.
``detections``
    ``{labelled: true, false_per_hour: 0.0, clutter_points: 0}``: with ``labelled: false``
    every observation and tracklet is issued with an empty object id (a truth file names the
    object behind each); ``false_per_hour`` clutter tracklets per site and observing hour
    (:mod:`.detections`), of ``clutter_points`` observations (0 = the schedule's track
    length, ``track_s / cadence_s``, or 4 when observing continuously).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from geosync_sim_sensor.core.scenario_fields import (
    ScenarioError,
    fields_of,
    finite_number,
    parse_epoch,
)

__all__ = ["Burn", "DetectionsSpec", "StationkeepingSpec", "burns_from_yaml",
           "detections_from_yaml", "stationkeeping_from_yaml"]

DEFAULT_CLUTTER_POINTS = 4  # observations of a clutter tracklet when observing continuously
MAX_DV_MPS = 1000.0  # m/s, largest burn: GEO stationkeeping and relocations are < 100 m/s


@dataclass(frozen=True)
class Burn:
    """An impulsive burn at ``utc`` (ISO 8601 UTC): Δv (m/s) in the pre-burn RIC axes."""

    utc: str
    dv_ric_mps: tuple[float, float, float]


@dataclass(frozen=True)
class StationkeepingSpec:
    """A controlled satellite's box (module docstring); angles in deg, time of day in h UTC."""

    longitude_deg: float = 0.0  # deg east, centre of the longitude box (required key)
    box_deg: float = 0.05  # deg, half width of the mean-longitude box
    inclination_max_deg: float | None = 0.05  # deg, N-S burn above this; None = no N-S
    check_hour_utc: float = 12.0  # h UTC, time of the daily check (and of E-W burns)


@dataclass(frozen=True)
class DetectionsSpec:
    """How detections are issued (module docstring)."""

    labelled: bool = True  # False = empty object ids, a truth file names the objects
    false_per_hour: float = 0.0  # clutter tracklets per site and observing hour, >= 0
    clutter_points: int = 0  # observations per clutter tracklet; 0 = the track length


def burns_from_yaml(items: Any, key: str) -> tuple[Burn, ...]:
    """Validate a YAML list of burns (``key`` its dotted path); times strictly increasing.

    Raises
    ------
    ScenarioError
        Naming ``key[j]`` and the bad field: not a mapping, unknown or missing keys, a bad
        time, a Δv that is not three finite numbers, or burns out of order.

    """
    if items is None:
        return ()
    if not isinstance(items, list | tuple):
        raise ScenarioError(key, items, "must be a list of {utc, dv_ric_mps}")
    burns: list[Burn] = []
    previous = None
    for j, item in enumerate(items):
        item_key = f"{key}[{j}]"
        if not isinstance(item, Mapping) or set(item) != {"utc", "dv_ric_mps"}:
            raise ScenarioError(item_key, item, "must be a mapping with exactly utc, "
                                "dv_ric_mps")
        if not isinstance(item["utc"], str):
            raise ScenarioError(f"{item_key}.utc", item["utc"], "must be a UTC ISO 8601 string")
        epoch = parse_epoch(f"{item_key}.utc", item["utc"])
        dv = item["dv_ric_mps"]
        if not isinstance(dv, list | tuple) or len(dv) != 3:
            raise ScenarioError(f"{item_key}.dv_ric_mps", dv, "must be [r, i, c] in m/s")
        values = tuple(finite_number(f"{item_key}.dv_ric_mps[{m}]", v)
                       for m, v in enumerate(dv))
        if not math.hypot(*values) <= MAX_DV_MPS:
            raise ScenarioError(f"{item_key}.dv_ric_mps", dv,
                                f"|dv| must be <= {MAX_DV_MPS} m/s")
        if previous is not None and not epoch - previous > 0.0:
            raise ScenarioError(f"{item_key}.utc", item["utc"],
                                "must be after the previous burn (burns in time order)")
        previous = epoch
        burns.append(Burn(item["utc"], values))  # type: ignore[arg-type]
    return tuple(burns)


def stationkeeping_from_yaml(data: Any, key: str) -> StationkeepingSpec | None:
    """Validate a stationkeeping mapping (None = uncontrolled).

    Raises
    ------
    ScenarioError
        For an unknown key, a missing ``longitude_deg`` or a value out of range.

    """
    if data is None:
        return None
    values = fields_of(StationkeepingSpec, data, key)
    if "longitude_deg" not in values:
        raise ScenarioError(f"{key}.longitude_deg", None, "is required (the box centre)")
    spec = StationkeepingSpec(**values)
    checks = (
        ("longitude_deg", -180.0 < spec.longitude_deg <= 180.0, "must be in (-180, 180]"),
        ("box_deg", 0.0 < spec.box_deg <= 5.0, "must be in (0, 5]"),
        ("inclination_max_deg", spec.inclination_max_deg is None
         or 0.0 < spec.inclination_max_deg <= 5.0, "must be in (0, 5] or null"),
        ("check_hour_utc", 0.0 <= spec.check_hour_utc < 24.0, "must be in [0, 24)"),
    )
    for name, ok, reason in checks:
        if not ok:
            raise ScenarioError(f"{key}.{name}", getattr(spec, name), reason)
    return spec


def detections_from_yaml(data: Any, key: str) -> DetectionsSpec:
    """Validate the ``detections`` section.

    Raises
    ------
    ScenarioError
        For an unknown key, a negative rate or a negative point count.

    """
    spec = DetectionsSpec(**fields_of(DetectionsSpec, data, key))
    if not spec.false_per_hour >= 0.0:
        raise ScenarioError(f"{key}.false_per_hour", spec.false_per_hour, "must be >= 0")
    if spec.clutter_points < 0:
        raise ScenarioError(f"{key}.clutter_points", spec.clutter_points,
                            "must be >= 0 (0 = the track length)")
    return spec
