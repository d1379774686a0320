"""The stationkeeping planner: daily checks, E-W burns keep the box, N-S burns at a node."""

from __future__ import annotations

import math

import numpy as np
import pytest

from geosync_propagator.core.constants import OMEGA_EARTH
from geosync_propagator.core.elements import convert
from geosync_propagator.core.frames import greenwich_sidereal_angle
from geosync_propagator.core.timescales import Epoch
from geosync_sim_sensor.core.catalogue import semimajor_axis
from geosync_sim_sensor.core.scenario import ObjectSpec, StationkeepingSpec
from geosync_sim_sensor.core.schedule import candidate_stamps
from geosync_sim_sensor.core.simulator import TruthTrajectory
from geosync_sim_sensor.core.stationkeeping import StationkeepingPlanner

EPOCH = "2016-01-01T00:00:00Z"
FORCES = "twobody,gravity4x4,sun,moon"
SLOT = -80.0  # deg east: lambda'' = -k sin 2(L - 75.07) < 0, the far edge is east


def _object(offset_deg: float, drift_deg_per_day: float, i_deg: float,
            control: StationkeepingSpec | None) -> ObjectSpec:
    """A GEO satellite at mean longitude SLOT + offset, drifting, raan = argp = 0."""
    g = math.degrees(greenwich_sidereal_angle(Epoch.from_utc_iso(EPOCH)))
    return ObjectSpec("SAT", EPOCH, semimajor_axis(drift_deg_per_day, True), 1e-4, i_deg,
                      0.0, 0.0, (g + SLOT + offset_deg) % 360.0, forces=FORCES,
                      stationkeeping=control)


def _truth(obj: ObjectSpec, days: float) -> TruthTrajectory:
    sec, nanosec = Epoch.from_utc_iso(EPOCH).posix_utc()
    return TruthTrajectory(obj, candidate_stamps(sec * 10**9 + nanosec, days * 86400.0,
                                                 3600.0))


def _daily_mean_offset(truth: TruthTrajectory) -> np.ndarray:
    """Mean longitude - SLOT (deg), averaged over each sliding 24-hour window."""
    kep = convert(truth.states, "cartesian", "keplerian", mu=truth.force.mu)
    g = greenwich_sidereal_angle(truth.epoch0) + OMEGA_EARTH * truth.t
    angle = kep[:, 3] + kep[:, 4] + kep[:, 5] - g - math.radians(SLOT)
    offset = np.degrees(np.unwrap(np.remainder(angle + math.pi, 2.0 * math.pi) - math.pi))
    return np.convolve(offset, np.ones(24) / 24.0, mode="valid")


def test_checks_come_daily_at_the_check_hour():
    obj = _object(0.0, 0.0, 0.0, StationkeepingSpec(SLOT, check_hour_utc=12.0))
    planner = StationkeepingPlanner(obj.stationkeeping, _truth(obj, 0.01).force)
    assert planner.next_check(0.0) == 43200.0
    assert planner.next_check(43200.0) == 43200.0 + 86400.0
    assert planner.next_check(43199.0) == 43200.0
    assert planner.acceleration < 0.0  # west at -80 deg: the far edge is east


@pytest.mark.slow
def test_east_west_burn_keeps_the_mean_longitude_in_the_box():
    control = StationkeepingSpec(SLOT, box_deg=0.05, inclination_max_deg=None)
    free = _truth(_object(0.03, 0.03, 0.01, None), 3.0)
    kept = _truth(_object(0.03, 0.03, 0.01, control), 3.0)
    # Daily means remove the once- and twice-daily terms of the osculating elements (their
    # residual after averaging 24 hourly samples is < 1e-4 deg: sidereal vs solar day,
    # amplitudes < 0.01 deg) and the parabola's curvature over a day, lambda'' D^2 / 24 =
    # 7e-5 deg: 2e-4 deg covers both.
    assert _daily_mean_offset(free).max() > 0.05 + 0.01  # uncontrolled, it leaves east
    assert np.abs(_daily_mean_offset(kept)).max() <= 0.05 + 2e-4
    assert [b.source for b in kept.burns] == ["east-west"]
    burn = kept.burns[0]
    assert burn.t_s == 43200.0  # the first check, 12:00 UTC
    # in-track only, raising the orbit to stop the eastward drift (d lambda' = -3 dv / a)
    assert burn.dv_ric_mps[0] == burn.dv_ric_mps[2] == 0.0
    expected = 42.16e6 * math.radians(0.03) / 86400.0 / 3.0  # 0.085 m/s: drift 0.03 -> ~0
    assert 0.5 * expected < burn.dv_ric_mps[1] < 1.5 * expected


def test_north_south_burn_at_a_node_removes_the_inclination():
    control = StationkeepingSpec(SLOT, box_deg=0.05, inclination_max_deg=0.05)
    truth = _truth(_object(0.0, 0.0, 0.08, control), 1.5)
    assert [b.source for b in truth.burns] == ["north-south"]
    burn = truth.burns[0]
    assert 43200.0 + 600.0 < burn.t_s < 43200.0 + 86400.0  # after the check, at a node
    kep = convert(truth.states, "cartesian", "keplerian", mu=truth.force.mu)
    before = truth.t < burn.t_s
    i_before = kep[before][-1, 2]  # < 1 h before the burn
    speed = np.linalg.norm(truth.states[before][-1, 3:])
    # Rotation by i about the radius at the node: dv_c = v sin i, dv_i = v (cos i - 1);
    # i drifts < 1e-4 deg an hour (luni-solar 0.85 deg/yr) and the node time is off by
    # < 0.1 deg of argument of latitude: 2e-4 deg of i (v * 3.5e-6 = 0.01 m/s).
    assert abs(abs(burn.dv_ric_mps[2]) - speed * math.sin(i_before)) < speed * math.radians(2e-4)
    assert abs(burn.dv_ric_mps[1]) < speed * (1.0 - math.cos(i_before)) + 1e-3
    assert abs(burn.dv_ric_mps[0]) < 1e-12  # the rotation axis: round-off, |v| eps = 7e-13
    after = kep[~before, 2]
    # left: sin(i) sin(node timing error) < 1.4e-3 * 2e-3 rad, plus 1e-4 deg/h of drift
    assert np.degrees(after).max() < 0.005
    assert math.degrees(i_before) > 0.079
