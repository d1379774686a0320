"""Score a run's CSVs against the simulator's truth files (issue 12 goals), with definitions.

Inputs: the truth files of ``geosync simulate`` (``detections_truth.csv``: ``tracklet_id,
site_id,utc,object_id|clutter``; ``maneuvers_truth.csv``: ``object_id,utc,dv_r,dv_i,dv_c,
source``, m/s in the pre-burn RIC axes) and a run's ``associations.csv`` and ``maneuvers.csv``
(the formats of ``geosync pipeline --out``, ``geosync_bringup.pipeline_outputs``), from the
pipeline or from ``operations_core``. Times are UTC; nights are an object's **local nights**:
from local mean noon at its longitude (deg east, the catalogue's ``longitude_deg``) to the
next, so a site's night near the object's longitude is never cut.

Definitions (every figure printed by ``bench_operations.py``):

Association (a tracklet is one ``(site_id, tracklet_id)``; "catalogued" objects are those in
the initial catalogue)
    precision = correctly assigned / assigned (every tracklet assigned to any object; one
    assigned to an initiated object is correct when that object's truth is its own);
    recall = correctly assigned / tracklets of catalogued objects; the same two over the
    tracklets of co-located cluster members (precision: those assigned to a member);
    clutter: clutter tracklets assigned to an object (goal 0) and left new or clutter;
    tracklets of uncatalogued objects assigned to a catalogued object (goal 0).
Maneuvers (truth burns of catalogued objects)
    A reported event (a ``maneuvers.csv`` row) *matches* a true burn of its object at
    ``t_b`` when ``last_pre_burn_utc - MATCH_SLACK_S <= t_b <= first_post_burn_utc +
    MATCH_SLACK_S`` (each burn and each event matched once, earliest first). A burn is
    *required* when ``|dv| >= REQUIRED_DV`` (0.05 m/s) and the object has a tracklet after it.
    Detected at the first night: a matching event whose ``detected_utc`` (the detecting
    night's last observation; not ``first_post_burn_utc``, which a burn located inside an
    earlier night puts before the detection) lies in the
    local night of the object's first tracklet after the burn (latency 0 nights; the
    latency in nights is the difference of the two nights' indices). Latency in hours:
    ``detected_utc - t_b``. Δv error: ``|dv_est - dv_true|`` (Euclidean, RIC, m/s) against
    the goal ``max(0.1 |dv_true|, 5 mm/s)``.
    False alarms: events of catalogued objects matching no true burn. Object-nights
    tested: the (object, local night) pairs with at least one tracklet the run assigned to
    the object, after the object's first such night; *burn-free* when no true burn of the
    object falls between the last tracklet assigned to it before that night and the last
    one in it. Rate per 1,000
    burn-free object-nights, with the one-sided 95 % Clopper-Pearson upper bound
    (``scipy.stats.beta.ppf(0.95, k + 1, N - k)``; for k = 0 it is ``1 - 0.05^(1/N)``, about
    3/N): a few hundred object-nights cannot show 1e-3 by themselves.
New objects (objects not in the initial catalogue)
    An initiated object is a new ``object_id`` on rows with decision ``new`` (INITIATED);
    its truth is the majority truth of all rows carrying its id. Time to catalogue = the
    latest tracklet_utc of its initiating rows minus the truth object's first tracklet, in
    days, and in nights: 1 + the difference of the two local nights' indices (goal <= 2:
    catalogued during the night of its first tracklet or the next). Clutter catalogued:
    initiated ids whose majority truth is clutter (goal 0); duplicates: ids whose truth
    object was already catalogued; repeated: further ids of a truth object another id
    already holds (a new object initiated twice; goal 0 both).
"""

from __future__ import annotations

import csv
import math
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.stats import beta

from geosync_propagator.core.timescales import Epoch
from geosync_sim_sensor.core.detections import CLUTTER

DAY_S = 86_400.0
REQUIRED_DV = 0.05  # m/s, the goal's smallest burn (issue 12)
DV_GOAL_FRACTION, DV_GOAL_FLOOR = 0.10, 5e-3  # Δv goal: max(10 %, 5 mm/s)
MATCH_SLACK_S = 60.0  # s, an observation's cadence: the burn is between two observations
CONFIDENCE = 0.95


def utc_s(text: str) -> float:
    """UTC ISO 8601 (with 'Z') -> POSIX s (float; ns truncated to the float's precision)."""
    sec, nanosec = Epoch.from_utc_iso(text).posix_utc()
    return sec + 1e-9 * nanosec


def read_csv(path: Path) -> list[dict[str, str]]:
    """Rows of a CSV file as dicts (empty list if the file is absent)."""
    if not path.exists():
        return []
    with path.open(newline="", encoding="utf-8") as handle:
        return list(csv.DictReader(handle))


@dataclass(frozen=True)
class TrueBurn:
    """A burn of ``maneuvers_truth.csv``: POSIX s, RIC m/s, its source."""

    object_id: str
    t: float
    dv: np.ndarray
    source: str


@dataclass
class Truth:
    """The truth files, indexed; ``longitude`` deg east per object (local nights)."""

    tracklets: dict[tuple[str, str], tuple[float, str]]  # (site, id) -> (POSIX s, object)
    burns: list[TrueBurn]
    longitude: dict[str, float]
    first_seen: dict[str, float] = field(default_factory=dict)

    @classmethod
    def read(cls, directory: Path, longitude: dict[str, float],
             until: float = math.inf) -> Truth:
        """Read ``detections_truth.csv`` and ``maneuvers_truth.csv`` from ``directory``.

        Only tracklets and burns before ``until`` (UTC POSIX s): a run over the first nights.
        """
        tracklets = {(r["site_id"], r["tracklet_id"]): (utc_s(r["utc"]), r["object_id"])
                     for r in read_csv(directory / "detections_truth.csv")
                     if utc_s(r["utc"]) < until}  # fmt: skip
        burns = [TrueBurn(r["object_id"], utc_s(r["utc"]),
                          np.array([float(r[k]) for k in ("dv_r", "dv_i", "dv_c")]),
                          r["source"]) for r in read_csv(directory / "maneuvers_truth.csv")
                 if utc_s(r["utc"]) < until]
        truth = cls(tracklets, sorted(burns, key=lambda b: b.t), longitude)
        for t, obj in sorted(tracklets.values()):
            truth.first_seen.setdefault(obj, t)
        return truth

    def night(self, object_id: str, t: float) -> int:
        """Index of the object's local night holding POSIX ``t`` (module docstring)."""
        noon = (0.5 - self.longitude[object_id] / 360.0) * DAY_S  # s after 00:00 UTC
        return math.floor((t - noon) / DAY_S)


def upper_bound(k: int, n: int, confidence: float = CONFIDENCE) -> float:
    """One-sided Clopper-Pearson upper bound of a rate from k events in n trials."""
    return 1.0 if n == 0 else float(beta.ppf(confidence, k + 1, n - k)) if k < n else 1.0


@dataclass
class AssociationScore:
    """Association figures (module docstring) and the d^2 samples of the plots."""

    precision: float
    recall: float
    assigned: int
    real: int
    cluster_precision: float
    cluster_recall: float
    cluster_real: int
    clutter: int
    clutter_assigned: int
    decisions: Counter
    d2_correct: np.ndarray
    d2_runner_up: np.ndarray
    d2_clutter: np.ndarray
    withheld_misassigned: int
    withheld_tracklets: int


def _ratio(a: int, b: int) -> float:
    return a / b if b else math.nan


def score_associations(truth: Truth, rows: list[dict[str, str]], catalogued: set[str],
                       clustered: set[str], aliases: dict[str, str]) -> AssociationScore:
    """Association figures of ``associations.csv`` rows (module docstring).

    ``aliases``: initiated id -> its truth object (``NewObjectScore.initiated``); a tracklet
    assigned to an initiated object is correct if that is its truth.
    """
    def obj(r):
        return truth.tracklets[(r["site_id"], r["tracklet_id"])][1]

    assigned = [r for r in rows if r["decision"] == "assigned"]
    correct = [r for r in assigned if aliases.get(r["object_id"], r["object_id"]) == obj(r)]
    real = [r for r in rows if obj(r) in catalogued]
    c_real = [r for r in real if obj(r) in clustered]
    c_assigned = [r for r in assigned if r["object_id"] in clustered]
    c_correct = [r for r in c_assigned if r["object_id"] == obj(r)]
    clutter = [r for r in rows if obj(r) == CLUTTER]
    withheld = [r for r in rows if obj(r) not in catalogued and obj(r) != CLUTTER]

    def finite(values):
        a = np.array([float(v) for v in values if v not in ("", None)], dtype=float)
        return a[np.isfinite(a)]

    return AssociationScore(
        _ratio(len(correct), len(assigned)),
        _ratio(sum(obj(r) in catalogued for r in correct), len(real)), len(assigned),
        len(real), _ratio(len(c_correct), len(c_assigned)), _ratio(len(c_correct), len(c_real)),
        len(c_real), len(clutter), sum(r["decision"] == "assigned" for r in clutter),
        Counter(r["decision"] for r in rows),
        # the attributable d2 only (4 dof): a MATCHED row carries the 6-dof state match
        finite(r["statistic"] for r in correct if r["dof"] == "4"),
        finite(r["runner_up_statistic"] for r in assigned),
        finite(r["statistic"] for r in clutter),
        sum(r["decision"] == "assigned" and r["object_id"] in catalogued for r in withheld),
        len(withheld))


@dataclass
class BurnRow:
    """One true burn and what the run made of it (s, m/s)."""

    burn: TrueBurn
    required: bool
    event: dict[str, str] | None
    latency_nights: int | None
    latency_h: float
    dv_error: float
    dv_goal: float


@dataclass
class ManeuverScore:
    """Maneuver figures (module docstring)."""

    burns: list[BurnRow]
    false_alarms: int
    object_nights: int
    burn_free_nights: int

    @property
    def required(self) -> list[BurnRow]:
        """The required burns (>= 5 cm/s, observed after)."""
        return [b for b in self.burns if b.required]

    @property
    def rate_per_1000(self) -> tuple[float, float]:
        """False alarms per 1,000 burn-free object-nights and its 95 % upper bound."""
        n = self.burn_free_nights
        return (1000.0 * _ratio(self.false_alarms, n),
                1000.0 * upper_bound(self.false_alarms, n))


def _object_nights(truth: Truth, rows: list[dict[str, str]]) -> tuple[int, int]:
    """(tested, burn-free) object-nights of the run's assignments (module docstring)."""
    times: dict[str, list[float]] = {}
    for r in rows:
        if r["decision"] == "assigned":
            times.setdefault(r["object_id"], []).append(utc_s(r["tracklet_utc"]))
    burns: dict[str, list[float]] = {}
    for b in truth.burns:
        burns.setdefault(b.object_id, []).append(b.t)
    tested = free = 0
    for object_id, ts in times.items():
        if object_id not in truth.longitude:
            continue  # an initiated object: its nights are not a catalogued track's
        nights: dict[int, list[float]] = {}
        for t in sorted(ts):
            nights.setdefault(truth.night(object_id, t), []).append(t)
        keys = sorted(nights)
        for before, now in zip(keys, keys[1:], strict=False):
            tested += 1
            lo, hi = nights[before][-1], nights[now][-1]
            free += not any(lo < t <= hi for t in burns.get(object_id, []))
    return tested, free


def score_maneuvers(truth: Truth, events: list[dict[str, str]],
                    associations: list[dict[str, str]], catalogued: set[str]) -> ManeuverScore:
    """Maneuver figures of ``maneuvers.csv`` rows (module docstring)."""
    seen: dict[str, list[float]] = {}
    for (_, _), (t, obj) in truth.tracklets.items():
        seen.setdefault(obj, []).append(t)
    for ts in seen.values():
        ts.sort()
    remaining = sorted(events, key=lambda e: utc_s(e["first_post_burn_utc"]))
    rows = []
    for b in (b for b in truth.burns if b.object_id in catalogued):
        after = [t for t in seen.get(b.object_id, []) if t > b.t]
        event = next((e for e in remaining if e["object_id"] == b.object_id
                      and utc_s(e["last_pre_burn_utc"]) - MATCH_SLACK_S <= b.t
                      <= utc_s(e["first_post_burn_utc"]) + MATCH_SLACK_S), None)  # fmt: skip
        goal = max(DV_GOAL_FRACTION * float(np.linalg.norm(b.dv)), DV_GOAL_FLOOR)
        latency_n, latency_h, error = None, math.nan, math.nan
        if event is not None:
            remaining.remove(event)
            if after:
                latency_n = (truth.night(b.object_id, utc_s(event["detected_utc"]))
                             - truth.night(b.object_id, after[0]))
            latency_h = (utc_s(event["detected_utc"]) - b.t) / 3600.0
            dv = np.array([float(event[k]) for k in ("dv_r_mps", "dv_i_mps", "dv_c_mps")])
            error = float(np.linalg.norm(dv - b.dv))
        rows.append(BurnRow(b, float(np.linalg.norm(b.dv)) >= REQUIRED_DV and bool(after),
                            event, latency_n, latency_h, error, goal))
    tested, free = _object_nights(truth, associations)
    return ManeuverScore(rows, sum(e["object_id"] in catalogued for e in remaining), tested,
                         free)


@dataclass
class NewObjectScore:
    """New-object figures (module docstring): per initiated id its truth and delay (days)."""

    initiated: dict[str, tuple[str, float, int]]  # id -> (truth, days, nights)
    withheld: set[str]
    clutter_catalogued: int
    duplicates: int  # ids whose truth object was catalogued
    repeated: int  # further ids of a truth object (not clutter) that another id already holds


def score_new_objects(truth: Truth, rows: list[dict[str, str]],
                      catalogued: set[str]) -> NewObjectScore:
    """New-object figures of ``associations.csv`` rows (module docstring)."""
    carrying: dict[str, list[str]] = {}
    initiating: dict[str, list[float]] = {}
    for r in rows:
        if r["object_id"] and r["object_id"] not in catalogued:
            carrying.setdefault(r["object_id"], []).append(
                truth.tracklets[(r["site_id"], r["tracklet_id"])][1])
            if r["decision"] == "new":
                initiating.setdefault(r["object_id"], []).append(utc_s(r["tracklet_utc"]))
    initiated = {}
    for new_id, objs in carrying.items():
        obj = Counter(objs).most_common(1)[0][0]
        if new_id in initiating and obj in truth.longitude:
            last, first = max(initiating[new_id]), truth.first_seen[obj]
            initiated[new_id] = (obj, (last - first) / DAY_S,
                                 1 + truth.night(obj, last) - truth.night(obj, first))
        else:
            initiated[new_id] = (obj, math.nan, -1)
    withheld = {o for o in truth.first_seen if o not in catalogued and o != CLUTTER}
    owners = Counter(v[0] for v in initiated.values() if v[0] != CLUTTER)
    return NewObjectScore(initiated, withheld,
                          sum(v[0] == CLUTTER for v in initiated.values()),
                          sum(v[0] in catalogued for v in initiated.values()),
                          sum(k - 1 for k in owners.values()))
