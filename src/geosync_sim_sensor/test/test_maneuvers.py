"""Impulsive burns in the truth: the post-burn orbit, the Gauss equation, validation."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from geosync_propagator.core.dynamics import SiderealClock, make_model
from geosync_propagator.core.elements import convert
from geosync_propagator.core.frames import greenwich_sidereal_angle
from geosync_propagator.core.integrators import RTOL_REFERENCE, propagate
from geosync_propagator.core.timescales import Epoch
from geosync_sim_sensor.core.scenario import (
    Burn,
    ObjectSpec,
    ScenarioError,
    scenario_from_dict,
    scenario_to_dict,
)
from geosync_sim_sensor.core.schedule import candidate_stamps
from geosync_sim_sensor.core.simulator import TruthTrajectory

EPOCH = ObjectSpec().epoch
BURN_S = 3 * 3600.0 + 17.0  # s after the epoch, off the output grid


def _stamps(hours: float, step_s: float) -> np.ndarray:
    sec, nanosec = Epoch.from_utc_iso(EPOCH).posix_utc()
    return candidate_stamps(sec * 10**9 + nanosec, hours * 3600.0, step_s)


def _burn(dv: tuple[float, float, float]) -> Burn:
    return Burn((Epoch.from_utc_iso(EPOCH) + BURN_S).utc_iso(3), dv)


def test_post_burn_orbit_is_the_propagation_of_the_post_burn_state():
    dv = (0.3, -0.2, 0.5)  # m/s, radial, in-track, cross-track
    obj = replace(ObjectSpec(), maneuvers=(_burn(dv),))
    truth = TruthTrajectory(obj, _stamps(8.0, 600.0))
    coast = TruthTrajectory(ObjectSpec(), _stamps(8.0, 600.0))
    assert [(b.t_s, b.dv_ric_mps, b.source) for b in truth.burns] == [
        (pytest.approx(BURN_S, abs=1e-6), dv, "scenario")]
    # Independently: coast to the burn, add the RIC dv built here, coast on.
    force = truth.force
    model = make_model("cartesian", SiderealClock(greenwich_sidereal_angle(truth.epoch0)),
                       force.mu)
    t_b = truth.burns[0].t_s
    x = propagate(model, force, truth.state0, [t_b], integrator="dop853")[0]
    r, v = x[:3], x[3:]
    radial = r / np.linalg.norm(r)
    cross = np.cross(r, v) / np.linalg.norm(np.cross(r, v))
    in_track = np.cross(cross, radial)
    x[3:] += dv[0] * radial + dv[1] * in_track + dv[2] * cross
    after = truth.t > t_b
    expected = propagate(model, force, x, truth.t[after], t0=t_b, integrator="dop853")
    # Both runs integrate the same legs from the same states (equal up to round-off of the
    # RIC rotation, ~1e-16 relative): scipy's DOP853 step sequence does not depend on the
    # output times, so they agree to round-off; were a step choice to flip, they would differ
    # by at most the local error bound rtol |r| = 3e-14 * 4.2e7 m = 1.3e-6 m per step over
    # < 10^3 steps in 8 h, i.e. 1.3e-3 m (velocity: times n = 7.3e-5 /s).
    bound_m = RTOL_REFERENCE * 4.3e7 * 1e3
    np.testing.assert_allclose(truth.states[after, :3], expected[:, :3], rtol=0, atol=bound_m)
    np.testing.assert_allclose(truth.states[after, 3:], expected[:, 3:], rtol=0,
                               atol=bound_m * 7.3e-5)
    np.testing.assert_allclose(truth.states[~after], coast.states[~after], rtol=0,
                               atol=bound_m)
    assert np.linalg.norm(truth.states[-1, :3] - coast.states[-1, :3]) > 1e3  # it burned


def test_small_in_track_burn_changes_a_by_the_gauss_amount():
    dv = 0.05  # m/s in-track
    obj = replace(ObjectSpec(), e=1e-6, forces="twobody", maneuvers=(_burn((0.0, dv, 0.0)),))
    truth = TruthTrajectory(obj, _stamps(6.0, 600.0))
    a = convert(truth.states, "cartesian", "keplerian", mu=truth.force.mu)[:, 0]
    before, after = a[truth.t < BURN_S], a[truth.t > BURN_S]
    n = math.sqrt(truth.force.mu / before[0] ** 3)
    # vis-viva: da = 2 a^2 v dv / mu + (a^2 dv^2 / mu)(1 + 4 a v^2 / mu) + O(dv^3); near
    # circular v = n a (1 +- e), so da = 2 dv / n (1 +- e) + 5 a^2 dv^2 / mu (2nd order:
    # 0.056 m here); two-body DOP853 keeps a to rtol * a = 1.3e-6 m per step (< 100 steps).
    bound = 2.0 * dv / n * obj.e + 5.0 * before[0] ** 2 * dv**2 / truth.force.mu * 1.01 + 1e-4
    assert np.ptp(before) < 1e-4 and np.ptp(after) < 1e-4
    assert abs(after.mean() - before.mean() - 2.0 * dv / n) <= bound
    assert after.mean() - before.mean() > 2.0 * dv / n - bound  # 1,371 m, not nothing


def _with(burns: object, **extra: object) -> dict:
    return {"objects": [{"maneuvers": burns, **extra}]}


GOOD = {"utc": "2005-07-02T12:00:00Z", "dv_ric_mps": [0.0, 0.1, 0.0]}


@pytest.mark.parametrize(("data", "key"), [
    (_with([{**GOOD, "dv": 1}]), "objects[0].maneuvers[0]"),
    (_with([{"utc": GOOD["utc"]}]), "objects[0].maneuvers[0]"),
    (_with([{**GOOD, "dv_ric_mps": [0.0, math.nan, 0.0]}]),
     "objects[0].maneuvers[0].dv_ric_mps[1]"),
    (_with([{**GOOD, "dv_ric_mps": [0.0, math.inf, 0.0]}]),
     "objects[0].maneuvers[0].dv_ric_mps[1]"),
    (_with([{**GOOD, "dv_ric_mps": [0.0, 0.1]}]), "objects[0].maneuvers[0].dv_ric_mps"),
    (_with([{**GOOD, "dv_ric_mps": [0.0, "1", 0.0]}]), "objects[0].maneuvers[0].dv_ric_mps[1]"),
    (_with([{**GOOD, "utc": "noon"}]), "objects[0].maneuvers[0].utc"),
    (_with([{**GOOD, "dv_ric_mps": [0.0, 1e300, 1e300]}]), "objects[0].maneuvers[0].dv_ric_mps"),
    (_with([GOOD, {**GOOD, "utc": "2005-07-02T11:00:00Z"}]), "objects[0].maneuvers[1].utc"),
    (_with([GOOD, GOOD]), "objects[0].maneuvers[1].utc"),
    (_with([{**GOOD, "utc": "2005-07-04T00:00:00Z"}]), "objects[0].maneuvers[0].utc"),
    (_with([{**GOOD, "utc": "2005-07-01T23:00:00Z"}]), "objects[0].maneuvers[0].utc"),
    (_with(GOOD), "objects[0].maneuvers"),
    (_with([], stationkeeping={"box_deg": 0.05}), "objects[0].stationkeeping.longitude_deg"),
    (_with([], stationkeeping={"longitude_deg": 10.0, "box_deg": 0.0}),
     "objects[0].stationkeeping.box_deg"),
    (_with([], stationkeeping={"longitude_deg": 10.0, "box": 1.0}),
     "objects[0].stationkeeping.box"),
    (_with([], stationkeeping={"longitude_deg": 10.0, "check_hour_utc": 24.0}),
     "objects[0].stationkeeping.check_hour_utc"),
    ({"detections": {"false_per_hour": -1.0}}, "detections.false_per_hour"),
    ({"detections": {"labelled": "no"}}, "detections.labelled"),
    ({"detections": {"clutter_points": -2}}, "detections.clutter_points"),
    ({"detections": {"labeled": False}}, "detections.labeled"),
])
def test_bad_burns_policies_and_detections_name_their_key(data, key):
    with pytest.raises(ScenarioError) as error:
        scenario_from_dict(data)
    assert error.value.key == key, error.value
    assert str(error.value).startswith(f"scenario {key}: ")


def test_burns_policy_and_detections_round_trip_through_yaml():
    data = _with([GOOD, {"utc": "2005-07-03T01:00:00Z", "dv_ric_mps": [1, -2.5, 0]}],
                 stationkeeping={"longitude_deg": -41.0, "inclination_max_deg": None})
    data["detections"] = {"labelled": False, "false_per_hour": 2.5}
    scenario = scenario_from_dict(data)
    obj = scenario.objects[0]
    assert obj.maneuvers[1] == Burn("2005-07-03T01:00:00Z", (1.0, -2.5, 0.0))
    assert obj.stationkeeping.longitude_deg == -41.0
    assert obj.stationkeeping.inclination_max_deg is None
    assert obj.stationkeeping.box_deg == 0.05
    assert not scenario.detections.labelled and scenario.detections.false_per_hour == 2.5
    text = yaml.safe_dump(scenario_to_dict(scenario), sort_keys=False)
    assert scenario_from_dict(yaml.safe_load(text)) == scenario


json_like = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=30),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(
        st.sampled_from(["utc", "dv_ric_mps", "x", "longitude_deg", "box_deg"]), inner,
        max_size=3),
    max_leaves=12)


@settings(max_examples=200, deadline=None, derandomize=True, database=None)
@given(burns=json_like, control=json_like)
def test_any_maneuvers_or_stationkeeping_value_is_accepted_or_refused_by_key(burns, control):
    try:
        scenario = scenario_from_dict(_with(burns, stationkeeping=control))
    except ScenarioError as error:
        assert error.key.startswith("objects[0].")
    else:
        for earlier, later in zip(scenario.objects[0].maneuvers,
                                  scenario.objects[0].maneuvers[1:], strict=False):
            assert Epoch.from_utc_iso(earlier.utc) < Epoch.from_utc_iso(later.utc)
