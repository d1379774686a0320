"""The admissible-region angles-only IOD against truth on drifting, eccentric GEO-ish orbits."""

from __future__ import annotations

import math

import numpy as np
import pytest

from geosync_estimator.core.angles_only_iod import (
    AdmissibleRegion,
    admissible_hypotheses,
    admissible_region_iod,
    gcrf_attributable,
)
from geosync_estimator.core.iod import IodError, circular_geo_iod
from geosync_estimator.core.measurements import MeasurementModel
from geosync_estimator.core.track_initiation import observations_of
from geosync_propagator.core.constants import A_GEO, GM_EGM96, OMEGA_EARTH
from geosync_propagator.core.frames import greenwich_sidereal_angle
from geosync_propagator.core.observation import Site
from geosync_propagator.core.timescales import Epoch
from geosync_sim_sensor.core.catalogue import NETWORK_SITES, semimajor_axis, survey_schedule
from geosync_sim_sensor.core.detections import CLUTTER
from geosync_sim_sensor.core.scenario import NoiseSpec, ObjectSpec, Scenario
from geosync_sim_sensor.core.scenario_sections import DetectionsSpec
from geosync_sim_sensor.core.simulator import simulate

EPOCH = "2016-01-01T00:00:00Z"
SPECS = (NETWORK_SITES[0], NETWORK_SITES[3])  # OGS and SAAO both see longitude ~0
SITES = {s.id: Site.from_degrees(s.latitude_deg, s.longitude_deg, s.height_m, s.id)
         for s in SPECS}  # fmt: skip
GMST = math.degrees(greenwich_sidereal_angle(Epoch.from_utc_iso(EPOCH)))
# Noise-free two-body truth: the residuals vanish at the truth (the simulator's light-time
# tolerance, 1e-9 s x 3 km/s = 3e-6 m, is 1e-13 rad), so the only error left is where
# least_squares stops: a relative step below xtol = 1e-8 of the hybrid elements (|y| <= 2 pi,
# and the longitude moves the position by A per rad): <= 1e-8 x 2 pi x A = 2.6 m in
# position and that times the orbital rate n in velocity.
POSITION_TOL = 1e-8 * 2.0 * math.pi * A_GEO
VELOCITY_TOL = POSITION_TOL * OMEGA_EARTH


@pytest.mark.parametrize(("drift", "e", "inc"), [(5.0, 0.05, 5.0), (10.0, 0.1, 10.0),
                                                 (-8.0, 0.02, 2.0)])  # fmt: skip
def test_drifting_eccentric_orbits_recovered_where_the_circular_iod_fails(drift, e, inc):
    spec = ObjectSpec(id="X", epoch=EPOCH, a_m=semimajor_axis(drift, False), e=e, i_deg=inc,
                      raan_deg=30.0, argp_deg=40.0, mean_anomaly_deg=(GMST - 70.0) % 360.0,
                      forces="twobody")  # fmt: skip
    sim = simulate(Scenario(sites=SPECS, objects=(spec,), schedule=survey_schedule(EPOCH, 2),
                            noise=NoiseSpec(enabled=False)))  # fmt: skip
    tracklets = sim.tracklets
    picked = [tracklets[0], tracklets[len(tracklets) // 2], tracklets[-1]]
    observations = observations_of(picked, SITES)
    epoch = observations.epochs[-1]
    truth = sim.truth["X"]
    x_true = truth.states[np.searchsorted(truth.stamps_ns, picked[-1].observations[-1].stamp_ns)]
    with pytest.raises(IodError):  # beyond the circular IOD's basin (drift <~ 1 deg/day)
        circular_geo_iod(observations, epoch, GM_EGM96)
    result = admissible_region_iod(observations, range(len(picked[0].observations)), epoch,
                                   GM_EGM96)  # fmt: skip
    assert np.linalg.norm(result.cartesian[:3] - x_true[:3]) <= POSITION_TOL
    assert np.linalg.norm(result.cartesian[3:] - x_true[3:]) <= VELOCITY_TOL


def test_a_star_has_no_admissible_orbit():
    spec = ObjectSpec(id="X", epoch=EPOCH, a_m=semimajor_axis(0.0, False), e=3e-4, i_deg=0.1,
                      raan_deg=0.0, argp_deg=0.0, mean_anomaly_deg=GMST % 360.0,
                      forces="twobody")  # fmt: skip
    sim = simulate(Scenario(sites=SPECS, objects=(spec,), schedule=survey_schedule(EPOCH, 1),
                            detections=DetectionsSpec(labelled=False, false_per_hour=3.0)))
    region = AdmissibleRegion()
    counts = {True: [], False: []}
    for t in sim.tracklets:
        model = MeasurementModel(observations_of([t], SITES))
        att = gcrf_attributable(model, range(len(t.observations)))
        found = admissible_hypotheses(att, GM_EGM96, region).shape[0]
        counts[sim.detection_truth[t.tracklet_id] == CLUTTER].append(found)
    # A star's inertial velocity at any GEO-band range is the site's (<= 0.47 km/s) plus a
    # radial rho_dot: e >= 1 - (0.47 / 3.07)^2 ~ 0.98 > max_eccentricity for every node.
    assert counts[True] and all(n == 0 for n in counts[True])
    # The object's attributable: its own state lies within half a grid step of a node, and
    # the admissible set (|da/A| <= 0.05, e <= 0.2) around it spans many nodes.
    assert counts[False] and all(n > 0 for n in counts[False])
