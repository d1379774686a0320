"""The ``geosync`` command line: one entry point, sub-commands contributed by each package.

Each geosync package registers its sub-commands under the ``geosync.commands`` entry-point
group (see the packages' ``setup.py``); an entry is a function ``register(subparsers)`` that
adds parsers whose ``func`` attribute runs the command and returns an exit code. This keeps
the dependency direction estimator/sim_sensor -> propagator while giving users one command.
"""

from __future__ import annotations

import argparse
import sys
from importlib.metadata import entry_points

ENTRY_POINT_GROUP = "geosync.commands"


def build_parser() -> argparse.ArgumentParser:
    """Return the top-level parser with every installed package's sub-commands."""
    parser = argparse.ArgumentParser(
        prog="geosync",
        description="geosync: GEO orbit propagation, estimation and simulation (SI units).",
    )
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for entry in sorted(entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name):
        entry.load()(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run ``geosync`` with ``argv`` (default: ``sys.argv[1:]``); return the exit code.

    Invalid input (a ``ValueError`` raised by the core, e.g. an unknown element set or an
    epoch outside the EOP table) is reported on stderr as ``geosync: error: ...`` with exit
    code 2, like argparse's own usage errors.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError) as error:
        print(f"geosync {args.command}: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
