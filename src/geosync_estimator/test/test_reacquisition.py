"""Re-acquisition after a burn (``core.reacquisition``): the hypothesis and simulated nights.

The simulated case: OGS observes the 300-object population's cluster 6 (three C1 objects
within 0.04 deg) and one isolated C1 object over 2016-01-01 (dark 00-04 h and 19-23 h
UTC) with star clutter, unlabelled; at 06:00 UTC a cluster member burns 5 cm/s in-track
and the isolated object 3 m/s cross-track (north-south). The catalogue is
bench_association's: every object's true pre-burn state at 00:00 UTC plus a draw from its
stated covariance, so the first pass assigns the morning's tracklets and leaves the
burners' evening tracklets NEW.
"""

from __future__ import annotations

import importlib.util
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.stats import binom, ncx2

from geosync_estimator.core.association import (
    ASSIGNED,
    DOF,
    NEW,
    AssociationConfig,
    AssociationError,
    associate,
)
from geosync_estimator.core.reacquisition import (
    DEFAULT_SIGMA_V,
    burn_covariance,
    burn_perturbation,
    reacquire,
    sigma_v_ric,
)
from geosync_propagator.core.constants import GM_EGM96, NANOSECONDS_PER_SECOND
from geosync_propagator.core.elements import convert
from geosync_propagator.core.frames import ric_matrix
from geosync_propagator.core.observation import Site
from geosync_propagator.core.timescales import Epoch
from geosync_sim_sensor.core.catalogue import NETWORK_SITES, generate_population, survey_schedule
from geosync_sim_sensor.core.detections import CLUTTER
from geosync_sim_sensor.core.scenario import Scenario
from geosync_sim_sensor.core.scenario_sections import Burn, DetectionsSpec
from geosync_sim_sensor.core.simulator import simulate

EPOCH = "2016-01-01T00:00:00Z"
BURN_UTC = "2016-01-01T06:00:00Z"
BURN_NS = Epoch.from_utc_iso(BURN_UTC).posix_utc()[0] * NANOSECONDS_PER_SECOND
IN_TRACK, NORTH_SOUTH = (0.0, 0.05, 0.0), (0.0, 0.0, 3.0)  # m/s, RIC
_spec = importlib.util.spec_from_file_location(
    "bench_association", Path(__file__).parents[3] / "bench" / "bench_association.py"
)
bench = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bench)


def _two_body(state: np.ndarray, seconds: float) -> np.ndarray:
    def rates(_t, y):
        return np.hstack([y[3:], -GM_EGM96 * y[:3] / np.linalg.norm(y[:3]) ** 3])

    return solve_ivp(rates, (0.0, seconds), state, method="DOP853", rtol=1e-12,
                     atol=1e-6).y[:, -1]  # fmt: skip


def test_burn_perturbation_is_the_two_body_effect_of_the_burn():
    state = convert(np.array([42_164e3, 0.0, math.radians(0.05), 1.0, 2.0, 3.0]),
                    "keplerian", "cartesian", mu=GM_EGM96)  # fmt: skip
    n, dv = math.sqrt(GM_EGM96 / 42_164e3**3), 0.05
    delays = np.array([3600.0, 21_600.0, 50_400.0])
    columns = burn_perturbation(state, delays[None, :])[0]
    for k, delay in enumerate(delays):
        at_burn = _two_body(state, delay)
        rot = ric_matrix(at_burn[:3], at_burn[3:])
        for axis in range(3):
            burnt = at_burn.copy()
            burnt[3:] += rot[axis] * dv
            truth = _two_body(burnt, -delay) - _two_body(at_burn, -delay)
            error = truth - columns[k, :, axis] * dv
            scale = np.hypot(n * np.linalg.norm(truth[:3]), np.linalg.norm(truth[3:]))
            # Clohessy-Wiltshire is the exact linearisation about a circular orbit: what is
            # left is second order, (|rho| / r) of the first, |rho| <= (1 + 3 n tau) dv / n
            # (the in-track drift), so relative <= 3 (1 + 3 n tau) dv / v with a factor 3
            # for the gravity gradient's next term; the integrations (rtol 1e-12) add 4e-5 m.
            bound = 3.0 * (1.0 + 3.0 * n * delay) * dv / (n * 42_164e3)
            assert np.hypot(n * np.linalg.norm(error[:3]), np.linalg.norm(error[3:])) \
                <= bound * scale, (delay, axis)  # fmt: skip


def test_a_burn_at_the_epoch_widens_the_velocity_only():
    state = convert(np.array([42_164e3, 3e-4, 0.001, 1.0, 2.0, 3.0]), "keplerian",
                    "cartesian", mu=GM_EGM96)  # fmt: skip
    sigma = np.array([0.3, 0.4, 3.0])
    q = burn_covariance(state, [0.0], sigma)[0]
    rot = ric_matrix(state[:3], state[3:])
    # CW at tau = 0 is the identity: exactly the RIC velocity covariance; round-off of the
    # rotation and the einsum products, a few ulp of sigma_c^2 = 9.
    assert np.allclose(q[:3, :], 0.0, atol=1e-14)
    assert np.allclose(q[3:, 3:], rot.T @ np.diag(sigma**2) @ rot, rtol=0.0, atol=1e-13)


def test_the_hypothesis_is_the_mean_over_burn_times_of_the_burn_covariance():
    states = np.array([convert(np.array([42_164e3, e, 0.001, 1.0, 2.0, m]), "keplerian",
                               "cartesian", mu=GM_EGM96)
                       for e, m in ((3e-4, 3.0), (0.01, 1.0))])  # fmt: skip
    sigma = np.array([0.3, 0.4, 3.0])
    spans = np.array([2.0 * 86_400.0, -3600.0])  # 96 burn times: two chunks; and backwards
    q = burn_covariance(states, spans, sigma)
    count = 96  # ceil(2 days / BURN_NODE_SPACING)
    delays = spans[:, None] * (np.arange(count) + 0.5) / count
    columns = burn_perturbation(states, delays) * sigma
    expected = np.einsum("nkia,nkja->nij", columns, columns) / count
    # The same products summed in another order: round-off, ~1e-15 of the largest entry.
    assert np.allclose(q, expected, rtol=0.0, atol=1e-12 * np.abs(expected).max())
    assert np.all(np.linalg.eigvalsh(q[:1]) > 0.0)  # full rank over two days (module doc)


def test_sigma_v_is_one_or_three_finite_non_negative_values():
    assert np.array_equal(sigma_v_ric(0.5), [0.5, 0.5, 0.5])
    assert np.array_equal(sigma_v_ric(DEFAULT_SIGMA_V), DEFAULT_SIGMA_V)
    for bad in (-0.1, math.nan, (1.0, 2.0), (0.1, 0.1, math.inf)):
        with pytest.raises(AssociationError, match="sigma_v"):
            sigma_v_ric(bad)


@pytest.fixture(scope="module")
def night():
    population = generate_population(300, 1)
    cluster = [o for o in population if o.cluster == 6]
    lonely = next(o for o in population if o.kind == "C1" and o.cluster < 0)
    burns = {cluster[0].spec.id: IN_TRACK, lonely.spec.id: NORTH_SOUTH}
    ogs = NETWORK_SITES[0]
    scenario = Scenario(
        sites=(ogs,),
        objects=tuple(replace(o.spec, maneuvers=(Burn(BURN_UTC, burns[o.spec.id]),)
                              if o.spec.id in burns else ()) for o in [*cluster, lonely]),
        schedule=replace(survey_schedule(EPOCH, 1), night_length_h=4.0),
        detections=DetectionsSpec(labelled=False, false_per_hour=3.0),
    )  # fmt: skip
    sim = simulate(scenario)
    catalogue = bench.perturbed_catalogue(population, np.random.default_rng(12))
    srp = {o.spec.id: (o.spec.mass_kg, o.spec.area_m2, o.spec.cr) for o in population}
    sites = {ogs.id: Site.from_degrees(ogs.latitude_deg, ogs.longitude_deg, ogs.height_m,
                                       ogs.id)}  # fmt: skip
    first = associate(sim.tracklets, sites, catalogue, srp=srp)
    return population, cluster, burns, sim, catalogue, srp, sites, first


def _after_burn(sim, object_id: str) -> list[int]:
    """Indices of the object's tracklets after the burn."""
    return [k for k, t in enumerate(sim.tracklets)
            if sim.detection_truth[t.tracklet_id] == object_id and t.stamp_ns > BURN_NS]


def _allowed_misses(tracklets, rows, catalogue, object_id: str, dv, count: int) -> int:
    """Misses the burn's non-centrality allows for ``count`` tracklets (module docstring).

    The d^2 of a post-burn tracklet is chi-square 4 dof with non-centrality ``lambda`` at
    most the burn's epoch-equivalent 6-dof distance under the hypothesis (a linear map
    does not increase a Mahalanobis distance): computed here for the true burn.
    """
    orbit = catalogue[object_id]
    last_ns = max(tracklets[k].observations[-1].stamp_ns for k in rows)
    horizon = Epoch.from_utc_posix(last_ns // NANOSECONDS_PER_SECOND,
                                   last_ns % NANOSECONDS_PER_SECOND)  # fmt: skip
    q = burn_covariance(orbit.state, [horizon - orbit.epoch], np.array(DEFAULT_SIGMA_V))[0]
    delay = Epoch.from_utc_iso(BURN_UTC) - orbit.epoch
    r = burn_perturbation(orbit.state, [[delay]])[0, 0] @ np.asarray(dv)
    lam = float(r @ np.linalg.solve(q, r))
    p_miss = ncx2.sf(AssociationConfig().gate, DOF, lam)
    # The fewest misses m with P(more than m) <= 1e-3 over the tracklets.
    return next(m for m in range(count + 1) if binom.sf(m, count, p_miss) <= 1e-3)


@pytest.mark.slow
def test_burners_are_reacquired_and_their_neighbours_keep_theirs(night):
    _population, cluster, burns, sim, catalogue, srp, sites, first = night
    truth = sim.detection_truth
    rows = [k for k, a in enumerate(first) if a.decision == NEW]
    second = reacquire(sim.tracklets, first, sites, catalogue, srp=srp)
    found = {k: a for k, a in second.items() if a.decision == ASSIGNED}
    for object_id, dv in burns.items():
        after = _after_burn(sim, object_id)
        assert len(after) >= 6  # 4 h of 30 min revisits
        # Precondition: the first pass loses them (in-track: 3 dv t = 7 km after 13 h
        # against ~0.9 km of in-track sigma; cross-track: 41 km |sin n t|).
        assert all(first[k].decision == NEW for k in after)
        missed = [k for k in after if k not in found or found[k].object_id != object_id]
        assert len(missed) <= _allowed_misses(sim.tracklets, rows, catalogue, object_id, dv,
                                              len(after)), missed  # fmt: skip
    # Precision: a wrong re-acquisition needs another left-over object inside the widened
    # gate, sqrt(18.47) x (3 sigma_i tau / sqrt 3 = 43 km in-track after 23 h) = 185 km
    # (0.28 deg at 38,000 km); the cluster's others are excluded (assigned in the same
    # scans), the nearest other object is 0.47 deg and 3.2 deg of inclination away.
    assert all(found[k].object_id == truth[sim.tracklets[k].tracklet_id] for k in found)
    # Only first-pass NEW tracklets take part; the neighbours keep their assignments.
    assert set(second) == set(rows)
    for o in cluster[1:]:
        assert any(a.decision == ASSIGNED and a.object_id == o.spec.id for a in first)
    # Stars trail ~15 arcsec/s: the widened rate sigma (0.3 m/s / 38,000 km ~ 0.002
    # arcsec/s) leaves them thousands of sigmas out: every clutter tracklet stays NEW.
    clutter = [k for k, t in enumerate(sim.tracklets) if truth[t.tracklet_id] == CLUTTER]
    assert clutter and not set(clutter) & set(found)


@pytest.mark.slow
def test_a_burner_missing_from_the_catalogue_is_not_given_to_its_neighbours(night):
    _population, cluster, _burns, sim, catalogue, srp, sites, _first = night
    burner = cluster[0].spec.id
    without = {i: o for i, o in catalogue.items() if i != burner}
    first = associate(sim.tracklets, sites, without, srp=srp)
    second = reacquire(sim.tracklets, first, sites, without, srp=srp)
    found = {k for k, a in second.items() if a.decision == ASSIGNED}
    # Its neighbours are assigned in its scans and so excluded; nothing else is within the
    # widened gate (previous test's precision argument): its tracklets stay NEW.
    assert not set(_after_burn(sim, burner)) & found


@pytest.mark.slow
def test_zero_sigma_v_disables_the_pass(night):
    _population, _cluster, _burns, sim, catalogue, srp, sites, first = night
    assert reacquire(sim.tracklets, first, sites, catalogue, sigma_v=0.0, srp=srp) == {}
    assert reacquire(sim.tracklets, first, sites, catalogue, sigma_v=(0, 0, 0), srp=srp) == {}
    with pytest.raises(AssociationError, match="do not match"):
        reacquire(sim.tracklets[1:], first, sites, catalogue, srp=srp)
