"""Weeks of unlabelled nights through the cores alone (no ROS): association, fits, maneuvers.

The loop a catalogue operator runs, period by period (``PERIOD_S`` = 24 h from the
scenario's start, 00:00 UTC, the estimator's fixed windows):

1. **Association.** The period's tracklets (unlabelled, with clutter) are associated with
   the catalogue (``core.association.associate``): each catalogued object's latest
   converged estimate (GCRF state and covariance at its epoch).
2. **Maneuver test.** Each catalogued object with assigned tracklets is tested against its
   latest estimate (``core.maneuver_tracking.assess_and_locate``, the night alone).
3. **Update.** Without a detection the object's window (its last ``NIGHTS_PER_WINDOW``
   periods since its last detected burn) is refitted from the estimate
   (``core.window_batch.fit_window``, what ``estimator_node`` runs; ``apriori_scale`` = the
   window's periods). With a detection the burn is located inside the night
   (``core.burn_location``, ``location``; None: the burn is taken to lie before the night)
   -- inside the previous night and it, against the estimate before both, when the previous
   night was an ordinary update (a burn late in a night can pass that night's test, its
   post-burn tail absorbed by the window fit) -- the track restarts from the fit of the
   post-burn part and the burn is estimated at once from it and the prior updated with the
   pre-burn part (``core.maneuver_estimation.estimate_burn``, revision 0). The next observed
   period of a restarted track is not tested against that one-night estimate: it is tested
   by one orbit through the post-burn nights and it (``core.post_burn.post_burn_test``, the
   likelihood ratio of one orbit against two); passing, their joint fit is the first
   converged multi-night post-burn estimate, the track's prior from then on, and the burn is
   re-estimated from it (revision 1, replacing revision 0 in ``maneuvers.csv``); failing,
   it is a new burn, located inside that period against the segment's fit (a second burn
   hours after the first), which restarts the track unless its post-burn part is shorter
   than ``LocationConfig.min_restart_span`` (then the track awaits its next period).
   After that first multi-night estimate the burn is refined
   (``core.burn_refinement``, ``refine_windows`` periods, as the node's
   ``maneuver_refine_windows``): each later converged update re-estimates it from the new
   estimate, and the estimate replaces the row (the next revision) when its dv covariance
   is tighter.
4. **Re-acquisition** (``core.reacquisition.reacquire``, burn sigma ``reacquire`` m/s,
   0 = off): a burn moves an object out of its association gate within hours, so the
   tracklets left NEW get a second pass against the left-over catalogued objects with a
   maneuver hypothesis; a tracklet so assigned closes the object's open night, so pre- and
   post-burn data never share a test.
5. **New objects.** The tracklets still NEW go to a ``core.track_initiation.TrackletPool``
   (what ``association_node`` runs); a promoted object joins the catalogue at once, its
   tracklets' rows become ``new`` with its id (INITIATED), expired ones ``clutter``. Its
   area-to-mass ratio is unknown, so its fits solve C_r (``SOLVED_CR``) and each solved
   value is its C_r from then on, in its fits, tests and association predictions.

Nights: an object's night runs from local mean noon at its estimated longitude to the next
(``CoreRun._night_end``), so a site's night is never cut; tracklets are associated in chunks
of ``CHUNK_S``.

The initial catalogue (assumption, stated): ``bench_association.perturbed_catalogue`` --
each object's true state at the scenario epoch plus a draw from its stated RIC covariance
(50/200/50 m, 15/4/4 mm/s) -- for every object except the ``withheld`` ones (new objects,
whose tracklets must stay NEW). Every fit and the association's predictions use the
object's true mass, area and C_r (a catalogue that estimated them) and the truth's force
model.

Outputs in ``out`` (the formats of ``geosync pipeline --out``, so one scorer reads both):
``associations.csv``, ``maneuvers.csv``, ``estimates.csv``, and ``assessments.csv`` (one
row per object-night tested: the statistics and gates of both tests).
"""

from __future__ import annotations

import csv
import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from bench_association import perturbed_catalogue
from geosync_bringup.pipeline_outputs import (
    ASSOCIATION_COLUMNS,
    DECISIONS,
    ESTIMATE_COLUMNS,
    MANEUVER_COLUMNS,
)

from geosync_estimator.cli_fit import records_observations
from geosync_estimator.core.association import (
    ASSIGNED,
    CATALOGUE_DYNAMICS,
    DOF,
    NEW,
    AssociationConfig,
    associate,
    tracklet_problems,
)
from geosync_estimator.core.batch import BatchSettings
from geosync_estimator.core.burn_location import BurnLocation, LocationConfig
from geosync_estimator.core.burn_refinement import REFINE_WINDOWS, refined, refining
from geosync_estimator.core.fit_result import FitResult
from geosync_estimator.core.initiation_matching import STATE_DOF
from geosync_estimator.core.maneuver_detection import DetectionConfig, NightProblem
from geosync_estimator.core.maneuver_estimation import BurnEstimate, estimate_burn
from geosync_estimator.core.maneuver_tracking import (
    NightTest,
    assess_and_locate,
    awaits_next_night,
    located,
    post_burn_detections,
)
from geosync_estimator.core.post_burn import PostBurnTest, post_burn_test
from geosync_estimator.core.reacquisition import DEFAULT_SIGMA_V, reacquire
from geosync_estimator.core.track_initiation import Initiated, TrackletPool
from geosync_estimator.core.tracking_records import TrackedObservation, Window
from geosync_estimator.core.window_batch import fit_window, observations_of
from geosync_estimator.core.window_fit import PriorEstimate, WindowFitConfig
from geosync_propagator.core.constants import TWO_PI
from geosync_propagator.core.elements import ElementError
from geosync_propagator.core.frames import greenwich_sidereal_angle
from geosync_propagator.core.observation import Site
from geosync_propagator.core.prediction import OrbitState
from geosync_propagator.core.timescales import Epoch
from geosync_sim_sensor.core.bag_io.reader import read_bag
from geosync_sim_sensor.core.catalogue import CatalogueObject
from geosync_sim_sensor.core.records import ObservationRecord, TrackletRecord

PERIOD_S = 86_400.0  # s, one night: from an object's local noon to the next
CHUNK_S = 3 * 3600.0  # s, tracklets associated together (scans never span 3 h)
NIGHTS_PER_WINDOW = 2  # periods per fitted window (estimator_node's nights_per_window)
FIT_STEP = 600.0  # s, integration step of the fits (the catalogue benchmarks' setting)
#: The fits of an initiated object: C_r solved (its area-to-mass ratio is unknown), with the
#: pipeline bench's weak a priori (``bench_operations.ESTIMATOR``: cr_sigma 50).
SOLVED_CR = BatchSettings(step=FIT_STEP, solve_cr=True, cr_sigma=50.0)
POST_BURN_MESSAGE = "the post-burn observations alone (post-burn restart)"
POST_BURN_TEST = "post-burn: likelihood ratio of one orbit through the post-burn nights"
ASSESSMENT_COLUMNS = ["object_id", "period", "epoch_utc", "detected", "residual_chi2",
                      "residual_dof", "residual_gate", "chi2_east_west", "chi2_north_south",
                      "chi2_eccentricity", "element_gate", "message"]


@dataclass
class _Pending:
    """A detected burn: its detection and what ``maneuvers.csv`` says of it.

    ``test`` holds the pre-burn estimate, the gap and the refinement state
    (``core.burn_refinement``).
    """

    test: NightTest
    statistic: float  # the detecting test's statistic and gate (residual chi2, else LR)
    gate: float
    group: str
    detected: Epoch  # t_c of the detecting night

    @property
    def pre(self) -> PriorEstimate:
        """The pre-burn estimate."""
        return self.test.prior

    @property
    def last_pre(self) -> Epoch:
        """The last pre-burn observation."""
        return self.test.last_pre

    @property
    def first_post(self) -> Epoch:
        """The first post-burn observation."""
        return self.test.first_post


@dataclass
class _Track:
    """One catalogued object: its latest estimate and its observations since its last burn.

    ``pending``: the latest burn while its track has no converged multi-night post-burn
    estimate (its next night is tested by ``post_burn_test``, then it is re-estimated).
    """

    prior: PriorEstimate
    config: WindowFitConfig
    last_epoch: Epoch | None = None  # its latest observation used
    segment: list[list[TrackedObservation]] = field(default_factory=list)  # per period
    pending: _Pending | None = None
    awaiting: bool = False  # pending, and no post-burn estimate yet (a located tail)
    #: the latest burn while later post-burn windows refine it (``core.burn_refinement``)
    refining: tuple[_Pending, NightTest] | None = None
    #: the estimate before the latest night, the observation before that night and the
    #: night (where a burn detected at the next night is searched; None after a burn)
    before: tuple[PriorEstimate, Epoch, list[TrackedObservation]] | None = None


@dataclass(frozen=True)
class CoreSummary:
    """Counts and costs of a core run (s: wall and CPU seconds of each stage)."""

    periods: int
    tracklets: int
    assessments: int
    fits: int
    failures: int
    reacquired: int
    initiated: int
    matched: int  # NEW tracklets forwarded to a catalogued object by the initiation's match
    located: int  # detected burns located inside their night (after its first observation)
    refined: int  # burn estimates replaced by a later post-burn window's (core.burn_refinement)
    rejected: int
    seconds: dict[str, tuple[float, float]]


def _tracked(record: ObservationRecord, object_id: str) -> TrackedObservation:
    return TrackedObservation(object_id, record.site_id,
                              Epoch.from_utc_posix(record.stamp_sec, record.stamp_nanosec),
                              record.azimuth, record.elevation, record.sigma_azimuth,
                              record.sigma_elevation, record.angle_type, record.reduction,
                              record.frame, record.right_ascension, record.declination,
                              record.sigma_right_ascension, record.sigma_declination)


def _prior(fit: FitResult) -> PriorEstimate:
    return PriorEstimate(fit.epoch, fit.cartesian, fit.covariance_cartesian)


def estimate_row(object_id: str, epoch: Epoch, state: np.ndarray, covariance: np.ndarray,
                 **extra: object) -> dict[str, object]:
    """An ``estimates.csv`` row (``pipeline_outputs.ESTIMATE_COLUMNS``; also a catalogue entry).

    ``state`` GCRF (m, m/s) and ``covariance`` (6, 6) at ``epoch``; ``extra`` other columns.
    """
    sec, nanosec = epoch.posix_utc()
    sigmas = np.sqrt(np.diag(covariance)[:3])
    return {"object_id": object_id, "epoch_utc": epoch.utc_iso(3), "converged": True,
            "status": 0, "method": "hybrid", "epoch_ns": sec * 1_000_000_000 + nanosec,
            **dict(zip(("x", "y", "z", "vx", "vy", "vz"), state, strict=True)),
            **dict(zip(("sigma_x", "sigma_y", "sigma_z"), sigmas, strict=True)),
            "covariance_cartesian": " ".join(f"{v:.17g}" for v in covariance.reshape(-1)),
            **extra}


def _fit_row(object_id: str, fit: FitResult, start: Epoch, used: int) -> dict[str, object]:
    return estimate_row(object_id, fit.epoch, fit.cartesian, fit.covariance_cartesian,
                        window_start_utc=start.utc_iso(3), observations_used=used,
                        observations_rejected=int(np.count_nonzero(fit.flags)),
                        iterations=fit.iterations,
                        residual_rms_arcsec=fit.rms_rad * 180.0 * 3600.0 / math.pi,
                        message=fit.message)


class _Writer:
    """The run's CSV files, written row by row."""

    def __init__(self, out: Path) -> None:
        out.mkdir(parents=True, exist_ok=True)
        self._files = {}
        self.writers = {}
        for name, columns in (("associations", ASSOCIATION_COLUMNS),
                              ("maneuvers", MANEUVER_COLUMNS),
                              ("estimates", ESTIMATE_COLUMNS),
                              ("assessments", ASSESSMENT_COLUMNS)):
            handle = (out / f"{name}.csv").open("w", newline="", encoding="utf-8")
            self._files[name] = handle
            self.writers[name] = csv.DictWriter(handle, columns)
            self.writers[name].writeheader()

    def row(self, name: str, values: list[object] | dict[str, object]) -> None:
        """One row: values in the file's column order, or by column name."""
        if not isinstance(values, dict):
            values = dict(zip(self.writers[name].fieldnames, values, strict=True))
        self.writers[name].writerow(values)

    def close(self) -> None:
        for handle in self._files.values():
            handle.close()


class CoreRun:
    """The loop of the module docstring over one simulated bag (its tracklets before
    ``until_ns``, UTC POSIX ns, if given)."""

    def __init__(self, bag: Path, population: list[CatalogueObject], forces: str,
                 withheld: set[str], out: Path, seed: int = 1,
                 reacquire: float | tuple[float, float, float] = DEFAULT_SIGMA_V,
                 until_ns: int | None = None,
                 location: LocationConfig | None = LocationConfig(),  # noqa: B008
                 refine_windows: int = REFINE_WINDOWS) -> None:
        contents = read_bag(bag)
        contents.raise_if_damaged()
        self.sites = {s.site_id: Site(s.latitude, s.longitude, s.height, s.site_id)
                      for s in contents.sites}  # fmt: skip
        kept = [t for t in contents.tracklets if until_ns is None or t.stamp_ns < until_ns]
        # what association_node rejects (e.g. a one-observation track cut by the weather)
        # is never decided: counted, left out of associations.csv, as the node does
        self.tracklets: list[TrackletRecord] = sorted(
            (t for t in kept if not tracklet_problems(t, self.sites)), key=lambda t: t.stamp_ns)
        self.rejected = len(kept) - len(self.tracklets)
        self.records = {(t.site_id, t.tracklet_id): t for t in self.tracklets}
        self.srp = {o.spec.id: (o.spec.mass_kg, o.spec.area_m2, o.spec.cr) for o in population}
        catalogue = perturbed_catalogue([o for o in population if o.spec.id not in withheld],
                                        np.random.default_rng([seed, 12]))
        settings = BatchSettings(step=FIT_STEP)
        self.tracks = {
            k: _Track(PriorEstimate(s.epoch, s.state, s.covariance),
                      WindowFitConfig(forces=forces, mass=self.srp[k][0], area=self.srp[k][1],
                                      cr=self.srp[k][2], settings=settings,
                                      apriori_scale=float(NIGHTS_PER_WINDOW)))
            for k, s in catalogue.items()}  # fmt: skip
        self.config = AssociationConfig(catalogue=replace(CATALOGUE_DYNAMICS, forces=forces))
        self.reacquire = reacquire
        self.location = location
        self.refine_windows = refine_windows
        self.session: dict[str, list[ObservationRecord]] = {}  # per object, its open night
        self.pool = TrackletPool()
        self.forces = forces
        self.rows: dict[tuple[str, str], list[object]] = {}  # associations.csv, last decision
        self.events: dict[tuple[str, str, str], dict[str, object]] = {}  # maneuvers.csv, latest
        self.writer = _Writer(out)
        self.counts = {"assessments": 0, "fits": 0, "failures": 0, "reacquired": 0,
                       "initiated": 0, "matched": 0, "located": 0, "refined": 0}
        self.seconds = {k: [0.0, 0.0] for k in ("association", "initiation", "assessment", "fit",
                                                  "burn")}

    def _timed(self, stage: str, func, *args, **kwargs):
        wall, cpu = time.perf_counter(), time.process_time()
        try:
            return func(*args, **kwargs)
        finally:
            self.seconds[stage][0] += time.perf_counter() - wall
            self.seconds[stage][1] += time.process_time() - cpu

    def run(self) -> CoreSummary:
        """Every chunk in time order; writes the CSVs; returns the counts and costs."""
        start = self.tracklets[0].stamp_ns
        chunk_ns = int(CHUNK_S * 1e9)
        chunks: dict[int, list[TrackletRecord]] = {}
        for t in self.tracklets:
            chunks.setdefault((t.stamp_ns - start) // chunk_ns, []).append(t)
        try:
            for k in sorted(chunks):
                self._chunk(chunks[k], start + (k + 1) * chunk_ns)
            for object_id in sorted(self.session):
                self._close(object_id)
            for row in self.rows.values():
                self.writer.row("associations", row)
            for row in self.events.values():
                self.writer.row("maneuvers", row)
        finally:
            self.writer.close()
        return CoreSummary(len(chunks), len(self.tracklets), self.counts["assessments"],
                           self.counts["fits"], self.counts["failures"],
                           self.counts["reacquired"], self.counts["initiated"],
                           self.counts["matched"], self.counts["located"],
                           self.counts["refined"], self.rejected,
                           {k: (v[0], v[1]) for k, v in self.seconds.items()})

    def _night_end(self, object_id: str, stamp_ns: int) -> int:
        """UTC POSIX ns of the end of the object's night holding ``stamp_ns``: local noon.

        Local noon at the object's sub-satellite longitude of its latest estimate (the
        sites that see a GEO object sit near its longitude, so their nights fall between two
        of its noons).
        """
        prior = self.tracks[object_id].prior
        g = greenwich_sidereal_angle(prior.epoch)
        longitude = math.atan2(prior.cartesian[1], prior.cartesian[0]) - g  # rad east
        # mean solar noon at longitude L is 12:00 UTC - L / (2 pi) days
        offset = int(((0.5 - longitude / TWO_PI) % 1.0) * PERIOD_S * 1e9)
        day = int(PERIOD_S * 1e9)
        return ((stamp_ns - offset) // day + 1) * day + offset

    def _chunk(self, batch: list[TrackletRecord], end_ns: int) -> None:
        """Associate one chunk's tracklets; close the nights that ended by ``end_ns``."""
        catalogue = {k: OrbitState(t.prior.epoch, t.prior.cartesian, t.prior.covariance)
                     for k, t in self.tracks.items()}  # fmt: skip
        results = self._timed("association", associate, batch, self.sites, catalogue,
                              self.config, self.srp)
        gate = self.config.gate
        second = self._timed("association", reacquire, batch, results, self.sites, catalogue,
                             self.reacquire, self.config, self.srp)
        reacquired: set[str] = set()
        for j, r in second.items():
            if r.decision == ASSIGNED:
                results[j] = r
                reacquired.add(r.object_id)
                self.counts["reacquired"] += 1
        for object_id in sorted(reacquired & set(self.session)):
            self._close(object_id)  # a burn hypothesis starts a new night: never mix them
        for tracklet, r in zip(batch, results, strict=True):
            self.rows[(r.site_id, r.tracklet_id)] = [
                r.tracklet_id, r.site_id, r.epoch.utc_iso(3), DECISIONS[r.decision], r.object_id,
                r.statistic, DOF, gate, r.runner_up_id, r.runner_up_statistic]
            if r.decision == ASSIGNED:
                self.session.setdefault(r.object_id, []).extend(tracklet.observations)
        self._initiate([t for t, r in zip(batch, results, strict=True) if r.decision == NEW],
                       catalogue)
        for object_id in sorted(self.session):
            first = min(o.stamp_ns for o in self.session[object_id])
            if self._night_end(object_id, first) <= end_ns:
                self._close(object_id)

    def _initiate(self, fresh: list[TrackletRecord], catalogue: dict[str, OrbitState]) -> None:
        """Pool the NEW tracklets; catalogue what ``TrackletPool.initiate`` promotes.

        A confirmed group that matches an object of ``catalogue`` (``initiation_matching``,
        as ``association_node`` passes its catalogue) is forwarded to it instead: its
        tracklets join the object's open night, their rows ``assigned`` (MATCHED).
        """
        clutter = self.pool.add(fresh, self.sites)
        promoted = self._timed("initiation", self.pool.initiate, self.sites, self.config,
                               catalogue)
        for key in clutter + self.pool.expire():
            self.rows[key][3] = "clutter"
        for new in promoted:
            (self._forward if new.matched else self._promote)(new)

    def _forward(self, new: Initiated) -> None:
        """A group found to be the catalogued ``new.object_id``: its tracklets are its data."""
        for key in new.tracklets:
            row = self.rows[key]
            row[3:8] = "assigned", new.object_id, new.match.statistic, STATE_DOF, new.match.gate
            self.session.setdefault(new.object_id, []).extend(self.records[key].observations)
        self.counts["matched"] += len(new.tracklets)

    def _promote(self, new: Initiated) -> None:
        """A new catalogue object from its confirming fit (the pool's default SRP data)."""
        fit = new.fit
        config = self.pool.config
        self.tracks[new.object_id] = _Track(
            _prior(fit), WindowFitConfig(forces=self.forces, mass=config.mass, area=config.area,
                                         cr=config.cr, settings=SOLVED_CR),
            last_epoch=fit.epoch)
        self.counts["initiated"] += 1
        for key in new.tracklets:
            row = self.rows[key]
            row[3], row[4], row[5] = "new", new.object_id, new.chi2_per_dof
        self._estimate(new.object_id, fit, fit.epoch, len(new.tracklets))

    def _close(self, object_id: str) -> None:
        records = sorted(self.session.pop(object_id), key=lambda o: o.stamp_ns)
        self._object_night(object_id, records)

    def _object_night(self, object_id: str, records: list[ObservationRecord]) -> None:
        track = self.tracks[object_id]
        period = int((records[0].stamp_ns - self.tracklets[0].stamp_ns) // int(PERIOD_S * 1e9))
        night = [_tracked(o, object_id) for o in records]
        if track.last_epoch is None:  # the initial catalogue entry: nothing to test against
            self._update(object_id, track, night)
            return
        if track.pending is not None:  # restarted: one orbit through the post-burn nights?
            self._post_burn_night(object_id, track, night, period)
            return
        problem = NightProblem(track.prior, records_observations(records, self.sites))
        search, searched = None, night
        if (track.before is not None  # the burn may lie in the previous night (its tail)
                and track.before[2][0].epoch - track.before[0].epoch > 0.0):
            searched = track.before[2] + night
            search = NightProblem(track.before[0], observations_of(
                searched, [self.sites[o.site_id] for o in searched]))
        (answer,) = self._timed("assessment", assess_and_locate, [problem],
                                DetectionConfig(window=track.config), self.location,
                                [search])  # fmt: skip
        if isinstance(answer, Exception):
            self._untested(object_id, period, night, answer)
            return
        a, where = answer
        self.counts["assessments"] += 1
        self.writer.row("assessments", [object_id, period, a.epoch.utc_iso(3), a.detected,
                                        a.residual_chi2, a.residual_dof, a.residual_gate,
                                        *a.element_chi2, a.element_gate, a.message])
        if not a.detected:
            self._update(object_id, track, night)
            return
        if search is not None and isinstance(where, BurnLocation):
            prior, last_pre = track.before[:2]  # type: ignore[index]
        else:  # searched in the night alone, or not at all: the burn before the night
            prior, last_pre, searched = track.prior, track.last_epoch or track.prior.epoch, night
        test = located(NightTest(a, prior, last_pre, searched[0].epoch, night[-1].epoch),
                       searched, where)
        if test.location_error:
            print(f"{object_id}: burn not located: {test.location_error}")
        post = test.assessment.post_fit
        post = post if post is not None and post.status == 0 else None
        if test.location is not None and test.location.earliest:
            self.counts["located"] += 1
        self._restart(object_id, track, searched[test.location.latest if test.location else 0:],
                      post, _Pending(test, a.residual_chi2, a.residual_gate, a.element_group,
                                     a.epoch))  # fmt: skip

    def _untested(self, object_id: str, period: int, night: list[TrackedObservation],
                  err: Exception) -> None:
        """A night whose test raised: counted, logged in ``assessments.csv``, left out."""
        self.counts["failures"] += 1
        self.writer.row("assessments", [object_id, period, night[-1].epoch.utc_iso(3), False,
                                        *[math.nan] * 7, f"not tested: {err}"])

    def _restart(self, object_id: str, track: _Track, night: list[TrackedObservation],
                 post: FitResult | None, pending: _Pending) -> None:
        """Restart the track at a detected burn from the fit ``post`` of its post-burn part.

        The burn is estimated from it at once (revision 0). Without one (that fit did not
        converge, or the post-burn part is a tail too short to fit) the track awaits its
        next night (``_post_burn_night``), with no estimate of the burn yet.
        """
        track.segment = [night]
        track.last_epoch = night[-1].epoch
        track.pending, track.awaiting, track.before = pending, post is None, None
        track.refining = None
        if post is None:  # the detection is reported now, its burn estimate when it can be
            self._event(object_id, pending, None, 0)
            return
        track.prior = _prior(post)
        self._adopt_cr(object_id, track, post)
        self._estimate(object_id, post, night[0].epoch, len(night), POST_BURN_MESSAGE)
        self._burn(object_id, pending, track.prior, track.config, 0)

    def _first_post_burn_fit(self, object_id: str, track: _Track,
                             night: list[TrackedObservation]) -> None:
        """Fit the post-burn nights of a track awaiting its first post-burn estimate.

        The fit has no a priori (started from the prior's state); converged, it is the
        track's estimate and the burn is estimated from it (revision 1: the detection's row,
        revision 0, had no dv, as the node's event), and the next
        night gets the post-burn test.
        """
        track.segment = (track.segment + [night])[-NIGHTS_PER_WINDOW:]
        track.last_epoch = night[-1].epoch
        window = [o for n in track.segment for o in n]
        start = PriorEstimate(track.prior.epoch, track.prior.cartesian, None)
        outcome = self._timed("fit", fit_window, window, [self.sites[o.site_id] for o in window],
                              "hybrid", start, track.config)  # fmt: skip
        self.counts["fits"] += 1
        if not outcome.converged:
            self.counts["failures"] += 1
            return
        track.prior, track.awaiting = _prior(outcome.result), False
        self._adopt_cr(object_id, track, outcome.result)
        self._estimate(object_id, outcome.result, window[0].epoch, len(window),
                       POST_BURN_MESSAGE)  # fmt: skip
        # revision 1: the event (revision 0) was reported at detection, without a dv
        self._burn(object_id, track.pending, track.prior, track.config, 1)  # type: ignore

    def _post_burn_night(self, object_id: str, track: _Track,
                         night: list[TrackedObservation], period: int) -> None:
        """Test a restarted track's new night by ``post_burn_test``; update or restart.

        A track awaiting its first post-burn estimate is fitted with the night untested
        (``_first_post_burn_fit``, as the node's next window).
        """
        if track.awaiting:
            self._first_post_burn_fit(object_id, track, night)
            return
        segment = [o for n in track.segment for o in n]
        try:
            t = self._timed("assessment", post_burn_test, segment,
                            [self.sites[o.site_id] for o in segment], night,
                            [self.sites[o.site_id] for o in night], track.prior,
                            DetectionConfig().false_alarm_probability, track.config)
        except ValueError as err:  # a fit failed: the night joins the segment untested
            self._untested(object_id, period, night, err)
            track.segment.append(night)
            track.last_epoch = night[-1].epoch
            return
        self.counts["assessments"] += 1
        self.writer.row("assessments", [object_id, period, night[-1].epoch.utc_iso(3),
                                        t.detected, t.statistic, t.dof, t.gate,
                                        *[math.nan] * 4, POST_BURN_TEST])
        if t.detected:
            self._post_burn_detection(object_id, track, night, segment, t)
            return
        pending, track.pending = track.pending, None
        track.segment = (track.segment + [night])[-NIGHTS_PER_WINDOW:]
        track.last_epoch = night[-1].epoch
        track.prior = _prior(t.joint)
        self._adopt_cr(object_id, track, t.joint)
        self._estimate(object_id, t.joint, segment[0].epoch, len(segment) + len(night))
        revision = self._revision(object_id, pending) + 1
        est = self._burn(object_id, pending, track.prior, track.config, revision)
        opened = refining(pending.test, est, revision, self.refine_windows)
        track.refining = None if opened is None else (pending, opened)

    def _post_burn_detection(self, object_id: str, track: _Track,
                             night: list[TrackedObservation],
                             segment: list[TrackedObservation], t: PostBurnTest) -> None:
        """Restart at a burn the post-burn test detected, located inside ``night``.

        ``maneuver_tracking.post_burn_detections`` (as the node): located against the
        segment's fit, as the ordinary test's detections against the prior; a located
        post-burn part shorter than ``min_restart_span``, or one without a converged fit,
        does not restart the track: it awaits its next night (``awaits_next_night``).
        """
        window = Window(object_id, tuple(segment + night), (len(segment), len(night)), 0)
        (test,) = self._timed("assessment", post_burn_detections, [
            (window, [self.sites[o.site_id] for o in window.observations], t, track.prior)],
            DetectionConfig(window=track.config), self.location)  # fmt: skip
        if test.location_error:
            print(f"{object_id}: burn not located: {test.location_error}")
        k = 0 if test.location is None else test.location.latest
        self.counts["located"] += test.location is not None and test.location.earliest > 0
        post = None if awaits_next_night(test, self.location) else test.assessment.post_fit
        self._restart(object_id, track, night[k:], post,
                      _Pending(test, t.statistic, t.gate, "", test.detected_at))  # fmt: skip

    def _update(self, object_id: str, track: _Track, night: list[TrackedObservation]) -> None:
        """Refit the object's window with ``night`` from its latest estimate."""
        track.segment = (track.segment + [night])[-NIGHTS_PER_WINDOW:]
        window = [o for n in track.segment for o in n]
        outcome = self._timed("fit", fit_window, window, [self.sites[o.site_id] for o in window],
                              "hybrid", track.prior,
                              replace(track.config,
                                      apriori_scale=float(len(track.segment))))  # fmt: skip
        self.counts["fits"] += 1
        previous = (track.prior, track.last_epoch or track.prior.epoch, night)
        track.last_epoch = night[-1].epoch
        track.before = None
        if not outcome.converged:
            self.counts["failures"] += 1
            return
        track.prior = _prior(outcome.result)
        track.before = previous if track.pending is None else None
        self._adopt_cr(object_id, track, outcome.result)
        self._estimate(object_id, outcome.result, window[0].epoch, len(window))
        if track.refining is not None:
            self._refine(object_id, track)

    def _refine(self, object_id: str, track: _Track) -> None:
        """Re-estimate the refining burn from the track's new estimate (``burn_refinement``)."""
        pending, opened = track.refining  # type: ignore[misc]
        est = self._estimate_burn(object_id, pending, track.prior, track.config)
        publish, after = refined(opened, est)
        if publish:
            self.counts["refined"] += 1
            self._event(object_id, pending, est, opened.revision + 1)
        track.refining = None if after is None else (pending, after)

    def _adopt_cr(self, object_id: str, track: _Track, fit: FitResult) -> None:
        """Adopt the C_r of a fit that solved it (an initiated object's) for the track's next
        fits and tests and for the association's predictions (not a non-positive one)."""
        if "cr" not in fit.parameter_names or not fit.parameter("cr")[0] > 0.0:
            return
        cr = fit.parameter("cr")[0]
        track.config = replace(track.config, cr=cr)
        self.srp[object_id] = (track.config.mass, track.config.area, cr)

    def _estimate(self, object_id: str, fit: FitResult, start: Epoch, used: int,
                  message: str = "") -> None:
        row = _fit_row(object_id, fit, start, used)
        row["message"] = message or row["message"]
        self.writer.row("estimates", row)

    def _burn(self, object_id: str, p: _Pending, post: PriorEstimate, config: WindowFitConfig,
              revision: int) -> BurnEstimate | None:
        """Estimate burn ``p`` from the post-burn estimate ``post``; its ``maneuvers.csv`` row.

        A later revision of the burn (same object and gap) replaces the earlier row; a burn
        that cannot be estimated keeps its row without an estimate (:meth:`_event`).
        Returns the estimate (None: it failed).
        """
        est = self._estimate_burn(object_id, p, post, config)
        self._event(object_id, p, est, revision)
        return est

    def _estimate_burn(self, object_id: str, p: _Pending, post: PriorEstimate,
                       config: WindowFitConfig) -> BurnEstimate | None:
        """``estimate_burn`` of burn ``p`` from ``post`` (None, counted, when it fails)."""
        try:
            return self._timed("burn", estimate_burn, p.pre, post, p.last_pre, p.first_post,
                               config, radial_free=None)  # fmt: skip
        except (ValueError, ElementError) as err:
            self.counts["failures"] += 1
            print(f"{object_id}: burn not estimated: {err}")
            return None

    def _revision(self, object_id: str, p: _Pending) -> int:
        """The latest revision written for burn ``p`` (-1: none)."""
        row = self.events.get((object_id, p.last_pre.utc_iso(3), p.first_post.utc_iso(3)))
        return -1 if row is None else int(row.get("revision", 0))

    def _event(self, object_id: str, p: _Pending, est: BurnEstimate | None,
               revision: int) -> None:
        """Write (or replace) the ``maneuvers.csv`` row of burn ``p`` with its estimate.

        Without one (``est`` None: a located tail awaiting its next night, or an estimate
        that failed) the row says the detection and its gap, as the node's ManeuverEvent
        without a burn estimate does: the epoch at mid-gap with the sigma of a uniform
        distribution over it, the gap as its window, the dv and its sigmas NaN.
        """
        key = (object_id, p.last_pre.utc_iso(3), p.first_post.utc_iso(3))
        if est is None:
            if key in self.events:  # an earlier revision's estimate stands
                return
            gap = p.first_post - p.last_pre
            fields = [(p.last_pre + 0.5 * gap).utc_iso(3), gap / math.sqrt(12.0), key[1],
                      key[2], *[math.nan] * 6]  # fmt: skip
        else:
            fields = [est.epoch.utc_iso(3), est.sigma, est.window[0].utc_iso(3),
                      est.window[1].utc_iso(3), *est.dv_ric,
                      *np.sqrt(np.diag(est.dv_covariance))]  # fmt: skip
        row = dict(zip(MANEUVER_COLUMNS, [*key, *fields, p.statistic, p.gate, p.group,
                                          p.detected.utc_iso(3)], strict=False))  # fmt: skip
        if "revision" in MANEUVER_COLUMNS:
            row["revision"] = revision
        self.events[key] = row
