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

``ros2 launch`` is not available from the pip wheels; ``launch/pipeline.launch.py`` starts
the same graph in a full ROS 2 install (without the supervision).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import subprocess
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from geosync_propagator.graph import NodeProcess, node_command

PACKAGE = "geosync_sim_sensor"
ESTIMATOR_STATUS_SUFFIX = ": orbit estimation"


class PipelineError(ValueError):
    """The graph could not run (a node refused its parameters, died, or timed out)."""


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
                      "sensor_sites:=/sensor_sites", "orbit_estimates:=/orbit_estimates"]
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
    source.update(spec.overrides.get("source", {}))
    commands["source"] = node_command(executable, source, spec.params_file)
    return commands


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

        self.node = rclpy.create_node("geosync_supervisor", context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.estimates: list[FitRecord] = []
        #: latest estimator diagnostics by estimator name: (wall time, {key: value})
        self.diagnostics: dict[str, tuple[float, dict[str, str]]] = {}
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
            if status.name.endswith(ESTIMATOR_STATUS_SUFFIX):
                name = status.name[:-len(ESTIMATOR_STATUS_SUFFIX)]
                self.diagnostics[name] = (time.monotonic(),
                                          {kv.key: kv.value for kv in status.values})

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

    def received_total(self) -> int:
        """Observations every estimator has handled (accepted + rejected + other shard)."""
        total = 0
        for _, values in self.diagnostics.values():
            total += sum(int(values.get(k, 0)) for k in ("accepted", "rejected",
                                                         "skipped_other_shard"))
        return total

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
    """

    def __init__(self, spec: GraphSpec, context: Any, log_dir: Path | None = None,
                 env: Mapping[str, str] | None = None) -> None:
        self.spec = spec
        self.commands = graph_commands(spec)
        self.namespaces = estimator_namespaces(spec.shards)
        self.supervisor = Supervisor(context, self.namespaces)
        self.processes: dict[str, NodeProcess] = {}
        self._logs: dict[str, IO[str]] = {}
        self.log_dir = log_dir
        if log_dir is not None:
            log_dir.mkdir(parents=True, exist_ok=True)
        for name, argv in self.commands.items():
            self._logs[name] = (open(log_dir / f"{name}.log", "w+", encoding="utf-8")  # noqa: SIM115
                                if log_dir is not None else _temporary_log())
            self.processes[name] = NodeProcess(argv, env, stdout=self._logs[name],
                                               stderr=subprocess.STDOUT)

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
        """Wait until the source has published everything and exited with code 0."""
        source = self.processes["source"].process
        if not self.supervisor.spin_until(lambda: source.poll() is not None, timeout_s,
                                          self.check_alive):
            raise PipelineError(f"the source did not finish within {timeout_s} s")
        if source.returncode != 0:
            raise PipelineError(f"the source exited with code {source.returncode}:\n"
                                f"{self.log_tail('source')}")

    def wait_until_settled(self, timeout_s: float) -> int:
        """Wait until every estimator reported and their counters stopped changing.

        Returns the number of observations handled. Stable = the same total in two
        diagnostics rounds; a deep queue still being taken keeps changing it.
        """
        sup = self.supervisor
        history: list[int] = []
        marks = {"last": 0.0}

        def settled() -> bool:
            if len(sup.diagnostics) < len(self.namespaces):
                return False
            newest = min(t for t, _ in sup.diagnostics.values())
            if newest > marks["last"]:
                marks["last"] = max(t for t, _ in sup.diagnostics.values())
                history.append(sup.received_total())
            return len(history) >= 3 and history[-1] == history[-2] == history[-3]

        if not sup.spin_until(settled, timeout_s, self.check_alive):
            raise PipelineError(f"the estimator(s) did not settle within {timeout_s} s")
        return history[-1]

    def finish_fits(self, timeout_s: float) -> list[FitRecord]:
        """Close every open night, wait for the queued fits; return every estimate received."""
        sup = self.supervisor
        sup.close_nights()
        closed_at = time.monotonic()

        def idle() -> bool:
            reports = list(sup.diagnostics.values())
            if len(reports) < len(self.namespaces):
                return False
            fresh = all(t > closed_at for t, _ in reports)
            pending = sum(int(v.get("fits_pending", 0)) for _, v in reports)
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
    """Return an initialised rclpy context (after applying ``env_defaults`` to os.environ)."""
    for key, value in (env_defaults or {}).items():
        os.environ.setdefault(key, value)
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context, args=[])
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
    """Run the graph to the end of its input; print and optionally write the estimates."""
    spec = _spec(args)
    graph_commands(spec)  # refuse bad arguments before anything starts
    from rclpy.executors import ExternalShutdownException

    context = ros_context({"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"})
    started = time.monotonic()
    source = f"bag {spec.bag}" if spec.bag else f"scenario {spec.scenario or '(parameters)'}"
    print(f"geosync pipeline: {source} -> {spec.shards} estimator(s) -> propagator; "
          f"parameters {spec.params_file}; ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', 0)}")
    try:
        with Pipeline(spec, context, args.out / "logs" if args.out else None) as pipeline:
            try:
                records = pipeline.run(args.timeout)
            except (KeyboardInterrupt, ExternalShutdownException):
                print("geosync pipeline: interrupted; stopping the nodes", file=sys.stderr)
                return 130
            except PipelineError as error:
                print(f"geosync pipeline: error: {error}", file=sys.stderr)
                return 2
            for record in records:
                print(f"  {describe(record.message)}")
            print(f"geosync pipeline: {len(records)} estimate(s) in "
                  f"{time.monotonic() - started:.1f} s")
            if args.out:
                print(f"  wrote {write_estimates(args.out / 'estimates.csv', records)}")
            if args.keep_running:
                print("geosync pipeline: serving predict_ephemeris; Ctrl-C stops")
                try:
                    pipeline.supervisor.spin_until(lambda: False, math.inf,
                                                   lambda: pipeline.check_alive(True))
                except (KeyboardInterrupt, ExternalShutdownException):
                    pass
                except PipelineError as error:
                    print(f"geosync pipeline: error: {error}", file=sys.stderr)
                    return 2
    finally:
        shutdown(context)
    return 0
