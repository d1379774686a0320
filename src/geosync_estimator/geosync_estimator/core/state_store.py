"""Durable estimator state in one SQLite file: what a restarted node rebuilds from.

The model is rosbag2's own sqlite3 storage: WAL journal, one transaction per batch. The file
``<state_dir>/estimator_state.db3`` holds

- ``observations``: the accepted observations the tracking store retains (open nights and the
  closed ones the next window needs); pruned ones are deleted in the batch that pruned them;
- ``tracks``: each object's window bookkeeping (:class:`~.tracking.TrackMarks`);
- ``sites``: the known sensor sites;
- ``pending``: windows emitted but not yet fitted (one row per window and state space),
  with their observations (they may already be pruned from ``observations``);
- ``priors``: the latest converged estimate per object (:class:`~.window_fit.PriorEstimate`,
  with the C_r it was fitted with and its sigma: ``cr`` NULL = the configured one);
- ``cuts``: per object, the first post-burn observation of its latest detected maneuver
  (the track is cut there, :meth:`~.tracking.TrackingStore.cut`; no earlier observation
  enters a window again); ``burns``: the detection epochs of its maneuvers; ``history``: its
  converged estimates (epoch, hybrid elements, covariance) for the characterisation,
  bounded by the node (:mod:`~.maneuver_tracking`); ``open_burns``: per object, the
  detection whose burn awaits its re-estimate from the first converged multi-night
  post-burn window (``ManeuverEvent`` revision 1; its night's own fit is not kept), or
  awaits its first post-burn estimate (``NightTest.awaiting``; with the latest revision
  published, ``NightTest.revision``, in the same JSON row: absent from older rows), or is
  refined by later post-burn windows (``NightTest.refine_left``, ``dv_trace``; absent from
  older rows: 0 and inf, not refined);
- ``meta``: the tracking store's reference epoch and, in fixed-window mode, the index of
  its latest closed boundary (``closed_boundary``; :mod:`~.tracking`).

Durability: ``synchronous=NORMAL`` in WAL mode. A committed transaction is in the WAL file
(the OS page cache) before ``commit`` returns, so it survives the death of the process
(``kill -9``, a crash) -- the case this store exists for; only a power loss or an OS crash
can lose the last transactions, and never corrupts the file (SQLite's documentation on
``PRAGMA synchronous``). ``FULL`` would add an fsync per batch for that case alone.

Schema version 2 stores each observation's angle type, reduction and RA/Dec frame and the
RA/Dec pair beside az/el. A version-1 file (az/el only) is migrated in place when opened, in
one transaction: its observations become AZEL, "geometric" (what version 1 meant); its pending
windows keep their 7-value rows, read the same way. Version 3 stores a pending window's
estimate epoch (fixed windows: the closing boundary; NULL: its last observation, what
versions 1 and 2 meant); older files gain the two columns when opened. Version 4 adds
``tracks.restarted`` (0 in older files: no track was cut) and the tables ``cuts``, ``burns``
and ``history`` (empty in older files: no maneuver detected, no history yet). Version 5
adds ``open_burns`` (empty in older files: no burn awaits its revision 1). Version 6 adds
``priors.cr`` and ``priors.cr_sigma`` (NULL and 0 in older files: fitted with the configured
C_r, what they meant), and the same pair in an open burn's pre-burn estimate (absent from
older rows: read as None and 0).

Epochs are stored exactly as their TT two-part Julian date (two REAL columns); times within
the tracking store as its float seconds since the reference, so a restored store compares
and prunes exactly as the one that wrote it. No ROS, no message types (pure core).
"""

from __future__ import annotations

import fcntl
import json
import math
import sqlite3
import threading
from collections.abc import Iterable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from geosync_propagator.core.observation import Site
from geosync_propagator.core.timescales import Epoch

from .characterisation import ElementRecord
from .maneuver_detection import ManeuverAssessment
from .maneuver_tracking import NightTest
from .tracking import Changes, TrackedObservation, TrackMarks, Window
from .window_fit import PriorEstimate

#: Version of the layout below (``PRAGMA user_version``); a file with a higher one is refused.
SCHEMA_VERSION = 6
FILE_NAME = "estimator_state.db3"
#: s, longest a commit waits for a writer outside this store (e.g. an inspection tool holding
#: the file) before it fails; the node then retries the batch at its next flush.
BUSY_TIMEOUT_S = 1.0

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value REAL NOT NULL);
CREATE TABLE IF NOT EXISTS sites (
    site_id TEXT PRIMARY KEY, lat REAL NOT NULL, lon REAL NOT NULL, h REAL NOT NULL);
CREATE TABLE IF NOT EXISTS observations (
    id INTEGER PRIMARY KEY, object_id TEXT NOT NULL, t REAL NOT NULL,
    site_id TEXT NOT NULL, tt1 REAL NOT NULL, tt2 REAL NOT NULL, azimuth REAL NOT NULL,
    elevation REAL NOT NULL, sigma_azimuth REAL NOT NULL, sigma_elevation REAL NOT NULL,
    angle_type TEXT NOT NULL DEFAULT 'AZEL', reduction TEXT NOT NULL DEFAULT 'geometric',
    frame TEXT NOT NULL DEFAULT 'GCRF', right_ascension REAL NOT NULL DEFAULT 0,
    declination REAL NOT NULL DEFAULT 0, sigma_right_ascension REAL NOT NULL DEFAULT 0,
    sigma_declination REAL NOT NULL DEFAULT 0);
CREATE INDEX IF NOT EXISTS observations_by_object ON observations (object_id, t);
CREATE TABLE IF NOT EXISTS tracks (
    object_id TEXT PRIMARY KEY, closed_through REAL, emitted_nights INTEGER NOT NULL,
    windows INTEGER NOT NULL, horizon REAL, restarted INTEGER NOT NULL DEFAULT 0);
CREATE TABLE IF NOT EXISTS pending (
    object_id TEXT NOT NULL, sequence INTEGER NOT NULL, space TEXT NOT NULL,
    night_sizes TEXT NOT NULL, observations TEXT NOT NULL, tt1 REAL, tt2 REAL,
    PRIMARY KEY (object_id, sequence, space));
CREATE TABLE IF NOT EXISTS priors (
    object_id TEXT PRIMARY KEY, tt1 REAL NOT NULL, tt2 REAL NOT NULL, cartesian TEXT NOT NULL,
    covariance TEXT, method TEXT NOT NULL, cr REAL, cr_sigma REAL NOT NULL DEFAULT 0);
CREATE TABLE IF NOT EXISTS cuts (object_id TEXT PRIMARY KEY, tt1 REAL NOT NULL, tt2 REAL NOT NULL);
CREATE TABLE IF NOT EXISTS burns (
    object_id TEXT NOT NULL, tt1 REAL NOT NULL, tt2 REAL NOT NULL,
    PRIMARY KEY (object_id, tt1, tt2));
CREATE TABLE IF NOT EXISTS history (
    object_id TEXT NOT NULL, tt1 REAL NOT NULL, tt2 REAL NOT NULL, hybrid TEXT NOT NULL,
    covariance TEXT NOT NULL, PRIMARY KEY (object_id, tt1, tt2));
CREATE TABLE IF NOT EXISTS open_burns (object_id TEXT PRIMARY KEY, detection TEXT NOT NULL);
"""
#: Version 1 -> 2: the columns version 2 added (their defaults are what version 1 meant).
_MIGRATE_1_TO_2 = """
ALTER TABLE observations ADD COLUMN angle_type TEXT NOT NULL DEFAULT 'AZEL';
ALTER TABLE observations ADD COLUMN reduction TEXT NOT NULL DEFAULT 'geometric';
ALTER TABLE observations ADD COLUMN frame TEXT NOT NULL DEFAULT 'GCRF';
ALTER TABLE observations ADD COLUMN right_ascension REAL NOT NULL DEFAULT 0;
ALTER TABLE observations ADD COLUMN declination REAL NOT NULL DEFAULT 0;
ALTER TABLE observations ADD COLUMN sigma_right_ascension REAL NOT NULL DEFAULT 0;
ALTER TABLE observations ADD COLUMN sigma_declination REAL NOT NULL DEFAULT 0;
"""
#: Version 2 -> 3: the estimate epoch of a pending window (NULL: its last observation).
_MIGRATE_2_TO_3 = """
ALTER TABLE pending ADD COLUMN tt1 REAL;
ALTER TABLE pending ADD COLUMN tt2 REAL;
"""
#: Version 3 -> 4: whether a track was cut at a maneuver (the new tables are in ``_SCHEMA``).
_MIGRATE_3_TO_4 = """
ALTER TABLE tracks ADD COLUMN restarted INTEGER NOT NULL DEFAULT 0;
"""
#: Version 5 -> 6: the C_r a prior was fitted with (NULL: the configured one) and its sigma.
_MIGRATE_5_TO_6 = """
ALTER TABLE priors ADD COLUMN cr REAL;
ALTER TABLE priors ADD COLUMN cr_sigma REAL NOT NULL DEFAULT 0;
"""
_PRIOR_COLUMNS = "object_id, tt1, tt2, cartesian, covariance, method, cr, cr_sigma"
_OBSERVATION_COLUMNS = ("object_id, t, site_id, tt1, tt2, azimuth, elevation, sigma_azimuth, "
                        "sigma_elevation, angle_type, reduction, frame, right_ascension, "
                        "declination, sigma_right_ascension, sigma_declination")  # fmt: skip


class StateStoreError(ValueError):
    """The state file cannot be used (not a database, a newer schema, ...); ``path`` names it."""

    def __init__(self, message: str, path: Path) -> None:
        super().__init__(f"{path}: {message}")
        self.path = path


@dataclass(frozen=True)
class PendingFit:
    """A window emitted for fitting in state space ``space`` and not fitted yet."""

    window: Window
    space: str


@dataclass(frozen=True)
class SavedState:
    """Everything :meth:`StateStore.load` read back (see the module docstring)."""

    reference: Epoch | None
    sites: dict[str, Site]
    marks: dict[str, TrackMarks]
    observations: list[tuple[float, TrackedObservation]]
    pending: list[PendingFit]
    priors: dict[str, PriorEstimate]
    closed_boundary: int | None = None
    cuts: dict[str, Epoch] = field(default_factory=dict)
    burns: dict[str, list[Epoch]] = field(default_factory=dict)
    history: dict[str, list[ElementRecord]] = field(default_factory=dict)
    open_burns: dict[str, NightTest] = field(default_factory=dict)


def _epoch_json(epoch: Epoch) -> list[float]:
    return list(epoch.tt_jd())


def _from_epoch_json(value: list[float]) -> Epoch:
    return Epoch.from_tt_jd(*value)


def _detection_json(test: NightTest) -> str:
    """``test`` as JSON (exact: epochs as TT two-part JD, floats as JSON numbers).

    ``"prior"``: ``[epoch, state, covariance, method, cr, cr_sigma]`` (version 6; the last
    two absent in older rows); ``"track"``: ``[awaiting, revision, refine_left, dv_trace]``
    (absent in older rows: not awaiting, revision 0; the last two absent in rows written
    before ``burn_refinement``: 0 and inf). ``dv_trace`` inf (no dv published yet) is stored
    as null: JSON has no infinity.
    """
    a, p = test.assessment, test.prior
    return json.dumps({
        "prior": [_epoch_json(p.epoch), np.asarray(p.cartesian, float).tolist(),
                  None if p.covariance is None
                  else np.asarray(p.covariance, float).ravel().tolist(), p.method, p.cr,
                  p.cr_sigma],
        "gap": [_epoch_json(e) for e in (test.last_pre, test.first_post, test.detected_at)],
        "track": [test.awaiting, test.revision, test.refine_left,
                  _finite_or_none(test.dv_trace)],
        "assessment": [a.detected, _epoch_json(a.epoch), a.residual_chi2, a.residual_dof,
                       a.residual_gate, np.asarray(a.element_chi2, float).tolist(),
                       a.element_gate, a.element_group, a.false_alarm_probability,
                       np.asarray(a.prior_state, float).tolist(),
                       np.asarray(a.prior_covariance, float).ravel().tolist(), a.message]})


def _detection(text: str) -> NightTest:
    """Return the NightTest of :func:`_detection_json` (``post_fit``, its night's fit: None)."""
    d = json.loads(text)
    epoch, state, cov, method, *srp = d["prior"]
    prior = _prior(_from_epoch_json(epoch), state, cov, method, *srp)
    detected, t_c, chi2_r, dof, gate_r, element, gate_e, group, p, x, pc, message = (
        d["assessment"])
    assessment = ManeuverAssessment(detected, _from_epoch_json(t_c), chi2_r, dof, gate_r,
                                    np.array(element, float), gate_e, group, p, np.array(x),
                                    np.reshape(pc, (6, 6)), None, message)  # fmt: skip
    awaiting, revision, refine_left, dv_trace = [*d.get("track", (False, 0)), 0, None][:4]
    return NightTest(assessment, prior, *(_from_epoch_json(e) for e in d["gap"]),
                     awaiting=bool(awaiting), revision=int(revision),
                     refine_left=int(refine_left),
                     dv_trace=math.inf if dv_trace is None else float(dv_trace))  # fmt: skip


def _prior(epoch: Epoch, state: list[float], covariance: list[float] | None, method: str,
           cr: float | None = None, cr_sigma: float = 0.0) -> PriorEstimate:
    """Return a stored prior (row-major covariance; ``cr`` absent: the configured one)."""
    return PriorEstimate(epoch, np.array(state),
                         None if covariance is None else np.reshape(covariance, (6, 6)),
                         method, cr, cr_sigma)  # fmt: skip


def _finite_or_none(value: float) -> float | None:
    return value if math.isfinite(value) else None


def _or_minus_inf(value: float | None) -> float:
    return -math.inf if value is None else value


def _observation_row(obs: TrackedObservation) -> list[object]:
    """Return the stored values of ``obs`` (the observation columns after ``t``).

    ``[site_id, tt1, tt2, azimuth, elevation, sigma_azimuth, sigma_elevation, angle_type,
    reduction, frame, right_ascension, declination, sigma_right_ascension,
    sigma_declination]``.
    """
    return [obs.site_id, *obs.epoch.tt_jd(), obs.azimuth, obs.elevation, obs.sigma_azimuth,
            obs.sigma_elevation, obs.angle_type, obs.reduction, obs.frame, obs.right_ascension,
            obs.declination, obs.sigma_right_ascension, obs.sigma_declination]  # fmt: skip


def _observation(object_id: str, row: list) -> TrackedObservation:
    """Rebuild the observation of ``object_id`` that :func:`_observation_row` wrote.

    A version-1 row (the first 7 values) is an AZEL observation: the fields it lacks take
    their defaults.
    """
    site_id, tt1, tt2, *values = row
    return TrackedObservation(object_id, site_id, Epoch.from_tt_jd(tt1, tt2), *values)


@contextmanager
def _transaction(db: sqlite3.Connection) -> Iterator[None]:
    """``BEGIN IMMEDIATE`` ... ``COMMIT`` (``ROLLBACK`` if the block raises)."""
    db.execute("BEGIN IMMEDIATE")
    try:
        yield
    except BaseException:
        db.execute("ROLLBACK")
        raise
    db.execute("COMMIT")


class StateStore:
    """The durable estimator state in ``directory / name`` (the directory is created).

    One process at a time: an exclusive ``flock`` on ``<file>.lock`` is held while the
    store is open (the kernel releases it when the process dies, even by ``kill -9``).
    Thread-safe: one connection behind a lock (the node writes batches from its executor
    thread and fit results from its worker).

    ``settings`` are the values the saved nights and windows depend on (the node's
    ``night_gap`` and ``nights_per_window``): written into a new file, compared with those of
    an existing one.

    Raises
    ------
    StateStoreError
        The file is in use by another process, is not an SQLite database, has a newer
        schema, cannot use WAL, or was written with other ``settings``.

    """

    def __init__(self, directory: str | Path, name: str = FILE_NAME,
                 settings: Mapping[str, float] | None = None) -> None:
        self.path = Path(directory) / name
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._owner = open(self.path.with_name(name + ".lock"), "w")  # noqa: SIM115 - held
        try:
            fcntl.flock(self._owner, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self._owner.close()
            raise StateStoreError("in use by another process (one estimator per state file)",
                                  self.path) from None  # fmt: skip
        self._lock = threading.Lock()
        self._db = sqlite3.connect(self.path, timeout=BUSY_TIMEOUT_S, check_same_thread=False,
                                   isolation_level=None)  # fmt: skip
        try:
            version = self._db.execute("PRAGMA user_version").fetchone()[0]
            if version > SCHEMA_VERSION:
                raise StateStoreError(f"schema version {version} is newer than this "
                                      f"estimator's {SCHEMA_VERSION}", self.path)  # fmt: skip
            mode = self._db.execute("PRAGMA journal_mode=WAL").fetchone()[0]
            if mode != "wal":
                raise StateStoreError(f"cannot use WAL journal mode (got {mode!r})", self.path)
            self._db.execute("PRAGMA synchronous=NORMAL")
            migration = ((_MIGRATE_1_TO_2 if version == 1 else "")
                         + (_MIGRATE_2_TO_3 if version in (1, 2) else "")
                         + (_MIGRATE_3_TO_4 if version in (1, 2, 3) else "")
                         + (_MIGRATE_5_TO_6 if 1 <= version <= 5 else ""))  # fmt: skip
            self._db.executescript(f"BEGIN IMMEDIATE; {migration} {_SCHEMA} "
                                   f"PRAGMA user_version = {SCHEMA_VERSION}; COMMIT;")
            self._keep_settings(dict(settings or {}))
        except sqlite3.DatabaseError as error:
            self.close()
            raise StateStoreError(f"not a usable estimator state file ({error})",
                                  self.path) from None  # fmt: skip
        except StateStoreError:
            self.close()
            raise

    def _keep_settings(self, settings: dict[str, float]) -> None:
        """Store ``settings`` in a new file; refuse a file written with other values."""
        stored = dict(self._db.execute("SELECT key, value FROM meta WHERE key LIKE 'setting.%'"))
        # identity of a configuration, not a numerical comparison: any change is a change
        changed = [f"{name} {stored[f'setting.{name}']!r} (now {value!r})"
                   for name, value in settings.items()
                   if stored.get(f"setting.{name}", value) != value]
        if changed:
            raise StateStoreError(f"written with {', '.join(changed)}: its nights and windows "
                                  "do not apply; use another state_dir", self.path)
        with _transaction(self._db):
            self._db.executemany("INSERT OR REPLACE INTO meta VALUES (?, ?)",
                                 ((f"setting.{k}", v) for k, v in settings.items()))

    # --- writing -------------------------------------------------------------------------
    def commit(self, reference: Epoch | None, changes: Changes,
               emitted: Iterable[PendingFit] = ()) -> None:
        """Write one batch in one transaction: observations, pruning, bookkeeping, windows.

        Parameters
        ----------
        reference : Epoch | None
            The tracking store's reference epoch (the ``t`` of ``changes`` counts from it).
        changes : Changes
            From :meth:`~.tracking.TrackingStore.pop_changes`.
        emitted : Iterable[PendingFit]
            Windows emitted in this batch, to be fitted.

        """
        db = self._db
        with self._lock, _transaction(db):
            if reference is not None:
                db.executemany("INSERT OR REPLACE INTO meta VALUES (?, ?)",
                               zip(("reference_tt1", "reference_tt2"), reference.tt_jd(),
                                   strict=True))  # fmt: skip
            if changes.closed_boundary is not None:
                db.execute("INSERT OR REPLACE INTO meta VALUES ('closed_boundary', ?)",
                           (changes.closed_boundary,))
            db.executemany(
                f"INSERT INTO observations ({_OBSERVATION_COLUMNS}) "
                f"VALUES ({', '.join('?' * len(_OBSERVATION_COLUMNS.split(',')))})",
                ([obs.object_id, t, *_observation_row(obs)] for t, obs in changes.added))
            for oid, mark in changes.marks.items():
                if math.isfinite(mark.horizon):
                    db.execute("DELETE FROM observations WHERE object_id = ? AND t < ?",
                               (oid, mark.horizon))  # fmt: skip
                db.execute("INSERT OR REPLACE INTO tracks VALUES (?, ?, ?, ?, ?, ?)",
                           (oid, _finite_or_none(mark.closed_through), mark.emitted_nights,
                            mark.windows, _finite_or_none(mark.horizon),
                            int(mark.restarted)))  # fmt: skip
            db.executemany(
                "INSERT OR REPLACE INTO pending VALUES (?, ?, ?, ?, ?, ?, ?)",
                ((p.window.object_id, p.window.sequence, p.space,
                  json.dumps(p.window.night_sizes),
                  json.dumps([_observation_row(o) for o in p.window.observations]),
                  *(p.window.epoch.tt_jd() if p.window.epoch is not None else (None, None)))
                 for p in emitted))  # fmt: skip

    def save_site(self, site_id: str, site: Site) -> None:
        """Write (or replace) a site."""
        with self._lock, _transaction(self._db):
            self._db.execute("INSERT OR REPLACE INTO sites VALUES (?, ?, ?, ?)",
                             (site_id, site.lat, site.lon, site.h))  # fmt: skip

    def finish_fit(self, done: PendingFit, prior: PriorEstimate | None, *,
                   drop_prior: bool = False, record: ElementRecord | None = None,
                   keep_from: Epoch | None = None, cut: Epoch | None = None,
                   burn: Epoch | None = None, open_burn: NightTest | None = None,
                   close_burn: bool = False) -> None:
        """Forget a fitted window and write what the fit changed, in one transaction.

        Parameters
        ----------
        done : PendingFit
            The fitted window (deleted from ``pending``).
        prior : PriorEstimate or None
            Stored as the object's latest converged estimate, if given.
        drop_prior : bool
            Delete the object's stored estimate (a post-burn restart that did not converge:
            the pre-burn estimate must never start a later window).
        record : ElementRecord or None
            Added to the object's history (replacing one at the same epoch).
        keep_from : Epoch or None
            History records and burns of the object before it are deleted (the bound).
        cut, burn : Epoch or None
            A detected maneuver: the track's cut (first post-burn observation) and the
            detection epoch.
        open_burn : NightTest or None
            Stored as the object's open burn, awaiting a revision or refined (replacing one).
        close_burn : bool
            Delete the object's open burn (re-estimated and refined, or given up).

        """
        oid = done.window.object_id
        db = self._db
        with self._lock, _transaction(db):
            db.execute("DELETE FROM pending WHERE object_id = ? AND sequence = ? AND "
                       "space = ?", (oid, done.window.sequence, done.space))
            if drop_prior:
                db.execute("DELETE FROM priors WHERE object_id = ?", (oid,))
            if prior is not None:
                self._write_prior(oid, prior)
            if cut is not None:
                db.execute("INSERT OR REPLACE INTO cuts VALUES (?, ?, ?)", (oid, *cut.tt_jd()))
            if burn is not None:
                db.execute("INSERT OR REPLACE INTO burns VALUES (?, ?, ?)",
                           (oid, *burn.tt_jd()))  # fmt: skip
            if close_burn:
                db.execute("DELETE FROM open_burns WHERE object_id = ?", (oid,))
            if open_burn is not None:
                db.execute("INSERT OR REPLACE INTO open_burns VALUES (?, ?)",
                           (oid, _detection_json(open_burn)))  # fmt: skip
            if record is not None:
                db.execute("INSERT OR REPLACE INTO history VALUES (?, ?, ?, ?, ?)",
                           (oid, *record.epoch.tt_jd(),
                            json.dumps(np.asarray(record.hybrid, float).tolist()),
                            json.dumps(np.asarray(record.covariance, float).ravel().tolist())))
            if keep_from is not None:
                # the same IEEE sum as the kept record's own: that record is not deleted
                oldest = sum(keep_from.tt_jd())
                for table in ("history", "burns"):
                    db.execute(f"DELETE FROM {table} WHERE object_id = ? AND tt1 + tt2 < ?",
                               (oid, oldest))  # fmt: skip

    def save_prior(self, object_id: str, prior: PriorEstimate) -> None:
        """Write (or replace) the latest converged estimate of ``object_id``."""
        with self._lock, _transaction(self._db):
            self._write_prior(object_id, prior)

    def _write_prior(self, object_id: str, prior: PriorEstimate) -> None:
        covariance = (None if prior.covariance is None
                      else json.dumps(np.asarray(prior.covariance, float).ravel().tolist()))
        self._db.execute(f"INSERT OR REPLACE INTO priors ({_PRIOR_COLUMNS}) VALUES "
                         f"(?, ?, ?, ?, ?, ?, ?, ?)",
                         (object_id, *prior.epoch.tt_jd(),
                          json.dumps(np.asarray(prior.cartesian, float).tolist()),
                          covariance, prior.method, prior.cr, prior.cr_sigma))  # fmt: skip

    # --- reading -------------------------------------------------------------------------
    def load(self) -> SavedState:
        """Read everything back (start-up); observations in the order they were accepted."""
        db = self._db
        with self._lock:
            meta = dict(db.execute("SELECT key, value FROM meta"))
            reference = (Epoch.from_tt_jd(meta["reference_tt1"], meta["reference_tt2"])
                         if "reference_tt1" in meta else None)  # fmt: skip
            sites = {sid: Site(lat, lon, h, sid)
                     for sid, lat, lon, h in db.execute("SELECT * FROM sites")}
            marks = {oid: TrackMarks(_or_minus_inf(closed), emitted, windows,
                                     _or_minus_inf(horizon), bool(restarted))
                     for oid, closed, emitted, windows, horizon, restarted
                     in db.execute("SELECT * FROM tracks")}  # fmt: skip
            observations = [(t, _observation(oid, row)) for oid, t, *row in db.execute(
                f"SELECT {_OBSERVATION_COLUMNS} FROM observations ORDER BY id")]
            pending = [
                PendingFit(Window(oid, tuple(_observation(oid, r) for r in json.loads(rows)),
                                  tuple(json.loads(sizes)), sequence,
                                  None if tt1 is None else Epoch.from_tt_jd(tt1, tt2)), space)
                for oid, sequence, space, sizes, rows, tt1, tt2 in db.execute(
                    "SELECT object_id, sequence, space, night_sizes, observations, tt1, tt2 "
                    "FROM pending ORDER BY rowid")]  # fmt: skip
            priors = {
                oid: _prior(Epoch.from_tt_jd(tt1, tt2), json.loads(state),
                            None if cov is None else json.loads(cov), method, cr, cr_sigma)
                for oid, tt1, tt2, state, cov, method, cr, cr_sigma in db.execute(
                    f"SELECT {_PRIOR_COLUMNS} FROM priors")}
            cuts = {oid: Epoch.from_tt_jd(tt1, tt2)
                    for oid, tt1, tt2 in db.execute("SELECT * FROM cuts")}
            burns: dict[str, list[Epoch]] = {}
            for oid, tt1, tt2 in db.execute("SELECT * FROM burns ORDER BY tt1 + tt2"):
                burns.setdefault(oid, []).append(Epoch.from_tt_jd(tt1, tt2))
            history: dict[str, list[ElementRecord]] = {}
            for oid, tt1, tt2, hybrid, cov in db.execute(
                    "SELECT * FROM history ORDER BY tt1 + tt2"):  # fmt: skip
                history.setdefault(oid, []).append(ElementRecord(
                    Epoch.from_tt_jd(tt1, tt2), np.array(json.loads(hybrid)),
                    np.reshape(json.loads(cov), (6, 6))))  # fmt: skip
            open_burns = {oid: _detection(text)
                          for oid, text in db.execute("SELECT * FROM open_burns")}
        boundary = meta.get("closed_boundary")
        return SavedState(reference, sites, marks, observations, pending, priors,
                          None if boundary is None else int(boundary), cuts, burns, history,
                          open_burns)

    def close(self) -> None:
        """Close the connection and release the file (everything committed is durable)."""
        with self._lock:
            self._db.close()
            self._owner.close()
