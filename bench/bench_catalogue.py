"""Issue [3/4]'s catalogue benchmark: cost against catalogue size, and the belt end to end.

Part 1, ``--scaling`` (sizes ``--sizes``, default 10 100 1040): for each size, the lock-step
refit of the catalogue scenario (``bench_catalogue_fit.report``: 2-night windows, full
force, each object's C_r solved), its prediction for one site over 12 h at 60 s with
covariance (``bench_catalogue_prediction.prediction_cost``) and its propagation over 2 days
(``bench_catalogue_propagation.propagation_cost``); printed, and plotted as CPU per object
against size (log-log) in ``--plot`` (default ``out/catalogue_cost.png``).

Part 2, end to end (``--end-to-end``): the catalogue of ``geosync scenario catalogue
--objects N`` (ESA population, the four-site network, two nights) is simulated into a
rosbag2 bag (or ``--bag`` reuses one) and replayed at rate 0 through ``geosync pipeline
--shards K`` for each K of ``--shards`` (default 1 and 2), with the estimator in
fixed-window mode (``window_mode: fixed``: a network watches the belt around the clock, so
no silence separates nights), ``workers: 2`` and C_r solved (with SRP in the forces).
Printed per run: the command's wall time, its own figure from the start of the graph to the
last estimate, observations published and received, estimates, converged objects, exit
code, and the ratio of the time to the issue's goal (2 minutes with one shard).

Usage: ``.venv/bin/python bench/bench_catalogue.py [--scaling] [--sizes 10 100 1040]
[--plot FILE] [--end-to-end] [--objects 1040] [--bag DIR] [--singles] [--shards 1 2]
[--forces SPEC] [--keep DIR]`` (neither part named: both). ``--forces`` is the end-to-end
truth's and fits' force model (default: the pipeline's, ``DEFAULT_FORCES``).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "test"))

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_catalogue_fit import report as fit_report  # noqa: E402
from bench_catalogue_prediction import prediction_cost  # noqa: E402
from bench_catalogue_propagation import propagation_cost  # noqa: E402
from flood_support import Replay, replay  # noqa: E402
from pipeline_support import pipeline_params  # noqa: E402

from geosync_estimator.core.batch import BatchSettings  # noqa: E402
from geosync_propagator.core.forces import DEFAULT_FORCES  # noqa: E402
from geosync_propagator.graph import node_command  # noqa: E402

GOAL_END_TO_END_S = 120.0  # issue [3/4]: 1,040 objects to the last estimate, one shard
#: Estimator parameters of the catalogue runs: fixed one-day windows (periods aligned to
#: 00:00 UTC), two per fit window; every ready window in one batch (``max_pending_fits``
#: above the catalogue); the hybrid set's 600 s RK5 step (README "Studies and benchmarks":
#: hybrid elements tolerate 600 s); the batch spread over both cores.
ESTIMATOR = {"window_mode": "fixed", "window_period": 86_400.0, "max_pending_fits": 4096,
             "step": 600.0, "workers": 2}
#: The refit's settings in part 1: the estimator's hybrid 600 s step, C_r solved.
FIT_SETTINGS = BatchSettings(step=600.0, solve_cr=True)
SINGLE_FITS = 3  # single-object fits timed per size, for the per-object ratio


def scaling(sizes: list[int], plot: Path) -> list[dict[str, float]]:
    """Fit, predict and propagate each catalogue size; print, plot; return the rows."""
    rows = []
    for n in sizes:
        fit = fit_report(n, SINGLE_FITS, seed=1, settings=FIT_SETTINGS)
        prediction = prediction_cost(n)
        propagation = propagation_cost(n)
        rows.append({"objects": n, "fit_cpu_ms": fit["cpu_s"] / n * 1e3,
                     "fit_wall_s": fit["wall_s"],
                     "single_fit_cpu_ms": fit["single_cpu_s"] * 1e3,
                     "prediction_cpu_ms": prediction["cpu_ms_per_object"],
                     "prediction_wall_s": prediction["wall_s"],
                     "propagation_cpu_ms": propagation["cpu_ms_per_object"],
                     "propagation_wall_s": propagation["wall_s"]})
        r = rows[-1]
        print(f"bench_catalogue: N = {n}: CPU ms per object: refit {r['fit_cpu_ms']:.1f} "
              f"(single fit {r['single_fit_cpu_ms']:.0f}), prediction 12 h "
              f"{r['prediction_cpu_ms']:.2f}, propagation 2 days "
              f"{r['propagation_cpu_ms']:.2f}; wall s: refit {r['fit_wall_s']:.1f}, "
              f"prediction {r['prediction_wall_s']:.1f}, propagation "
              f"{r['propagation_wall_s']:.2f}", flush=True)
    _plot(rows, plot)
    print(f"  plot: {plot}")
    return rows


def _plot(rows: list[dict[str, float]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = [r["objects"] for r in rows]
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    for key, label in (("fit_cpu_ms", "refit, 2-night windows (lock-step)"),
                       ("single_fit_cpu_ms", "one fit alone"),
                       ("prediction_cpu_ms", "prediction, 12 h at 60 s, covariance"),
                       ("propagation_cpu_ms", "propagation, 2 days")):
        ax.loglog(n, [r[key] for r in rows], "o-", label=label)
    ax.set_xlabel("catalogue size (objects)")
    ax.set_ylabel("CPU per object (ms)")
    ax.set_title("geosync: catalogue cost against size (full force model)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def catalogue_bag(work: Path, objects: int, forces: str, seed: int = 1,
                  tracklets: bool = True) -> tuple[Path, float]:  # fmt: skip
    """Write the catalogue scenario and simulate it into ``work/sim/bag``; (bag, wall s).

    ``tracklets``: each track recorded as one ``Tracklet`` (a survey sensor's output), else
    one message per observation.
    """
    geosync = node_command("geosync")[0]
    scenario = work / "catalogue.yaml"
    started = time.perf_counter()
    subprocess.run([geosync, "scenario", "catalogue", "--objects", str(objects), "--seed",
                    str(seed), "--forces", forces, "--out", str(scenario)],
                   check=True)  # fmt: skip
    subprocess.run([geosync, "simulate", "--scenario", str(scenario), "--out",
                    str(work / "sim"), *(["--tracklets"] if tracklets else [])],
                   check=True, stdout=subprocess.DEVNULL)  # fmt: skip
    return work / "sim" / "bag", time.perf_counter() - started


def end_to_end(bag: Path, work: Path, shards: int, forces: str,
               timeout_s: float = 3600.0) -> Replay:  # fmt: skip
    """Replay ``bag`` through ``geosync pipeline --shards`` with the catalogue settings."""
    fit = {"forces": forces, "solve_cr": "srp" in forces.split(",")}  # C_r needs SRP
    params = pipeline_params(work / f"params{shards}.yaml", estimator={**ESTIMATOR, **fit},
                             propagator=fit)  # fmt: skip
    return replay(bag, params, work / f"out{shards}", timeout_s, shards)


def report(shards: int, run: Replay) -> str:
    """One benchmark line for a replay."""
    ratio = run.reported_s / GOAL_END_TO_END_S
    return (f"  --shards {shards}: exit {run.returncode}; {run.reported_s:.1f} s to the last "
            f"estimate (command {run.pipeline_s:.1f} s; goal {GOAL_END_TO_END_S:.0f} s with "
            f"one shard: ratio {ratio:.2f}); published {run.published}, received by "
            f"{run.received} ({run.verdict}); {run.estimates} estimates, "
            f"{len(run.converged_objects)} objects converged")


def main() -> int:
    """Run the end-to-end benchmark; exit 0 if every run lost nothing and exited 0."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scaling", action="store_true", help="part 1 only (with part 2)")
    parser.add_argument("--sizes", type=int, nargs="+", default=[10, 100, 1040])
    parser.add_argument("--plot", type=Path, default=Path("out/catalogue_cost.png"))
    parser.add_argument("--end-to-end", action="store_true", help="part 2 (with part 1)")
    parser.add_argument("--objects", type=int, default=1040)
    parser.add_argument("--bag", type=Path, default=None, help="reuse this catalogue bag")
    parser.add_argument("--shards", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--forces", default=DEFAULT_FORCES)
    parser.add_argument("--singles", action="store_true",
                        help="simulate the bag as single observations, not tracklets")
    parser.add_argument("--keep", type=Path, default=None, help="work directory to keep")
    args = parser.parse_args()
    both = not (args.scaling or args.end_to_end)
    if args.scaling or both:
        scaling(args.sizes, args.plot)
    if not (args.end_to_end or both):
        return 0
    with tempfile.TemporaryDirectory(prefix="geosync-catalogue-") as tmp:
        work = args.keep or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        bag = args.bag
        if bag is None:
            bag, simulated = catalogue_bag(work, args.objects, args.forces,
                                           tracklets=not args.singles)  # fmt: skip
            print(f"bench_catalogue: {args.objects} objects simulated into {bag} in "
                  f"{simulated:.0f} s")
        ok = True
        for shards in args.shards:
            run = end_to_end(bag, work, shards, args.forces)
            print(report(shards, run), flush=True)
            ok = ok and run.returncode == 0 and run.verdict == "none lost"
            if run.returncode != 0:
                print(run.output[-3000:])
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
