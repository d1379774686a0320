"""``geosync demo``: run a small real ROS 2 graph and show the messages flowing.

``sim_sensor_node`` simulates the default scenario and publishes its ``AngularObservation``s
over DDS to ``observation_monitor_node`` in another process, which prints them. Issue [5/5]
turns this into the full pipeline (simulated nights -> estimator -> propagator).
"""

from __future__ import annotations

import argparse
import os

from geosync_propagator.graph import NodeProcess, node_command


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``demo`` sub-command to the ``geosync`` parser."""
    parser = subparsers.add_parser("demo", help="run a small live graph and print its traffic")
    parser.add_argument("--count", type=int, default=10, help="observations to show")
    parser.add_argument("--timeout", type=float, default=60.0, help="s, give up after this")
    parser.set_defaults(func=run_demo)


def run_demo(args: argparse.Namespace) -> int:
    """Start sensor and monitor, wait for the monitor to see ``count`` observations."""
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.setdefault("ROS_DOMAIN_ID", str(100 + os.getpid() % 100))
    print(f"geosync demo: ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}, sensor -> monitor over DDS")
    # The default scenario (TDRS 8 from AMOS) at 600 x real time: one observation per 0.2 s.
    sensor_argv = node_command("sim_sensor_node", {"rate": 600.0, "wait_for_subscribers": 1})
    monitor_argv = node_command("observation_monitor_node", {"count": args.count})
    with NodeProcess(sensor_argv, env) as _sensor, NodeProcess(monitor_argv, env) as monitor:
        code = monitor.process.wait(args.timeout)
    print(f"geosync demo: monitor exited with code {code}")
    return code
