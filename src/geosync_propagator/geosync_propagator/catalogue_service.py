"""``PredictCatalogue`` request <-> core: validation and the flattened response.

The propagator node keeps the tables (estimates, failures, sites); this module turns a
request and those tables into a ``core.catalogue_prediction.predict_catalogue`` call, and
its result into the response's arrays (object-major, index ``n * K + k``). Every refusal is
a ``ValueError`` with the reason the client reads in ``message``.
"""

from __future__ import annotations

import array
import math
from dataclasses import dataclass

import numpy as np

from geosync_msgs.srv import PredictCatalogue
from geosync_propagator.conversions import epoch_from_stamp, stamp_from_epoch
from geosync_propagator.core.catalogue_prediction import CataloguePrediction
from geosync_propagator.core.observation import ANGLE_TYPES, Site
from geosync_propagator.core.prediction import (
    DEFAULT_REDUCTIONS,
    RADEC_FRAME_IDS,
    OrbitState,
    point_count,
    propagation_span,
)
from geosync_propagator.core.reductions import check_reduction
from geosync_propagator.core.timescales import Epoch

#: Bytes per object-point of a response (5 float64 arrays, a 16-entry covariance, a bool).
BYTES_PER_POINT = 8 * (5 + 16) + 1


@dataclass(frozen=True)
class CatalogueJob:
    """A validated request: what to pass to ``predict_catalogue`` and how to answer."""

    names: list[str]
    orbits: list[OrbitState]
    stale: list[str]  # "" when not stale, else the newest failure's message
    site: Site
    start: Epoch
    step: float
    count: int
    angle_type: str
    frame: str
    reduction: str
    min_elevation: float
    max_sun_elevation: float | None


def catalogue_job(
    request: PredictCatalogue.Request,
    orbits: dict[str, OrbitState],
    failures: dict[str, tuple[Epoch, str]],
    sites: dict[str, Site],
    max_points: int,
    max_span: float,
) -> CatalogueJob:
    """Validate ``request`` against the node's tables (copies) and limits.

    Raises
    ------
    ValueError
        With the reason: unknown ids (named) or site, bad times/step/angle type/frame/
        reduction/elevations, more than ``max_points`` object-points, or a span from some
        estimate's epoch beyond ``max_span`` s.

    """
    names = list(request.object_ids) or sorted(orbits)
    if not names:
        raise ValueError("no converged estimate known: nothing to predict")
    unknown = [n for n in names if n not in orbits]
    if unknown:
        detail = [f"{n!r} ({failures[n][1]})" if n in failures else repr(n) for n in unknown]
        raise ValueError(
            f"no converged estimate of {len(unknown)} object(s): "
            + ", ".join(detail[:10])
            + (" ..." if len(detail) > 10 else "")
        )
    if len(set(names)) != len(names):
        raise ValueError("object_ids repeats an id")
    site = _site(request, sites)
    start, stop = epoch_from_stamp(request.start), epoch_from_stamp(request.stop)
    if stop - start < 0.0:
        raise ValueError("stop is before start")
    if not (math.isfinite(request.step) and request.step > 0.0):
        raise ValueError(f"step must be a positive number of seconds, got {request.step}")
    count = point_count(stop - start, request.step)
    if count * len(names) > max_points:
        raise ValueError(
            f"{len(names)} objects x {count} points = {count * len(names)} "
            f"object-points, max_catalogue_points is {max_points}"
        )
    served = [orbits[n] for n in names]
    widest = max(propagation_span(o.epoch, start, stop) for o in served)
    if widest > max_span:
        raise ValueError(
            f"request spans {widest:.0f} s from an estimate epoch to its "
            f"farthest point, max_span is {max_span:.0f} s"
        )
    angle_type = request.angle_type or "AZEL"
    if angle_type not in ANGLE_TYPES:
        raise ValueError(
            f"angle_type must be one of {', '.join(ANGLE_TYPES)} or empty, got {angle_type!r}"
        )
    if angle_type == "AZEL" and request.frame:
        raise ValueError("frame is for RADEC only (az/el are in the site's horizon frame)")
    frame = RADEC_FRAME_IDS.get(request.frame or "gcrf")
    if frame is None:
        raise ValueError(f"unknown frame {request.frame!r} (known: {', '.join(RADEC_FRAME_IDS)})")
    reduction = check_reduction(request.reduction or DEFAULT_REDUCTIONS[angle_type])
    for name, value in (
        ("min_elevation", request.min_elevation),
        ("max_sun_elevation", request.max_sun_elevation),
    ):
        if not (math.isfinite(value) and abs(value) <= 0.5 * math.pi):
            raise ValueError(f"{name} must be in [-pi/2, pi/2] rad, got {value}")
    stale = [failures[n][1] if n in failures and orbits[n].epoch < failures[n][0] else ""
             for n in names]  # fmt: skip
    return CatalogueJob(names, served, stale, site, start, float(request.step), count,
                        angle_type, frame, reduction, float(request.min_elevation),
                        float(request.max_sun_elevation) if request.require_darkness
                        else None)  # fmt: skip


def _site(request: PredictCatalogue.Request, sites: dict[str, Site]) -> Site:
    if request.site_id:
        site = sites.get(request.site_id)
        if site is None:
            raise ValueError(
                f"unknown site {request.site_id!r} (known: {', '.join(sorted(sites)) or 'none'})"
            )
        return site
    given = request.site
    if not given.site_id:
        raise ValueError("name a site: site_id, or a site with its site_id")
    return Site(given.latitude, given.longitude, given.height, given.site_id)


def _doubles(values: np.ndarray) -> array.array:
    """Return a float64 message sequence of an array (one copy, no per-element check)."""
    return array.array("d", np.ascontiguousarray(values, dtype=np.float64).tobytes())


def fill_response(response: PredictCatalogue.Response, job: CatalogueJob,
                  result: CataloguePrediction) -> None:  # fmt: skip
    """Write ``result`` into ``response`` (module docstring), success and message too."""
    response.times = [stamp_from_epoch(e) for e in result.epochs]
    response.object_ids = job.names
    response.estimate_epochs = [stamp_from_epoch(o.epoch) for o in job.orbits]
    response.estimate_ages = _doubles(result.ages)
    response.stale = [bool(s) for s in job.stale]
    response.stale_reasons = job.stale
    response.has_covariance = result.has_covariance.tolist()
    response.angle_1 = _doubles(result.angles[..., 0])
    response.angle_2 = _doubles(result.angles[..., 1])
    response.rate_1 = _doubles(result.rates[..., 0])
    response.rate_2 = _doubles(result.rates[..., 1])
    response.range = _doubles(result.range)
    response.covariance = _doubles(result.covariance)
    response.visible = result.visible.ravel().tolist()
    response.success = True
    stale = sum(bool(s) for s in job.stale)
    response.message = (
        f"{len(job.names)} objects x {job.count} points, "
        f"{int(result.visible.sum())} visible, {stale} stale"
    )
