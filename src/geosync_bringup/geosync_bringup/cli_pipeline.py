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
(every ``ManeuverEvent`` heard on ``maneuvers``), ``DIR/associations.csv`` (each tracklet's
last ``Association`` decision; header only without association) and the nodes' logs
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
import json
import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from geosync_bringup.pipeline_accounting import Account, AssociationAccount
from geosync_bringup.pipeline_outputs import (
    ARCSEC,
    decision_counts,
    describe,
    describe_maneuver,
    read_catalogue,
    write_associations,
    write_estimates,
    write_maneuvers,
)
from geosync_bringup.pipeline_supervisor import FitRecord, PipelineError, Supervisor
from geosync_propagator.graph import NodeProcess, node_command

__all__ = ["ARCSEC", "EXIT_ERROR", "EXIT_LOST", "EXIT_NO_ESTIMATE", "Account",
           "GraphSpec", "Pipeline", "PipelineError", "Stopped", "Supervisor", "config_file",
           "describe", "graph_commands", "ros_context", "run_pipeline", "shutdown",
           "stop_signals", "write_estimates"]

PACKAGE = "geosync_bringup"
EXIT_ERROR = 2
EXIT_LOST = 3
EXIT_NO_ESTIMATE = 4
#: Signals that stop the command (and its nodes) cleanly.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
#: s (wall), the estimators' received counts may stay unchanged this long, short of the
#: source's total, before the missing observations are declared lost.
STALL_S = 30.0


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


@contextmanager
def _signals_deferred() -> Iterator[None]:
    """Hold stop signals back during the block; a pending one is delivered after it."""
    signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)


def config_file(name: str) -> Path:
    """Return ``config/<name>`` of this package: the source tree, else the install share."""
    candidates = [Path(__file__).resolve().parents[1] / "config" / name,
                  Path(sys.prefix) / "share" / PACKAGE / "config" / name]
    for path in candidates:
        if path.is_file():
            return path
    raise FileNotFoundError(f"{name} not found in {[str(c) for c in candidates]}")


def _string(value: str | os.PathLike[str]) -> str:
    """Return a ``-p`` value that stays a string whatever it looks like (YAML-quoted)."""
    return json.dumps(str(value))


@dataclass
class GraphSpec:
    """Which nodes to start, with which parameters (see :func:`graph_commands`)."""

    params_file: Path
    bag: Path | None = None
    scenario: Path | None = None
    rate: float | None = None
    shards: int = 1
    #: extra ``-p`` parameters per role ("source", "estimator", "propagator", "association")
    overrides: dict[str, dict[str, object]] = field(default_factory=dict)
    #: start association_node between the source's tracklets and the estimators
    associate: bool = False
    #: an earlier run's estimates.csv, published latched as the catalogue
    catalogue: Path | None = None


def estimator_namespaces(shards: int) -> list[str]:
    """Namespaces of the estimator shards (``""`` = the caller's, for a single one)."""
    return [""] if shards == 1 else [f"/shard{k}" for k in range(shards)]


def graph_commands(spec: GraphSpec) -> dict[str, list[str]]:
    """Return ``{name: argv}`` of every node of the pipeline, the source last."""
    if spec.bag is not None and spec.scenario is not None:
        raise ValueError("give --bag or --scenario, not both")
    if spec.shards < 1:
        raise ValueError(f"--shards must be >= 1, got {spec.shards}")
    commands = {"propagator": node_command(
        "propagator_node", spec.overrides.get("propagator"), spec.params_file)}
    for k, namespace in enumerate(estimator_namespaces(spec.shards)):
        parameters: dict[str, object] = dict(spec.overrides.get("estimator", {}))
        remaps: list[str] = []
        name = "estimator"
        if namespace:
            parameters.update(shard_index=k, shard_count=spec.shards)
            remaps = [f"__ns:={namespace}", "observations:=/observations",
                      "tracklets:=/tracklets", "sensor_sites:=/sensor_sites",
                      "orbit_estimates:=/orbit_estimates"]
            name = f"estimator{namespace.replace('/', '_')}"
        commands[name] = node_command("estimator_node", parameters, spec.params_file, remaps)
    source: dict[str, object] = {}
    if spec.bag is not None:
        executable = "bag_player_node"
        source["bag"] = _string(spec.bag)
    else:
        executable = "sim_sensor_node"
        if spec.scenario is not None:
            source["scenario_file"] = _string(spec.scenario)
    if spec.rate is not None:
        if not (math.isfinite(spec.rate) and spec.rate >= 0.0):
            raise ValueError(f"--rate must be >= 0 (0 = as fast as possible), got {spec.rate}")
        source["rate"] = float(spec.rate)
    remaps = []
    if spec.associate:
        from geosync_estimator.association_node import DETECTIONS_TOPIC
        from geosync_propagator.ros_common import TRACKLETS_TOPIC

        commands["association"] = node_command(
            "association_node", spec.overrides.get("association"), spec.params_file)
        # The source's tracklets are detections to identify; its only reader of them is the
        # association node (the estimators are known to be up: Pipeline.start_source).
        remaps = [f"{TRACKLETS_TOPIC}:={DETECTIONS_TOPIC}"]
        source["wait_for_subscribers"] = 1
    elif spec.shards > 1:
        # Every shard subscribes to every observation: the source must wait for all of them,
        # or a shard that matches late misses the start of a volatile stream.
        source["wait_for_subscribers"] = spec.shards
    source.update(spec.overrides.get("source", {}))
    commands["source"] = node_command(executable, source, spec.params_file, remaps)
    return commands


def unconverged_objects(records: list[FitRecord]) -> list[str]:
    """Objects whose latest estimate (per state space) did not converge, sorted."""
    latest: dict[tuple[str, str], Any] = {}
    for record in records:
        latest[(record.message.object_id, record.message.method)] = record.message
    return sorted({key[0] for key, msg in latest.items() if not msg.converged})


class Pipeline:
    """The running graph: one child process per node plus a :class:`Supervisor`.

    ``log_dir`` receives ``<name>.log`` per node (stdout and stderr); without it the nodes'
    output is discarded except for the last words of a node that fails (kept in memory).
    ``prefixes`` places nodes elsewhere: node name -> argv prefix put before its command
    (e.g. ``["ip", "netns", "exec", "hostB"]``); the prefix must execute the node in place
    (same pid) so that stopping and ``PR_SET_PDEATHSIG`` still reach it.

    With association or a catalogue the source is started later, by :meth:`start_source`
    (called by :meth:`wait_for_source`), once the rest of the graph is ready for it.
    """

    def __init__(self, spec: GraphSpec, context: Any, log_dir: Path | None = None,
                 env: Mapping[str, str] | None = None,
                 prefixes: Mapping[str, Sequence[str]] | None = None) -> None:
        self.spec = spec
        prefixes = prefixes or {}
        commands = graph_commands(spec)
        unknown = sorted(set(prefixes) - set(commands))
        if unknown:
            raise PipelineError(f"prefixes for nodes not in the graph: {unknown} "
                                f"(nodes: {sorted(commands)})")  # fmt: skip
        self.commands = {name: [*prefixes.get(name, ()), *argv]
                         for name, argv in commands.items()}  # fmt: skip
        self.namespaces = estimator_namespaces(spec.shards)
        catalogue = read_catalogue(spec.catalogue) if spec.catalogue is not None else []
        self.supervisor = Supervisor(context, self.namespaces, spec.associate, catalogue)
        self.processes: dict[str, NodeProcess] = {}
        self._logs: dict[str, IO[str]] = {}
        self._env = env
        self.log_dir = log_dir
        if log_dir is not None:
            log_dir.mkdir(parents=True, exist_ok=True)
        self._deferred = spec.associate or spec.catalogue is not None
        try:
            for name in self.commands:
                if not (self._deferred and name == "source"):
                    self._start(name)
        except BaseException:  # a failed start (or a stop signal) leaves no child behind
            self.stop()
            raise

    def _start(self, name: str) -> None:
        log_dir = self.log_dir
        self._logs[name] = (open(log_dir / f"{name}.log", "w+", encoding="utf-8")  # noqa: SIM115
                            if log_dir is not None else _temporary_log())
        self.processes[name] = NodeProcess(self.commands[name], self._env,
                                           stdout=self._logs[name], stderr=subprocess.STDOUT)

    def ready(self) -> bool:
        """Return whether the source may start.

        True once every estimator reports on ``/diagnostics`` and, with association, every
        reader of the association node's ``tracklets`` (estimators and supervisor) is
        discovered and the association node holds the whole catalogue (or rejected the rest
        of it).
        """
        sup = self.supervisor
        if len(sup.diagnostics) < len(self.namespaces):
            return False
        if not self.spec.associate:
            return True
        from geosync_propagator.ros_common import TRACKLETS_TOPIC

        if not sup.association or sup.node.count_subscribers(
                f"/{TRACKLETS_TOPIC}") < len(self.namespaces) + 1:
            return False
        (_, values), = sup.association.values()
        held = int(values.get("catalogue_objects", 0)) + int(values.get("estimates_rejected",
                                                                            0))
        return held >= len(sup.catalogue)

    def start_source(self, timeout_s: float) -> None:
        """Start the source once :meth:`ready` (at once if it was not deferred)."""
        if "source" in self.processes:
            return
        if not self.supervisor.spin_until(self.ready, timeout_s, self.check_alive):
            raise PipelineError(f"the graph was not ready for the source within {timeout_s} s"
                                f" (diagnostics from {sorted(self.supervisor.diagnostics)}, "
                                f"association {self.supervisor.association})")
        self._start("source")

    # ---- supervision --------------------------------------------------------------------
    def log_tail(self, name: str, lines: int = 15) -> str:
        """Return the last ``lines`` lines a node wrote."""
        handle = self._logs[name]
        handle.flush()
        handle.seek(0)
        return "".join(handle.readlines()[-lines:])

    def check_alive(self, except_source: bool = True) -> None:
        """Raise PipelineError if a node (other than the source) has exited."""
        for name, child in self.processes.items():
            if except_source and name == "source":
                continue
            code = child.process.poll()
            if code is not None:
                raise PipelineError(f"{name} exited with code {code}:\n{self.log_tail(name)}")

    def wait_for_source(self, timeout_s: float) -> None:
        """Wait until the source has published everything and exited.

        Exit code 0, or the playback's ``EXIT_UNDELIVERED`` (a reader did not acknowledge
        everything: :meth:`account` then reports the loss); any other code raises.
        """
        from geosync_sim_sensor.timed_playback import EXIT_UNDELIVERED

        self.start_source(timeout_s)
        source = self.processes["source"].process
        if not self.supervisor.spin_until(lambda: source.poll() is not None, timeout_s,
                                          self.check_alive):
            raise PipelineError(f"the source did not finish within {timeout_s} s")
        if source.returncode not in (0, EXIT_UNDELIVERED):
            raise PipelineError(f"the source exited with code {source.returncode}:\n"
                                f"{self.log_tail('source')}")

    def source_totals(self) -> tuple[int, int, bool]:
        """(observations to publish, published, all acknowledged) from the source's report."""
        sup = self.supervisor
        if not sup.playback:
            raise PipelineError("the source exited without reporting its totals on "
                                f"/diagnostics:\n{self.log_tail('source')}")
        (_, values), = sup.playback.values()
        return (int(values.get("observations_total", 0)),
                int(values.get("observations_published", 0)),
                values.get("acknowledged") == "true")

    def wait_until_settled(self, timeout_s: float, stall_s: float = STALL_S) -> int:
        """Wait until every estimator received every observation the source published.

        With association: until :meth:`account` finds nothing lost (every tracklet decided,
        the assigned ones forwarded and received). Gives up early once the counts (all
        estimators reporting) have not changed for ``stall_s``: what is missing then is lost
        (:meth:`account`). Returns the fewest observations an estimator received.
        """
        sup = self.supervisor
        total = self.source_totals()[1]
        marks: dict[str, Any] = {"counts": None, "since": time.monotonic()}

        def settled() -> bool:
            if len(sup.diagnostics) < len(self.namespaces):
                return False
            if self.spec.associate:
                if not self.account().lost:
                    return True
                counts = (sup.received(), sup.tracklets_received(), tuple(sup.forwarded),
                          len(sup.associations),
                          {k: v for _, values in sup.association.values()
                           for k, v in values.items() if k != "last_batch_s"})
            else:
                counts = sup.received()
                if all(n == total for n in counts.values()):
                    return True
            if counts != marks["counts"]:
                marks.update(counts=counts, since=time.monotonic())
            return time.monotonic() - marks["since"] > stall_s

        if not sup.spin_until(settled, timeout_s, self.check_alive):
            raise PipelineError(f"the estimator(s) did not receive the observations within "
                                f"{timeout_s} s: {sup.received()} of {total} published"
                                + (f"; {self.account().describe()}" if self.spec.associate
                                   else ""))
        return min(sup.received().values())

    def account(self) -> Account:
        """Return the run's count (:mod:`.pipeline_accounting`; the source has exited)."""
        total, published, acknowledged = self.source_totals()
        sup = self.supervisor
        association = None
        if self.spec.associate:
            from geosync_estimator.association_node import DETECTIONS_TOPIC
            from geosync_propagator.ros_common import OBSERVATIONS_TOPIC

            (_, playback), = sup.playback.values()
            (_, values), = sup.association.values() or [(0.0, {})]
            association = AssociationAccount.of(
                int(playback.get(f"published./{DETECTIONS_TOPIC}", 0)),
                int(playback.get(f"published./{OBSERVATIONS_TOPIC}", 0)), values,
                sup.forwarded, sup.associations, sup.tracklets_received())
        return Account(total, published, acknowledged, sup.received(), association)

    def finish_fits(self, timeout_s: float) -> list[FitRecord]:
        """Close every open night, wait for every fit (queued or waiting); return the estimates."""
        sup = self.supervisor
        sup.close_nights()
        closed_at = time.monotonic()

        def idle() -> bool:
            reports = list(sup.diagnostics.values())
            if len(reports) < len(self.namespaces):
                return False
            fresh = all(t > closed_at for t, _ in reports)
            pending = sum(int(v.get("fits_pending", 0)) + int(v.get("windows_waiting", 0))
                          for _, v in reports)
            run = sum(int(v.get("fits_run", 0)) for _, v in reports)
            return fresh and pending == 0 and len(sup.estimates) >= run

        if not sup.spin_until(idle, timeout_s, self.check_alive):
            raise PipelineError(f"the fits did not finish within {timeout_s} s")
        return sup.estimates

    def collect_maneuvers(self, timeout_s: float = 10.0) -> int:
        """Wait (at most ``timeout_s``) for as many maneuvers as the estimators detected.

        Returns that count (the estimators' ``maneuvers_detected`` diagnostics, summed; call
        after :meth:`finish_fits`, whose diagnostics are fresh).
        """
        sup = self.supervisor
        expected = sum(int(values.get("maneuvers_detected", 0))
                       for _, values in sup.diagnostics.values())
        sup.spin_until(lambda: len(sup.maneuvers) >= expected, timeout_s, self.check_alive)
        return expected

    def run(self, timeout_s: float) -> list[FitRecord]:
        """Source to the end, settle, close the nights, fit: return the estimates."""
        deadline = time.monotonic() + timeout_s
        self.wait_for_source(timeout_s)
        self.wait_until_settled(max(5.0, deadline - time.monotonic()))
        return self.finish_fits(max(5.0, deadline - time.monotonic()))

    def stop(self) -> dict[str, int]:
        """Stop every node (SIGINT, then SIGKILL) and the supervisor; return exit codes."""
        with _signals_deferred():
            codes = {name: child.stop() for name, child in self.processes.items()}
            self.supervisor.close()
            for handle in self._logs.values():
                handle.close()
        return codes

    def __enter__(self) -> Pipeline:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def _temporary_log() -> IO[str]:
    import tempfile

    return tempfile.TemporaryFile("w+", encoding="utf-8")  # noqa: SIM115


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
        "pipeline", help="run sensor/bag -> estimator -> propagator as child processes")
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
        print(f"geosync pipeline: {len(sup.maneuvers)} maneuver(s)" + (
            "" if detected == len(sup.maneuvers) else
            f" (WARNING: the estimators detected {detected})"))
        for event in sup.maneuvers:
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
