"""Benchmark: 1,040 GEO objects x 2 days, full force model, on one shared RK5 grid.

Measures, in one run (issue 11 item 3):

* wall and CPU time of ``core.batch_propagation.propagate_batch`` for the whole catalogue
  for each ``--runs`` method:step (Cowell; fixed-step RK5 or RK8), the per-object cost, and
  the ratio to the issue's goal (catalogue x 2 days <= 1 s); the same with the STMs
  (variational equations);
* the accuracy of each run: position difference after 2 days to an RK5 60 s run of the
  same objects (the truncation error), and of 60 s to 30 s for ``--check`` objects;
* one object at a time (``integrators.propagate``, Cowell, one ``ForceModel`` per object, as
  every geosync command does) on ``--single`` objects, scaled to the catalogue;
* satkit (Rust core, adaptive RK9(8), EGM2008 4x4, Sun, Moon, SRP; tides and relativity
  off) one object after the other on ``--satkit`` objects, scaled, when satkit and
  satkit-data are installed (``pip install satkit satkit-data``; not a geosync
  dependency), else a line saying so;
* the cost per object for 10, 100 and 1,040 objects (``propagation_cost``, importable).

Population: a plausible GEO belt (seeded): longitudes uniform, a = A_GEO, e < 1e-3,
i < 1 deg, A/m from 0.005 to 0.05 m^2/kg (mass 500-3000 kg, C_r 1.2-1.5).

Run: ``.venv/bin/python bench/bench_catalogue_propagation.py`` (about 4 minutes).
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from geosync_propagator.core.batch_propagation import propagate_batch
from geosync_propagator.core.constants import A_GEO, GM_DEFAULT
from geosync_propagator.core.dynamics import SiderealClock, make_model
from geosync_propagator.core.forces import DEFAULT_FORCES, ForceModel
from geosync_propagator.core.integrators import propagate
from geosync_propagator.core.timescales import Epoch

EPOCH0 = Epoch.from_utc_iso("2005-07-02T00:00:00Z")  # paper Table 1
SPAN_S = 2 * 86_400.0  # s
GOAL_S = 1.0  # s, issue 11: 1,040 objects x 2 days, full force
SIZES = (10, 100, 1040)


def population(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """GCRF states (n, 6) m, m/s, and mass (kg), area (m^2), C_r of a plausible GEO belt."""
    rng = np.random.default_rng(seed)
    lon = rng.uniform(0.0, 2.0 * math.pi, n)
    e = rng.uniform(0.0, 1e-3, n)
    inc = np.radians(rng.uniform(0.0, 1.0, n))
    node = rng.uniform(0.0, 2.0 * math.pi, n)
    # perigee at the starting point: r = a (1 - e), speed sqrt(mu (1 + e) / r), in the plane
    # rotated by inclination about the line of nodes
    r = A_GEO * (1.0 - e)
    speed = np.sqrt(GM_DEFAULT * (1.0 + e) / r)
    u = lon - node  # argument of latitude
    cn, sn, ci, si = np.cos(node), np.sin(node), np.cos(inc), np.sin(inc)
    p = np.stack([cn * np.cos(u) - sn * np.sin(u) * ci, sn * np.cos(u) + cn * np.sin(u) * ci,
                  np.sin(u) * si], axis=1)  # fmt: skip
    q = np.stack([-cn * np.sin(u) - sn * np.cos(u) * ci, -sn * np.sin(u) + cn * np.cos(u) * ci,
                  np.cos(u) * si], axis=1)  # fmt: skip
    states = np.hstack([r[:, None] * p, speed[:, None] * q])
    mass = rng.uniform(500.0, 3000.0, n)
    area_over_mass = rng.uniform(0.005, 0.05, n)
    return states, mass, area_over_mass * mass, rng.uniform(1.2, 1.5, n)


def batch_run(
    states,
    mass,
    area,
    cr,
    step: float,
    span_s: float = SPAN_S,
    stm: bool = False,
    method: str = "rk5",
) -> tuple[float, float, np.ndarray]:
    """Wall and CPU time (s) and final states of one batched run (fresh force model)."""
    force = ForceModel.from_spec(EPOCH0, DEFAULT_FORCES, mass=1.0, area=1.0, cr=1.0)
    n_steps = round(span_s / step)
    wall, cpu = time.perf_counter(), time.process_time()
    result = propagate_batch(force, states, step, n_steps, mass=mass, area=area, cr=cr,
                             every=n_steps, stm=stm, method=method)  # fmt: skip
    return time.perf_counter() - wall, time.process_time() - cpu, result[1][-1]


def propagation_cost(n: int, step: float = 2880.0, span_s: float = SPAN_S, seed: int = 11,
                     stm: bool = False, method: str = "rk8") -> dict[str, float]:  # fmt: skip
    """Wall/CPU time (s) and per-object CPU (ms) of propagating ``n`` GEO objects together.

    Default: RK8 at 2880 s (8.5e-3 m from an RK5 60 s run after 2 days).
    """
    states, mass, area, cr = population(n, seed)
    wall, cpu, _ = batch_run(states, mass, area, cr, step, span_s, stm, method)
    return {"objects": n, "wall_s": wall, "cpu_s": cpu, "cpu_ms_per_object": cpu / n * 1e3}


def single_run(states, mass, area, cr, step: float) -> tuple[float, np.ndarray]:
    """CPU time (s) and final states of one-at-a-time runs (one ForceModel per object)."""
    model = make_model("cartesian", SiderealClock(0.0))
    finals = []
    start = time.process_time()
    for i in range(states.shape[0]):
        force = ForceModel.from_spec(EPOCH0, DEFAULT_FORCES, mass=mass[i], area=area[i],
                                     cr=cr[i])  # fmt: skip
        finals.append(propagate(model, force, states[i], [SPAN_S], step=step)[0])
    return time.process_time() - start, np.array(finals)


def satkit_run(states, mass, area, cr) -> tuple[float, np.ndarray] | str:
    """CPU time (s) and final states of satkit one object after the other, or why not."""
    try:
        import satkit as sk  # noqa: PLC0415 - optional, benchmark only
    except ImportError:
        return "satkit not installed (pip install satkit satkit-data): column skipped"
    settings = sk.propsettings(gravity_degree=4, gravity_order=4, use_spaceweather=False,
                               tide_model=sk.tidemodel.none, use_relativistic_correction=False,
                               enable_interp=False)  # fmt: skip
    t0 = sk.time.from_unixtime(EPOCH0.posix_utc()[0])
    finals = []
    try:
        sk.propagate(states[0], t0, duration_secs=60.0, propsettings=settings)  # data load
        start = time.process_time()
        for i in range(states.shape[0]):
            props = sk.satproperties(craoverm=cr[i] * area[i] / mass[i])
            result = sk.propagate(states[i], t0, duration_secs=SPAN_S, propsettings=settings,
                                  satproperties=props)  # fmt: skip
            finals.append(np.concatenate([result.pos, result.vel]))
    except (RuntimeError, ValueError, OSError) as error:  # e.g. its JPL file not downloadable
        return f"satkit failed ({str(error).splitlines()[0]}): column skipped"
    return time.process_time() - start, np.array(finals)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", type=int, default=1040)
    parser.add_argument("--runs", nargs="+",
                        default=["rk5:600", "rk8:1800", "rk8:2880", "rk8:3600"],
                        help="method:step (s) pairs to time")  # fmt: skip
    parser.add_argument("--single", type=int, default=5, help="objects timed one at a time")
    parser.add_argument("--satkit", type=int, default=50, help="objects timed with satkit")
    parser.add_argument("--check", type=int, default=5, help="objects for the 30 s check")
    parser.add_argument("--seed", type=int, default=11)
    args = parser.parse_args()
    n = args.objects
    states, mass, area, cr = population(n, args.seed)
    batch_run(states[:2], mass[:2], area[:2], cr[:2], 3600.0)  # warm-up: DE421, EOP, ERFA
    print(f"{n} GEO objects x {SPAN_S / 86400:.0f} days, forces {DEFAULT_FORCES}, Cowell + "
          f"fixed-step Runge-Kutta; times are wall (CPU) s on a shared machine")  # fmt: skip
    wall60, cpu60, ref = batch_run(states, mass, area, cr, 60.0)
    print(f"rk5    60 s: {wall60:6.2f} ({cpu60:6.2f}) s: the accuracy reference")
    runs = [(run.split(":")[0], float(run.split(":")[1])) for run in args.runs]
    for method, step in runs:
        wall, cpu, final = batch_run(states, mass, area, cr, step, method=method)
        err = np.linalg.norm(final[:, :3] - ref[:, :3], axis=1)
        wall_s, cpu_s, _ = batch_run(states, mass, area, cr, step, stm=True, method=method)
        print(f"{method} {step:5.0f} s: {wall:6.2f} ({cpu:5.2f}) s, {cpu / n * 1e3:5.2f} ms CPU/"
              f"object, goal {GOAL_S:.0f} s -> ratio {wall / GOAL_S:4.2f} wall, "
              f"{cpu / GOAL_S:4.2f} CPU; vs 60 s after 2 days: max {err.max():.1e} m, median "
              f"{np.median(err):.1e} m; with STMs {wall_s:6.2f} ({cpu_s:5.2f}) s")  # fmt: skip
    k = args.check
    _, _, fine = batch_run(states[:k], mass[:k], area[:k], cr[:k], 30.0)
    d60 = np.linalg.norm(ref[:k, :3] - fine[:, :3], axis=1)
    print(f"60 s vs 30 s, position at 2 days: max {d60.max():.3e} m over {k} objects")
    m = args.single
    single, single_finals = single_run(states[:m], mass[:m], area[:m], cr[:m], 600.0)
    print(f"one at a time, 600 s: {single / m * 1e3:6.1f} ms CPU/object ({m} timed), "
          f"{single / m * n:6.1f} s scaled to {n}")  # fmt: skip
    s = args.satkit
    outcome = satkit_run(states[:s], mass[:s], area[:s], cr[:s])
    if isinstance(outcome, str):
        print(outcome)
    else:
        cpu_sk, finals_sk = outcome
        diff = np.linalg.norm(finals_sk[:, :3] - ref[:s, :3], axis=1)
        print(f"satkit RK9(8) one after the other: {cpu_sk / s * 1e3:6.2f} ms CPU/object ({s} "
              f"timed), {cpu_sk / s * n:6.2f} s scaled to {n}; its 2-day position vs our 60 s "
              f"run: median {np.median(diff):.1f} m (EGM2008 vs EGM96, its own ephemerides "
              f"and shadow)")  # fmt: skip
    for size in SIZES:
        cost = propagation_cost(size, seed=args.seed)
        print(
            f"{size:5d} objects, rk8 2880 s: {cost['wall_s']:6.2f} "
            f"({cost['cpu_s']:5.2f}) s, {cost['cpu_ms_per_object']:6.2f} ms CPU/object"
        )


if __name__ == "__main__":
    main()
