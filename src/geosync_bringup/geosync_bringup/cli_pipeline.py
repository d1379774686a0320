"""``geosync pipeline``: sensor (or bag) -> [association] -> estimator -> propagator.

``geosync pipeline [--params FILE.yaml] [--bag DIR | --scenario FILE.yaml] [--rate R]
[--out DIR] [--shards N] [--associate] [--catalogue FILE] [--keep-running]`` starts the
source (``sim_sensor_node``, or ``bag_player_node`` with ``--bag``), ``estimator_node``
(``--shards`` of them), ``propagator_node`` and, with association, ``association_node``,
each with the same parameters file (default ``config/pipeline.yaml``: one section per node),
and supervises them from a small rclpy node in this process (:class:`Supervisor`). When the
source has published everything and exited, and the ``/diagnostics`` counters have settled,
it calls every estimator's ``close_nights`` so the last night is fitted too, waits for the
fits, prints them and, with ``--out``, writes ``DIR/estimates.csv``, ``DIR/maneuvers.csv``
(each burn's latest ``ManeuverEvent`` revision heard on ``maneuvers``),
``DIR/associations.csv`` (each tracklet's last ``Association`` decision; header only
without association) and the nodes' logs
``DIR/logs/<node>.log`` (formats: :mod:`.pipeline_outputs`). With ``--keep-running`` the
estimator(s) and the propagator then stay up (``predict_ephemeris`` served) until Ctrl-C.

Several estimator shards run in namespaces ``/shard<k>`` with their topics remapped back to
the shared ones, so each has its own ``close_nights`` service and diagnostics name while the
``/**/estimator`` section of the parameters file still applies.

Association (``--associate``; automatic for a scenario whose ``detections.labelled`` is
false; a bag is not opened to find out, so a bag of unlabelled tracklets needs the flag —
without it the estimators count its observations ``unidentified`` and the command hints at
the flag): the source's ``tracklets`` are remapped onto ``detections``, which one
``association_node`` (serving every shard) reads; the tracklets it assigns reach the
estimators on ``tracklets`` with their object ids. It correlates against the latched
``orbit_estimates``: the estimators' own fits and a ``--catalogue``.

Catalogue (``--catalogue FILE``, an ``estimates.csv`` of an earlier ``--out``): each object's
newest converged estimate in it is published by the supervisor, latched, on
``orbit_estimates`` before anything starts; the association node correlates with it and the
estimators take it as the previous estimate (start and a priori of the object's next
window, within their ``max_prior_age``). The source starts only once every estimator
reports and, with association, the association node holds the whole catalogue and the
estimators' ``tracklets`` subscriptions are discovered. (An estimator's ``state_dir``
restores its priors but publishes no estimate, so it could not serve the association node.)

Counting end to end: the source reports on ``/diagnostics`` how many observations it had to
publish and published (``observations_total``, ``observations_published`` of
:mod:`geosync_sim_sensor.timed_playback`: single ``AngularObservation`` messages and the
observations inside ``Tracklet`` messages alike, so a bag of singles, of tracklets or of both
is counted exactly), every estimator how many it received (alone or in tracklets); after the
source has exited the supervisor waits until every shard received every observation (each
shard sees all of them and skips the other shards' objects), or until the counts stop moving
for ``STALL_S``. With association "every observation" means: every tracklet received and
decided by the association node (assigned, new, ambiguous, rejected, failed, or pending
without any catalogue), every assigned tracklet received by every estimator, and every
estimator's observations = the source's single observations + those of the assigned
tracklets; the rest are the held or rejected tracklets' (:mod:`.pipeline_accounting`).
Exit codes of the command:

* 0 — every observation received by every estimator (or accounted for by the association
  node), and every object fitted has a converged latest estimate;
* 2 — the graph could not run (bad arguments, a node refused its parameters, died or timed
  out);
* :data:`EXIT_LOST` (3) — observations lost: a shard received fewer (or more) than the source
  had to publish, or the source's readers did not acknowledge everything; with association,
  any of the equations above failed;
* :data:`EXIT_NO_ESTIMATE` (4) — nothing lost, but no estimate at all, or an object whose
  latest estimate did not converge;
* 128 + signal number — stopped by SIGINT (130), SIGTERM (143) or SIGHUP (129): the nodes
  are stopped first (SIGINT, then SIGKILL), as at the end of a run. (With
  ``--keep-running`` a stop signal is the normal end: exit 0.)

The nodes are children in their own process groups; on Linux they also get SIGTERM if the
command itself is killed (:mod:`geosync_propagator.graph`). Their pids are printed at start.

``ros2 launch`` is not available from the pip wheels; ``launch/pipeline.launch.py`` starts
the same graph in a full ROS 2 install (without the supervision).
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import time
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from geosync_bringup.pipeline_accounting import Account
from geosync_bringup.pipeline_graph import STOP_SIGNALS, GraphSpec, Pipeline, graph_commands
from geosync_bringup.pipeline_outputs import (
    ARCSEC,
    decision_counts,
    describe,
    describe_maneuver,
    latest_maneuvers,
    read_catalogue,
    write_associations,
    write_estimates,
    write_maneuvers,
)
from geosync_bringup.pipeline_supervisor import FitRecord, PipelineError, Supervisor

__all__ = ["ARCSEC", "EXIT_ERROR", "EXIT_LOST", "EXIT_NO_ESTIMATE", "Account",
           "GraphSpec", "Pipeline", "PipelineError", "Stopped", "Supervisor", "config_file",
           "describe", "graph_commands", "ros_context", "run_pipeline", "shutdown",
           "stop_signals", "write_estimates"]

PACKAGE = "geosync_bringup"
EXIT_ERROR = 2
EXIT_LOST = 3
EXIT_NO_ESTIMATE = 4


class Stopped(Exception):  # noqa: N818 - it is not an error: a stop request
    """A stop signal (``STOP_SIGNALS``) arrived; ``signum`` is the signal."""

    def __init__(self, signum: int) -> None:
        super().__init__(f"stopped by {signal.Signals(signum).name}")
        self.signum = signum


@contextmanager
def stop_signals() -> Iterator[None]:
    """Within the block, a stop signal raises :class:`Stopped` in the main thread.

    Later stop signals are ignored until the block ends (stopping must not be interrupted);
    the previous handlers are restored afterwards. rclpy's own handlers are not installed
    (:func:`ros_context`): they would end the process on SIGTERM before its children.
    """
    def handler(signum: int, _frame: object) -> None:
        for number in STOP_SIGNALS:
            signal.signal(number, signal.SIG_IGN)
        raise Stopped(signum)

    previous = {number: signal.signal(number, handler) for number in STOP_SIGNALS}
    try:
        yield
    finally:
        for number, old in previous.items():
            signal.signal(number, old)


def config_file(name: str) -> Path:
    """Return ``config/<name>`` of this package: the source tree, else the install share."""
    candidates = [Path(__file__).resolve().parents[1] / "config" / name,
                  Path(sys.prefix) / "share" / PACKAGE / "config" / name]
    for path in candidates:
        if path.is_file():
            return path
    raise FileNotFoundError(f"{name} not found in {[str(c) for c in candidates]}")


def unconverged_objects(records: list[FitRecord]) -> list[str]:
    """Objects whose latest estimate (per state space) did not converge, sorted."""
    latest: dict[tuple[str, str], Any] = {}
    for record in records:
        latest[(record.message.object_id, record.message.method)] = record.message
    return sorted({key[0] for key, msg in latest.items() if not msg.converged})


# ---- rclpy set-up shared with `geosync demo` -----------------------------------------------
def ros_context(env_defaults: Mapping[str, str] | None = None) -> Any:
    """Return an initialised rclpy context (after applying ``env_defaults`` to os.environ).

    rclpy's signal handlers are not installed: the command handles stop signals itself
    (:func:`stop_signals`).
    """
    for key, value in (env_defaults or {}).items():
        os.environ.setdefault(key, value)
    import rclpy
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions

    context = Context()
    rclpy.init(context=context, args=[], signal_handler_options=SignalHandlerOptions.NO)
    return context


def shutdown(context: Any) -> None:
    """Shut ``context`` down (idempotent)."""
    import rclpy

    rclpy.try_shutdown(context=context)


# ---- the command ---------------------------------------------------------------------------
def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``pipeline`` sub-command to the ``geosync`` parser."""
    parser = subparsers.add_parser(
        "pipeline", help="run sensor/bag -> [association] -> estimator -> propagator as "
                    "child processes")
    parser.add_argument("--params", type=Path, default=None,
                        help="parameters YAML with one section per node "
                             "(default: config/pipeline.yaml)")
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--bag", type=Path, default=None, help="replay this rosbag2 bag")
    source.add_argument("--scenario", type=Path, default=None,
                        help="simulate this scenario YAML (default: the sensor's parameters)")
    parser.add_argument("--rate", type=float, default=None,
                        help="source speed: 1 = real time, 0 = as fast as possible "
                             "(default: the params file's)")
    parser.add_argument("--out", type=Path, default=None,
                        help="write DIR/estimates.csv, DIR/maneuvers.csv, "
                             "DIR/associations.csv and DIR/logs/<node>.log")
    parser.add_argument("--associate", action="store_true",
                        help="identify the source's tracklets with association_node before "
                             "the estimators (automatic for an unlabelled scenario; needed "
                             "for a bag of unlabelled tracklets)")
    parser.add_argument("--catalogue", type=Path, default=None,
                        help="estimates.csv of an earlier --out: each object's newest "
                             "converged estimate is published as the catalogue (and prior)")
    parser.add_argument("--shards", type=int, default=1, help="estimator shards (default 1)")
    parser.add_argument("--timeout", type=float, default=1800.0,
                        help="s, give up after this (default 1800)")
    parser.add_argument("--keep-running", action="store_true",
                        help="keep estimator and propagator up after the fits (Ctrl-C stops)")
    parser.set_defaults(func=run_pipeline)


def _spec(args: argparse.Namespace) -> GraphSpec:
    params = args.params if args.params is not None else config_file("pipeline.yaml")
    for name, path in (("--params", params), ("--bag", args.bag), ("--scenario", args.scenario),
                       ("--catalogue", args.catalogue)):
        if path is not None and not path.exists():
            raise FileNotFoundError(f"{name} {path} does not exist")
    if args.catalogue is not None and not read_catalogue(args.catalogue):
        raise ValueError(f"--catalogue {args.catalogue} holds no converged estimate")
    return GraphSpec(params.resolve(), args.bag.resolve() if args.bag else None,
                     args.scenario.resolve() if args.scenario else None, args.rate, args.shards,
                     associate=args.associate or _unlabelled(args.scenario),
                     catalogue=args.catalogue.resolve() if args.catalogue else None)


def _unlabelled(scenario: Path | None) -> bool:
    """Return whether the scenario file issues unlabelled detections (``detections``)."""
    if scenario is None:
        return False
    from geosync_sim_sensor.core.scenario import load_scenario

    return not load_scenario(scenario).detections.labelled


def run_pipeline(args: argparse.Namespace) -> int:
    """Run the graph to the end of its input; print and optionally write the estimates.

    Returns the exit code (module docstring).
    """
    spec = _spec(args)
    graph_commands(spec)  # refuse bad arguments before anything starts
    try:
        with stop_signals():
            context = ros_context({"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"})
            try:
                return _run_graph(spec, context, args)
            finally:
                shutdown(context)
    except Stopped as stop:
        print(f"geosync pipeline: {stop}; the nodes were stopped", file=sys.stderr)
        return 128 + stop.signum


def _run_graph(spec: GraphSpec, context: Any, args: argparse.Namespace) -> int:
    started = time.monotonic()
    source = f"bag {spec.bag}" if spec.bag else f"scenario {spec.scenario or '(parameters)'}"
    print(f"geosync pipeline: {source} -> {spec.shards} estimator(s) -> propagator; "
          f"parameters {spec.params_file}; ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', 0)}")
    with Pipeline(spec, context, args.out / "logs" if args.out else None) as pipeline:
        print("geosync pipeline: started " + ", ".join(
            f"{name} pid {child.pid}" for name, child in pipeline.processes.items()),
            flush=True)
        try:
            records = pipeline.run(args.timeout)
        except PipelineError as error:
            print(f"geosync pipeline: error: {error}", file=sys.stderr)
            return EXIT_ERROR
        account = pipeline.account()
        sup = pipeline.supervisor
        for record in records:
            print(f"  {describe(record.message)}")
        print(f"geosync pipeline: {len(records)} estimate(s) in "
              f"{time.monotonic() - started:.1f} s; {account.describe()}", flush=True)
        if spec.associate:
            counts = decision_counts(sup.associations)
            print(f"geosync pipeline: associations: {sum(counts.values())} tracklets: "
                  + ", ".join(f"{n} {decision}" for decision, n in counts.items()))
        detected = pipeline.collect_maneuvers()
        burns = latest_maneuvers(sup.maneuvers)
        print(f"geosync pipeline: {len(burns)} maneuver(s)" + (
            "" if detected == len(burns) else
            f" (WARNING: the estimators detected {detected})"))
        for event in burns:
            print(f"  {describe_maneuver(event)}")
        if args.out:
            for path in (write_estimates(args.out / "estimates.csv", records),
                         write_maneuvers(args.out / "maneuvers.csv", sup.maneuvers),
                         write_associations(args.out / "associations.csv", sup.associations)):
                print(f"  wrote {path}")
        unidentified = sum(int(values.get("unidentified", 0))
                           for _, values in sup.diagnostics.values())
        code = _verdict(account, records, unidentified)
        if args.keep_running and code == 0:
            print("geosync pipeline: serving predict_ephemeris; Ctrl-C stops", flush=True)
            try:
                pipeline.supervisor.spin_until(lambda: False, math.inf,
                                               lambda: pipeline.check_alive(True))
            except Stopped:
                pass  # the normal end of --keep-running
            except PipelineError as error:
                print(f"geosync pipeline: error: {error}", file=sys.stderr)
                return EXIT_ERROR
    return code


def _verdict(account: Account, records: list[FitRecord], unidentified: int = 0) -> int:
    """Exit code of a finished run, the reason printed (module docstring).

    ``unidentified``: observations without object id the estimators received (a hint).
    """
    if account.lost:
        print(f"geosync pipeline: error: observations were lost ({account.describe()})",
              file=sys.stderr)
        return EXIT_LOST
    if not records:
        print("geosync pipeline: error: no estimate (no object was observed on enough "
              "nights for a window?" + ("; the estimators received unidentified "
                                        "observations: --associate?" if unidentified else "")
              + ")", file=sys.stderr)
        return EXIT_NO_ESTIMATE
    failed = unconverged_objects(records)
    if failed:
        print(f"geosync pipeline: error: no converged estimate for {len(failed)} object(s): "
              f"{', '.join(failed)}", file=sys.stderr)
        return EXIT_NO_ESTIMATE
    return 0
