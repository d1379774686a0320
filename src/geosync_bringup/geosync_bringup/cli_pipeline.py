"""``geosync pipeline``: sensor (or bag) -> estimator -> propagator as child processes.

``geosync pipeline [--params FILE.yaml] [--bag DIR | --scenario FILE.yaml] [--rate R]
[--out DIR] [--shards N] [--keep-running]`` starts the source (``sim_sensor_node``, or
``bag_player_node`` with ``--bag``), ``estimator_node`` (``--shards`` of them) and
``propagator_node``, each with the same parameters file (default ``config/pipeline.yaml``:
one section per node), and supervises them from a small rclpy node in this process
(:class:`Supervisor`). When the source has published everything and exited, and the
estimators' ``/diagnostics`` counters have settled, it calls every estimator's
``close_nights`` so the last night is fitted too, waits for the fits, prints them and, with
``--out``, writes ``DIR/estimates.csv`` and the nodes' logs ``DIR/logs/<node>.log``. With
``--keep-running`` the estimator(s) and the propagator then stay up (``predict_ephemeris``
served) until Ctrl-C.

Several estimator shards run in namespaces ``/shard<k>`` with their topics remapped back to
the shared ones, so each has its own ``close_nights`` service and diagnostics name while the
``/**/estimator`` section of the parameters file still applies.

Counting end to end: the source reports on ``/diagnostics`` how many observations it had to
publish and published (``observations_total``, ``observations_published`` of
:mod:`geosync_sim_sensor.timed_playback`: single ``AngularObservation`` messages and the
observations inside ``Tracklet`` messages alike, so a bag of singles, of tracklets or of both
is counted exactly), every estimator how many it received (alone or in tracklets); after the
source has exited the supervisor waits until every shard received every observation (each
shard sees all of them and skips the other shards' objects), or until the counts stop moving
for ``STALL_S``. Exit codes of the command:

* 0 — every observation received by every estimator, and every object fitted has a
  converged latest estimate;
* 2 — the graph could not run (bad arguments, a node refused its parameters, died or timed
  out);
* :data:`EXIT_LOST` (3) — observations lost: a shard received fewer (or more) than the source
  had to publish, or the source's readers did not acknowledge everything;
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
import csv
import json
import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from geosync_propagator.graph import NodeProcess, node_command

PACKAGE = "geosync_bringup"
ESTIMATOR_STATUS_SUFFIX = ": orbit estimation"
EXIT_ERROR = 2
EXIT_LOST = 3
EXIT_NO_ESTIMATE = 4
#: Signals that stop the command (and its nodes) cleanly.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
#: s (wall), the estimators' received counts may stay unchanged this long, short of the
#: source's total, before the missing observations are declared lost.
STALL_S = 30.0
#: Estimator diagnostics whose sum is the observations received, where the estimator does
#: not report ``received`` itself (every observation lands in exactly one of them).
RECEIVED_PARTS = ("accepted", "rejected", "skipped_other_shard", "held_for_unknown_site",
                  "unidentified")


class PipelineError(ValueError):
    """The graph could not run (a node refused its parameters, died, or timed out)."""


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
    #: extra ``-p`` parameters per role ("source", "estimator", "propagator")
    overrides: dict[str, dict[str, object]] = field(default_factory=dict)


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
    if spec.shards > 1:
        # Every shard subscribes to every observation: the source must wait for all of them,
        # or a shard that matches late misses the start of a volatile stream.
        source["wait_for_subscribers"] = spec.shards
    source.update(spec.overrides.get("source", {}))
    commands["source"] = node_command(executable, source, spec.params_file)
    return commands


@dataclass
class Account:
    """End-to-end count of one run's observations (``Pipeline.account``)."""

    total: int  #: observations the source had to publish (the bag's, the scenario's)
    published: int  #: observations it published
    acknowledged: bool  #: every reader acknowledged every published message
    received: dict[str, int]  #: observations each estimator received, by name

    @property
    def lost(self) -> bool:
        """True if any estimator did not receive exactly ``total`` observations."""
        return not self.acknowledged or any(n != self.total for n in self.received.values())

    def describe(self) -> str:
        """One line: the counts, and LOST with the shortfall if observations were lost."""
        received = ", ".join(f"{name or '/estimator'} {n}"
                             for name, n in sorted(self.received.items()))
        line = (f"observations: {self.total} to publish, {self.published} published, "
                f"received by {received}")
        if not self.lost:
            return line + "; none lost"
        missing = max((self.total - n for n in self.received.values()), default=self.total)
        return line + (f"; LOST {missing}" if missing else "; MISMATCH") + (
            "" if self.acknowledged else " (the source's readers did not acknowledge "
                                         "everything)")


def unconverged_objects(records: list[FitRecord]) -> list[str]:
    """Objects whose latest estimate (per state space) did not converge, sorted."""
    latest: dict[tuple[str, str], Any] = {}
    for record in records:
        latest[(record.message.object_id, record.message.method)] = record.message
    return sorted({key[0] for key, msg in latest.items() if not msg.converged})


@dataclass
class FitRecord:
    """One ``OrbitEstimate`` as received, with the wall time it arrived."""

    message: Any
    received: float


class Supervisor:
    """An rclpy node in this process that watches the graph and talks to its services.

    Subscribes to ``orbit_estimates`` (latched) and ``/diagnostics``; clients of every
    estimator's ``close_nights`` and of ``predict_ephemeris``. ``context`` is an initialised
    rclpy context.
    """

    def __init__(self, context: Any, namespaces: list[str]) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from std_srvs.srv import Trigger

        from geosync_msgs.msg import OrbitEstimate
        from geosync_msgs.srv import PredictEphemeris
        from geosync_propagator.propagator_node import PREDICT_SERVICE
        from geosync_propagator.ros_common import LATCHED_QOS, ORBIT_ESTIMATES_TOPIC
        from geosync_sim_sensor.timed_playback import PLAYBACK_STATUS_SUFFIX

        self.node = rclpy.create_node("geosync_supervisor", context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.estimates: list[FitRecord] = []
        #: latest estimator diagnostics by estimator name: (wall time, {key: value})
        self.diagnostics: dict[str, tuple[float, dict[str, str]]] = {}
        #: latest playback report by source node name: (wall time, {key: value})
        self.playback: dict[str, tuple[float, dict[str, str]]] = {}
        self._playback_suffix = PLAYBACK_STATUS_SUFFIX
        self.node.create_subscription(OrbitEstimate, ORBIT_ESTIMATES_TOPIC, self._on_estimate,
                                      LATCHED_QOS)
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics,
                                      10)
        self.close_clients = {ns: self.node.create_client(Trigger, f"{ns}/close_nights"
                                                          if ns else "close_nights")
                              for ns in namespaces}
        self.predict_client = self.node.create_client(PredictEphemeris, PREDICT_SERVICE)
        self._trigger = Trigger
        self._predict_type = PredictEphemeris

    def _on_estimate(self, msg: Any) -> None:
        self.estimates.append(FitRecord(msg, time.monotonic()))

    def _on_diagnostics(self, msg: Any) -> None:
        for status in msg.status:
            for suffix, reports in ((ESTIMATOR_STATUS_SUFFIX, self.diagnostics),
                                    (self._playback_suffix, self.playback)):
                if status.name.endswith(suffix):
                    reports[status.name[:-len(suffix)]] = (
                        time.monotonic(), {kv.key: kv.value for kv in status.values})

    def spin_until(self, done: Callable[[], bool], timeout_s: float,
                   check: Callable[[], None] = lambda: None) -> bool:
        """Spin until ``done()`` or the deadline; ``check()`` may raise to abort."""
        deadline = time.monotonic() + timeout_s
        while not done():
            if time.monotonic() > deadline:
                return False
            check()
            self.executor.spin_once(timeout_sec=0.05)
        return True

    def received(self) -> dict[str, int]:
        """Observations each estimator received (its ``received``, else ``RECEIVED_PARTS``)."""
        return {name: int(values["received"]) if "received" in values
                else sum(int(values.get(k, 0)) for k in RECEIVED_PARTS)
                for name, (_, values) in self.diagnostics.items()}

    def call(self, client: Any, request: Any, timeout_s: float) -> tuple[Any, float]:
        """Call a service; return (response, latency in s) or raise PipelineError."""
        if not client.wait_for_service(timeout_sec=timeout_s):
            raise PipelineError(f"service {client.srv_name} is not available")
        started = time.perf_counter()
        future = client.call_async(request)
        if not self.spin_until(future.done, timeout_s):
            raise PipelineError(f"service {client.srv_name} did not answer in {timeout_s} s")
        return future.result(), time.perf_counter() - started

    def close_nights(self, timeout_s: float = 30.0) -> list[str]:
        """Call ``close_nights`` on every estimator; return their messages."""
        messages = []
        for client in self.close_clients.values():
            response, _ = self.call(client, self._trigger.Request(), timeout_s)
            if not response.success:
                raise PipelineError(f"{client.srv_name}: {response.message}")
            messages.append(response.message)
        return messages

    def predict(self, object_id: str, start: Any, stop: Any, step_s: float,
                site_id: str = "", timeout_s: float = 120.0) -> tuple[Any, float]:
        """Call ``predict_ephemeris``; return (response, latency in s)."""
        request = self._predict_type.Request(object_id=object_id, site_id=site_id,
                                             start=start, stop=stop, step=float(step_s))
        return self.call(self.predict_client, request, timeout_s)

    def close(self) -> None:
        """Destroy the node and its executor."""
        self.executor.shutdown()
        self.node.destroy_node()


class Pipeline:
    """The running graph: one child process per node plus a :class:`Supervisor`.

    ``log_dir`` receives ``<name>.log`` per node (stdout and stderr); without it the nodes'
    output is discarded except for the last words of a node that fails (kept in memory).
    ``prefixes`` places nodes elsewhere: node name -> argv prefix put before its command
    (e.g. ``["ip", "netns", "exec", "hostB"]``); the prefix must execute the node in place
    (same pid) so that stopping and ``PR_SET_PDEATHSIG`` still reach it.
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
        self.supervisor = Supervisor(context, self.namespaces)
        self.processes: dict[str, NodeProcess] = {}
        self._logs: dict[str, IO[str]] = {}
        self.log_dir = log_dir
        if log_dir is not None:
            log_dir.mkdir(parents=True, exist_ok=True)
        try:
            for name, argv in self.commands.items():
                self._logs[name] = (open(log_dir / f"{name}.log", "w+", encoding="utf-8")  # noqa: SIM115
                                    if log_dir is not None else _temporary_log())
                self.processes[name] = NodeProcess(argv, env, stdout=self._logs[name],
                                                   stderr=subprocess.STDOUT)
        except BaseException:  # a failed start (or a stop signal) leaves no child behind
            self.stop()
            raise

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

        Gives up early once the received counts (all estimators reporting) have not changed
        for ``stall_s``: what is missing then is lost (:meth:`account`). Returns the fewest
        observations an estimator received.
        """
        sup = self.supervisor
        total = self.source_totals()[1]
        marks: dict[str, Any] = {"counts": None, "since": time.monotonic()}

        def settled() -> bool:
            if len(sup.diagnostics) < len(self.namespaces):
                return False
            counts = sup.received()
            if all(n == total for n in counts.values()):
                return True
            if counts != marks["counts"]:
                marks.update(counts=counts, since=time.monotonic())
            return time.monotonic() - marks["since"] > stall_s

        if not sup.spin_until(settled, timeout_s, self.check_alive):
            raise PipelineError(f"the estimator(s) did not receive the observations within "
                                f"{timeout_s} s: {sup.received()} of {total} published")
        return min(sup.received().values())

    def account(self) -> Account:
        """Observations to publish, published and received per estimator (source exited)."""
        total, published, acknowledged = self.source_totals()
        return Account(total, published, acknowledged, self.supervisor.received())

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


# ---- output --------------------------------------------------------------------------------
ESTIMATE_COLUMNS = ["object_id", "epoch_utc", "window_start_utc", "converged", "status",
                    "observations_used", "observations_rejected", "iterations",
                    "residual_rms_arcsec", "x", "y", "z", "vx", "vy", "vz",
                    "sigma_x", "sigma_y", "sigma_z", "message"]
ARCSEC = math.pi / (180.0 * 3600.0)


def estimate_row(msg: Any) -> list[object]:
    """One ``estimates.csv`` row (SI units, GCRF; sigmas from the covariance diagonal)."""
    from geosync_propagator.conversions import epoch_from_stamp

    c = msg.cartesian
    cov = list(msg.covariance_cartesian)
    sigmas = ([math.sqrt(cov[7 * k]) if cov[7 * k] >= 0.0 else float("nan") for k in range(3)]
              if len(cov) == 36 else [float("nan")] * 3)
    return [msg.object_id, epoch_from_stamp(msg.header.stamp).utc_iso(3),
            epoch_from_stamp(msg.window_start).utc_iso(3), msg.converged, msg.status,
            msg.observations_used, msg.observations_rejected, msg.iterations,
            msg.residual_rms / ARCSEC, c.position.x, c.position.y, c.position.z,
            c.velocity.x, c.velocity.y, c.velocity.z, *sigmas, msg.message]


def write_estimates(path: Path, records: list[FitRecord]) -> Path:
    """Write every estimate received to ``path`` (CSV, ``ESTIMATE_COLUMNS``)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(ESTIMATE_COLUMNS)
        for record in records:
            writer.writerow(estimate_row(record.message))
    return path


def describe(msg: Any) -> str:
    """One line about an estimate."""
    from geosync_propagator.conversions import epoch_from_stamp

    state = "converged" if msg.converged else f"NOT converged (status {msg.status})"
    return (f"{msg.object_id}: {state}, epoch {epoch_from_stamp(msg.header.stamp).utc_iso(0)}, "
            f"{msg.observations_used} obs used, {msg.observations_rejected} rejected, "
            f"{msg.iterations} iterations, rms {msg.residual_rms / ARCSEC:.3f} arcsec")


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
                        help="write DIR/estimates.csv and DIR/logs/<node>.log")
    parser.add_argument("--shards", type=int, default=1, help="estimator shards (default 1)")
    parser.add_argument("--timeout", type=float, default=1800.0,
                        help="s, give up after this (default 1800)")
    parser.add_argument("--keep-running", action="store_true",
                        help="keep estimator and propagator up after the fits (Ctrl-C stops)")
    parser.set_defaults(func=run_pipeline)


def _spec(args: argparse.Namespace) -> GraphSpec:
    params = args.params if args.params is not None else config_file("pipeline.yaml")
    for name, path in (("--params", params), ("--bag", args.bag), ("--scenario", args.scenario)):
        if path is not None and not path.exists():
            raise FileNotFoundError(f"{name} {path} does not exist")
    return GraphSpec(params.resolve(), args.bag.resolve() if args.bag else None,
                     args.scenario.resolve() if args.scenario else None, args.rate, args.shards)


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
        for record in records:
            print(f"  {describe(record.message)}")
        print(f"geosync pipeline: {len(records)} estimate(s) in "
              f"{time.monotonic() - started:.1f} s; {account.describe()}", flush=True)
        if args.out:
            print(f"  wrote {write_estimates(args.out / 'estimates.csv', records)}")
        code = _verdict(account, records)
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


def _verdict(account: Account, records: list[FitRecord]) -> int:
    """Exit code of a finished run, the reason printed (module docstring)."""
    if account.lost:
        print(f"geosync pipeline: error: observations were lost ({account.describe()})",
              file=sys.stderr)
        return EXIT_LOST
    if not records:
        print("geosync pipeline: error: no estimate (no object was observed on enough "
              "nights for a window?)", file=sys.stderr)
        return EXIT_NO_ESTIMATE
    failed = unconverged_objects(records)
    if failed:
        print(f"geosync pipeline: error: no converged estimate for {len(failed)} object(s): "
              f"{', '.join(failed)}", file=sys.stderr)
        return EXIT_NO_ESTIMATE
    return 0
