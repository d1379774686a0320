"""``geosync convert`` and ``geosync propagate``: element conversions and propagation.

Registered under the top-level ``geosync`` command through ``register(subparsers)``;
``main(argv)`` runs the two sub-commands stand-alone (used by the tests).
"""

from __future__ import annotations

import argparse
import csv
import json
import re
import sys
from collections.abc import Sequence

import numpy as np

from geosync_propagator.core.constants import GM_DEFAULT, MU_PAPER
from geosync_propagator.core.dynamics import MODEL_NAMES, SiderealClock, make_model
from geosync_propagator.core.elements import COMPONENTS, SETS, convert
from geosync_propagator.core.integrators import INTEGRATORS, propagate

MU_CHOICES = {"egm96": GM_DEFAULT, "paper": MU_PAPER}
# argparse before Python 3.13 takes "-6.6e-06" for an option; accept exponents in --values
_NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")


def _epoch_and_g(text: str):
    from geosync_propagator.core.frames import greenwich_sidereal_angle
    from geosync_propagator.core.timescales import Epoch

    epoch = Epoch.from_utc_iso(text)
    return epoch, greenwich_sidereal_angle(epoch)


def _add_state_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--epoch", required=True, help="UTC ISO 8601, e.g. 2005-07-02T00:00:00Z")
    p.add_argument("--from", dest="from_set", required=True, choices=SETS,
                   help="element set of --values")  # fmt: skip
    p.add_argument("--values", required=True, type=float, nargs=6, metavar="V",
                   help="six values in SI units and radians (see `convert` keys)")  # fmt: skip


def _cmd_convert(args: argparse.Namespace) -> int:
    _, g = _epoch_and_g(args.epoch)
    mu = MU_CHOICES[args.mu]
    out: dict[str, object] = {"epoch": args.epoch, "set": args.to_set, "mu": mu}
    values = convert(args.values, args.from_set, args.to_set, g=g, mu=mu)
    out.update(zip(COMPONENTS[args.to_set], values.tolist(), strict=True))
    print(json.dumps(out))
    return 0


def _cmd_propagate(args: argparse.Namespace) -> int:
    from geosync_propagator.core.forces import ForceModel

    epoch, g = _epoch_and_g(args.epoch)
    force = ForceModel.from_spec(epoch, args.forces, mass=args.mass, area=args.area,
                                 cr=args.cr)  # fmt: skip
    x0 = convert(args.values, args.from_set, "cartesian", g=g, mu=force.mu)
    output_step = args.output_step if args.output_step is not None else args.step
    times = np.arange(0.0, args.span + 0.5 * output_step, output_step)
    model = make_model(args.model, SiderealClock(g), force.mu)
    states = propagate(model, force, x0, times, integrator=args.integrator, step=args.step)
    with open(args.out, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["t", "x", "y", "z", "vx", "vy", "vz"])
        for t, row in zip(times.tolist(), states.tolist(), strict=True):
            writer.writerow([repr(t)] + [repr(v) for v in row])
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``convert`` and ``propagate`` sub-commands to a ``geosync`` parser."""
    p = subparsers.add_parser("convert", help="convert a state between element sets")
    p._negative_number_matcher = _NEGATIVE_NUMBER
    _add_state_arguments(p)
    p.add_argument("--to", dest="to_set", required=True, choices=SETS)
    p.add_argument("--mu", choices=sorted(MU_CHOICES), default="egm96",
                   help="GM for the conversion: egm96 (default) or the paper's value")  # fmt: skip
    p.set_defaults(func=_cmd_convert)

    p = subparsers.add_parser("propagate", help="propagate a state and write a CSV")
    p._negative_number_matcher = _NEGATIVE_NUMBER
    _add_state_arguments(p)
    p.add_argument("--model", required=True, choices=MODEL_NAMES)
    p.add_argument("--step", type=float, default=60.0, help="integration step, s (60)")
    p.add_argument("--span", type=float, required=True, help="propagation span, s")
    p.add_argument("--output-step", type=float, default=None,
                   help="output interval, s, a multiple of --step (default --step)")  # fmt: skip
    p.add_argument("--forces", default="twobody,gravity4x4,sun,moon,srp",
                   help="force-model spec (default twobody,gravity4x4,sun,moon,srp)")  # fmt: skip
    p.add_argument("--mass", type=float, default=None, help="spacecraft mass, kg")
    p.add_argument("--area", type=float, default=None, help="SRP area, m^2")
    p.add_argument("--cr", type=float, default=None, help="SRP reflectivity coefficient")
    p.add_argument("--integrator", choices=INTEGRATORS, default="rk5")
    p.add_argument("--out", required=True, help="output CSV: t,x,y,z,vx,vy,vz (s, m, m/s)")
    p.set_defaults(func=_cmd_propagate)


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``convert`` or ``propagate`` with ``argv`` (default ``sys.argv[1:]``)."""
    parser = argparse.ArgumentParser(prog="geosync")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except ValueError as err:
        print(f"geosync {args.command}: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
