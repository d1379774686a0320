"""``geosync fit``: batch orbit fit of angles-only observations from a CSV file or a bag.

CSV header ``utc,azimuth,elevation[,sigma_azimuth,sigma_elevation]``: ISO UTC reception
epochs and angles in rad (azimuth from north toward east); the site comes from ``--site``.
A directory is read as a rosbag2 of ``/observations`` and ``/sensor_sites`` (through
``geosync_sim_sensor.core.bag_io``, which checks its integrity): the sites come from the bag,
``--object`` picks the object when the bag holds several. Prints one JSON object.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import time

import numpy as np

from geosync_propagator.core.elements import SETS, convert
from geosync_propagator.core.forces import ForceModel
from geosync_propagator.core.frames import greenwich_sidereal_angle
from geosync_propagator.core.observation import Site
from geosync_propagator.core.timescales import Epoch

from .core.batch import BatchSettings, FitResult, fit_batch, force_cache_size
from .core.iod import circular_geo_iod
from .core.measurements import ARCSEC, Observations
from .core.stm import STM_KINDS

DEFAULT_SIGMA_ARCSEC = 2.0  # arcsec, the paper's noise level, used when the CSV has none


def read_observations(path: str, site: Site, sigma_arcsec: float) -> Observations:
    """Observations from the CSV at ``path`` (module docstring)."""
    with open(path, encoding="utf-8", newline="") as handle:
        reader = csv.DictReader(handle)
        missing = {"utc", "azimuth", "elevation"} - set(reader.fieldnames or ())
        if missing:
            raise ValueError(f"{path}: CSV header lacks {sorted(missing)}")
        rows = list(reader)
    has_sigma = all(r.get("sigma_azimuth") and r.get("sigma_elevation") for r in rows)
    default = sigma_arcsec * ARCSEC

    def column(name: str) -> list[float]:
        return [float(r[name]) for r in rows]

    return Observations.build(
        [Epoch.from_utc_iso(r["utc"]) for r in rows], column("azimuth"), column("elevation"),
        column("sigma_azimuth") if has_sigma else default,
        column("sigma_elevation") if has_sigma else default, site,
    )


def read_bag_observations(path: str, object_id: str | None) -> Observations:
    """Observations of one object from the rosbag2 directory ``path`` (module docstring)."""
    try:  # the bag reader lives in geosync_sim_sensor (which already depends on us at run time)
        from geosync_sim_sensor.core.bag_io import read_bag
    except ImportError as err:
        raise ValueError(f"reading the bag {path} needs geosync_sim_sensor installed") from err

    contents = read_bag(path)
    contents.raise_if_damaged()
    objects = sorted({o.object_id for o in contents.observations})
    if object_id is None:
        if len(objects) != 1:
            raise ValueError(f"{path}: holds objects {objects}; choose one with --object")
        object_id = objects[0]
    records = [o for o in contents.observations if o.object_id == object_id]
    if not records:
        raise ValueError(f"{path}: no observations of {object_id!r} (objects: {objects})")
    sites = {s.site_id: Site(s.latitude, s.longitude, s.height, s.site_id)
             for s in contents.sites}  # fmt: skip
    unknown = sorted({o.site_id for o in records} - set(sites))
    if unknown:
        raise ValueError(f"{path}: observations from sites without a SensorSite: {unknown}")
    return Observations.build(
        [Epoch.from_utc_posix(o.stamp_sec, o.stamp_nanosec) for o in records],
        [o.azimuth for o in records], [o.elevation for o in records],
        [o.sigma_azimuth for o in records], [o.sigma_elevation for o in records],
        [sites[o.site_id] for o in records])


def _parse_site(text: str) -> Site:
    try:
        lat, lon, h = (float(v) for v in text.split(","))
    except ValueError as err:
        raise ValueError(f"--site must be LAT_DEG,LON_DEG,HEIGHT_M, got {text!r}") from err
    return Site.from_degrees(lat, lon, h)


def result_json(result: FitResult) -> dict:
    """Build the JSON object printed by ``geosync fit``."""
    x, y = result.cartesian, result.hybrid
    return {
        "converged": result.converged,
        "status": result.status_name,
        "message": result.message,
        "method": result.method,
        "iterations": result.iterations,
        "rms_arcsec": result.rms_arcsec,
        "weighted_rms": result.weighted_rms,
        "condition_number": result.condition_number,
        "epoch": result.epoch.utc_iso(6),
        "cartesian": dict(zip(("x", "y", "z", "vx", "vy", "vz"), x.tolist(), strict=True)),
        "hybrid": dict(zip(("lambda", "delta_a", "ex", "ey", "q1", "q2"), y.tolist(),
                           strict=True)),  # fmt: skip
        "covariance_cartesian": result.covariance_cartesian.reshape(36).tolist(),
        "covariance_hybrid": result.covariance_hybrid.reshape(36).tolist(),
        "observations_used": result.observations_used,
        "observations_rejected": result.observations_rejected,
        "biases_arcsec": (result.biases / ARCSEC).tolist(),
        "fit_seconds": result.fit_seconds,
    }


def _plot(result: FitResult, obs: Observations, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    hours = np.array([(e - obs.epochs[0]) / 3600.0 for e in obs.epochs])
    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(8, 5))
    for ax, col, name in zip(axes, (0, 1), ("azimuth", "elevation"), strict=True):
        used = result.flags == 0
        ax.plot(hours[used], result.residuals[used, col] / ARCSEC, ".", label="used")
        ax.plot(hours[~used], result.residuals[~used, col] / ARCSEC, "x", label="edited")
        ax.set_ylabel(f"{name} O-C (arcsec)")
    axes[0].legend()
    axes[1].set_xlabel(f"hours since {obs.epochs[0].utc_iso(0)}")
    fig.suptitle(f"{result.method} fit: {result.status_name}, RMS {result.rms_arcsec:.3f}\"")
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _cmd_fit(args: argparse.Namespace) -> int:
    started = time.perf_counter()
    if os.path.isdir(args.observations):
        obs = read_bag_observations(args.observations, args.object)
    elif args.site is None:
        raise ValueError("--site is needed with a CSV file (a bag carries its sites)")
    else:
        obs = read_observations(args.observations, _parse_site(args.site), args.sigma)
    epoch = Epoch.from_utc_iso(args.epoch) if args.epoch else min(obs.epochs)
    span = max(abs(e - epoch) for e in obs.epochs) + max(e - min(obs.epochs) for e in obs.epochs)
    force = ForceModel.from_spec(epoch, args.forces, mass=args.mass, area=args.area, cr=args.cr,
                                 cache_size=force_cache_size(span))  # fmt: skip
    if args.apriori is not None:
        g = greenwich_sidereal_angle(epoch)
        x0 = convert(np.array(args.apriori), args.apriori_from, "cartesian", g=g, mu=force.mu)
    else:
        x0 = circular_geo_iod(obs, epoch, force.mu).cartesian
    settings = BatchSettings(stm=args.stm, max_iterations=args.max_iterations,
                             levenberg_marquardt=args.lm, solve_biases=args.biases)  # fmt: skip
    result = fit_batch(obs, args.method, force, epoch, x0, settings)
    result.fit_seconds = time.perf_counter() - started
    if args.plot:
        _plot(result, obs, args.plot)
    print(json.dumps(result_json(result)))
    return 0 if result.converged else 1


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``geosync fit`` to the top-level sub-commands."""
    p = subparsers.add_parser("fit", help="batch-fit an orbit to az/el observations (JSON)")
    p.add_argument("--observations", required=True, metavar="PATH",
                   help="CSV utc,azimuth,elevation[,sigma_azimuth,sigma_elevation] (rad), "
                        "or a rosbag2 directory")
    p.add_argument("--site", metavar="LAT_DEG,LON_DEG,HEIGHT_M",
                   help="WGS84 geodetic site of a CSV, degrees (east positive) and metres")
    p.add_argument("--object", help="object to fit when a bag holds several")
    p.add_argument("--method", choices=("hybrid", "cartesian"), default="hybrid")
    p.add_argument("--epoch", help="estimation epoch, ISO UTC (default: first observation)")
    p.add_argument("--apriori-from", choices=SETS, default="cartesian",
                   help="element set of --apriori (units of geosync convert)")
    p.add_argument("--apriori", type=float, nargs=6, metavar="V",
                   help="starting state at the epoch (default: angles-only IOD)")
    p.add_argument("--forces", default="gravity4x4,sun,moon",
                   help="force model, e.g. gravity4x4,sun,moon,srp")
    p.add_argument("--mass", type=float, help="kg (srp)")
    p.add_argument("--area", type=float, help="m^2 (srp)")
    p.add_argument("--cr", type=float, help="reflectivity coefficient (srp)")
    p.add_argument("--stm", choices=STM_KINDS, default="two-body")
    p.add_argument("--sigma", type=float, default=DEFAULT_SIGMA_ARCSEC,
                   help="arcsec, 1-sigma of both angles when the CSV has no sigma columns")
    p.add_argument("--max-iterations", type=int, default=25)
    p.add_argument("--lm", action="store_true", help="Levenberg-Marquardt damping")
    p.add_argument("--biases", action="store_true", help="solve for az/el biases")
    p.add_argument("--plot", metavar="FILE.png", help="write a residual plot")
    p.set_defaults(func=_cmd_fit)


__all__ = ["read_bag_observations", "read_observations", "register", "result_json"]
