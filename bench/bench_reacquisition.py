"""Benchmark: re-acquisition of catalogued objects after a burn (``core.reacquisition``).

Issue 12 (goal: every burn >= 5 cm/s detected at the first night after it; the estimator
can only detect it if the object's post-burn tracklets reach it). The catalogue scenario
of bench_association (the seeded population, the first ``--sites`` network sites, the
survey schedule, star clutter ``--false-per-hour``) is simulated for about ``--simulated``
objects: whole co-located clusters (two thirds) and isolated objects, plus every other
object within ``NEAR_DEG`` of a burner (as the full survey would observe them: an
unobserved neighbour is a left-over object competing under the hypothesis). One member of
each cluster and every third isolated object burns once, at a time uniform in 01:00-12:00 UTC
of the first day, the kinds in turn: an east-west burn (in-track, |dv| uniform in 4 mm/s -
0.23 m/s, the simulator's stationkeeping range), a north-south burn (cross-track 3 m/s), an
in-track 5 cm/s burn. The catalogue is every object's pre-burn truth at 00:00 UTC plus a
draw from bench_association's covariance (all ``--objects``). Each night is one batch:
``associate``, then ``reacquire`` on what it left NEW.

Printed, per burn kind: the post-burn tracklets, the fraction the first pass left NEW,
the fraction re-acquired (right object), wrong re-acquisitions, the fraction the second
pass found AMBIGUOUS, the burners with at least one post-burn tracklet assigned to them
(by either pass) in their first night after the burn (what the estimator needs; without
the second pass in brackets) and the median widened d^2; the non-burners' tracklets the
second pass took (the first pass's chi-square tail: right or wrong); clutter taken by the
second pass and the smallest widened d^2 any clutter tracklet reached (NaN: none passed
the pre-gate); wall and CPU time of both passes and their ratio. ``--coverage`` prints
instead the bound on the burn's non-centrality (module docstring of
``core.reacquisition``) per axis and span.
``--hijack`` shows what the estimator's maneuver detection does with a false
re-acquisition (bench_maneuvers' TDRS 8 set-up: a prior from nights 1-2, night 3 tested by
``assess_night``): night 3 of another, uncatalogued object 0.1 deg away (inside the
widened gate), and the object's own night 3 with one such foreign tracklet added.

Run: ``.venv/bin/python bench/bench_reacquisition.py --simulated 30 --cache /tmp/r.pkl``
(about 5 minutes, mostly the simulation); ``--coverage`` a second, ``--hijack`` a minute.
"""

from __future__ import annotations

import argparse
import math
import pickle
import time
from collections import Counter, defaultdict
from dataclasses import replace
from pathlib import Path

import numpy as np
from bench_association import NIGHT_NS, perturbed_catalogue
from bench_maneuvers import WINDOW, _estimate, _night_obs

from geosync_estimator.core.association import AMBIGUOUS, ASSIGNED, associate
from geosync_estimator.core.maneuver_detection import DetectionConfig, assess_night
from geosync_estimator.core.measurements import Observations
from geosync_estimator.core.reacquisition import (
    DEFAULT_SIGMA_V,
    burn_covariance,
    burn_perturbation,
    reacquire,
)
from geosync_propagator.core.constants import GM_EGM96, NANOSECONDS_PER_SECOND
from geosync_propagator.core.elements import convert
from geosync_propagator.core.observation import Site
from geosync_propagator.core.timescales import Epoch
from geosync_sim_sensor.core.catalogue import catalogue_scenario, survey_schedule
from geosync_sim_sensor.core.detections import CLUTTER
from geosync_sim_sensor.core.scenario import scenario_from_dict
from geosync_sim_sensor.core.scenario_sections import Burn, DetectionsSpec
from geosync_sim_sensor.core.simulator import simulate

EPOCH = "2016-01-01T00:00:00Z"
KINDS = ("east-west", "north-south", "in-track 5 cm/s")
NEAR_DEG = 0.5  # deg of longitude: beyond the widened gate (~0.3 deg, core.reacquisition)
SPANS_H = (0.5, 1.0, 6.0, 12.0, 20.0, 24.0, 48.0, 120.0)


def _observed(population, count: int) -> tuple[list, list]:
    """Whole clusters (about 2/3 of ``count``), isolated objects, the burners' neighbours."""
    clusters: dict[int, list] = defaultdict(list)
    for o in population:
        if o.cluster >= 0:
            clusters[o.cluster].append(o)
    chosen, burners = [], []
    for members in clusters.values():
        if len(chosen) + len(members) > 2 * count // 3:
            break
        chosen += members
        burners.append(members[0])
    isolated = [o for o in population if o.cluster < 0][: count - len(chosen)]
    burners += isolated[::3]
    chosen += isolated
    near = [o for o in population if o not in chosen and any(
        abs((o.longitude_deg - b.longitude_deg + 180.0) % 360.0 - 180.0) < NEAR_DEG
        for b in burners)]  # fmt: skip
    return chosen + near, burners


def _burns(burners, rng) -> dict[str, tuple[str, Burn]]:
    """A burn for each burner, kinds in turn (module docstring)."""
    t0 = Epoch.from_utc_iso(EPOCH)
    result = {}
    for k, o in enumerate(burners):
        kind = KINDS[k % 3]
        dv = {"east-west": (0.0, rng.uniform(0.004, 0.23) * rng.choice([-1, 1]), 0.0),
              "north-south": (0.0, 0.0, 3.0 * rng.choice([-1, 1])),
              "in-track 5 cm/s": (0.0, 0.05 * rng.choice([-1, 1]), 0.0)}[kind]  # fmt: skip
        utc = (t0 + rng.uniform(3600.0, 12 * 3600.0)).utc_iso(3)
        result[o.spec.id] = (kind, Burn(utc, dv))
    return result


def _simulation(args, scenario, population):
    if args.cache and args.cache.exists():
        return pickle.loads(args.cache.read_bytes())
    simulated, burners = _observed(population, args.simulated)
    burns = _burns(burners, np.random.default_rng([args.seed, 5]))
    sub = replace(
        scenario,
        sites=scenario.sites[: args.sites],
        objects=tuple(replace(o.spec, maneuvers=(burns[o.spec.id][1],))
                      if o.spec.id in burns else o.spec for o in simulated),
        detections=DetectionsSpec(labelled=False, false_per_hour=args.false_per_hour),
    )  # fmt: skip
    started = time.perf_counter()
    sim = simulate(sub)
    print(f"simulated {len(simulated)} objects, {len(sim.tracklets)} tracklets in "
          f"{time.perf_counter() - started:.0f} s")  # fmt: skip
    result = (sim.tracklets, sim.detection_truth, burns, sub.sites)
    if args.cache:
        args.cache.write_bytes(pickle.dumps(result))
    return result


def _coverage(sigma: np.ndarray) -> None:
    """The largest non-centrality of a dv = sigma burn per axis over the span (docstring)."""
    state = convert(np.array([42_164e3, 3e-4, math.radians(0.05), 1.0, 2.0, 3.0]),
                    "keplerian", "cartesian", mu=GM_EGM96)  # fmt: skip
    print("span h | max lambda for dv = sigma along R, I, C (burn time over the span)")
    for hours in SPANS_H:
        span = hours * 3600.0
        q = burn_covariance(state, [span], sigma)[0]
        columns = burn_perturbation(state, np.linspace(0.0, span, 401)[None, :])[0] * sigma
        lam = np.einsum("kia,ij,kja->ka", columns, np.linalg.inv(q), columns).max(axis=0)
        print(f"{hours:6.1f} | " + "  ".join(f"{x:.2f}" for x in lam))


def _hijack() -> None:
    """assess_night on a foreign night and on a night with a foreign tracklet (docstring)."""
    sims = [simulate(scenario_from_dict({
        "objects": [{"id": f"OBJ-{k}", "forces": "twobody", "mean_anomaly_deg": 12.5343 + shift}],
        "noise": {"seed": 1 + k},
        "schedule": {"nights": 3, "cadence_s": 300.0, "truth_step_s": 300.0}}))
        for k, shift in enumerate((0.0, 0.1))]  # fmt: skip
    prior = _estimate(_night_obs(sims[0], (0, 1)))
    own, foreign = _night_obs(sims[0], (2,)), _night_obs(sims[1], (2,))
    one = foreign.subset(np.arange(4))  # one 4-observation tracklet of the other object
    mixed = Observations.build(
        [*own.epochs, *one.epochs], np.r_[own.azimuth, one.azimuth],
        np.r_[own.elevation, one.elevation], np.r_[own.sigma_azimuth, one.sigma_azimuth],
        np.r_[own.sigma_elevation, one.sigma_elevation], [*own.site_list, *one.site_list])
    config = DetectionConfig(window=WINDOW)
    for name, night in (("own night 3", own), ("foreign night 3 (0.1 deg away)", foreign),
                        ("own night 3 + one foreign tracklet", mixed)):
        a = assess_night(prior, night, config)
        print(f"{name}: {len(night)} observations, detected={a.detected} "
              f"group={a.element_group or '-'} chi2_r/gate={a.residual_chi2 / a.residual_gate:.2f}"
              f" element chi2 {np.round(a.element_chi2, 1)} (gate {a.element_gate:.1f})")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", type=int, default=1040, help="catalogue size (1040)")
    parser.add_argument("--simulated", type=int, default=30, help="objects observed (30)")
    parser.add_argument("--sites", type=int, default=2, help="network sites used (2)")
    parser.add_argument("--nights", type=int, default=2, help="nights x 24 h (2)")
    parser.add_argument("--false-per-hour", type=float, default=2.0,
                        help="clutter tracklets per site and observing hour (2)")  # fmt: skip
    parser.add_argument("--sigma-v", type=float, nargs=3, default=DEFAULT_SIGMA_V,
                        help="m/s, burn sigma per RIC axis (0.3 0.3 3.0)")  # fmt: skip
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--cache", type=Path, help="pickle of the simulation")
    parser.add_argument("--coverage", action="store_true", help="print the bound table only")
    parser.add_argument("--hijack", action="store_true", help="the false-association check")
    args = parser.parse_args()
    sigma = np.array(args.sigma_v)
    if args.coverage or args.hijack:
        _coverage(sigma) if args.coverage else _hijack()
        return
    scenario, population = catalogue_scenario(
        args.objects, args.seed, schedule=survey_schedule(EPOCH, args.nights)
    )
    tracklets, truth, burns, used_sites = _simulation(args, scenario, population)
    catalogue = perturbed_catalogue(population, np.random.default_rng([args.seed, 12]))
    srp = {o.spec.id: (o.spec.mass_kg, o.spec.area_m2, o.spec.cr) for o in population}
    sites = {s.id: Site.from_degrees(s.latitude_deg, s.longitude_deg, s.height_m, s.id)
             for s in used_sites}  # fmt: skip
    burn_ns = {i: Epoch.from_utc_iso(b.utc).posix_utc()[0] * NANOSECONDS_PER_SECOND
               for i, (_kind, b) in burns.items()}  # fmt: skip
    first_ns = min(t.stamp_ns for t in tracklets)
    times = Counter()
    per_kind: dict[str, Counter] = defaultdict(Counter)
    d2: dict[str, list[float]] = defaultdict(list)
    first_night: dict[str, int] = {}  # burner -> night index of its first post-burn tracklet
    hit: dict[bool, set[str]] = {True: set(), False: set()}  # with / without the 2nd pass
    others, clutter_taken, clutter_d2 = Counter(), 0, []
    for night in range(args.nights):
        batch = [t for t in tracklets if (t.stamp_ns - first_ns) // NIGHT_NS == night]
        wall, cpu = time.perf_counter(), time.process_time()
        first = associate(batch, sites, catalogue, srp=srp)
        times["first_wall"] += time.perf_counter() - wall
        times["first_cpu"] += time.process_time() - cpu
        wall, cpu = time.perf_counter(), time.process_time()
        second = reacquire(batch, first, sites, catalogue, sigma, srp=srp)
        times["second_wall"] += time.perf_counter() - wall
        times["second_cpu"] += time.process_time() - cpu
        for k, t in enumerate(batch):
            owner, again = truth[t.tracklet_id], second.get(k)
            taken = again is not None and again.decision == ASSIGNED
            if owner == CLUTTER:
                clutter_taken += taken
                if again is not None and math.isfinite(again.statistic):
                    clutter_d2.append(again.statistic)
            elif owner in burns and t.stamp_ns > burn_ns[owner]:
                kind = burns[owner][0]
                first_night.setdefault(owner, night)
                per_kind[kind]["tracklets"] += 1
                per_kind[kind]["first_new"] += first[k].decision != ASSIGNED
                per_kind[kind]["right"] += taken and again.object_id == owner
                per_kind[kind]["wrong"] += taken and again.object_id != owner
                per_kind[kind]["ambiguous"] += again is not None and again.decision == AMBIGUOUS
                ordinary = first[k].decision == ASSIGNED and first[k].object_id == owner
                if taken and again.object_id == owner:
                    d2[kind].append(again.statistic)
                if first_night[owner] == night:
                    if ordinary or (taken and again.object_id == owner):
                        hit[True].add(owner)
                    if ordinary:
                        hit[False].add(owner)
            elif taken:
                others["right" if again.object_id == owner else "wrong"] += 1
    print(f"sigma_v (R, I, C) = {args.sigma_v} m/s; {len(catalogue)} catalogue objects, "
          f"{len(burns)} burners")  # fmt: skip
    for kind in KINDS:
        c = per_kind[kind]
        n = max(c["tracklets"], 1)
        burners = [i for i, (k, _b) in burns.items() if k == kind and i in first_night]
        found = [sum(i in hit[p] for i in burners) for p in (True, False)]
        print(f"{kind}: {c['tracklets']} post-burn tracklets, first pass NEW "
              f"{c['first_new'] / n:.3f}, re-acquired {c['right'] / n:.3f}, wrong "
              f"{c['wrong']}, second pass AMBIGUOUS {c['ambiguous'] / n:.3f}; burners with a "
              f"tracklet in their first night {found[0]}/{len(burners)} (ratio to goal "
              f"{found[0] / max(len(burners), 1):.3f}; first pass alone {found[1]}); median "
              f"widened d2 {np.median(d2[kind]) if d2[kind] else math.nan:.2f}")  # fmt: skip
    print(f"non-burners' tracklets taken by the second pass: {dict(others)}")
    print(f"clutter: {sum(truth[t.tracklet_id] == CLUTTER for t in tracklets)} tracklets, "
          f"{clutter_taken} taken by the second pass; smallest widened d2 "
          f"{min(clutter_d2) if clutter_d2 else math.nan:.3g} ({len(clutter_d2)} met a "
          "left-over object in the pre-gate)")  # fmt: skip
    print(f"time: first pass {times['first_wall']:.2f} s wall, {times['first_cpu']:.2f} s "
          f"CPU; second pass {times['second_wall']:.2f} s wall, {times['second_cpu']:.2f} s "
          f"CPU (ratio {times['second_cpu'] / times['first_cpu']:.2f})")  # fmt: skip


if __name__ == "__main__":
    main()
