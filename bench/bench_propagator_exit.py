"""How long a propagator_node takes to exit on SIGINT/SIGTERM, idle or inside a prediction.

A real ``propagator_node`` process (default full force model) is fed the Table 1 estimate of
TDRS 8 and the AMOS site over real DDS; with ``--busy`` it is first asked for a 7-point
ephemeris 29 days after the estimate (with covariances and site angles: ~20 s of one core),
and the signal comes once the node logs that it is computing it. Printed: the exit code,
the wall time from the signal to the exit, the node's CPU time (whole life, from
``getrusage`` of the reaped child), and the ratio to the baseline: the exit of the node
before its predictions ran on abandonable daemon threads (``request_threads``), which waited
for the prediction: 21.4 s at a load average of 2, 57.0 s at 9 (the same command).

Usage (a ROS domain of your own)::

    ROS_DOMAIN_ID=155 .venv/bin/python bench/bench_propagator_exit.py [--busy] [--signal SIGTERM]

Measured on the shared 2-core machine (load average 9-10): idle 0.77-0.88 s, busy
0.71-0.88 s (the node's CPU 2.5 s in all, start-up included); before: busy 57.0 s (CPU
22.8 s).
"""

from __future__ import annotations

import argparse
import os
import resource
import signal
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src/geosync_propagator/test"))

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("FASTDDS_BUILTIN_TRANSPORTS", "UDPv4")

import rclpy  # noqa: E402
from propagator_graph import (  # noqa: E402
    AMOS,
    EPOCH0,
    PropagatorProcess,
    estimate_msg,
    site_msg,
    spin_until,
)
from rclpy.context import Context  # noqa: E402

BASELINE_S = 21.4  # s, busy exit before the fix at a load average of 2 (module docstring)
SPAN_S = 29 * 86_400.0  # s, the busy request's integration span (max_span is 30 days)


def main() -> int:
    """Start the node, optionally make it busy, signal it; print the exit figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--busy", action="store_true", help="signal during a long prediction")
    parser.add_argument("--signal", default="SIGINT", choices=["SIGINT", "SIGTERM"])
    args = parser.parse_args()
    if "ROS_DOMAIN_ID" not in os.environ:
        parser.error("set ROS_DOMAIN_ID to a domain nobody else uses")
    context = Context()
    rclpy.init(context=context)
    with tempfile.TemporaryDirectory(prefix="geosync-exit-") as tmp:
        graph = PropagatorProcess(context, Path(tmp) / "propagator.log")
        graph.estimates.publish(estimate_msg())
        graph.sites.publish(site_msg())
        graph.wait_served()
        if args.busy:
            far = EPOCH0 + SPAN_S
            graph.client.call_async(graph.request(start=far - 3_600.0, stop=far, step=600.0,
                                                  site_id=AMOS.name))  # fmt: skip
            if not spin_until(graph.executor,
                              lambda: f"{int(SPAN_S)} s integrated" in graph.log_text(), 120.0):
                print(graph.log_text())
                return 1
        start = time.monotonic()
        graph.process._signal(getattr(signal, args.signal))  # noqa: SLF001 - no SIGKILL after
        code = graph.process.process.wait(600.0)
        wall = time.monotonic() - start
        usage = resource.getrusage(resource.RUSAGE_CHILDREN)
        graph.stop()
    rclpy.try_shutdown(context=context)
    print(f"{'busy' if args.busy else 'idle'} node, {args.signal}: exit code {code} after "
          f"{wall:.2f} s wall; node CPU {usage.ru_utime + usage.ru_stime:.2f} s (whole life); "
          f"ratio to the busy baseline {BASELINE_S} s: {wall / BASELINE_S:.3f}")
    return 0 if code == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
