"""Simulated optical observations of GEO objects: truth, constraints, measurement, noise.

For every object the truth is propagated once with the full force model of its scenario
entry (``forces.ForceModel.from_spec``, default gravity 4x4 + Sun + Moon + SRP) in Cartesian
coordinates with the adaptive DOP853 integrator (``integrators.propagate``, tolerances of the
propagator's reference runs), onto the union of the candidate instants and the truth grid.
The angles come from the estimator's own measurement model,
``geosync_propagator.core.observation.ObservationGeometry.predict`` (light time, optional
aberration), so a noise-free simulation fitted by the estimator returns the truth. The
light-time iteration asks for states at ``t - tau`` (tau ~ 0.12 s at GEO); they are
``r + v dt + a dt^2 / 2``, ``v + a dt`` from the propagated state and the force model's total
acceleration at ``t``, whose error (jerk * tau^3 / 6) is 5e-9 m.

Constraints at each candidate (``schedule``): Sun altitude at the site below the site's limit
(geometric, DE421 Sun, no refraction), true elevation above the site's mask, object
illuminated (``srp.shadow_fraction`` with the conical Earth shadow, at the transmit time)
at least ``min_illumination``, outside the gaps of every site and the site's own (its weather),
within the night length and tracks.

Noise: for each (site, object) pair one generator, seeded by ``(seed, site index, object
index)``, draws a standard normal pair for every candidate instant (also the rejected ones),
so changing the constraints or gaps never changes the noise of the instants that remain.
Observed angles are ``truth + bias + sigma * n``, azimuth wrapped into [0, 2 pi).

Measurement (per site, ``SiteSpec.measurement``): azimuth/elevation, or topocentric right
ascension/declination in the site's ``frame`` (``ObservationGeometry.predict_radec``, the
model the estimator fits) with the site's reduction (``scenario.site_reduction``), RA wrapped
into [0, 2 pi), noise and bias of ``noise.*_right_ascension_arcsec`` / ``*_declination_*``.
The constraints use the geometric light-time elevation either way. Every observation
records its reduction explicitly.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import yaml
from numpy.typing import NDArray

from geosync_propagator.core.constants import NANOSECONDS_PER_SECOND, TWO_PI
from geosync_propagator.core.dynamics import SiderealClock, make_model
from geosync_propagator.core.elements import convert
from geosync_propagator.core.forces import ForceModel
from geosync_propagator.core.frames import greenwich_sidereal_angle
from geosync_propagator.core.integrators import propagate
from geosync_propagator.core.observation import ObservationGeometry, Site
from geosync_propagator.core.srp import shadow_fraction
from geosync_propagator.core.third_body import SunMoonEphemeris
from geosync_propagator.core.timescales import Epoch
from geosync_sim_sensor.core.bag_io import write_bag
from geosync_sim_sensor.core.detections import (
    CLUTTER,
    clutter_points,
    clutter_tracklets,
    issued,
    number_tracklets,
    write_detection_truth,
)
from geosync_sim_sensor.core.maneuvers import (
    ExecutedBurn,
    PendingBurn,
    constant,
    propagate_with_burns,
)
from geosync_sim_sensor.core.records import ObservationRecord, SiteRecord, TrackletRecord
from geosync_sim_sensor.core.scenario import (
    Gap,
    ObjectSpec,
    Scenario,
    SiteSpec,
    scenario_to_dict,
    site_reduction,
)
from geosync_sim_sensor.core.schedule import (
    candidate_stamps,
    dark_runs,
    night_mask,
    outside_gaps,
    topocentric_elevation,
)
from geosync_sim_sensor.core.stationkeeping import StationkeepingPlanner

__all__ = [
    "PairDiagnostics", "Simulation", "TruthTrajectory", "perfect", "simulate", "write_simulation",
]


def _epochs(stamps_ns: NDArray[np.int64]) -> list[Epoch]:
    return [Epoch.from_utc_posix(*divmod(int(ns), NANOSECONDS_PER_SECOND)) for ns in stamps_ns]


class TruthTrajectory:
    """The true GCRF trajectory of one object at given instants (module docstring).

    Parameters
    ----------
    obj : ObjectSpec
        Elements, epoch, spacecraft data and force model.
    stamps_ns : int64 array (N,)
        Instants (POSIX ns, increasing) at which states are kept.
    eop_policy : {"raise", "zero"}
        EOP behaviour outside the IERS table.

    """

    def __init__(self, obj: ObjectSpec, stamps_ns: NDArray[np.int64],
                 eop_policy: str = "raise") -> None:
        self.object_id = obj.id
        self.stamps_ns = np.asarray(stamps_ns, dtype=np.int64)
        self.epoch0 = Epoch.from_utc_iso(obj.epoch)
        self.force = ForceModel.from_spec(self.epoch0, obj.forces, mass=obj.mass_kg,
                                          area=obj.area_m2, cr=obj.cr, eop_policy=eop_policy)
        self.state0 = convert(np.array(obj.keplerian), "keplerian", "cartesian",
                              mu=self.force.mu)
        clock = SiderealClock(greenwich_sidereal_angle(self.epoch0, eop_policy=eop_policy))
        model = make_model("cartesian", clock, self.force.mu)
        self.epochs = _epochs(self.stamps_ns)
        self.t = np.array([epoch - self.epoch0 for epoch in self.epochs])
        self.states = np.empty((self.t.size, 6))

        def segment(t0: float, x0: NDArray[np.float64],
                    times: NDArray[np.float64]) -> NDArray[np.float64]:
            return propagate(model, self.force, x0, times, t0=t0, integrator="dop853")

        ahead = self.t >= 0.0
        burns = [PendingBurn(Epoch.from_utc_iso(b.utc) - self.epoch0, constant(b.dv_ric_mps),
                             "scenario") for b in obj.maneuvers]
        planner = (None if obj.stationkeeping is None
                   else StationkeepingPlanner(obj.stationkeeping, self.force))
        #: The burns executed (the scenario's and the planner's), time order.
        self.burns: list[ExecutedBurn] = []
        for part in (ahead, ~ahead):  # DOP853 runs away from t0 in each direction
            if part.any():
                order = np.argsort(np.abs(self.t[part]))
                times = self.t[part][order]
                if part is ahead:  # burns lie after the epoch (scenario validation)
                    states, self.burns = propagate_with_burns(segment, self.state0, times,
                                                              burns, planner)
                else:
                    states = segment(0.0, self.state0, times)
                self.states[np.flatnonzero(part)[order]] = states
        self.force.prepare(self.t)  # one vectorised environment pass for the accelerations
        self.accelerations = np.array([self.force.acceleration(t, x[:3], x[3:])
                                       for t, x in zip(self.t, self.states, strict=True)])

    def index(self, stamps_ns: NDArray[np.int64]) -> NDArray[np.intp]:
        """Return the indices of ``stamps_ns`` among the kept instants (each must be one)."""
        idx = np.searchsorted(self.stamps_ns, stamps_ns)
        if np.any(idx >= self.stamps_ns.size) or np.any(self.stamps_ns[
                np.minimum(idx, self.stamps_ns.size - 1)] != stamps_ns):
            raise ValueError("requested instants were not propagated")
        return idx

    def shifted(self, idx: NDArray[np.intp], dt_s: NDArray[np.float64]) -> NDArray[np.float64]:
        """GCRF states (N, 6) at kept instant ``idx[k]`` + ``dt_s[k]`` (|dt| << 1 min)."""
        x, a = self.states[idx], self.accelerations[idx]
        dt = np.asarray(dt_s, dtype=np.float64)[:, None]
        return np.hstack([x[:, :3] + x[:, 3:] * dt + 0.5 * a * dt * dt, x[:, 3:] + a * dt])


@dataclass(frozen=True)
class PairDiagnostics:
    """Every candidate of one (site, object) pair, with the constraint values (for checks).

    Arrays have one entry per candidate instant ``stamps_ns``; ``selected`` marks the
    observations. Angles in rad; ``azimuth``/``elevation`` are noise-free (the model);
    ``illumination`` is NaN where another constraint already rejects the candidate.
    """

    site_id: str
    object_id: str
    stamps_ns: NDArray[np.int64]
    azimuth: NDArray[np.float64]
    elevation: NDArray[np.float64]
    light_time: NDArray[np.float64]
    sun_altitude: NDArray[np.float64]
    illumination: NDArray[np.float64]
    selected: NDArray[np.bool_]
    noise: NDArray[np.float64]  # (N, 2) standard normal draws (azimuth, elevation)


@dataclass
class Simulation:
    """The result of :func:`simulate`."""

    scenario: Scenario
    sites: list[SiteRecord]
    observations: list[ObservationRecord]  # time order, all pairs
    truth: dict[str, TruthTrajectory]  # by object id
    truth_stamps_ns: NDArray[np.int64]  # the truth.csv grid
    pairs: list[PairDiagnostics]
    tracklets: list[TrackletRecord] = field(default_factory=list)  # as issued, time order
    detection_truth: dict[str, str] = field(default_factory=dict)  # tracklet id -> object


def _site_model(spec: SiteSpec) -> Site:
    return Site.from_degrees(spec.latitude_deg, spec.longitude_deg, spec.height_m, spec.id)


def _site_record(spec: SiteSpec, stamp_ns: int) -> SiteRecord:
    sec, nanosec = divmod(stamp_ns, NANOSECONDS_PER_SECOND)
    longitude = math.remainder(math.radians(spec.longitude_deg), TWO_PI)
    return SiteRecord(spec.id, math.radians(spec.latitude_deg), longitude, spec.height_m,
                      math.radians(spec.elevation_mask_deg), sec, nanosec)


def _posix_ns(epoch: Epoch) -> int:
    sec, nanosec = epoch.posix_utc()
    return sec * NANOSECONDS_PER_SECOND + nanosec


def _gaps_ns(gaps: Sequence[Gap]) -> list[tuple[int, int]]:
    return [(_posix_ns(Epoch.from_utc_iso(g.start)), _posix_ns(Epoch.from_utc_iso(g.end)))
            for g in gaps]


def simulate(scenario: Scenario) -> Simulation:
    """Simulate the scenario's observations (module docstring); deterministic.

    Raises
    ------
    ValueError
        E.g. ``EopRangeError`` for instants outside the IERS table, or a bad force spec.

    """
    schedule, noise, model = scenario.schedule, scenario.noise, scenario.model
    start_ns = _posix_ns(scenario.start)
    candidates = candidate_stamps(start_ns, scenario.span_s, schedule.cadence_s)
    truth_grid = candidate_stamps(start_ns, scenario.span_s + 0.5 * schedule.truth_step_s,
                                  schedule.truth_step_s)
    kept = np.union1d(candidates, truth_grid)
    truths = {obj.id: TruthTrajectory(obj, kept, model.eop_policy) for obj in scenario.objects}
    epochs = _epochs(candidates)
    ephemeris = SunMoonEphemeris()
    tdb = np.array([epoch.tdb_jd() for epoch in epochs])
    r_sun = ephemeris.sun_moon(tdb[:, 0], tdb[:, 1])[0]
    light_time_tol = 1e-9 if model.light_time else math.inf  # inf: one geometric pass
    pairs, runs = [], []
    for i_site, site_spec in enumerate(scenario.sites):
        site_allowed = outside_gaps(candidates, _gaps_ns(
            [g for g in schedule.gaps if g.site in ("", site_spec.id)]))
        geometry = ObservationGeometry(_site_model(site_spec), epochs, model.eop_policy)
        sun_altitude = topocentric_elevation(geometry.gcrf_to_enu, geometry.site_gcrf, r_sun)
        dark = sun_altitude < math.radians(site_spec.sun_altitude_limit_deg)
        in_night = night_mask(candidates, dark, None if schedule.night_length_h is None
                              else schedule.night_length_h * 3600.0, schedule.track_s,
                              schedule.track_gap_s)
        observing = site_allowed & in_night & dark
        reduction = site_reduction(site_spec, model)
        radec = site_spec.measurement == "RADEC"
        sigma, bias = ((noise.radec_sigma_rad, noise.radec_bias_rad) if radec
                       else (noise.sigma_rad, noise.bias_rad))
        scale = 1.0 if noise.enabled else 0.0

        def record(k: int, first: float, second: float, object_id: str,
                   site_spec: SiteSpec = site_spec, reduction: str = reduction,
                   radec: bool = radec, sigma: tuple[float, float] = sigma,
                   ) -> ObservationRecord:
            sec, nanosec = divmod(int(candidates[k]), NANOSECONDS_PER_SECOND)
            first, second = float(np.mod(first, TWO_PI)), float(second)
            return (ObservationRecord(sec, nanosec, object_id, site_spec.id, 0.0, 0.0, 0.0,
                                      0.0, site_spec.frame.lower(), "RADEC", reduction,
                                      first, second, sigma[0], sigma[1]) if radec
                    else ObservationRecord(sec, nanosec, object_id, site_spec.id, first,
                                           second, sigma[0], sigma[1], reduction=reduction))

        for i_obj, obj in enumerate(scenario.objects):
            truth = truths[obj.id]
            idx = truth.index(candidates)

            def provider(at: Sequence[Epoch], offsets: NDArray[np.float64],
                         truth: TruthTrajectory = truth,
                         idx: NDArray[np.intp] = idx) -> NDArray[np.float64]:
                if len(at) != idx.size:
                    raise ValueError("state provider called for other epochs")
                return truth.shifted(idx, offsets)

            prediction = geometry.predict(provider, light_time_tol=light_time_tol,
                                          reduction="geometric" if radec else reduction)
            needed = (site_allowed & in_night & dark
                      & (prediction.elevation > math.radians(site_spec.elevation_mask_deg)))
            illumination = np.full(candidates.size, np.nan)  # only where it decides
            illumination[needed] = [shadow_fraction(prediction.state_transmit[k, :3], r_sun[k],
                                                    truth.force.shadow)
                                    for k in np.flatnonzero(needed)]
            selected = needed & (illumination >= schedule.min_illumination)
            rng = np.random.default_rng([noise.seed, i_site, i_obj])
            draws = rng.standard_normal((candidates.size, 2))
            pairs.append(PairDiagnostics(site_spec.id, obj.id, candidates, prediction.azimuth,
                                         prediction.elevation, prediction.light_time,
                                         sun_altitude, illumination, selected, draws))
            if radec:
                angles = geometry.predict_radec(provider, reduction, site_spec.frame,
                                                light_time_tol).values()
            else:
                angles = np.stack([prediction.azimuth, prediction.elevation], axis=1)
            observed = angles + scale * (np.asarray(bias) + np.asarray(sigma) * draws)
            runs += [(site_spec.id, obj.id, [record(k, *observed[k], obj.id)
                                             for k in range(i0, i1)])
                     for i0, i1 in dark_runs(selected)]
        if scenario.detections.false_per_hour > 0.0:
            rng = np.random.default_rng([noise.seed, i_site, 0, 1])
            for star in clutter_tracklets(rng, scenario.detections.false_per_hour,
                                          clutter_points(scenario), candidates, observing,
                                          schedule.cadence_s, geometry.gcrf_to_enu,
                                          math.radians(site_spec.elevation_mask_deg)):
                angles = (np.tile(star.radec, (star.index.size, 1)) if radec else star.azel)
                observed = angles + scale * (np.asarray(bias) + np.asarray(sigma)
                                             * rng.standard_normal(angles.shape))
                runs.append((site_spec.id, CLUTTER, [record(k, *angle, "") for k, angle
                                                     in zip(star.index, observed,
                                                            strict=True)]))
    labelled = number_tracklets(runs)
    tracklets = [issued(tracklet, scenario.detections) for tracklet, _ in labelled]
    observations = sorted((o for t in tracklets for o in t.observations),
                          key=lambda o: (o.stamp_ns, o.site_id, o.object_id))
    # Sites are issued with the first observation, so a replay does not wait for dusk.
    issued_ns = observations[0].stamp_ns if observations else start_ns
    sites = [_site_record(spec, issued_ns) for spec in scenario.sites]
    return Simulation(scenario, sites, observations, truths, truth_grid, pairs, tracklets,
                      {t.tracklet_id: truth for t, truth in labelled})


def write_simulation(sim: Simulation, out_dir: str | os.PathLike[str],
                     storage: str = "mcap",
                     truth_path: str | os.PathLike[str] | None = None) -> list[Path]:
    """Write the truth, the observations and the bag into ``out_dir``; return the paths.

    Files: ``truth.csv`` (``utc,x,y,z,vx,vy,vz``: ISO UTC, GCRF m and m/s, every
    ``truth_step_s``), ``observations.csv`` (``utc,azimuth,elevation,sigma_azimuth,
    sigma_elevation``: the ``geosync fit`` input, rad; ``utc,right_ascension,declination,
    sigma_right_ascension,sigma_declination`` for a RADEC site), ``bag/`` (rosbag2, every site and
    observation) and ``scenario.yaml`` (the complete scenario used). With several objects
    or sites the CSV files are per object (``truth_<object>.csv``) and per pair
    (``observations_<object>_<site>.csv``), as the fit CSV holds one site and one object;
    they name the true object also in unlabelled mode (they are truth). Unlabelled or with
    clutter: ``detections_truth.csv`` (or ``truth_path``; :mod:`.detections`). With burns:
    ``maneuvers_truth.csv`` (``object_id,utc,dv_r,dv_i,dv_c,source``: m/s in the pre-burn
    RIC axes; source ``scenario``, ``east-west`` or ``north-south``).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if (out / "bag").exists():
        raise FileExistsError(f"{out / 'bag'} exists already; choose an empty output directory")
    single = len(sim.scenario.objects) == 1 and len(sim.scenario.sites) == 1
    written = []
    truth_utc = [epoch.utc_iso(6) for epoch in _epochs(sim.truth_stamps_ns)]  # every object's
    for object_id, truth in sim.truth.items():
        path = out / ("truth.csv" if single else f"truth_{object_id}.csv")
        idx = truth.index(sim.truth_stamps_ns)
        with path.open("w", newline="", encoding="utf-8") as handle:
            writer = csv.writer(handle)
            writer.writerow(["utc", "x", "y", "z", "vx", "vy", "vz"])
            for utc, k in zip(truth_utc, idx, strict=True):
                writer.writerow([utc, *map(repr, truth.states[k].tolist())])
        written.append(path)
    by_pair: dict[tuple[str, str], list[ObservationRecord]] = {}
    for tracklet in sim.tracklets:  # time order kept within each pair
        key = (tracklet.site_id, sim.detection_truth[tracklet.tracklet_id])
        by_pair.setdefault(key, []).extend(tracklet.observations)
    for site in sim.scenario.sites:
        for obj in sim.scenario.objects:
            path = out / ("observations.csv" if single else f"observations_{obj.id}_{site.id}.csv")
            with path.open("w", newline="", encoding="utf-8") as handle:
                writer = csv.writer(handle)
                columns = (("right_ascension", "declination", "sigma_right_ascension",
                            "sigma_declination") if site.measurement == "RADEC"
                           else ("azimuth", "elevation", "sigma_azimuth", "sigma_elevation"))
                writer.writerow(["utc", *columns])
                for o in by_pair.get((site.id, obj.id), []):
                    utc = Epoch.from_utc_posix(o.stamp_sec, o.stamp_nanosec).utc_iso(9)
                    writer.writerow([utc, *(repr(getattr(o, c)) for c in columns)])
            written.append(path)
    detections = sim.scenario.detections
    if not detections.labelled or detections.false_per_hour > 0.0:
        written.append(write_detection_truth(
            out / "detections_truth.csv" if truth_path is None else truth_path,
            [(t, sim.detection_truth[t.tracklet_id]) for t in sim.tracklets]))
    if any(truth.burns for truth in sim.truth.values()):
        written.append(_write_burns(out / "maneuvers_truth.csv", sim.truth))
    written.append(write_bag(out / "bag", sim.observations, sim.sites, storage=storage))
    scenario_path = out / "scenario.yaml"
    scenario_path.write_text(yaml.safe_dump(scenario_to_dict(sim.scenario), sort_keys=False),
                             encoding="utf-8")
    written.append(scenario_path)
    return written


def _write_burns(path: Path, truths: dict[str, TruthTrajectory]) -> Path:
    with path.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(["object_id", "utc", "dv_r", "dv_i", "dv_c", "source"])
        for object_id, truth in truths.items():
            for burn in truth.burns:
                writer.writerow([object_id, (truth.epoch0 + burn.t_s).utc_iso(6),
                                 *map(repr, burn.dv_ric_mps), burn.source])
    return path


def perfect(scenario: Scenario) -> Scenario:
    """Return ``scenario`` with the noise switched off (sigmas kept for the weights)."""
    return replace(scenario, noise=replace(scenario.noise, enabled=False))
