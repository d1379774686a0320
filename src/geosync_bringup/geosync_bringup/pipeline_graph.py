"""The graph of ``geosync pipeline``: its nodes' commands, and the running graph.

:func:`graph_commands` says which nodes run with which arguments; :class:`Pipeline` starts
them, supervises them, waits until the counts settle, accounts, fits and stops.

See :mod:`geosync_bringup.cli_pipeline` for the command, the association and catalogue
set-up and the meaning of the counts (:mod:`.pipeline_accounting`).
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import time
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from geosync_bringup.pipeline_accounting import Account, AssociationAccount
from geosync_bringup.pipeline_outputs import latest_maneuvers, read_catalogue
from geosync_bringup.pipeline_supervisor import FitRecord, PipelineError, Supervisor
from geosync_propagator.graph import NodeProcess, node_command

#: Signals that stop the command (and its nodes) cleanly.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
#: s (wall), the estimators' received counts may stay unchanged this long, short of the
#: source's total, before the missing observations are declared lost.
STALL_S = 30.0


@contextmanager
def _signals_deferred() -> Iterator[None]:
    """Hold stop signals back during the block; a pending one is delivered after it."""
    signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)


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
        # The source's tracklets are detections to identify; their only reader is the
        # association node, so the source can wait for one reader per topic (the estimators
        # are known to be up: Pipeline.start_source). Single observations of a bag beside
        # its tracklets go to the shards directly; one that a shard matched too late for
        # is reported lost (exit 3), not silently missing.
        remaps = [f"{TRACKLETS_TOPIC}:={DETECTIONS_TOPIC}"]
        source["wait_for_subscribers"] = 1
    elif spec.shards > 1:
        # Every shard subscribes to every observation: the source must wait for all of them,
        # or a shard that matches late misses the start of a volatile stream.
        source["wait_for_subscribers"] = spec.shards
    source.update(spec.overrides.get("source", {}))
    commands["source"] = node_command(executable, source, spec.params_file, remaps)
    return commands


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
            # every fit is published, and so is every object the association node initiated
            run = sum(int(v.get("fits_run", 0)) for _, v in reports) + sum(
                int(v.get("initiation_initiated", 0)) for _, v in sup.association.values())
            return fresh and pending == 0 and len(sup.estimates) >= run

        if not sup.spin_until(idle, timeout_s, self.check_alive):
            raise PipelineError(f"the fits did not finish within {timeout_s} s")
        return sup.estimates

    def collect_maneuvers(self, timeout_s: float = 10.0) -> int:
        """Wait (at most ``timeout_s``) for as many burns as the estimators detected.

        Returns that count (the estimators' ``maneuvers_detected`` diagnostics, summed; call
        after :meth:`finish_fits`, whose diagnostics are fresh). A burn counts once however
        many revisions of it were heard (:func:`.pipeline_outputs.latest_maneuvers`).
        """
        sup = self.supervisor
        expected = sum(int(values.get("maneuvers_detected", 0))
                       for _, values in sup.diagnostics.values())
        sup.spin_until(lambda: len(latest_maneuvers(sup.maneuvers)) >= expected, timeout_s,
                       self.check_alive)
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


