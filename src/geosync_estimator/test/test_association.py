"""Tracklet association core: attributables, d^2, gate, clusters, ambiguity, bad input.

Tracklets here are the catalogue prediction itself sampled every 60 s (``predict_catalogue``
on a 60 s grid, i.e. at the observation times, no interpolation), with seeded Gaussian
noise; the association predicts on its own 600 s grid and interpolates, so what is tested
is the fit, the interpolation, the residual, the gate and the assignment. The end-to-end
check against the simulator is test_association_simulated.py.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.stats import chi2

from geosync_estimator.core.association import (
    AMBIGUOUS,
    ASSIGNED,
    DOF,
    NEW,
    AssociationConfig,
    AssociationError,
    associate,
    attributables,
    tracklet_problems,
)
from geosync_estimator.core.association_groups import GroupInput, decide_groups
from geosync_propagator.core.catalogue_prediction import CatalogueConfig, predict_catalogue
from geosync_propagator.core.constants import GM_EGM96, NANOSECONDS_PER_SECOND, TWO_PI
from geosync_propagator.core.elements import convert
from geosync_propagator.core.frames import greenwich_sidereal_angle, ric_matrix
from geosync_propagator.core.observation import Site
from geosync_propagator.core.prediction import OrbitState
from geosync_propagator.core.timescales import Epoch
from geosync_sim_sensor.core.catalogue import generate_population
from geosync_sim_sensor.core.records import ObservationRecord, TrackletRecord

ARCSEC = math.pi / 648_000.0
SIGMA = 2.0 * ARCSEC  # rad, observation noise (the simulator's default)
START = Epoch.from_utc_iso("2016-01-01T20:00:00Z")
START_NS = 1_451_678_400 * NANOSECONDS_PER_SECOND  # the same instant, POSIX ns
# Estimate covariance in RIC: 50/200/50 m, 15/4/4 mm/s (a two-night fit, bench_association).
RIC_SIGMAS = np.array([50.0, 200.0, 50.0, 0.015, 0.004, 0.004])
GATE = float(chi2.ppf(0.999, DOF))


def _site(name: str = "SSO") -> Site:
    coordinates = {"SSO": (-31.2733, 149.0644, 1165.0), "OGS": (28.3003, -16.5122, 2393.0)}
    return Site.from_degrees(*coordinates[name], name)


def _covariance(state: np.ndarray) -> np.ndarray:
    rot = ric_matrix(state[:3], state[3:])
    t = np.zeros((6, 6))
    t[:3, :3] = t[3:, 3:] = rot.T
    return t @ np.diag(RIC_SIGMAS**2) @ t.T


def _orbit(keplerian: list[float]) -> OrbitState:
    state = convert(np.array(keplerian), "keplerian", "cartesian", mu=GM_EGM96)
    return OrbitState(START, state, _covariance(state))


def _population(ids: list[str]) -> dict[str, OrbitState]:
    population = {o.spec.id: o.spec for o in generate_population(300, 1)}
    return {i: _orbit(population[i].keplerian) for i in ids}


def _due_north(site: Site) -> OrbitState:
    """A geostationary orbit at the site's longitude: due north of a southern site."""
    lon = greenwich_sidereal_angle(START) + site.lon
    return _orbit([42_164_172.0, 0.0, 0.0, 0.0, 0.0, math.degrees(lon) % 360.0])


def _tracklets(truth: dict[str, OrbitState], site: Site, firsts: list[int], rng, *,
               points: int = 4, angle_type: str = "AZEL", noise: float = SIGMA
               ) -> list[TrackletRecord]:  # fmt: skip
    """One tracklet per object and first minute: minutes ``first .. first + points - 1``.

    ``noise`` (rad) is the standard deviation drawn; the reported sigmas are SIGMA.
    """
    pred = predict_catalogue(list(truth.values()), site, START, 60.0, max(firsts) + points,
                             angle_type=angle_type)  # fmt: skip
    result = []
    for first, (n, name) in ((f, item) for f in firsts for item in enumerate(truth)):
        obs = []
        for k in range(first, first + points):
            a1, a2 = pred.angles[n, k] + noise * rng.standard_normal(2)
            sec = START_NS // NANOSECONDS_PER_SECOND + k * 60
            if angle_type == "AZEL":
                obs.append(ObservationRecord(sec, 0, "", site.name, a1 % TWO_PI, a2, SIGMA, SIGMA))
            else:
                obs.append(
                    ObservationRecord(
                        sec,
                        0,
                        "",
                        site.name,
                        0.0,
                        0.0,
                        0.0,
                        0.0,
                        "gcrf",
                        "RADEC",
                        "",
                        a1 % TWO_PI,
                        a2,
                        SIGMA,
                        SIGMA,
                    )
                )
        result.append(TrackletRecord(f"{name}@{site.name}-{first}", "", site.name, tuple(obs)))
    return result


def _perturbed(truth: dict[str, OrbitState], rng) -> dict[str, OrbitState]:
    """The catalogue: each truth state plus a draw from its covariance (which it carries)."""
    return {name: OrbitState(o.epoch, rng.multivariate_normal(o.state, o.covariance),
                             o.covariance) for name, o in truth.items()}  # fmt: skip


def _cluster(number: int) -> list[str]:
    return [o.spec.id for o in generate_population(300, 1) if o.cluster == number]


SSO_OBJECTS = ["GEO-D-0008", "GEO-D-0011", "GEO-C2-0015"]
OGS_CLUSTERS = _cluster(6) + _cluster(8)  # 3 + 3 co-located objects, 0.01..0.04 deg apart


def test_attributable_of_a_line_is_exact_with_the_least_squares_covariance():
    # Angles exactly linear in time: the fit returns them at the mid time to round-off
    # (|y| ~ 6 rad, a few ulps: 1e-14 rad) and the textbook covariance sigma^2 / n,
    # sigma^2 / sum(tau^2) (diagonal: the times are symmetric about the mid time).
    times = np.array([0.0, 60.0, 120.0, 180.0])
    az = 6.2 + 1e-4 * times  # crosses 2 pi: the fit unwraps from the first observation
    el = 0.7 - 2e-6 * times
    sec = START_NS // NANOSECONDS_PER_SECOND
    obs = tuple(ObservationRecord(sec + int(t), 0, "", "SSO", a % TWO_PI, e, SIGMA, 2 * SIGMA)
                for t, a, e in zip(times, az, el, strict=True))  # fmt: skip
    att = attributables([TrackletRecord("t", "", "SSO", obs)])
    # Epoch keeps TT as two doubles (days): ~1e-11 d = 1 us at a 2016 date.
    assert att.epochs[0] - (START + 90.0) == pytest.approx(0.0, abs=2e-6)
    expected = [(6.2 + 90e-4) % TWO_PI, 0.7 - 180e-6, 1e-4, -2e-6]
    np.testing.assert_allclose(att.values[0], expected, rtol=0.0, atol=1e-13)
    tau2 = float(np.sum((times - 90.0) ** 2))
    diagonal = [SIGMA**2 / 4, 4 * SIGMA**2 / 4, SIGMA**2 / tau2, 4 * SIGMA**2 / tau2]
    np.testing.assert_allclose(np.diag(att.covariance[0]), diagonal, rtol=1e-12)
    off = att.covariance[0] - np.diag(np.diag(att.covariance[0]))
    assert np.abs(off).max() < 1e-12 * SIGMA**2  # S1 = sum(tau) = 0 up to round-off


@pytest.mark.parametrize(("site_name", "angle_type"), [("SSO", "AZEL"), ("OGS", "RADEC")])
def test_noise_free_tracklet_of_the_catalogue_orbit_has_d2_near_zero(site_name, angle_type):
    # Residual left: the Hermite interpolation (<= 1.9e-8 rad on angles, module docstring)
    # against C_trk (sigma^2/4 = 2.4e-11 rad^2 on angles): d^2 <= 2 (1.9e-8)^2 / 2.4e-11 =
    # 3e-5 from the angles; the rates' share is smaller. Bound 1e-3 leaves 30x. At SSO one
    # object is due north (azimuth at 0 / 2 pi); the RA/Dec angles are in GCRF.
    site = _site(site_name)
    names = SSO_OBJECTS if site_name == "SSO" else OGS_CLUSTERS
    truth = {**_population(names), "NORTH": _due_north(site)}
    tracklets = _tracklets(truth, site, [95], np.random.default_rng(1), angle_type=angle_type,
                           noise=0.0)  # fmt: skip
    result = associate(tracklets, {site_name: site}, truth)
    for r, name in zip(result, truth, strict=True):
        assert (r.decision, r.object_id) == (ASSIGNED, name)
        assert r.statistic < 1e-3
        assert r.candidates >= 1


def test_d2_of_true_pairs_is_chi_square_with_four_dof():
    # 8 objects x 25 tracklets (every 20 min over 8 h), noisy observations, catalogue drawn
    # from its covariance: d^2 ~ chi2(4), mean 4, variance 8; the mean of 200 draws has
    # sigma sqrt(8/200) = 0.2; the draws of one object share its catalogue error, so the
    # effective count is lower: |mean - 4| < 1.5 (> 5 sigma even for 40 independent draws).
    rng = np.random.default_rng(7)
    site = _site("OGS")
    truth = _population(OGS_CLUSTERS + ["GEO-C1-0097", "GEO-C1-0108"])
    tracklets = _tracklets(truth, site, list(range(0, 480, 20)), rng)
    result = associate(tracklets, {"OGS": site}, _perturbed(truth, rng))
    d2 = np.array([r.statistic for r in result if r.object_id == r.tracklet_id.split("@")[0]])
    assert abs(d2.mean() - DOF) < 1.5
    wrong = [r for r in result if r.decision == ASSIGNED
             and r.object_id != r.tracklet_id.split("@")[0]]  # fmt: skip
    assert not wrong


def test_cluster_objects_each_get_their_own_tracklet_or_are_flagged_never_swapped():
    # Cluster members 0.01..0.04 deg (36..144 arcsec) apart. With the catalogue covariance
    # as in the other tests (along-track 200 m = 1.1 arcsec) each member's pre-gate holds
    # only itself; with it 10x wider (2 km = 11 arcsec) the neighbours enter the gate and
    # the one-to-one assignment must sort them out: every tracklet goes to its own object
    # or is flagged AMBIGUOUS, none to a neighbour.
    rng = np.random.default_rng(3)
    site = _site("OGS")
    truth = _population(OGS_CLUSTERS)
    tight = associate(_tracklets(truth, site, [30], rng), {"OGS": site}, _perturbed(truth, rng))
    assert [(r.decision, r.object_id) for r in tight] == [(ASSIGNED, name) for name in truth]
    wide = {name: OrbitState(o.epoch, o.state, 100.0 * o.covariance) for name, o in truth.items()}
    tracklets = _tracklets(truth, site, list(range(0, 240, 30)), rng)
    result = associate(tracklets, {"OGS": site}, _perturbed(wide, rng))
    truths = [t.tracklet_id.split("@")[0] for t in tracklets]
    assert all(r.object_id == name or r.decision == AMBIGUOUS
               for r, name in zip(result, truths, strict=True))  # fmt: skip
    assert any(r.runner_up_id in OGS_CLUSTERS and r.runner_up_statistic <= GATE for r in result)
    assert sum(r.decision == ASSIGNED for r in result) >= len(result) // 2


def test_indistinguishable_objects_are_ambiguous_and_one_object_owns_one_tracklet_a_scan():
    # Two catalogue entries with the same orbit: equal d^2, no margin -> AMBIGUOUS, the
    # runner-up is the twin with the same statistic (same numbers: exact equality up to the
    # solver's round-off, 1e-9). In the same scan a second tracklet of the same object
    # (another catalogue entry is absent) cannot also be assigned to it.
    rng = np.random.default_rng(4)
    site = _site("OGS")
    truth = _population(OGS_CLUSTERS[:1])
    name = OGS_CLUSTERS[0]
    catalogue = {name: truth[name], "TWIN": truth[name]}
    result = associate(_tracklets(truth, site, [30], rng), {"OGS": site}, catalogue)
    (r,) = result
    assert r.decision == AMBIGUOUS and r.object_id in catalogue
    assert r.runner_up_id in catalogue and r.runner_up_id != r.object_id
    assert r.runner_up_statistic == pytest.approx(r.statistic, abs=1e-9)
    twice = _tracklets(truth, site, [30], rng) + _tracklets(truth, site, [31], rng)
    result = associate(twice, {"OGS": site}, truth)
    assert sorted(r.decision for r in result) == [ASSIGNED, NEW]
    new = next(r for r in result if r.decision == NEW)
    assert new.object_id == "" and new.statistic <= GATE  # in the gate, but the object is owned


MARGIN = 2.0 * math.log(100.0)  # AssociationConfig's ambiguity margin
SINGLES = AssociationConfig(group_decisions=False)


def _with_duplicate(name: str, along_track: float, scale: float) -> dict[str, OrbitState]:
    """The truth of ``name`` and a second entry ``along_track`` m ahead, covariances x scale.

    The second entry is a duplicate of the same object, or a co-located neighbour whose
    estimate is that close to the first's track: the catalogue cannot tell the two apart.
    """
    o = _population([name])[name]
    ahead = o.state.copy()
    ahead[:3] += ric_matrix(o.state[:3], o.state[3:]).T @ np.array([0.0, along_track, 0.0])
    return {name: OrbitState(o.epoch, o.state, scale * o.covariance),
            "NEIGHBOUR": OrbitState(o.epoch, ahead, scale * o.covariance)}  # fmt: skip


def _night_of(catalogue: dict[str, OrbitState], every: int, seed: int):
    """Noise-free tracklets of the first entry from OGS every ``every`` min for 6 h."""
    name = next(iter(catalogue))
    return _tracklets({name: catalogue[name]}, _site("OGS"), list(range(0, 360, every)),
                      np.random.default_rng(seed), noise=0.0)  # fmt: skip


def test_a_night_decides_the_tracklets_that_a_single_one_cannot():
    # One object seen every 30 min for 6 h (12 scans, noise-free) against its own entry and
    # a neighbour 450 m ahead, both with 1 % of the usual covariance (20 m along track, 0.1
    # arcsec at GEO range, against the tracklet's 1 arcsec angle sigma: the tracklet noise
    # dominates). d^2 to its own entry is the interpolation residual (< 1e-3, as in
    # test_noise_free_...); to the neighbour the offset's delta^T S^-1 delta, below the
    # margin in every scan (450 m = 2.6 arcsec at most, ~ (2.6 / 1)^2 < 9.2 in the angles),
    # so each tracklet alone is AMBIGUOUS. Together: the sum exceeds the margin (checked),
    # and the common-error model can absorb only the share of the offset that the entry's
    # own covariance allows (0.1 arcsec against 1: ~ 1 %/tracklet x 12 scans, ~ 12 %), so the
    # night decides every tracklet for its own object.
    name = OGS_CLUSTERS[0]
    catalogue = _with_duplicate(name, 450.0, 0.01)
    tracklets, sites = _night_of(catalogue, 30, 5), {"OGS": _site("OGS")}
    single = associate(tracklets, sites, catalogue, SINGLES)
    assert all(r.decision == AMBIGUOUS for r in single)
    assert sum(abs(r.runner_up_statistic - r.statistic) for r in single) > 2 * MARGIN
    for r in associate(tracklets, sites, catalogue):
        assert (r.decision, r.object_id, r.runner_up_id) == (ASSIGNED, name, "NEIGHBOUR")
        assert r.statistic < 1e-3


def test_a_night_within_the_rivals_own_covariance_stays_ambiguous():
    # The same, every 15 min (24 scans), with the usual covariance (200 m along track) and
    # the neighbour 400 m = 2 sigma ahead. Summed as independent, the night's d^2 favour the
    # object by more than the margin (checked below); but the neighbour's offset is one
    # error of its own estimate, 2 sigma of its along-track covariance: the common-error
    # model explains it at a cost of ~ 2^2 = 4 < 9.2 (2 ln 100). The night is not decisive
    # and every tracklet stays AMBIGUOUS (a wrong assignment is worse than none).
    catalogue = _with_duplicate(OGS_CLUSTERS[0], 400.0, 1.0)
    tracklets, sites = _night_of(catalogue, 15, 6), {"OGS": _site("OGS")}
    single = associate(tracklets, sites, catalogue, SINGLES)
    assert sum(r.runner_up_statistic - r.statistic for r in single) > MARGIN
    for r in associate(tracklets, sites, catalogue):
        assert r.decision == AMBIGUOUS and r.object_id in catalogue


def test_twins_stay_ambiguous_however_many_tracklets():
    # Two entries with the same orbit: every group statistic ties exactly (margin 0), with
    # noise, over 8 scans.
    site = _site("OGS")
    name = OGS_CLUSTERS[0]
    truth = _population([name])
    tracklets = _tracklets(truth, site, list(range(0, 240, 30)), np.random.default_rng(8))
    result = associate(tracklets, {"OGS": site}, {name: truth[name], "TWIN": truth[name]})
    assert all(r.decision == AMBIGUOUS for r in result)


def test_rivals_seen_twice_in_one_scan_are_not_linked():
    # Two objects with the same rivals in one scan are two objects: the group is not one
    # object's and its tracklets keep their single decisions, however decisive the sum.
    # Synthetic pairs: tracklets 0, 1 in scan 0, tracklet 2 in scan 1; rivals 0 and 1 for
    # all, object 0 better by 5 each (15 in all, > the margin), no prediction covariance.
    d2 = np.array([1.0, 6.0, 1.0, 6.0, 1.0, 6.0])
    data = GroupInput(scan=np.array([0, 0, 1]), site=np.zeros(3, dtype=np.intp),
                      mid=np.array([0.0, 0.0, 1800.0]),
                      tracklet_covariance=np.repeat(np.eye(4)[None], 3, axis=0),
                      j=np.array([0, 0, 1, 1, 2, 2]), obj=np.array([0, 1, 0, 1, 0, 1]), d2=d2,
                      residual=np.zeros((6, 4)), prediction_covariance=np.zeros((6, 4, 4)))
    owner, ambiguous = np.array([0, 1, 0]), np.ones(3, dtype=bool)
    same = decide_groups(data, owner, ambiguous, 0.999, MARGIN)
    np.testing.assert_array_equal(same[0], owner)
    np.testing.assert_array_equal(same[1], ambiguous)
    # Without the second tracklet of scan 0 the other two are linked and decided: with T = I
    # and no prediction covariance both models give D = sum r^T r, here the d^2 (1 and 6
    # from the residuals below), 2 against 12: 10 > 9.2 = 2 ln 100, and 2 is inside the
    # 4 x 2 dof group gate (26.1).
    data = GroupInput(scan=np.array([0, 1]), site=np.zeros(2, dtype=np.intp),
                      mid=np.array([0.0, 1800.0]),
                      tracklet_covariance=np.repeat(np.eye(4)[None], 2, axis=0),
                      j=np.array([0, 0, 1, 1]), obj=np.array([0, 1, 0, 1]),
                      d2=np.array([1.0, 6.0, 1.0, 6.0]),
                      residual=np.array([[1.0, 0, 0, 0], [6.0**0.5, 0, 0, 0]] * 2),
                      prediction_covariance=np.zeros((4, 4, 4)))  # fmt: skip
    owner, ambiguous = decide_groups(data, np.array([0, 1]), np.ones(2, dtype=bool), 0.999,
                                     MARGIN)  # fmt: skip
    np.testing.assert_array_equal(owner, [0, 0])
    assert not ambiguous.any()


def test_clutter_far_from_every_object_is_new_without_candidates():
    # A star: a fixed RA/Dec 30 deg from the GEO belt, observed from OGS for 3 minutes.
    site = _site("OGS")
    obs = tuple(ObservationRecord(START_NS // NANOSECONDS_PER_SECOND + 60 * k, 0, "", "OGS",
                                  0.0, 0.0, 0.0, 0.0, "gcrf", "RADEC", "", 1.0, 0.5, SIGMA, SIGMA)
                for k in range(4))  # fmt: skip
    (r,) = associate([TrackletRecord("star", "", "OGS", obs)], {"OGS": site},
                     _population(OGS_CLUSTERS))  # fmt: skip
    assert (r.decision, r.object_id, r.candidates, r.runner_up_id) == (NEW, "", 0, "")
    assert math.isnan(r.statistic) and math.isnan(r.runner_up_statistic)


def test_all_sites_share_one_prediction_and_match_each_site_alone():
    # Each site's tracklets associated alone with the former dynamics (RK8 at 1200 s) is the
    # former code exactly: one catalogue prediction per (site, kind) from the group's first
    # observation; scans, hence assignment components, never span two sites. Together, one
    # propagation (RK8 at 2880 s) serves both sites. The predictions differ by RK8's
    # truncation (8.5e-3 m in 2 days at 2880 s) and the quintic Hermite between its nodes
    # (0.08 m; CatalogueConfig), 0.1 m in all: 2.8e-9 rad from >= 3.58e7 m, against the
    # attributable's angle sigma 2 arcsec / 2 = 4.8e-6 rad, 5.8e-4 sigma; rates: that
    # error's derivative, <= 6 x 0.1 m / 2880 s / 3.58e7 m = 6e-12 rad/s against 7.2e-8
    # rad/s (sigma / sqrt(sum tau^2) = sigma / 134 s), 8e-5 sigma. So the whitened residual
    # moves by w <= sqrt(2 (5.8e-4^2 + 8e-5^2)) = 8.3e-4 and d^2 by <= 2 sqrt(d^2) w + w^2
    # (the covariances by ~1e-8 relative: nothing at this scale). Every object has the
    # configured SRP product (0.05 m^2/kg): no high area-to-mass ratio, where shadow
    # crossings would break these bounds (CATALOGUE_DYNAMICS).
    rng = np.random.default_rng(11)
    sites = {"SSO": _site("SSO"), "OGS": _site("OGS")}
    truth = {"SSO": _population(SSO_OBJECTS), "OGS": _population(OGS_CLUSTERS)}
    tracklets = {name: _tracklets(truth[name], sites[name], firsts, rng) for name, firsts
                 in (("SSO", [10, 200, 400]), ("OGS", [40, 300]))}  # fmt: skip
    catalogue = _perturbed({**truth["SSO"], **truth["OGS"]}, rng)
    together = associate(tracklets["SSO"] + tracklets["OGS"], sites, catalogue)
    former = AssociationConfig(catalogue=CatalogueConfig(step=1200.0))
    alone = [r for name in ("SSO", "OGS")
             for r in associate(tracklets[name], sites, catalogue, former)]  # fmt: skip
    w = math.sqrt(2 * (5.8e-4**2 + 8e-5**2))
    assert sum(r.decision == ASSIGNED for r in together) >= len(together) - 1
    for a, b in zip(together, alone, strict=True):
        assert (a.tracklet_id, a.decision, a.object_id, a.runner_up_id, a.candidates) == (
            b.tracklet_id, b.decision, b.object_id, b.runner_up_id, b.candidates)
        assert abs(a.statistic - b.statistic) <= 2 * math.sqrt(b.statistic) * w + w * w


def test_the_catalogue_orbits_own_srp_product_is_used():
    # Tracklets of objects with three times the configured C_r A/m, noise-free, 10 h after
    # the catalogue epoch. A catalogue carrying the product (OrbitState.cr_area_to_mass) is
    # the same as the per-object srp mapping with C_r = product m / a (2 ulp apart: d^2
    # agrees to the solver's round-off, 1e-9); the configured product instead leaves
    # ~0.5 x 4.5e-7 m/s^2 x (36000 s)^2 = 290 m along track, 8e-6 rad, against the
    # catalogue's along-track sigma by then, sqrt(200^2 + (2 x 15 mm/s / n)^2 + (3 x 4 mm/s
    # x 36000 s)^2) = 630 m = 1.75e-5 rad, and the tracklet's 4.8e-6 rad: d^2 ~ 0.19 from
    # the angles alone; > 0.05 (a quarter of it for the crude SRP estimate) is still 50x the
    # 1e-3 of a noise-free true pair (test_noise_free_tracklet_of_the_catalogue_orbit_...).
    config = CatalogueConfig()
    product = 3.0 * config.cr * config.area / config.mass  # m^2/kg
    site = _site("OGS")
    plain = _population(OGS_CLUSTERS[:2])
    own = {name: replace(o, cr_area_to_mass=product) for name, o in plain.items()}
    tracklets = _tracklets(own, site, [600], np.random.default_rng(2), noise=0.0)
    carried = associate(tracklets, {"OGS": site}, own)
    srp = {name: (config.mass, config.area, product * config.mass / config.area)
           for name in plain}  # fmt: skip
    mapped = associate(tracklets, {"OGS": site}, plain, srp=srp)
    default = associate(tracklets, {"OGS": site}, plain)
    for a, b, c in zip(carried, mapped, default, strict=True):
        name = a.tracklet_id.split("@")[0]
        assert (a.decision, a.object_id) == (b.decision, b.object_id) == (ASSIGNED, name)
        assert a.statistic == pytest.approx(b.statistic, abs=1e-9) and a.statistic < 1e-3
        assert c.statistic > 0.05


def _record(sec: int, **changes) -> ObservationRecord:
    fields = {"stamp_sec": sec, "stamp_nanosec": 0, "object_id": "", "site_id": "OGS",
              "azimuth": 1.0, "elevation": 0.5, "sigma_azimuth": SIGMA,
              "sigma_elevation": SIGMA}  # fmt: skip
    return ObservationRecord(**{**fields, **changes})


@pytest.mark.parametrize(("tracklet", "reason"), [
    (TrackletRecord("", "", "OGS", (_record(1), _record(2))), "empty_id"),
    (TrackletRecord("t", "", "XX", (_record(1), _record(2))), "unknown_site"),
    (TrackletRecord("t", "", "OGS", (_record(1),)), "too_few_observations"),
    (TrackletRecord("t", "", "OGS", (_record(1), _record(2, azimuth=math.nan))),
     "invalid_observation"),
    (TrackletRecord("t", "", "OGS", (_record(1), _record(2, site_id="SSO"))),
     "mixed_observations"),
    (TrackletRecord("t", "", "OGS", (_record(2), _record(1))), "unordered_times"),
    (TrackletRecord("t", "", "OGS", (_record(1), _record(1))), "unordered_times"),
])  # fmt: skip
def test_bad_tracklets_are_refused_with_a_reason(tracklet, reason):
    sites = {"OGS": _site("OGS"), "SSO": _site("SSO")}
    problems = tracklet_problems(tracklet, sites)
    assert problems and problems[0].startswith(reason)
    with pytest.raises(AssociationError, match=reason):
        associate([tracklet], sites, _population(OGS_CLUSTERS[:1]))


def test_bad_configuration_and_empty_catalogue_are_refused():
    for bad in ({"gate_probability": 1.0}, {"gate_probability": 0.0},
                {"ambiguity_margin": -1.0}, {"step": 0.0}, {"step": math.nan}):  # fmt: skip
        with pytest.raises(AssociationError):
            AssociationConfig(**bad)
    with pytest.raises(AssociationError, match="empty catalogue"):
        associate([], {}, {})
    assert associate([], {}, _population(OGS_CLUSTERS[:1])) == []
    assert AssociationConfig().gate == pytest.approx(18.4668, abs=1e-4)  # chi2 tables, 4 dof
