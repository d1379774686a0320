"""The files ``geosync pipeline --out DIR`` writes, and the ``--catalogue`` it reads.

``estimates.csv`` — one row per ``OrbitEstimate`` received, in arrival order
(:data:`ESTIMATE_COLUMNS`): ``object_id, epoch_utc, window_start_utc, converged, status,
observations_used, observations_rejected, iterations, residual_rms_arcsec, x, y, z, vx, vy,
vz`` (GCRF, m and m/s), ``sigma_x, sigma_y, sigma_z`` (m, from the covariance diagonal),
``message``, then (appended in issue 12, so older readers by column name still work)
``method`` ("hybrid"/"cartesian"), ``epoch_ns`` (the estimate's stamp, UTC POSIX ns:
exact, where ``epoch_utc`` is rounded to the ms), ``apriori_weighted``, ``initial_guess``,
``srp_cr_area_to_mass`` (m^2/kg), ``characterisation``, ``maneuvers_detected`` and
``covariance_cartesian`` (36 values, row-major, GCRF m and m/s units, space-separated; empty
if the estimate had none). Floats are written with ``repr`` (round-trip exact).

The file is also a catalogue: ``--catalogue FILE`` (:func:`read_catalogue`) takes each
object's newest converged (status OK) estimate from it and rebuilds the ``OrbitEstimate``
(state, covariance, epoch, method, fit summary; the hybrid elements are not stored: every
consumer of a catalogue entry — the association node, the estimator's prior, the
propagator — reads the Cartesian state and covariance).

``maneuvers.csv`` — one row per burn (:data:`MANEUVER_COLUMNS`, ISO UTC with 'Z', SI units;
the Δv sigmas are the square roots of the covariance diagonal): of the ``ManeuverEvent``
messages received for one ``(object_id, last_pre_burn_stamp, first_post_burn_stamp)``, the
one with the highest ``revision`` (a refinement replaces the estimate at detection,
revision 0; :func:`latest_maneuvers`), in the order the burns were first heard; the
``revision`` column is last.

``associations.csv`` — one row per ``(site_id, tracklet_id)`` with its last decision
(:data:`ASSOCIATION_COLUMNS`): ``assigned`` (ASSIGNED, or NEW then MATCHED by track
initiation to a catalogued object and forwarded to it; object_id = that object),
``ambiguous``, ``new`` (undecided at the end, object_id "", or INITIATED into a new object,
object_id = its id) or ``clutter``.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable
from pathlib import Path
from typing import Any

ARCSEC = math.pi / (180.0 * 3600.0)
NANOSECONDS = 1_000_000_000
ESTIMATE_COLUMNS = ["object_id", "epoch_utc", "window_start_utc", "converged", "status",
                    "observations_used", "observations_rejected", "iterations",
                    "residual_rms_arcsec", "x", "y", "z", "vx", "vy", "vz",
                    "sigma_x", "sigma_y", "sigma_z", "message",
                    "method", "epoch_ns", "apriori_weighted", "initial_guess",
                    "srp_cr_area_to_mass", "characterisation", "maneuvers_detected",
                    "covariance_cartesian"]
#: Columns a ``--catalogue`` file must have (the state, its covariance and epoch).
CATALOGUE_COLUMNS = ("object_id", "converged", "status", "method", "epoch_ns",
                     "x", "y", "z", "vx", "vy", "vz", "covariance_cartesian")
MANEUVER_COLUMNS = ["object_id", "last_pre_burn_utc", "first_post_burn_utc",
                    "burn_epoch_utc", "burn_epoch_sigma_s", "burn_epoch_min_utc",
                    "burn_epoch_max_utc", "dv_r_mps", "dv_i_mps", "dv_c_mps",
                    "sigma_dv_r_mps", "sigma_dv_i_mps", "sigma_dv_c_mps", "residual_chi2",
                    "residual_gate", "element_group", "detected_utc", "revision"]
ASSOCIATION_COLUMNS = ["tracklet_id", "site_id", "tracklet_utc", "decision", "object_id",
                       "statistic", "dof", "gate", "runner_up_id", "runner_up_statistic"]
#: Association.decision -> the associations.csv decision (common contract of issue 12).
DECISIONS = {"ASSIGNED": "assigned", "AMBIGUOUS": "ambiguous", "NEW": "new",
             "INITIATED": "new", "CLUTTER": "clutter", "MATCHED": "assigned"}


#: ``OrbitEstimate.message`` of a catalogue entry (:func:`is_catalogue_entry`).
CATALOGUE_MESSAGE = "catalogue entry"


class CatalogueError(ValueError):
    """A ``--catalogue`` file that cannot be used (missing columns, bad values)."""


def _utc(stamp: Any) -> str:
    """ISO-8601 UTC with 'Z' of a ``builtin_interfaces/Time`` (to the µs)."""
    from geosync_propagator.conversions import epoch_from_stamp

    return epoch_from_stamp(stamp).utc_iso(6)


def _stamp_ns(stamp: Any) -> int:
    """UTC POSIX nanoseconds of a ``builtin_interfaces/Time``."""
    return stamp.sec * NANOSECONDS + stamp.nanosec


def _sigma(variance: float) -> float:
    """Square root of a variance; NaN for a negative one (a broken covariance shows)."""
    return math.sqrt(variance) if variance >= 0.0 else float("nan")


def _write(path: Path, columns: list[str], rows: Iterable[list[object]]) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(columns)
        writer.writerows(rows)
    return path


# ---- estimates.csv and the catalogue -------------------------------------------------------
def estimate_row(msg: Any) -> list[object]:
    """One ``estimates.csv`` row (module docstring)."""
    from geosync_propagator.conversions import epoch_from_stamp

    c = msg.cartesian
    cov = list(msg.covariance_cartesian)
    sigmas = [_sigma(cov[7 * k]) for k in range(3)] if len(cov) == 36 else [math.nan] * 3
    stamp = msg.header.stamp
    return [msg.object_id, epoch_from_stamp(stamp).utc_iso(3),
            epoch_from_stamp(msg.window_start).utc_iso(3), msg.converged, msg.status,
            msg.observations_used, msg.observations_rejected, msg.iterations,
            msg.residual_rms / ARCSEC, c.position.x, c.position.y, c.position.z,
            c.velocity.x, c.velocity.y, c.velocity.z, *sigmas, msg.message,
            msg.method, _stamp_ns(stamp), msg.apriori_weighted,
            msg.initial_guess, msg.srp_cr_area_to_mass, msg.characterisation,
            msg.maneuvers_detected, " ".join(repr(float(v)) for v in cov)]


def write_estimates(path: Path, records: Iterable[Any]) -> Path:
    """Write every estimate received (records with a ``message``) to ``path``."""
    return _write(path, ESTIMATE_COLUMNS, (estimate_row(r.message) for r in records))


def _catalogue_entry(row: dict[str, str], line: int) -> tuple[int, Any]:
    """Return (epoch ns, ``OrbitEstimate``) of one converged row; CatalogueError if bad."""
    from builtin_interfaces.msg import Time

    from geosync_msgs.msg import OrbitEstimate

    try:
        epoch_ns = int(row["epoch_ns"])
        state = [float(row[k]) for k in ("x", "y", "z", "vx", "vy", "vz")]
        covariance = [float(v) for v in row["covariance_cartesian"].split()]
    except ValueError as error:
        raise CatalogueError(f"line {line} ({row['object_id']!r}): {error}") from None
    if len(covariance) != 36 or not all(map(math.isfinite, state + covariance)):
        raise CatalogueError(f"line {line} ({row['object_id']!r}): the state must be 6 "
                             "finite numbers and covariance_cartesian 36")
    msg = OrbitEstimate(object_id=row["object_id"], method=row["method"], converged=True,
                        status=OrbitEstimate.STATUS_OK, covariance_cartesian=covariance)
    msg.header.stamp = Time(sec=epoch_ns // NANOSECONDS, nanosec=epoch_ns % NANOSECONDS)
    msg.header.frame_id = "gcrf"
    msg.cartesian.header = msg.header
    c = msg.cartesian
    c.position.x, c.position.y, c.position.z = state[:3]
    c.velocity.x, c.velocity.y, c.velocity.z = state[3:]
    for key, kind in (("observations_used", int), ("observations_rejected", int),
                      ("iterations", int), ("srp_cr_area_to_mass", float),
                      ("maneuvers_detected", int)):
        if row.get(key):
            setattr(msg, key, kind(row[key]))
    msg.characterisation = row.get("characterisation") or ""
    msg.message = f"{CATALOGUE_MESSAGE} (from {row.get('epoch_utc') or epoch_ns})"
    return epoch_ns, msg


def is_catalogue_entry(msg: Any) -> bool:
    """Return whether an estimate is one the pipeline published from ``--catalogue``.

    A fit always has a window (``window_start`` > 0); a catalogue entry has none and its
    ``message`` starts with :data:`CATALOGUE_MESSAGE`.
    """
    return (msg.window_start.sec == 0 and msg.window_start.nanosec == 0
            and msg.message.startswith(CATALOGUE_MESSAGE))


def read_catalogue(path: Path) -> list[Any]:
    """Each object's newest converged (status 0) estimate of an ``estimates.csv``.

    Returns ``OrbitEstimate`` messages sorted by object id (module docstring). Raises
    :class:`CatalogueError` if the file lacks :data:`CATALOGUE_COLUMNS` (written before they
    were added: run that ``geosync pipeline --out`` again), or a converged row is malformed.
    """
    with path.open(newline="", encoding="utf-8") as handle:
        reader = csv.DictReader(handle)
        missing = [c for c in CATALOGUE_COLUMNS if c not in (reader.fieldnames or ())]
        if missing:
            raise CatalogueError(f"{path} lacks the columns {missing} (an estimates.csv of "
                                 "an older geosync pipeline?)")
        newest: dict[str, tuple[int, Any]] = {}
        for line, row in enumerate(reader, start=2):
            if row["converged"] != "True" or row["status"] != "0":
                continue
            entry = _catalogue_entry(row, line)
            if row["object_id"] not in newest or newest[row["object_id"]][0] <= entry[0]:
                newest[row["object_id"]] = entry
    return [newest[key][1] for key in sorted(newest)]


# ---- maneuvers.csv -------------------------------------------------------------------------
def maneuver_row(msg: Any) -> list[object]:
    """One ``maneuvers.csv`` row of a ``ManeuverEvent`` (:data:`MANEUVER_COLUMNS`)."""
    variances = [msg.dv_covariance[4 * k] for k in range(3)]
    return [msg.object_id, _utc(msg.last_pre_burn_stamp), _utc(msg.first_post_burn_stamp),
            _utc(msg.burn_epoch), msg.burn_epoch_sigma, _utc(msg.burn_epoch_min),
            _utc(msg.burn_epoch_max), *(float(v) for v in msg.dv_ric),
            *(_sigma(v) for v in variances), msg.residual_chi2, msg.residual_gate,
            msg.element_group, _utc(msg.header.stamp), msg.revision]


def latest_maneuvers(events: Iterable[Any]) -> list[Any]:
    """Return each burn's ``ManeuverEvent`` of the highest revision, first-heard order.

    A burn is ``(object_id, last_pre_burn_stamp, first_post_burn_stamp)``; of equal
    revisions (one heard twice) the later heard wins.
    """
    latest: dict[tuple[str, int, int], Any] = {}
    for msg in events:
        key = (msg.object_id, _stamp_ns(msg.last_pre_burn_stamp),
               _stamp_ns(msg.first_post_burn_stamp))  # fmt: skip
        if key not in latest or latest[key].revision <= msg.revision:
            latest[key] = msg
    return list(latest.values())


def write_maneuvers(path: Path, events: Iterable[Any]) -> Path:
    """Write one row per burn (:func:`latest_maneuvers`) to ``path`` (header only if none)."""
    return _write(path, MANEUVER_COLUMNS, (maneuver_row(e) for e in latest_maneuvers(events)))


# ---- associations.csv ----------------------------------------------------------------------
def last_decisions(messages: Iterable[Any]) -> dict[tuple[str, str], Any]:
    """Return the last ``Association`` per ``(site_id, tracklet_id)``, first-heard order.

    A later INITIATED, MATCHED or CLUTTER decision replaces the NEW one; a repeated first decision
    (there should be none) replaces the earlier one too.
    """
    last: dict[tuple[str, str], Any] = {}
    for msg in messages:
        last[(msg.site_id, msg.tracklet_id)] = msg
    return last


def association_row(msg: Any) -> list[object]:
    """One ``associations.csv`` row (:data:`ASSOCIATION_COLUMNS`, :data:`DECISIONS`)."""
    decision = DECISIONS.get(msg.decision)
    if decision is None:
        raise ValueError(f"tracklet {msg.tracklet_id!r}: unknown decision {msg.decision!r}")
    object_id = "" if msg.decision in ("NEW", "CLUTTER") else msg.object_id
    return [msg.tracklet_id, msg.site_id, _utc(msg.tracklet_stamp), decision, object_id,
            msg.statistic, msg.dof, msg.gate, msg.runner_up_id, msg.runner_up_statistic]


def write_associations(path: Path, messages: Iterable[Any]) -> Path:
    """Write each tracklet's last decision (:func:`last_decisions`) to ``path``."""
    return _write(path, ASSOCIATION_COLUMNS,
                  (association_row(m) for m in last_decisions(messages).values()))


def decision_counts(messages: Iterable[Any]) -> dict[str, int]:
    """How many tracklets end in each associations.csv decision (all four keys present)."""
    counts = dict.fromkeys(("assigned", "new", "ambiguous", "clutter"), 0)
    for msg in last_decisions(messages).values():
        counts[DECISIONS.get(msg.decision, msg.decision)] += 1
    return counts


# ---- printed lines -------------------------------------------------------------------------
def describe(msg: Any) -> str:
    """One line about an estimate."""
    from geosync_propagator.conversions import epoch_from_stamp

    state = "converged" if msg.converged else f"NOT converged (status {msg.status})"
    return (f"{msg.object_id}: {state}, epoch {epoch_from_stamp(msg.header.stamp).utc_iso(0)}, "
            f"{msg.observations_used} obs used, {msg.observations_rejected} rejected, "
            f"{msg.iterations} iterations, rms {msg.residual_rms / ARCSEC:.3f} arcsec")


def describe_maneuver(msg: Any) -> str:
    """One line about a ``ManeuverEvent``."""
    dv = ", ".join(f"{1000.0 * float(v):.1f}" for v in msg.dv_ric)
    return (f"{msg.object_id}: burn at {_utc(msg.burn_epoch)} +- {msg.burn_epoch_sigma:.0f} s "
            f"(between {_utc(msg.last_pre_burn_stamp)} and {_utc(msg.first_post_burn_stamp)}),"
            f" dv RIC [{dv}] mm/s")
