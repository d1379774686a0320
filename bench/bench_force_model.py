"""Benchmark of the full force model (gravity4x4 + Sun + Moon + SRP) on the Table 1 GEO orbit.

For each environment setting (``"interpolated"``, the default, and ``"exact"``, see
``geosync_propagator.core.forces``) prints the cost of one ``ForceModel.perturbation`` call
with the environment cached (hit) and not cached (miss), and the wall time of hybrid-model
RK5 propagations (2 days at 600 s, 1 day at 60 s) on a fresh force model ("first") and on
the same model again ("repeat", the situation of finite-difference STMs and batch-fit
iterations), with the ratio to the 0.1 s goal for the 2-day case.

Run: ``.venv/bin/python bench/bench_force_model.py [--repeat N]`` (best of N, default 3).
Single-threaded; the timings are wall-clock minima.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src/geosync_propagator/test"))

from propagator_support import G0_TABLE1, table1_cartesian  # noqa: E402

from geosync_propagator.core.dynamics import SiderealClock, make_model  # noqa: E402
from geosync_propagator.core.forces import ENVIRONMENTS, ForceModel  # noqa: E402
from geosync_propagator.core.integrators import propagate  # noqa: E402
from geosync_propagator.core.timescales import Epoch  # noqa: E402

EPOCH0 = Epoch.from_utc_iso("2005-07-02T00:00:00Z")  # paper Table 1
SPACECRAFT = {"mass": 1733.4973, "area": 65.65, "cr": 1.38251}  # paper Table 1
SPEC = "twobody,gravity4x4,sun,moon,srp"
GOAL_S = 0.1  # s, target for the 2-day 600 s hybrid propagation
CASES = (("2 d @ 600 s", 2 * 86_400.0, 600.0), ("1 d @ 60 s", 86_400.0, 60.0))


CACHE: dict[str, int] = {}  # cache_size override from the command line


def _force(environment: str) -> ForceModel:
    return ForceModel.from_spec(EPOCH0, SPEC, **SPACECRAFT, **CACHE, environment=environment)


def _per_call_us(environment: str, repeat: int) -> tuple[float, float]:
    """(hit, miss) cost of one perturbation call, microseconds."""
    x0 = table1_cartesian()
    r, v = x0[:3].copy(), x0[3:].copy()
    n = 2000
    hit = math.inf
    force = _force(environment)
    force.perturbation(100.0, r, v)
    for _ in range(repeat):
        start = time.perf_counter()
        for _ in range(n):
            force.perturbation(100.0, r, v)
        hit = min(hit, (time.perf_counter() - start) / n * 1e6)
    miss = math.inf
    m = 200
    for k in range(repeat):
        force = _force(environment)
        times = (1000.0 * k + np.arange(m) * 1.37).tolist()
        start = time.perf_counter()
        for t in times:
            force.perturbation(t, r, v)
        miss = min(miss, (time.perf_counter() - start) / m * 1e6)
    return hit, miss


def _propagation_s(
    environment: str, span: float, step: float, repeat: int
) -> tuple[float, float, int]:
    """(first, repeat) wall time of a hybrid propagation, s, and the number of evaluations."""
    x0 = table1_cartesian()
    t_out = np.arange(0.0, span + 1.0, step)
    first = again = math.inf
    calls = 0
    for _ in range(repeat):
        force = _force(environment)
        model = make_model("hybrid", SiderealClock(G0_TABLE1), force.mu)
        start = time.perf_counter()
        propagate(model, force, x0, t_out, step=step)
        first = min(first, time.perf_counter() - start)
        start = time.perf_counter()
        propagate(model, force, x0, t_out, step=step)
        again = min(again, time.perf_counter() - start)
        calls = 6 * (t_out.size - 1)
    return first, again, calls


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="best of N (default 3)")
    parser.add_argument("--cache-size", type=int, default=None,
                        help="ForceModel cache_size (default: the model's default)")
    args = parser.parse_args()
    if args.cache_size is not None:
        CACHE["cache_size"] = args.cache_size
    for environment in ENVIRONMENTS:  # the first run also loads DE421 and the EOP table
        _force(environment).perturbation(0.0, *np.split(table1_cartesian(), 2))
    for environment in ENVIRONMENTS:
        print(f"environment={environment!r}")
        hit, miss = _per_call_us(environment, args.repeat)
        print(f"  perturbation, environment cached (hit) : {hit:8.1f} us/call")
        print(f"  perturbation, environment new (miss)   : {miss:8.1f} us/call")
        for name, span, step in CASES:
            first, again, calls = _propagation_s(environment, span, step, args.repeat)
            line = (f"  hybrid {name}: first {first:7.3f} s ({first / calls * 1e6:6.1f} "
                    f"us/eval), repeat {again:7.3f} s ({again / calls * 1e6:6.1f} us/eval), "
                    f"{calls} evals")
            if step == 600.0:
                line += f"; first/goal {first / GOAL_S:.2f}, repeat/goal {again / GOAL_S:.2f}"
            print(line)

if __name__ == "__main__":
    main()
