"""SIGINT / SIGTERM end a propagator_node promptly, even inside a long prediction.

A real node process over real DDS is sent a request within its limits but long to compute
(200 days of the default full force model with the covariance mapping and site angles);
once it logs that it is computing it, the signal comes. The node must exit with code 0
without finishing the prediction (it is abandoned: ``request_threads``). A node whose exit
waits for its executor's threads (as Python does for a ``ThreadPoolExecutor``) exits only
after the prediction: the bound below fails it.
"""

from __future__ import annotations

import signal

import pytest
from propagator_graph import PropagatorProcess, estimate_msg, site_msg

LONG_SPAN_S = 200 * 86_400.0  # s, the request's integration span
#: s. The long request costs ~100 s of one free core (12 days measured ~6 s in
#: test_propagator_concurrency; the fixed-step cost grows linearly with the span). The exit
#: itself (destroy the node, shut rclpy down, leave the interpreter) took 0.6 s here on the
#: shared machine: 30 s leaves it a 50x slowdown and is less than a third of the prediction
#: on an idle core, so a node that finishes the prediction before exiting cannot pass.
EXIT_S = 30.0


@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_ends_the_node_at_once_during_a_long_prediction(ros_context, tmp_path,
                                                                 signum):
    graph = PropagatorProcess(ros_context, tmp_path / "propagator.log",
                              {"max_span": LONG_SPAN_S + 86_400.0})
    try:
        graph.estimates.publish(estimate_msg())
        graph.sites.publish(site_msg())
        graph.wait_served()
        long = graph.start_long_request(LONG_SPAN_S)
        assert not long.done()
        graph.process._signal(signum)  # noqa: SLF001 - the signal alone, no SIGKILL after it
        assert graph.process.process.wait(EXIT_S) == 0, graph.log_text()
        assert "Traceback" not in graph.log_text(), graph.log_text()
    finally:
        assert graph.stop() == 0
