"""Lock-step catalogue refit (``fit_batch_many``) of N GEO objects against one-at-a-time fits.

Scenario: ``geosync scenario catalogue --objects N`` (``catalogue.catalogue_scenario``: the
seeded GEO population, the four-site network with its weather gaps, the 2-night survey:
4-point tracks 60 s apart every 30 min per site from dusk, Sun below -12 deg, elevation
above 10 deg, 2" noise), with the observations built directly from the truth instead of
``geosync simulate`` (which propagates one object at a time: 252 s for 1,040 objects):

* truth: every object's Cowell propagation with the full default force model and its own
  area-to-mass ratio and C_r (``batch_propagation.propagate_batch``, 60 s RK5);
* which candidates are kept: the simulator's rules (``schedule`` module: weather gaps,
  night, tracks, geometric elevation of the truth above the mask);
* the angles: the estimator's own measurement model (light time, geometric az/el) on the
  truth, plus seeded Gaussian noise of the scenario's sigma.

Each object is then fitted at the scenario start (hybrid space, default settings, the
estimator's default force model with TDRS 8's SRP parameters for every object -- the
estimator has one force model, not one per object) from its truth perturbed by ~1 km /
0.1 m/s (seeded), as a refit from the previous estimate starts. Printed per N: wall and
CPU time of ``fit_batch_many`` (its per-object cost), of ``--singles`` one-object
``fit_batch`` runs of the same data in the same run (their mean), the ratio (goal <= 1/10),
the process's peak RSS (``resource.getrusage``: it includes the scenario), the statuses, and
the fraction of converged objects whose estimate lies within its covariance of the truth
(hybrid elements, d^2 <= 22.46, chi-square 6 dof at 99.9 %; goal >= 99 %) with the others
listed by class and area-to-mass ratio.

``--truth-srp fit`` gives every object's truth the fit's SRP parameters instead (no
force-model error: a check of the estimator itself); ``--solve-cr`` estimates each object's
C_r (absorbing its area-to-mass ratio: cannonball SRP is linear in C_r A/m); ``--step``
sets the fits' RK5 step (hybrid elements: 1,800 s stays within 5 mm of a 60 s
propagation over two days with the full force model, 600 s within 7 um).

Usage: ``.venv/bin/python bench/bench_catalogue_fit.py [--objects 10 100 1040] [--singles
5] [--seed 1] [--truth-srp own|fit] [--solve-cr] [--step S]``. The functions are importable
(``catalogue_observations``, ``fit_catalogue``, ``fit_singles``, ``chi_square``,
``report``) for ``bench/bench_catalogue.py``.
"""

from __future__ import annotations

import argparse
import math
import resource
import sys
import time
from dataclasses import dataclass

import numpy as np

from geosync_estimator.core.batch import (
    STATUS_NAMES,
    BatchSettings,
    EstimationError,
    FitResult,
    fit_batch,
    fit_space,
    force_cache_size,
)
from geosync_estimator.core.batch_trajectory import BatchTrajectory
from geosync_estimator.core.catalogue_fit import FitProblem, fit_batch_many
from geosync_estimator.core.measurements import MeasurementModel, Observations
from geosync_propagator.core.batch_propagation import batch_derivatives, propagate_batch
from geosync_propagator.core.elements import convert
from geosync_propagator.core.forces import (
    DEFAULT_AREA,
    DEFAULT_CR,
    DEFAULT_FORCES,
    DEFAULT_MASS,
    ForceModel,
)
from geosync_propagator.core.observation import ObservationGeometry, Site
from geosync_propagator.core.timescales import Epoch
from geosync_sim_sensor.core.catalogue import CatalogueObject, catalogue_scenario
from geosync_sim_sensor.core.schedule import night_mask, outside_gaps, topocentric_elevation

CHI2_6DOF_999 = 22.46  # chi-square, 6 degrees of freedom, 99.9 % quantile
GOAL_RATIO = 0.1  # per-object batch cost / single fit
GOAL_FRACTION = 0.99
GOAL_1040_S = 10.0  # s, wall time for 1,040 objects (60 s at most)
TRUTH_STEP_S = 60.0
OUTSIDE_LISTED = 5  # objects outside their covariance listed by name
START_SIGMA = (1000.0, 0.1)  # m, m/s: the refit's start error per axis / sqrt(3)


@dataclass
class Catalogue:
    """A catalogue scenario's observations and truth (times: s after ``epoch``)."""

    epoch: Epoch
    objects: list[CatalogueObject]
    truth: np.ndarray  # (N, 6) GCRF at epoch
    observations: list[Observations | None]  # None: never observed
    build_seconds: float


def _truth_trajectory(force: ForceModel, objects: list[CatalogueObject], x0: np.ndarray,
                      span_s: float, own_srp: bool) -> BatchTrajectory:
    """All objects' Cowell truth on one 60 s grid, interpolable (``BatchTrajectory``).

    ``own_srp``: each object's mass, area and C_r; else ``force``'s for all (the fit's).
    """
    if own_srp:
        mass = np.array([o.spec.mass_kg for o in objects])
        area = np.array([o.spec.area_m2 for o in objects])
        cr = np.array([o.spec.cr for o in objects])
    else:
        mass, area, cr = (np.full(len(objects), v) for v in (force.mass, force.area, force.cr))
    n_steps = math.ceil(span_s / TRUTH_STEP_S) + 1
    nodes, states = propagate_batch(force, x0, TRUTH_STEP_S, n_steps, mass=mass, area=area,
                                    cr=cr)
    force.prepare(nodes)
    cram = cr * area / mass
    accel = np.array([batch_derivatives(force, t, s, cram)[:, 3:] for t, s in
                      zip(nodes.tolist(), states, strict=True)])
    space = fit_space("cartesian", force)
    return BatchTrajectory(space, TRUTH_STEP_S, nodes, states, accel, states,
                           np.zeros((0,)), np.ones(len(objects), dtype=bool))


def catalogue_observations(n_objects: int, seed: int = 1, own_srp: bool = True) -> Catalogue:
    """The catalogue scenario of ``n_objects`` and its observations (module docstring).

    ``own_srp=False`` gives every object's truth the fit's SRP parameters (a check of the
    estimator alone: no force-model error left).
    """
    started = time.perf_counter()
    scenario, objects = catalogue_scenario(n_objects, seed)
    epoch = scenario.start
    truth_force = ForceModel.from_spec(epoch, DEFAULT_FORCES, mass=DEFAULT_MASS,
                                       area=DEFAULT_AREA, cr=DEFAULT_CR)
    x0 = np.array([convert(np.array(o.spec.keplerian), "keplerian", "cartesian",
                           mu=truth_force.mu) for o in objects])
    truth = _truth_trajectory(truth_force, objects, x0, scenario.span_s, own_srp)
    schedule, noise = scenario.schedule, scenario.noise
    # candidates from one cadence after the start: the truth grid starts at it (light time)
    t = np.arange(schedule.cadence_s, scenario.span_s, schedule.cadence_s)
    stamps = np.round(t * 1e9).astype(np.int64)  # ns after the start (the rules use only
    epochs = [epoch + ti for ti in t]  # differences)
    r_sun = np.array([truth_force.environment(float(ti)).sun for ti in t])
    picked: list[list[tuple[np.ndarray, Site]]] = [[] for _ in objects]
    for spec in scenario.sites:
        gaps = [(round((Epoch.from_utc_iso(g.start) - epoch) * 1e9),
                 round((Epoch.from_utc_iso(g.end) - epoch) * 1e9))
                for g in schedule.gaps if g.site in ("", spec.id)]
        site = Site.from_degrees(spec.latitude_deg, spec.longitude_deg, spec.height_m, spec.id)
        geometry = ObservationGeometry(site, epochs)
        dark = topocentric_elevation(geometry.gcrf_to_enu, geometry.site_gcrf, r_sun) < (
            math.radians(spec.sun_altitude_limit_deg))
        night_length = None if schedule.night_length_h is None else schedule.night_length_h * 3600
        allowed = np.flatnonzero(outside_gaps(stamps, gaps) & dark & night_mask(
            stamps, dark, night_length, schedule.track_s, schedule.track_gap_s))
        for k in range(len(objects)):
            pos = truth.state_at(np.full(allowed.size, k), t[allowed])[:, :3]
            el = topocentric_elevation(geometry.gcrf_to_enu[allowed], geometry.site_gcrf[allowed],
                                       pos)
            seen = allowed[el > math.radians(spec.elevation_mask_deg)]
            if seen.size:
                picked[k].append((seen, site))
    sigma = noise.sigma_rad
    rng = np.random.default_rng(seed)
    observations: list[Observations | None] = []
    for k, parts in enumerate(picked):
        if not parts:
            observations.append(None)
            continue
        index = np.concatenate([p[0] for p in parts])
        sites = [s for idx, s in parts for _ in idx]
        order = np.argsort(index, kind="stable")
        index, sites = index[order], [sites[j] for j in order]
        exact = Observations.build([epochs[j] for j in index], np.zeros(index.size),
                                   np.zeros(index.size), *sigma, sites)
        pred = MeasurementModel(exact).predict(
            lambda rows, offsets, k=k, index=index: truth.state_at(
                np.full(rows.size, k), t[index[rows]] + offsets))
        draws = rng.standard_normal((index.size, 2)) * np.array(sigma)
        observations.append(Observations.build(
            exact.epochs, pred.computed[:, 0] + draws[:, 0], pred.computed[:, 1] + draws[:, 1],
            *sigma, sites))
    return Catalogue(epoch, objects, x0, observations, time.perf_counter() - started)


def fit_force(catalogue: Catalogue) -> ForceModel:
    """The estimator's default force model at the catalogue's epoch, memo for 2 days."""
    return ForceModel.from_spec(catalogue.epoch, DEFAULT_FORCES, mass=DEFAULT_MASS,
                                area=DEFAULT_AREA, cr=DEFAULT_CR,
                                cache_size=force_cache_size(2 * 86_400.0 + 7200.0, 600.0))


def problems(catalogue: Catalogue, seed: int = 7) -> list[FitProblem | None]:
    """One FitProblem per observed object, started ~1 km / 0.1 m/s off the truth."""
    rng = np.random.default_rng(seed)
    out: list[FitProblem | None] = []
    for x, obs in zip(catalogue.truth, catalogue.observations, strict=True):
        error = np.concatenate([rng.normal(0.0, START_SIGMA[0] / math.sqrt(3), 3),
                                rng.normal(0.0, START_SIGMA[1] / math.sqrt(3), 3)])
        out.append(None if obs is None else FitProblem(obs, x + error))
    return out


def fit_catalogue(catalogue: Catalogue, settings: BatchSettings | None = None
                  ) -> tuple[list[FitResult | EstimationError | None], float, float]:
    """``fit_batch_many`` of every observed object: results (None: unobserved), wall, CPU s."""
    force = fit_force(catalogue)
    todo = problems(catalogue)
    kept = [p for p in todo if p is not None]
    wall, cpu = time.perf_counter(), time.process_time()
    results = iter(fit_batch_many(kept, "hybrid", force, catalogue.epoch, settings))
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    return [None if p is None else next(results) for p in todo], wall, cpu


def fit_singles(catalogue: Catalogue, count: int, settings: BatchSettings | None = None
                ) -> tuple[float, float, int]:
    """Mean wall and CPU s of ``fit_batch`` over the first ``count`` observed objects.

    A fresh force model (cold memo) as the batch had; the first fit fills the memo, the
    others find it filled (the fair comparison: the batch also fills it once).
    """
    force = fit_force(catalogue)
    todo = [p for p in problems(catalogue) if p is not None][:count]
    wall, cpu = time.perf_counter(), time.process_time()
    for p in todo:
        try:
            fit_batch(p.observations, "hybrid", force, catalogue.epoch, p.initial_cartesian,
                      settings)
        except EstimationError:
            pass
    n = max(len(todo), 1)
    return (time.perf_counter() - wall) / n, (time.process_time() - cpu) / n, len(todo)


def chi_square(space, truth_cartesian: np.ndarray, result: FitResult) -> float:
    """d^2 of the truth (GCRF at the epoch, t = 0) against the estimate and its covariance,
    in the hybrid elements of ``space``."""
    dy = space.difference(space.from_cartesian(0.0, truth_cartesian), result.hybrid)
    return float(dy @ np.linalg.solve(result.covariance_hybrid, dy))


def _srp(o: CatalogueObject) -> float:
    """The object's ``C_r A / m``, m^2/kg."""
    return o.spec.cr * o.spec.area_m2 / o.spec.mass_kg


def settings_solve_cr(results: list) -> bool:
    """Whether the fits solved for C_r (their parameter names say so)."""
    return any(isinstance(r, FitResult) and "cr" in r.parameter_names for r in results)


def report(n_objects: int, singles: int, seed: int, own_srp: bool = True,
           settings: BatchSettings | None = None) -> dict[str, float]:
    """Run and print one catalogue size; return its figures."""
    catalogue = catalogue_observations(n_objects, seed, own_srp)
    n_obs = sum(len(o) for o in catalogue.observations if o is not None)
    observed = sum(o is not None for o in catalogue.observations)
    print(f"N = {n_objects}: {n_obs} observations of {observed} observed objects "
          f"(scenario + truth + observations {catalogue.build_seconds:.1f} s)")
    results, wall, cpu = fit_catalogue(catalogue, settings)
    single_wall, single_cpu, n_single = fit_singles(catalogue, singles, settings)
    peak_mib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    statuses: dict[str, int] = {}
    d2: list[tuple[int, float]] = []
    space = fit_space("hybrid", fit_force(catalogue))
    for k, r in enumerate(results):
        name = ("UNOBSERVED" if r is None else type(r).__name__ if isinstance(r, Exception)
                else STATUS_NAMES[r.status])
        statuses[name] = statuses.get(name, 0) + 1
        if isinstance(r, FitResult) and r.converged:
            d2.append((k, chi_square(space, catalogue.truth[k], r)))
    inside = sum(v <= CHI2_6DOF_999 for _, v in d2)
    fraction = inside / max(len(d2), 1)
    per_object_wall, per_object_cpu = wall / max(observed, 1), cpu / max(observed, 1)
    ratio = per_object_cpu / single_cpu
    print(f"  fit_batch_many: wall {wall:.2f} s, CPU {cpu:.2f} s; per object wall "
          f"{per_object_wall * 1e3:.1f} ms, CPU {per_object_cpu * 1e3:.1f} ms")
    print(f"  fit_batch x {n_single}: per fit wall {single_wall * 1e3:.1f} ms, CPU "
          f"{single_cpu * 1e3:.1f} ms; per-object ratio (CPU) {ratio:.3f} (goal <= "
          f"{GOAL_RATIO}: {ratio / GOAL_RATIO:.2f} x goal)")
    print(f"  peak RSS {peak_mib:.0f} MiB; statuses {statuses}")
    print(f"  within covariance (d^2 <= {CHI2_6DOF_999}): {inside}/{len(d2)} = {fraction:.3f} "
          f"(goal >= {GOAL_FRACTION})")
    outside = [(k, v) for k, v in sorted(d2, key=lambda kv: -kv[1]) if v > CHI2_6DOF_999]
    fit_srp = DEFAULT_CR * DEFAULT_AREA / DEFAULT_MASS
    mismatch = [_srp(catalogue.objects[k]) / fit_srp - 1.0 for k, _ in outside]
    if outside and not settings_solve_cr(results):
        print(f"    outside: {len(outside)}, of which C_r A/m off the fit's by > 10 %: "
              f"{sum(abs(m) > 0.1 for m in mismatch)}, > 50 %: "
              f"{sum(abs(m) > 0.5 for m in mismatch)}")
    for (k, v), m in list(zip(outside, mismatch, strict=True))[:OUTSIDE_LISTED]:
        o = catalogue.objects[k]
        print(f"    outside: {o.spec.id} d^2 {v:.1f}, C_r A/m {_srp(o):.4f} m^2/kg ({m:+.0%} "
              f"off the fit's {fit_srp:.4f}), cluster {o.cluster}, "
              f"{len(catalogue.observations[k])} observations")
    if n_objects >= 1040:
        print(f"  1,040-object goal {GOAL_1040_S} s: wall {wall / GOAL_1040_S:.2f} x goal")
    return {"objects": n_objects, "wall_s": wall, "cpu_s": cpu, "single_wall_s": single_wall,
            "single_cpu_s": single_cpu, "ratio": ratio, "peak_mib": peak_mib,
            "fraction_inside": fraction}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--objects", type=int, nargs="+", default=[10, 100, 1040])
    parser.add_argument("--singles", type=int, default=5)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--truth-srp", choices=("own", "fit"), default="own",
                        help="truth SRP: each object's own (default) or the fit's for all")
    parser.add_argument("--solve-cr", action="store_true",
                        help="estimate each object's C_r (no a priori), the fit's A/m fixed")
    parser.add_argument("--step", type=float, default=None,
                        help="RK5 step of the fits, s (default: the hybrid space's, 600 s)")
    args = parser.parse_args(argv)
    settings = BatchSettings(solve_cr=args.solve_cr, step=args.step)
    print(f"settings: solve_cr={args.solve_cr}, step={args.step or 'default'}; truth SRP: "
          f"{args.truth_srp}")
    for n in args.objects:
        report(n, args.singles, args.seed, args.truth_srp == "own", settings)
    return 0


if __name__ == "__main__":
    sys.exit(main())
