"""``geosync scenario catalogue`` maneuver options: stationkeeping, random burns, detections."""

from __future__ import annotations

import argparse
import math
from dataclasses import replace

import numpy as np
import pytest
import yaml
from scipy.stats import poisson

from geosync_propagator.core.timescales import Epoch
from geosync_sim_sensor import cli_scenario
from geosync_sim_sensor.core.catalogue import generate_population, with_maneuvers
from geosync_sim_sensor.core.scenario import ScenarioError, scenario_from_dict

OBJECTS, NIGHTS, PER_YEAR = 200, 14, 26.0


def _run(tmp_path, name: str, *extra: str):
    parser = argparse.ArgumentParser()
    cli_scenario.register(parser.add_subparsers())
    out = tmp_path / name
    args = parser.parse_args(["scenario", "catalogue", "--objects", str(OBJECTS), "--nights",
                              str(NIGHTS), "--out", str(out), *extra])
    assert args.func(args) == 0
    return out.read_bytes(), scenario_from_dict(yaml.safe_load(out.read_bytes()))


def test_controlled_objects_get_policies_and_seeded_random_burns(tmp_path):
    options = ("--stationkeeping", "--maneuvers-per-year", str(PER_YEAR), "--maneuver-dv",
               "0.05", "0.2", "--unlabelled", "--false-per-hour", "3")
    text, scenario = _run(tmp_path, "a.yaml", *options)
    assert text == _run(tmp_path, "b.yaml", *options)[0]  # seeded
    _, plain = _run(tmp_path, "c.yaml")
    population = generate_population(OBJECTS, 1, forces=scenario.objects[0].forces)
    kinds = [o.kind for o in population]
    start = Epoch.from_utc_iso(scenario.schedule.start)
    controlled = 0
    for obj, drawn, bare in zip(scenario.objects, population, plain.objects, strict=True):
        # the population itself is untouched
        assert replace(obj, maneuvers=(), stationkeeping=None) == bare
        if drawn.kind in ("C1", "C2"):
            controlled += 1
            policy = obj.stationkeeping
            assert policy.inclination_max_deg == (0.05 if drawn.kind == "C1" else None)
            offset = (drawn.longitude_deg - policy.longitude_deg + 180.0) % 360.0 - 180.0
            assert abs(offset) <= policy.box_deg  # its slot's box holds it
        else:
            assert obj.stationkeeping is None and obj.maneuvers == ()
        for burn in obj.maneuvers:
            assert 0.05 <= math.hypot(*burn.dv_ric_mps) <= 0.2 + 1e-12
            assert 0.0 < Epoch.from_utc_iso(burn.utc) - start < scenario.span_s
    assert controlled == kinds.count("C1") + kinds.count("C2") > 0
    # Poisson total: mean = controlled x rate x span; a 1e-6 two-sided interval cannot be
    # left by a correct generator but for one seed in a million.
    mean = controlled * PER_YEAR * NIGHTS / 365.25
    low, high = poisson.interval(1.0 - 1e-6, mean)
    assert low <= sum(len(o.maneuvers) for o in scenario.objects) <= high
    assert not scenario.detections.labelled and scenario.detections.false_per_hour == 3.0


def test_without_options_nothing_changes(tmp_path):
    _, scenario = _run(tmp_path, "a.yaml")
    assert all(o.stationkeeping is None and o.maneuvers == () for o in scenario.objects)
    assert scenario.detections.labelled and scenario.detections.false_per_hour == 0.0


@pytest.mark.parametrize(("kwargs", "key"), [({"per_year": -1.0}, "maneuvers_per_year"),
                                              ({"dv_range": (0.5, 0.1)}, "maneuver_dv"),
                                              ({"dv_range": (-0.1, 0.1)}, "maneuver_dv")])
def test_bad_maneuver_options_are_refused(kwargs, key):
    with pytest.raises(ScenarioError) as error:
        with_maneuvers(generate_population(5, 1), 1, 86400.0, **kwargs)
    assert error.value.key == key


def test_directions_cover_the_ric_sphere():
    objects = with_maneuvers(generate_population(300, 2), 2, 30 * 86400.0, per_year=50.0)
    dv = np.array([b.dv_ric_mps for o in objects for b in o.spec.maneuvers])
    unit = dv / np.linalg.norm(dv, axis=1)[:, None]
    # uniform on the sphere: each component has mean 0 and variance 1/3; 4-sigma bounds
    # (the mean of n has sigma sqrt(1/(3n)))
    assert dv.shape[0] > 100
    assert np.all(np.abs(unit.mean(axis=0)) < 4.0 / math.sqrt(3.0 * dv.shape[0]))
