"""``geosync study estimation --out DIR [--quick]`` (entry point group ``geosync.studies``)."""

from __future__ import annotations

import argparse
from pathlib import Path


def _run(args: argparse.Namespace) -> int:
    from geosync_estimator.studies.estimation import write_study  # matplotlib: lazy

    for path in write_study(args.out, quick=args.quick):
        print(path)
    return 0


def add_study(studies: argparse._SubParsersAction) -> None:
    """Add the ``estimation`` study (paper Sec. IV, Figs. 11-13, Tables 2, 10, 11)."""
    p = studies.add_parser(
        "estimation",
        help="hybrid vs Cartesian batch estimation on simulated AMOS nights (paper Sec. IV)",
        description="Simulate two AMOS nights of the Table 1 orbit (2\" noise), fit the 2x2 "
        "grid {hybrid, cartesian} x {two-body, full STM}, Monte Carlo NEES, Table 2; writes "
        "PNG figures and DIR/summary.md. The full run (50 seeds) takes several minutes.",
    )
    p.add_argument("--out", required=True, type=Path, metavar="DIR",
                   help="output directory (created if missing)")  # fmt: skip
    p.add_argument("--quick", action="store_true", help="4 Monte Carlo seeds, coarse curves")
    p.set_defaults(func=_run)
