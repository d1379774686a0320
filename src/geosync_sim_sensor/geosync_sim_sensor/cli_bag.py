"""``geosync play BAG`` and ``geosync bag-info BAG``: replay and inspect rosbag2 bags.

``play`` runs ``bag_player_node`` as a child process (``ros2 bag play`` is not available from
the pip wheels) and returns its exit code; ``bag-info`` prints the topics (``/tracklets`` too,
if recorded), counts (messages per topic; observations, alone or in tracklets), time span and
the integrity report of :func:`geosync_sim_sensor.core.bag_io.read_bag`, and exits with
code 1 if the bag is damaged.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from geosync_propagator.graph import NodeProcess, node_command
from geosync_sim_sensor.core.bag_io import format_bag_info, read_bag


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``play`` and ``bag-info`` sub-commands to the ``geosync`` parser."""
    play = subparsers.add_parser("play", help="replay a rosbag2 bag into the ROS graph")
    play.add_argument("bag", type=Path, help="bag directory (or .mcap/.db3 file)")
    play.add_argument("--rate", type=float, default=1.0,
                      help="speed factor (default 1; 0 = as fast as possible)")
    play.add_argument("--clock", action="store_true", help="publish /clock with the bag time")
    play.add_argument("--loop", action="store_true", help="play again and again until Ctrl-C")
    play.add_argument("--delay", type=float, default=0.5,
                      help="s, pause before the first message (default 0.5)")
    play.add_argument("--allow-damaged", action="store_true",
                      help="play the intact messages of a damaged bag")
    play.set_defaults(func=run_play)
    info = subparsers.add_parser("bag-info", help="print a bag's topics, span and integrity")
    info.add_argument("bag", type=Path, help="bag directory (or .mcap/.db3 file)")
    info.set_defaults(func=run_bag_info)


def run_play(args: argparse.Namespace) -> int:
    """Run the player node in a child process until it is done or Ctrl-C."""
    if not args.bag.exists():
        raise FileNotFoundError(f"bag {args.bag} does not exist")
    for option, value in (("--rate", args.rate), ("--delay", args.delay)):
        if not (math.isfinite(value) and value >= 0.0):
            raise ValueError(f"{option} must be a finite number >= 0, got {value}")
    parameters = {
        # JSON quoting makes the value a YAML string whatever the path looks like.
        "bag": json.dumps(str(args.bag.resolve())),
        "rate": float(args.rate),
        "publish_clock": bool(args.clock),
        "loop": bool(args.loop),
        "start_delay": float(args.delay),
        "allow_damaged": bool(args.allow_damaged),
    }
    with NodeProcess(node_command("bag_player_node", parameters)) as player:
        try:
            return player.process.wait()
        except KeyboardInterrupt:
            return player.stop()


def run_bag_info(args: argparse.Namespace) -> int:
    """Print the bag summary; exit code 1 if the bag is damaged."""
    contents = read_bag(args.bag)
    print(format_bag_info(contents))
    return 0 if contents.intact else 1
