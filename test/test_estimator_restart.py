"""kill -9 of estimator_node mid-replay, restart on the same state_dir: nothing lost.

Real processes over real DDS and a real bag: a simulated two-night bag of TDRS 8 (two-body
truth, 2 arcsec noise) is replayed by bag_player_node into estimator_node with a
``state_dir``.

Run 1 replays the bag uninterrupted. Run 2 replays it slowly, SIGKILLs the estimator in the
middle of the first night (once its /diagnostics show committed observations), starts it
again on the same state_dir and replays the whole bag again. The restarted node must have
restored what was committed, reject every restored observation as a duplicate (nothing
counted twice), accept the rest, and produce the estimates of run 1.

In both window modes: "silence" (one window, the two nights, closed by close_nights) and
"fixed" (daily periods: the second day's stamps close the first window, day 0 alone, and
close_nights the second, days 0 and 1, fitted from the first's estimate), whose closed
boundary and window bookkeeping must survive the kill too.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
from pathlib import Path

import numpy as np
import pytest
from geosync_bringup.cli_pipeline import GraphSpec, Supervisor, config_file, graph_commands
from pipeline_support import TWOBODY, TWOBODY_SCENARIO

from geosync_propagator.graph import NodeProcess
from geosync_sim_sensor.core.scenario import scenario_from_dict
from geosync_sim_sensor.core.simulator import simulate, write_simulation

#: bag seconds per wall second of the interrupted replay: a night of 8 h takes ~10 s, long
#: enough to see committed observations in a 0.2 s diagnostics period and kill mid-night.
SLOW_RATE = 3000.0
#: estimator parameters and the estimates expected of the bag, per window mode
MODES = {"silence": ({}, 1),
         "fixed": ({"window_mode": json.dumps("fixed"), "close_latency": 0.0}, 2)}
#: s, longest wait for a started estimator's first /diagnostics: its start-up (imports,
#: parameters, state store, discovery) took 7-11 s here at a load average of 12 on 2 cores;
#: the bag player, started only then, waits 30 s (pipeline.yaml) for its subscriber
START_S = 120.0
#: added to the children's environment: SIGABRT makes them print every thread's Python
#: stack (a failed wait does that, so a stalled child's log says where it stood)
CHILD_ENV = {"PYTHONFAULTHANDLER": "1", "RCUTILS_LOGGING_BUFFERED_STREAM": "0"}


class _Graph:
    """estimator_node and bag_player_node processes on one bag, watched by a Supervisor."""

    def __init__(self, context, bag: Path, state_dir: Path, log_dir: Path, mode: str) -> None:
        self.bag, self.state_dir, self.log_dir = bag, state_dir, log_dir
        self.parameters, self.windows = MODES[mode]
        self.supervisor = Supervisor(context, [""])
        self.children: list[tuple[NodeProcess, Path]] = []  # with its log
        self.starts = 0

    def _command(self, role: str, rate: float) -> list[str]:
        spec = GraphSpec(config_file("pipeline.yaml"), bag=self.bag, rate=rate, overrides={
            "estimator": {**TWOBODY, **self.parameters, "diagnostics_period": 0.2,
                          "state_dir": json.dumps(str(self.state_dir))}})
        return graph_commands(spec)[role]

    def start(self, role: str, rate: float = 0.0) -> NodeProcess:
        self.starts += 1
        path = self.log_dir / f"{role}-{self.state_dir.name}-{self.starts}.log"
        log = open(path, "w")  # noqa: SIM115
        child = NodeProcess(self._command(role, rate), {**os.environ, **CHILD_ENV}, stdout=log,
                            stderr=subprocess.STDOUT)  # fmt: skip
        self.children.append((child, path))
        return child

    def start_estimator(self) -> NodeProcess:
        """Start the estimator and wait until its /diagnostics arrive (it is up, and seen).

        Its source is not started yet, so its reports say ``received`` 0: one still queued
        from a killed predecessor (which had received observations) is not taken for it.
        """
        self.supervisor.diagnostics.clear()
        estimator = self.start("estimator")
        self.wait(lambda: self.values().get("received") == "0", START_S, "estimator silent")
        return estimator

    def values(self) -> dict[str, str]:
        entry = self.supervisor.diagnostics.get("/estimator")
        return entry[1] if entry else {}

    def wait(self, done, timeout_s: float, what: str) -> None:
        if not self.supervisor.spin_until(done, timeout_s):
            pytest.fail(f"{what}: {self.values()}\n{self._report()}")

    def _report(self) -> str:
        """What the supervisor's participant discovered, and every child's stacks and log."""
        node = self.supervisor.node
        lines = [f"graph seen by the supervisor: {node.get_node_names_and_namespaces()}; "
                 f"/observations {node.count_publishers('/observations')} publishers, "
                 f"{node.count_subscribers('/observations')} subscribers; /diagnostics "
                 f"{node.count_publishers('/diagnostics')} publishers"]
        for child, path in self.children:
            if child.process.poll() is None:
                os.killpg(child.pid, signal.SIGABRT)
                child.process.wait(30.0)
            lines.append(f"--- {path.name} (exit {child.process.returncode}):\n"
                         f"{path.read_text()[-6000:]}")
        return "\n".join(lines)

    def fit(self, count: int) -> list:
        """Wait until ``count`` observations were received, close the nights, get the fits.

        The estimates are returned in the order of their epochs.
        """
        self.wait(lambda: self.values().get("received") == str(count), 60.0, "not received")
        self.supervisor.close_nights()
        self.wait(lambda: len(self.supervisor.estimates) == self.windows, 120.0,
                  "estimates missing")  # fmt: skip
        return sorted((r.message for r in self.supervisor.estimates),
                      key=lambda m: (m.header.stamp.sec, m.header.stamp.nanosec))

    def close(self) -> None:
        for child, _ in self.children:
            child.stop()
        self.supervisor.close()


def _kill(child: NodeProcess) -> None:
    os.killpg(child.process.pid, signal.SIGKILL)
    child.process.wait(10.0)


def _state(msg) -> np.ndarray:
    c = msg.cartesian
    return np.array([c.position.x, c.position.y, c.position.z,
                     c.velocity.x, c.velocity.y, c.velocity.z])  # fmt: skip


@pytest.mark.slow
@pytest.mark.parametrize("mode", list(MODES))
def test_a_killed_estimator_restarts_without_loss_and_fits_the_same(tmp_path, ros_context,
                                                                    mode):
    sim = simulate(scenario_from_dict(TWOBODY_SCENARIO))
    write_simulation(sim, tmp_path)
    bag, total = tmp_path / "bag", len(sim.observations)

    # --- run 1: uninterrupted --------------------------------------------------------------
    graph = _Graph(ros_context, bag, tmp_path / "state1", tmp_path, mode)
    try:
        graph.start_estimator()
        graph.start("source")
        references = graph.fit(total)
        first = graph.values()
        assert first["accepted"] == str(total) and first["rejected"] == "0", first
    finally:
        graph.close()
    assert all(r.converged for r in references), [r.message for r in references]

    # --- run 2: kill -9 in the middle of the first night, restart, replay again ------------
    graph = _Graph(ros_context, bag, tmp_path / "state2", tmp_path, mode)
    try:
        estimator = graph.start_estimator()
        player = graph.start("source", rate=SLOW_RATE)
        graph.wait(lambda: int(graph.values().get("accepted", 0)) >= 10, 60.0, "no commit")
        _kill(estimator)
        player.stop()
        graph.start_estimator()
        restored = int(graph.values()["restored"])
        graph.start("source")  # the whole bag again, as fast as possible
        estimates = graph.fit(total)
        values = graph.values()
    finally:
        graph.close()
    print(f"killed after {restored} of {total} observations were committed; restarted node: "
          f"{values['accepted']} accepted, {values['rejected.duplicate']} duplicates")
    # committed before the kill (>= the 10 reported), and the kill was mid-replay
    assert 10 <= restored < total // 2
    # every restored observation came again and was refused as a duplicate; the others
    # were accepted: the union is run 1's set, nothing lost, nothing counted twice
    assert values["rejected.duplicate"] == values["rejected"] == str(restored)
    assert int(values["accepted"]) + restored == int(first["accepted"]) == total
    assert values["callback_errors"] == values["worker_errors"] == "0"

    # Same observations, in the same order (sorted by epoch), same start (the IOD: no prior
    # exists yet), same deterministic arithmetic in the same binary: the estimates can differ
    # only by a different BLAS reduction order. That perturbs each normal-matrix entry by at
    # most n_obs * eps relative (n_obs = 2 * observations summed), so the last correction
    # |dx| by cond * n_obs * eps relative; with |dx| < 1 km on the last iteration (the fit
    # starts within ~100 km of the truth and converges quadratically) and cond < 1e6 this is
    # < 1e3 m * 1e6 * 400 * 2.2e-16 = 9e-5 m, and the state sum x + dx adds eps * |x| =
    # 9e-9 m: well inside 1 mm (and 1e-6 m/s, velocity ~ position * n, n = 7.3e-5 rad/s).
    # Fixed mode's second window starts from (and is weighted towards) the first estimate:
    # its inputs then differ by that 9e-5 m at most, which moves the least-squares solution
    # (a weighted mean of a priori and data, weights <= 1) by no more, plus its own 9e-5 m.
    assert len(estimates) == len(references)
    for estimate, reference in zip(estimates, references, strict=True):
        assert estimate.converged and estimate.observations_used == reference.observations_used
        assert reference.condition_number < 1e6, reference.condition_number
        difference = _state(estimate) - _state(reference)
        print(f"condition number {reference.condition_number:.3g}; restarted vs "
              f"uninterrupted: |dr| {np.linalg.norm(difference[:3]):.3g} m, "
              f"|dv| {np.linalg.norm(difference[3:]):.3g} m/s")
        assert np.linalg.norm(difference[:3]) < 1e-3
        assert np.linalg.norm(difference[3:]) < 1e-6
        assert reference.header.stamp == estimate.header.stamp

