"""An estimator node process for the restart tests: started, SIGKILLed and started again.

``peer``: a ``test_estimator_maneuvers.Peer`` (its executor spun here).
"""

from __future__ import annotations

import json
import os
import signal

from geosync_propagator.graph import NodeProcess, node_command


def start_estimator(peer, parameters: dict, timeout_s: float
                    ) -> tuple[list[str], NodeProcess]:  # fmt: skip
    """Start ``estimator_node`` with ``parameters``; return its command and process.

    Returns once ``peer``'s observations have a reader; the process is stopped if that does
    not come within ``timeout_s``. String values are passed as JSON (a path stays a string).
    """
    command = node_command("estimator_node", {
        k: json.dumps(v) if isinstance(v, str) else v for k, v in parameters.items()})
    return command, _matched(peer, NodeProcess(command), timeout_s,
                             lambda: peer.observations.get_subscription_count() > 0)


def _matched(peer, process: NodeProcess, timeout_s: float, done) -> NodeProcess:
    """``process`` once ``done()`` (spinning ``peer``), else stopped and the error raised."""
    try:
        peer.spin_until(done, timeout_s)
    except BaseException:
        process.stop()
        raise
    return process


def kill_and_restart(peer, estimator: NodeProcess, command: list[str],
                     timeout_s: float) -> NodeProcess:
    """SIGKILL ``estimator`` (its process group), start ``command`` again, return the new one.

    Returns once the peer sees the new node's observation reader (the killed one may still
    count as matched) and a /diagnostics report of it; the new process is stopped if that
    does not come within ``timeout_s``.
    """
    old = {bytes(i.endpoint_gid) for i in peer.readers()}
    os.killpg(estimator.pid, signal.SIGKILL)
    estimator.process.wait(10.0)
    restarted = _matched(peer, NodeProcess(command), timeout_s,
                         lambda: bool({bytes(i.endpoint_gid) for i in peer.readers()} - old))
    peer.diagnostics.clear()  # a report of the new node
    _matched(peer, restarted, timeout_s, lambda: "restored" in peer.values())
    peer.executor.spin_once(timeout_sec=1.0)  # matching completes with the discovery
    return restarted
