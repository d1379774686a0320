"""A synthetic GEO population, an optical site network and a survey schedule (a scenario).

Every object is placed by its geographic **mean longitude** ``lambda`` (deg east, the
``synchronous`` set's ``lambda`` of ``geosync_propagator.core.elements`` with the true
longitude replaced by the mean one) and its longitude **drift rate** (deg/day) at the
epoch; the osculating GCRF Keplerian elements the scenario's objects take follow from
``raan + argp + M = G(epoch) + lambda`` (``G`` the Greenwich sidereal angle, IAU 2006) and
``a`` from the drift rate (:func:`semimajor_axis`).

Population (fractions of the objects; ``CLASS_FRACTIONS``)
-------------------------------------------------------------
Sources: ESA Space Debris Office, *Classification of Geosynchronous Objects*, Issue 18
(T. Flohrer, S. Frey, GEN-DB-LOG-00195-OPS-GR, 3 June 2016, status 1 January 2016, DISCOS
and KIAM orbits): of 1,434 objects with orbits, 471 controlled, 747 drifting, 190 in a
libration orbit, 15 highly inclined, 11 undetermined. The 26 highly inclined and
undetermined objects are left out (not GEO-like), so the fractions are 471/1408 controlled,
747/1408 drifting and 190/1408 librating. Issue 7 (I. Serraller, R. Jehn, January 2005,
Sec. 7): 221 of the 346 controlled objects were under longitude **and** inclination control
(class C1), the rest longitude only (C2): C1 = 221/346 of the controlled.

- **C1** (controlled, E-W and N-S): longitude in a box of +-0.05 deg about its slot (the
  usual ITU station-keeping tolerance is +-0.05 to +-0.1 deg), drift 0, i < 0.1 deg,
  e < 5e-4 (eccentricity control).
- **C2** (controlled in longitude only): as C1 but the inclination has grown freely since
  N-S control stopped, 0 to 5 years ago (pole precession below).
- **Co-located clusters**: ``CLUSTER_FRACTION`` = 0.25 of the controlled satellites share a
  slot with 2 to 5 others (cluster sizes 3 to 6, all inside the same +-0.05 deg box, so
  within 0.1 deg of each other), as at ASTRA 19.2 deg E or Hot Bird 13 deg E.
  *Assumption* (the reports list slots, not cluster statistics).
- **D** (drifting): ``REORBITED_FRACTION`` = 0.6 re-orbited above GEO by 200 to 400 km
  (the IADC re-orbit rule asks >= 235 km + SRP term; Issue 18 counts most end-of-life
  re-orbits as compliant), the rest drifting through GEO with delta a ~ N(0, 100 km);
  drift rate = -1.5 n delta a / a (deg/day). Fractions *assumed* from the reports' lists.
- **L1 / L2** (librating about the stable points, ``STABLE_LONGITUDES_DEG``, from the EGM96
  C22/S22 phase: 75.07 deg E and 104.93 deg W), half each (*assumption*; the reports count
  both classes, of similar size), libration amplitude uniform in 5..85 deg (objects with
  larger amplitudes circulate between both points and count as L3/drifting). Offset
  ``d = lambda - lambda_s = A sin psi``, psi uniform, and the drift rate of the pendulum
  orbit through it, ``lambda_dot^2 = k (cos 2 d - cos 2 A)``, either sign,
  ``k = 18 omega_E^2 J22 (R/a)^2`` (E. M. Soop, *Handbook of Geostationary Orbits*, 1994:
  0.00168 deg/day^2; EGM96 gives 0.00170).
- **Inclination** of every uncontrolled object (C2, D, L): the orbit pole precesses about
  the pole of the invariant (Laplace) plane, i = 7.4 deg, RAAN 0, in 53 years (Allan &
  Cook 1964; Soop 1994): starting from i = 0 when control stopped ``tau`` years ago,
  ``(i cos raan, i sin raan) = 7.4 deg (1 - cos phi, sin phi)``, ``phi = 2 pi tau / 53 yr``,
  so i = 14.8 |sin(phi/2)| <= 14.8 deg and raan = 90 deg - phi/2: i and RAAN are correlated.
  D and L objects have ``tau`` uniform in [0, 53) yr (*assumption*: GEO use began in 1964).
- **Area-to-mass and SRP**: intact satellites mass 1,500..6,500 kg, A/m 0.01..0.04 m^2/kg
  (TDRS 8: 0.038), C_r 1.2..1.5; ``DEBRIS_FRACTION`` = 0.2 of the drifting objects are high
  A/m debris, A/m log-uniform in 0.1..20 m^2/kg (Schildknecht et al., "Properties of the
  high area-to-mass ratio space debris population in GEO", AMOS 2005: 0.1 to > 20 m^2/kg
  from ESA OGS surveys), mass 0.1..10 kg, C_r 1.0..1.8. Eccentricity of uncontrolled
  objects uniform in [0, e_f], e_f = 0.011 C_r A/m (the SRP-forced eccentricity at GEO,
  Soop 1994), capped at 0.3.

Every draw comes from one ``numpy.random.default_rng(seed)`` in a fixed order: the same
seed and counts give the same catalogue, bit for bit.

Site network (``NETWORK_SITES``)
--------------------------------
Coordinates from the observatories' published positions (heights above mean sea level,
used as ellipsoidal heights: the geoid undulation there, < 60 m, moves a GEO direction by
< 0.3 arcsec): ESA Optical Ground Station, Teide Observatory, Tenerife (Europe; ESA OGS
28.3003 N, 16.5122 W, 2393 m); AMOS, Haleakala, Maui (North America/Pacific; the scenario
default, 20.7083 N, 156.2567 W, 3058 m); Siding Spring Observatory, NSW (Australia; MPC
code 413: 31.2733 S, 149.0644 E, 1165 m); SAAO Sutherland (Africa; 32.3794 S, 20.8107 E,
1798 m). Cloud fractions (``CLOUD_FRACTIONS``), the fraction of night time lost to cloud,
*approximate* from the observatories' site statistics (Teide ~25 %, Haleakala ~30 %,
Siding Spring ~35 %, Sutherland ~30 %). Weather: the span is cut into ``CLOUD_BLOCK_S``
(2 h) blocks, each cloudy with the site's cloud fraction (independently, seeded per site);
runs of cloudy blocks become that site's gaps (``schedule.gaps`` entries with ``site``).

Maneuvers (``with_maneuvers``, optional)
----------------------------------------
With ``stationkeeping``, every controlled object gets the policy of
:mod:`.stationkeeping` about its slot (the cluster's or its own box centre, ``slot_deg``):
C1 east-west and north-south (``inclination_max_deg`` 0.05), C2 east-west only. With
``per_year`` > 0, the controlled objects also get random burns (an *assumption* standing
for the unplanned ones: relocations, collision avoidance, eccentricity control), a Poisson
number with mean ``per_year`` x the span in years each, at uniform times inside the span,
|dv| uniform in ``dv_range`` (m/s), direction uniform on the RIC unit sphere; drawn from
``numpy.random.default_rng([seed, 2])``, so the population and the weather stay as they are.

Survey schedule (``survey_schedule``)
-------------------------------------
Every object in view of a site is observed in short tracks of ``track_points`` observations
``cadence_s`` apart, one track every ``revisit_s`` from dusk (the scenario's ``track_s`` /
``track_gap_s``), per site.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from geosync_propagator.core.constants import GM_EGM96, OMEGA_EARTH, SECONDS_PER_DAY
from geosync_propagator.core.forces import DEFAULT_FORCES
from geosync_propagator.core.frames import greenwich_sidereal_angle
from geosync_propagator.core.gravity import _normalisation, egm96_path, load_gfc
from geosync_propagator.core.timescales import Epoch
from geosync_sim_sensor.core.scenario import (
    Burn,
    Gap,
    ObjectSpec,
    Scenario,
    ScenarioError,
    ScheduleSpec,
    SiteSpec,
    StationkeepingSpec,
)
from geosync_sim_sensor.core.schedule import dark_runs

__all__ = [
    "CLASSES",
    "CLASS_FRACTIONS",
    "CLOUD_FRACTIONS",
    "NETWORK_SITES",
    "STABLE_LONGITUDES_DEG",
    "CatalogueObject",
    "catalogue_scenario",
    "generate_population",
    "libration_constant",
    "semimajor_axis",
    "survey_schedule",
    "weather_gaps",
    "with_maneuvers",
]

CONTROLLED, DRIFTING, LIBRATING = 471, 747, 190  # ESA Issue 18 counts (module docstring)
_KNOWN = CONTROLLED + DRIFTING + LIBRATING
C1_OF_CONTROLLED = 221 / 346  # ESA Issue 7, Sec. 7
CLASS_FRACTIONS = {  # fraction of all objects per class
    "C1": CONTROLLED / _KNOWN * C1_OF_CONTROLLED,
    "C2": CONTROLLED / _KNOWN * (1.0 - C1_OF_CONTROLLED),
    "D": DRIFTING / _KNOWN,
    "L1": LIBRATING / _KNOWN / 2.0,
    "L2": LIBRATING / _KNOWN / 2.0,
}
CLASSES = tuple(CLASS_FRACTIONS)
CLUSTER_FRACTION = 0.25  # of the controlled: in co-located clusters (assumption)
CLUSTER_SIZES = (3, 6)  # satellites per cluster, inclusive
BOX_HALF_WIDTH_DEG = 0.05  # deg, station-keeping box half width
REORBITED_FRACTION = 0.6  # of the drifting: re-orbited 200..400 km above GEO (assumption)
DEBRIS_FRACTION = 0.2  # of the drifting: high area-to-mass debris (assumption)
LIBRATION_AMPLITUDE_DEG = (5.0, 85.0)  # deg, uniform
INVARIANT_PLANE_DEG = 7.4  # deg, inclination of the Laplace plane at GEO
PRECESSION_PERIOD_YR = 53.0  # yr, pole precession period about it
C2_FREE_YEARS = 5.0  # yr, C2 inclination grown over U(0, this)
SRP_ECCENTRICITY_PER_AMR = 0.011  # kg/m^2, forced e per C_r A/m (Soop 1994)
MAX_ECCENTRICITY = 0.3

NETWORK_SITES = (
    SiteSpec("OGS", 28.3003, -16.5122, 2393.0),
    SiteSpec("AMOS", 20.7083, -156.2567, 3058.0),
    SiteSpec("SSO", -31.2733, 149.0644, 1165.0),
    SiteSpec("SAAO", -32.3794, 20.8107, 1798.0),
)
CLOUD_FRACTIONS = {"OGS": 0.25, "AMOS": 0.30, "SSO": 0.35, "SAAO": 0.30}
CLOUD_BLOCK_S = 7200.0  # s, weather block length


def _j2_j22() -> tuple[float, float, float]:
    """(J2, J22, lambda22 rad) of EGM96, un-normalised (M&G eq. 3.14)."""
    field = load_gfc(egm96_path(), 2)
    n20, n22 = _normalisation(2, 0), _normalisation(2, 2)
    c22, s22 = field.c[2, 2] * n22, field.s[2, 2] * n22
    return (float(-field.c[2, 0] * n20), math.hypot(c22, s22),
            0.5 * math.atan2(float(s22), float(c22)))


J2, J22, _LAMBDA22 = _j2_j22()
R_EARTH = 6378136.3  # m, EGM96 reference radius
# deg east: the stable points lie 90 deg from the J22 axis
STABLE_LONGITUDES_DEG = {"L1": math.degrees(_LAMBDA22) + 90.0,
                         "L2": math.degrees(_LAMBDA22) - 90.0}


def semimajor_axis(drift_deg_per_day: float, with_j2: bool) -> float:
    """Osculating semimajor axis (m) of a circular equatorial orbit with this drift rate.

    The orbit rate is ``w = omega_E + drift``. Two-body: ``a = (mu / w^2)^(1/3)``. With J2:
    the circular radius solves ``w^2 = mu / r^3 (1 + 1.5 J2 (R/r)^2)`` and the osculating
    ``a`` of that circular velocity is ``r / (1 - 1.5 J2 (R/r)^2)`` (vis-viva).
    """
    w = OMEGA_EARTH + math.radians(drift_deg_per_day) / SECONDS_PER_DAY
    r = (GM_EGM96 / w**2) ** (1.0 / 3.0)
    if not with_j2:
        return r
    for _ in range(5):  # fixed point, contraction ~3e-5 per step
        r = (GM_EGM96 * (1.0 + 1.5 * J2 * (R_EARTH / r) ** 2) / w**2) ** (1.0 / 3.0)
    return r / (1.0 - 1.5 * J2 * (R_EARTH / r) ** 2)


def libration_constant() -> float:
    """Return k (deg/day^2) of ``lambda'' = -k sin 2(lambda - lambda_s)``."""
    k = 18.0 * OMEGA_EARTH**2 * J22 * (R_EARTH / semimajor_axis(0.0, False)) ** 2
    return math.degrees(k) * SECONDS_PER_DAY**2


@dataclass(frozen=True)
class CatalogueObject:
    """A generated object: its scenario entry and how it was drawn (for checks).

    ``longitude_deg`` is the mean longitude at the epoch (deg east, (-180, 180]),
    ``drift_deg_per_day`` its rate; ``amplitude_deg`` the libration amplitude (L1/L2, else
    NaN); ``cluster`` the cluster number of co-located satellites (-1 = none); ``slot_deg``
    the centre of a controlled object's box (C1/C2, else NaN).
    """

    spec: ObjectSpec
    kind: str
    longitude_deg: float
    drift_deg_per_day: float
    amplitude_deg: float = math.nan
    cluster: int = -1
    slot_deg: float = math.nan


def _wrap_deg(angle: float) -> float:
    """Angle (deg) wrapped into (-180, 180]."""
    return 180.0 - (180.0 - angle) % 360.0


def _precessed(rng: np.random.Generator, years: float) -> tuple[float, float]:
    """(i, raan) deg after ``U(0, years)`` of pole precession from i = 0."""
    phi = 2.0 * math.pi * rng.uniform(0.0, years) / PRECESSION_PERIOD_YR
    return 2.0 * INVARIANT_PLANE_DEG * abs(math.sin(0.5 * phi)), (90.0 - math.degrees(
        0.5 * phi)) % 360.0


def _spacecraft(rng: np.random.Generator, debris: bool) -> tuple[float, float, float]:
    """(mass kg, area m^2, C_r)."""
    if debris:
        mass = rng.uniform(0.1, 10.0)
        amr = math.exp(rng.uniform(math.log(0.1), math.log(20.0)))
        return mass, mass * amr, rng.uniform(1.0, 1.8)
    mass = rng.uniform(1500.0, 6500.0)
    return mass, mass * rng.uniform(0.01, 0.04), rng.uniform(1.2, 1.5)


def _libration(rng: np.random.Generator, kind: str) -> tuple[float, float, float]:
    """(longitude deg, drift deg/day, amplitude deg) on an amplitude-A libration orbit."""
    amplitude = rng.uniform(*LIBRATION_AMPLITUDE_DEG)
    d = amplitude * math.sin(rng.uniform(0.0, 2.0 * math.pi))  # deg from the stable point
    energy = math.cos(math.radians(2.0 * d)) - math.cos(math.radians(2.0 * amplitude))
    sign = 1.0 if rng.uniform() < 0.5 else -1.0
    rate = sign * math.degrees(math.sqrt(math.radians(libration_constant()) * energy))
    return _wrap_deg(STABLE_LONGITUDES_DEG[kind] + d), rate, amplitude


def _with_j2(forces: str) -> bool:
    return any(token.strip().startswith("gravity") for token in forces.split(","))


def _clusters(rng: np.random.Generator, count: int) -> list[int]:
    """Cluster number (-1 = alone) of each of ``count`` controlled satellites, in order.

    A satellite starts a cluster with probability p = f / (m (1 - f) + f), m the mean
    cluster size, so that the expected fraction in clusters is ``CLUSTER_FRACTION`` = f.
    """
    low, high = CLUSTER_SIZES
    mean = 0.5 * (low + high)
    p = CLUSTER_FRACTION / (mean * (1.0 - CLUSTER_FRACTION) + CLUSTER_FRACTION)
    labels, number, k = [-1] * count, 0, 0
    while k < count:
        if rng.uniform() < p:
            size = int(rng.integers(low, high + 1))
            labels[k:k + size] = [number] * len(labels[k:k + size])
            number, k = number + 1, k + size
        else:
            k += 1
    return labels


def generate_population(n_objects: int, seed: int, epoch: str = "2016-01-01T00:00:00Z",
                        forces: str = DEFAULT_FORCES) -> list[CatalogueObject]:
    """Draw ``n_objects`` GEO objects (module docstring); same arguments, same objects.

    Parameters
    ----------
    n_objects : int
        Number of objects (>= 1).
    seed : int
        Seed (>= 0) of the ``numpy.random.default_rng`` stream.
    epoch : str
        UTC ISO 8601 epoch of every object's elements (the ESA Issue 18 reference date by
        default; it must lie in the IERS EOP table for the sidereal angle).
    forces : str
        Truth force model of every object; with a ``gravityNxM`` term the semimajor axes
        include the J2 rate (:func:`semimajor_axis`).

    Raises
    ------
    ScenarioError
        For ``n_objects < 1`` or ``seed < 0``.

    """
    if n_objects < 1:
        raise ScenarioError("objects", n_objects, "must be >= 1")
    if seed < 0:
        raise ScenarioError("seed", seed, "must be >= 0")
    rng = np.random.default_rng([seed, 0])
    sidereal_deg = math.degrees(greenwich_sidereal_angle(Epoch.from_utc_iso(epoch)))
    with_j2 = _with_j2(forces)
    kinds = rng.choice(CLASSES, size=n_objects, p=list(CLASS_FRACTIONS.values())).tolist()
    controlled = [k for k, kind in enumerate(kinds) if kind in ("C1", "C2")]
    cluster_of = dict(zip(controlled, _clusters(rng, len(controlled)), strict=True))
    slots: dict[int, float] = {}
    objects = []
    for k, kind in enumerate(kinds):
        amplitude, cluster, debris, centre = math.nan, cluster_of.get(k, -1), False, math.nan
        if kind in ("C1", "C2"):
            if cluster >= 0 and cluster not in slots:
                slots[cluster] = rng.uniform(-180.0, 180.0)
            centre = slots[cluster] if cluster >= 0 else rng.uniform(-180.0, 180.0)
            longitude = _wrap_deg(centre + rng.uniform(-BOX_HALF_WIDTH_DEG, BOX_HALF_WIDTH_DEG))
            drift = 0.0
            if kind == "C1":
                i_deg, raan = rng.uniform(0.0, 0.1), rng.uniform(0.0, 360.0)
            else:
                i_deg, raan = _precessed(rng, C2_FREE_YEARS)
            e = rng.uniform(0.0, 5e-4)
        else:
            if kind == "D":
                reorbited = rng.uniform() < REORBITED_FRACTION
                delta_a = (rng.uniform(200e3, 400e3) if reorbited
                           else rng.normal(0.0, 100e3))  # m
                drift = -1.5 * math.degrees(OMEGA_EARTH) * SECONDS_PER_DAY * delta_a / (
                    semimajor_axis(0.0, False))
                longitude = rng.uniform(-180.0, 180.0)
                debris = rng.uniform() < DEBRIS_FRACTION
            else:
                longitude, drift, amplitude = _libration(rng, kind)
            i_deg, raan = _precessed(rng, PRECESSION_PERIOD_YR)
            e = None
        mass, area, cr = _spacecraft(rng, debris)
        if e is None:
            e = rng.uniform(0.0, min(SRP_ECCENTRICITY_PER_AMR * cr * area / mass,
                                     MAX_ECCENTRICITY))
        argp = rng.uniform(0.0, 360.0)
        mean_anomaly = (sidereal_deg + longitude - raan - argp) % 360.0
        spec = ObjectSpec(f"GEO-{kind}-{k + 1:04d}", epoch, semimajor_axis(drift, with_j2),
                          e, i_deg, raan, argp, mean_anomaly, area, mass, cr, forces)
        objects.append(CatalogueObject(spec, kind, longitude, drift, amplitude, cluster,
                                       _wrap_deg(centre)))
    return objects


def with_maneuvers(population: list[CatalogueObject], seed: int, span_s: float,
                   stationkeeping: bool = False, per_year: float = 0.0,
                   dv_range: tuple[float, float] = (0.05, 0.5)) -> list[CatalogueObject]:
    """Return the population with the controlled objects' policies and burns (docstring).

    ``span_s`` (s) from the objects' epoch bounds the random burn times; ``per_year`` is
    the mean number of random burns per controlled object and year, ``dv_range`` (m/s) the
    range of their magnitudes.

    Raises
    ------
    ScenarioError
        For a negative rate or a bad Δv range.

    """
    if not per_year >= 0.0:
        raise ScenarioError("maneuvers_per_year", per_year, "must be >= 0")
    if not 0.0 <= dv_range[0] <= dv_range[1]:
        raise ScenarioError("maneuver_dv", dv_range, "must be 0 <= min <= max (m/s)")
    rng = np.random.default_rng([seed, 2])
    result = []
    for obj in population:
        spec = obj.spec
        if obj.kind in ("C1", "C2"):
            if stationkeeping:
                spec = replace(spec, stationkeeping=StationkeepingSpec(
                    obj.slot_deg, BOX_HALF_WIDTH_DEG, 0.05 if obj.kind == "C1" else None))
            count = int(rng.poisson(per_year * span_s / (365.25 * SECONDS_PER_DAY)))
            epoch = Epoch.from_utc_iso(spec.epoch)
            times = sorted({(epoch + t).utc_iso(3) for t in rng.uniform(1.0, span_s - 1.0,
                                                                        count)})
            burns = []
            for utc in times:
                direction = rng.standard_normal(3)
                dv = rng.uniform(*dv_range) * direction / np.linalg.norm(direction)
                burns.append(Burn(utc, (float(dv[0]), float(dv[1]), float(dv[2]))))
            spec = replace(spec, maneuvers=tuple(burns))
        result.append(replace(obj, spec=spec))
    return result


def weather_gaps(site_id: str, cloud_fraction: float, start: str, span_s: float,
                 rng: np.random.Generator) -> tuple[Gap, ...]:
    """Return one site's cloudy intervals (UTC), seeded by ``rng``.

    The span from ``start`` is cut into ``CLOUD_BLOCK_S`` blocks, each cloudy with
    probability ``cloud_fraction``; consecutive cloudy blocks are merged into one gap.

    Raises
    ------
    ScenarioError
        If ``cloud_fraction`` is outside [0, 1].

    """
    if not 0.0 <= cloud_fraction <= 1.0:
        raise ScenarioError("cloud_fraction", cloud_fraction, "must be in [0, 1]")
    t0 = Epoch.from_utc_iso(start)
    cloudy = rng.uniform(size=math.ceil(span_s / CLOUD_BLOCK_S)) < cloud_fraction
    return tuple(Gap((t0 + i0 * CLOUD_BLOCK_S).utc_iso(3), (t0 + i1 * CLOUD_BLOCK_S).utc_iso(3),
                     site_id) for i0, i1 in dark_runs(cloudy))


def survey_schedule(start: str, nights: int = 2, cadence_s: float = 60.0,
                    track_points: int = 4, revisit_s: float = 1800.0) -> ScheduleSpec:
    """Return a survey schedule from ``start`` (UTC ISO 8601) for ``nights`` x 24 h.

    Tracks of ``track_points`` observations ``cadence_s`` apart (s), one track of every
    object in view every ``revisit_s`` (s) from each site's dusk.

    Raises
    ------
    ScenarioError
        If a track does not fit in the revisit interval or ``track_points < 1``.

    """
    if track_points < 1:
        raise ScenarioError("track_points", track_points, "must be >= 1")
    track_s = track_points * cadence_s  # instants 0 .. (points - 1) * cadence are < track_s
    if not revisit_s > track_s:
        raise ScenarioError("revisit_s", revisit_s,
                            f"must exceed the track length {track_s} s")
    return ScheduleSpec(start=start, nights=nights, cadence_s=cadence_s, track_s=track_s,
                        track_gap_s=revisit_s - track_s)


def catalogue_scenario(n_objects: int, seed: int, sites: tuple[SiteSpec, ...] = NETWORK_SITES,
                       epoch: str = "2016-01-01T00:00:00Z", forces: str = DEFAULT_FORCES,
                       schedule: ScheduleSpec | None = None,
                       cloud_fractions: dict[str, float] | None = None,
                       ) -> tuple[Scenario, list[CatalogueObject]]:
    """Return the catalogue scenario (population, sites with weather gaps, survey) and objects.

    Sites named in ``cloud_fractions`` (default ``CLOUD_FRACTIONS``) get seeded weather
    gaps (seed ``[seed, 1, site index]``) added to ``schedule.gaps``; the noise seed is ``seed``.
    ``schedule`` defaults to ``survey_schedule(epoch)``.
    """
    population = generate_population(n_objects, seed, epoch, forces)
    schedule = schedule or survey_schedule(epoch)
    fractions = CLOUD_FRACTIONS if cloud_fractions is None else cloud_fractions
    span_s = schedule.nights * SECONDS_PER_DAY
    weather = tuple(gap for k, site in enumerate(sites) if site.id in fractions
                    for gap in weather_gaps(site.id, fractions[site.id], schedule.start or epoch,
                                            span_s, np.random.default_rng([seed, 1, k])))
    scenario = Scenario(sites=sites, objects=tuple(o.spec for o in population),
                        schedule=replace(schedule, gaps=schedule.gaps + weather))
    return replace(scenario, noise=replace(scenario.noise, seed=seed)), population
