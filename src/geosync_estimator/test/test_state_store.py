"""StateStore: round trip, WAL mode, pruning, crash safety of a batch, refused files."""

from __future__ import annotations

import json
import math
import sqlite3
import subprocess
import sys
import textwrap
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from geosync_estimator.core.maneuver_detection import ManeuverAssessment
from geosync_estimator.core.maneuver_tracking import NightTest
from geosync_estimator.core.state_store import (
    FILE_NAME,
    SCHEMA_VERSION,
    PendingFit,
    StateStore,
    StateStoreError,
)
from geosync_estimator.core.tracking import TrackedObservation, TrackingConfig, TrackingStore
from geosync_estimator.core.window_fit import PriorEstimate
from geosync_propagator.core.observation import Site
from geosync_propagator.core.timescales import Epoch

T0 = Epoch.from_utc_iso("2005-07-02T06:00:00Z")
DAY = 86_400.0
AMOS = Site.from_degrees(20.7083, -156.2567, 3058.0, "AMOS")


def _obs(t_s: float, object_id: str = "TDRS-8") -> TrackedObservation:
    # az/el values with full 53-bit mantissas, so an inexact round trip would show
    return TrackedObservation(object_id, "AMOS", T0 + t_s, 1.0 + t_s / 7e5, 0.5 - t_s / 9e5,
                              9.696273622190779e-06, 1.1e-05)  # fmt: skip


def _tracking() -> TrackingStore:
    store = TrackingStore()
    store.set_site("AMOS", AMOS)
    return store


def _nights(store: TrackingStore, days: range, count: int = 4) -> None:
    for day in days:
        for k in range(count):
            assert store.add(_obs(day * DAY + 600.0 * k + 0.123456789)).accepted


def _store_with_pending_windows(directory: Path) -> tuple[StateStore, list]:
    """A store in ``directory`` holding three nights and their closed windows as pending."""
    tracking = _tracking()
    _nights(tracking, range(3))
    tracking.close_nights()
    windows = tracking.pop_ready()
    state = StateStore(directory)
    state.commit(tracking.reference, tracking.pop_changes(),
                 [PendingFit(w, "hybrid") for w in windows])  # fmt: skip
    return state, windows


#: A solved C_r and its sigma with full 53-bit mantissas (an inexact round trip would show).
SOLVED_CR = (52.81234567890123, 0.7123456789012345)


def _prior(seconds: float = 0.0, cr: tuple[float, float] | None = None) -> PriorEstimate:
    """A prior ``seconds`` after T0, fitted with the configured C_r or ``cr`` (C_r, sigma)."""
    rng = np.random.default_rng(5)
    a = rng.normal(size=(6, 6))
    return PriorEstimate(T0 + seconds, np.array([4.2e7, 1.1e3, -2.5e2, 0.01, 3074.6, 0.3]),
                         a @ a.T, "cartesian", *(cr or ()))  # fmt: skip


def _equal_prior(a: PriorEstimate, b: PriorEstimate) -> bool:
    return (a.epoch == b.epoch and a.method == b.method
            and np.array_equal(a.cartesian, b.cartesian)
            and np.array_equal(a.covariance, b.covariance)
            and (a.cr, a.cr_sigma) == (b.cr, b.cr_sigma))  # fmt: skip


def test_round_trip_is_exact_and_pruned_observations_are_deleted(tmp_path):
    tracking = _tracking()
    state = StateStore(tmp_path / "state")  # the directory is created
    state.save_site("AMOS", AMOS)
    _nights(tracking, range(2))
    state.commit(tracking.reference, tracking.pop_changes())
    _nights(tracking, range(2, 3), count=1)  # closes night 1: window (0, 1), night 0 pruned
    (window,) = tracking.pop_ready()
    pending = [PendingFit(window, "hybrid"), PendingFit(window, "cartesian")]
    state.commit(tracking.reference, tracking.pop_changes(), pending)
    state.save_prior("TDRS-8", _prior())
    state.close()

    saved = StateStore(tmp_path / "state").load()
    assert saved.reference == tracking.reference
    assert saved.sites == {"AMOS": AMOS}
    assert [o for _, o in saved.observations] == [o for n in tracking.nights("TDRS-8")
                                                  for o in n]  # exact, night 0 deleted
    assert len(saved.observations) == 5
    assert saved.pending == pending  # windows keep their (pruned) observations
    assert _equal_prior(saved.priors["TDRS-8"], _prior())
    copy = _tracking()
    copy.restore(saved.reference, saved.marks, saved.observations)
    assert copy.nights("TDRS-8") == tracking.nights("TDRS-8")


def test_finish_fit_forgets_the_window_and_keeps_the_prior(tmp_path):
    state, windows = _store_with_pending_windows(tmp_path)
    state.finish_fit(PendingFit(windows[0], "hybrid"), _prior(60.0))
    state.finish_fit(PendingFit(windows[1], "hybrid"), None)  # not converged: no prior
    saved = state.load()
    assert saved.pending == [] and list(saved.priors) == ["TDRS-8"]
    assert _equal_prior(saved.priors["TDRS-8"], _prior(60.0))
    prior = PriorEstimate(T0, np.ones(6), None, "hybrid")
    state.save_prior("TDRS-8", prior)  # a prior without covariance
    loaded = state.load().priors["TDRS-8"]
    assert loaded.covariance is None and np.array_equal(loaded.cartesian, np.ones(6))


def test_a_solved_cr_round_trips_exactly_and_is_replaced(tmp_path):
    """A prior's C_r and its sigma come back bit for bit (REAL columns), in the same file
    and in a reopened one; a later prior fitted with the configured C_r replaces them."""
    state, windows = _store_with_pending_windows(tmp_path)
    state.finish_fit(PendingFit(windows[0], "hybrid"), _prior(60.0, SOLVED_CR))
    assert _equal_prior(state.load().priors["TDRS-8"], _prior(60.0, SOLVED_CR))
    state.close()
    state = StateStore(tmp_path)
    assert _equal_prior(state.load().priors["TDRS-8"], _prior(60.0, SOLVED_CR))
    state.save_prior("TDRS-8", _prior(120.0))
    loaded = state.load().priors["TDRS-8"]
    assert (loaded.cr, loaded.cr_sigma) == (None, 0.0)


def _detection(prior: PriorEstimate) -> tuple[NightTest, ManeuverAssessment]:
    """A detection (its assessment's values with full mantissas, a NaN) against ``prior``."""
    rng = np.random.default_rng(5)
    assessment = ManeuverAssessment(True, T0 + DAY, 123.25, 40, 75.5, np.array([1.0, np.nan,
                                    3.5]), 21.2, "EAST_WEST", 1e-4, rng.normal(size=6),
                                    rng.normal(size=(6, 6)), None, "")  # fmt: skip
    return NightTest(assessment, prior, T0 + 100.0, T0 + DAY - 1.0, T0 + DAY), assessment


@pytest.mark.parametrize(("cr", "track"), [(None, (False, 0)), (SOLVED_CR, (True, 1))])
def test_an_open_burn_round_trips_exactly_and_is_closed(tmp_path, cr, track):
    """The detection awaiting its revision 1 (or, ``awaiting``, its first post-burn
    estimate, with the latest revision published) comes back field for field (its pre-burn
    estimate's C_r too; its night's own fit is not stored: None), a row of an older node
    (no ``track``) as not awaiting at revision 0, and ``close_burn`` deletes it."""
    state, windows = _store_with_pending_windows(tmp_path)
    test, assessment = _detection(_prior(60.0, cr))
    test = replace(test, awaiting=track[0], revision=track[1])
    state.finish_fit(PendingFit(windows[0], "hybrid"), _prior(60.0), open_burn=test)
    (got,) = state.load().open_burns.values()
    assert (got.awaiting, got.revision) == track
    with sqlite3.connect(tmp_path / FILE_NAME) as db:  # the row as version 6 wrote it
        ((oid, text),) = db.execute("SELECT * FROM open_burns")
        older = {k: v for k, v in json.loads(text).items() if k != "track"}
        db.execute("UPDATE open_burns SET detection = ? WHERE object_id = ?",
                   (json.dumps(older), oid))  # fmt: skip
    (old,) = state.load().open_burns.values()
    assert (old.awaiting, old.revision) == (False, 0) and old.last_pre == test.last_pre
    assert _equal_prior(got.prior, test.prior)
    assert (got.last_pre, got.first_post, got.detected_at) == (
        test.last_pre, test.first_post, test.detected_at)
    a, b = got.assessment, assessment
    assert (a.detected, a.epoch, a.residual_chi2, a.residual_dof, a.residual_gate,
            a.element_gate, a.element_group, a.false_alarm_probability, a.message) == (
        b.detected, b.epoch, b.residual_chi2, b.residual_dof, b.residual_gate,
        b.element_gate, b.element_group, b.false_alarm_probability, b.message)
    np.testing.assert_array_equal(a.element_chi2, b.element_chi2)  # NaN included
    np.testing.assert_array_equal(a.prior_state, b.prior_state)
    np.testing.assert_array_equal(a.prior_covariance, b.prior_covariance)
    assert a.post_fit is None
    state.finish_fit(PendingFit(windows[1], "hybrid"), None, close_burn=True)
    assert state.load().open_burns == {}


#: m^2/s^2, a dv covariance trace with a full 53-bit mantissa (an inexact round trip shows)
DV_TRACE = 2.345678901234567e-06


@pytest.mark.parametrize(("refine_left", "dv_trace"), [(3, DV_TRACE), (2, math.inf)])
def test_a_refined_burn_round_trips_its_windows_left_and_dv_trace(tmp_path, refine_left,
                                                                   dv_trace):
    """A burn being refined (``burn_refinement``) comes back with its refinement windows
    left and its latest published dv trace exactly; inf (published without a dv) is stored
    as JSON null, not as Python's non-standard ``Infinity``."""
    state, windows = _store_with_pending_windows(tmp_path)
    test, _ = _detection(_prior(60.0))
    test = replace(test, revision=2, refine_left=refine_left, dv_trace=dv_trace)
    state.finish_fit(PendingFit(windows[0], "hybrid"), _prior(60.0), open_burn=test)
    (got,) = state.load().open_burns.values()
    assert (got.awaiting, got.revision, got.refine_left, got.dv_trace) == (
        False, 2, refine_left, dv_trace)
    with sqlite3.connect(tmp_path / FILE_NAME) as db:
        ((text,),) = db.execute("SELECT detection FROM open_burns")
    track = json.loads(text)["track"]
    assert track[2:] == [refine_left, dv_trace if math.isfinite(dv_trace) else None]


def test_an_open_burn_of_an_older_node_is_not_refined(tmp_path):
    """A row written before ``burn_refinement`` (``track`` of two entries: awaiting, revision)
    reads as not refined: no refinement window left and no dv trace (0 and inf), its
    awaiting flag and revision as written; no schema change is involved."""
    state, windows = _store_with_pending_windows(tmp_path)
    test, _ = _detection(_prior(60.0))
    state.finish_fit(PendingFit(windows[0], "hybrid"), _prior(60.0),
                     open_burn=replace(test, revision=1, refine_left=3, dv_trace=DV_TRACE))
    with sqlite3.connect(tmp_path / FILE_NAME) as db:
        ((text,),) = db.execute("SELECT detection FROM open_burns")
        row = json.loads(text)
        row["track"] = [True, 1]
        db.execute("UPDATE open_burns SET detection = ?", (json.dumps(row),))
    (got,) = state.load().open_burns.values()
    assert (got.awaiting, got.revision, got.refine_left, got.dv_trace) == (True, 1, 0, math.inf)


def test_the_file_is_in_wal_mode(tmp_path):
    StateStore(tmp_path).close()
    with sqlite3.connect(tmp_path / FILE_NAME) as db:
        assert db.execute("PRAGMA journal_mode").fetchone()[0] == "wal"


CHILD = textwrap.dedent("""
    import os, sys
    from geosync_estimator.core.state_store import StateStore
    from geosync_estimator.core.tracking import Changes
    sys.path.insert(0, {test_dir!r})
    from test_state_store import _nights, _tracking

    tracking = _tracking()
    state = StateStore({directory!r})
    _nights(tracking, range(1))
    state.commit(tracking.reference, tracking.pop_changes())  # batch 1: committed
    _nights(tracking, range(1, 3))
    added = tracking.pop_changes().added

    def dying():  # batch 2: the process dies in the middle of its transaction
        for k, item in enumerate(added):
            if k == 3:
                os._exit(9)
            yield item

    state.commit(tracking.reference, Changes(dying(), {{}}))
""")


def test_a_process_killed_inside_a_batch_leaves_the_previous_batch_intact(tmp_path):
    script = CHILD.format(test_dir=str(Path(__file__).parent),
                          directory=str(tmp_path))
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                            timeout=120)  # fmt: skip
    assert result.returncode == 9, result.stderr
    saved = StateStore(tmp_path).load()
    first = _tracking()
    _nights(first, range(1))
    assert [o for _, o in saved.observations] == list(first.nights("TDRS-8")[0])


def test_a_file_that_is_not_a_database_is_refused_naming_it(tmp_path):
    (tmp_path / FILE_NAME).write_bytes(b"this is not an SQLite file" * 100)
    with pytest.raises(StateStoreError, match="not a usable estimator state file") as caught:
        StateStore(tmp_path)
    assert caught.value.path == tmp_path / FILE_NAME


def test_a_newer_schema_is_refused(tmp_path):
    with sqlite3.connect(tmp_path / FILE_NAME) as db:
        db.execute("PRAGMA user_version = 99")
    with pytest.raises(StateStoreError, match="schema version 99 is newer"):
        StateStore(tmp_path)


def test_non_finite_marks_round_trip(tmp_path):
    tracking = _tracking()
    _nights(tracking, range(1))
    # closed on demand, but a window needs two nights: nothing emitted, nothing pruned
    tracking.close_nights()
    state = StateStore(tmp_path)
    state.commit(tracking.reference, tracking.pop_changes())
    (marks,) = state.load().marks.values()
    assert math.isfinite(marks.closed_through) and marks.horizon == -math.inf


def test_a_second_process_on_the_same_file_is_refused(tmp_path):
    first = StateStore(tmp_path)
    script = ("import sys; from geosync_estimator.core.state_store import StateStore\n"
              f"StateStore({str(tmp_path)!r})")
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                            timeout=120)  # fmt: skip
    assert result.returncode != 0 and "in use by another process" in result.stderr
    first.close()
    StateStore(tmp_path).close()  # free again once closed (or once its process died)


def test_a_file_written_with_other_settings_is_refused(tmp_path):
    StateStore(tmp_path, settings={"night_gap": 10800.0, "nights_per_window": 2}).close()
    StateStore(tmp_path, settings={"night_gap": 10800.0, "nights_per_window": 2}).close()
    with pytest.raises(StateStoreError, match=r"nights_per_window 2.0 \(now 3\)"):
        StateStore(tmp_path, settings={"night_gap": 10800.0, "nights_per_window": 3})


def _radec(t_s: float, frame: str = "EME2000") -> TrackedObservation:
    # RA/Dec with full mantissas and a non-default reduction and frame, so that a column
    # lost or swapped in the round trip would show
    return TrackedObservation("TDRS-8", "AMOS", T0 + t_s, 0.0, 0.0, 0.0, 0.0, "RADEC",
                              "apparent", frame, 4.1 + t_s / 7e5, -0.1 - t_s / 9e5,
                              4.848136811095360e-06, 5.1e-06)  # fmt: skip


def test_radec_observations_round_trip_exactly(tmp_path):
    """Angle type, reduction, frame and the RA/Dec pair survive the file, in the retained
    observations and in a pending window alike (float64 REAL columns and JSON repr are exact)."""
    tracking = _tracking()
    for day in range(2):
        for k in range(3):
            obs = _radec(day * DAY + 600.0 * k, "GCRF" if k % 2 else "EME2000")
            assert tracking.add(obs).accepted
    tracking.close_nights()
    (window,) = tracking.pop_ready()
    state = StateStore(tmp_path)
    state.commit(tracking.reference, tracking.pop_changes(), [PendingFit(window, "hybrid")])
    state.close()
    saved = StateStore(tmp_path).load()
    assert [o for _, o in saved.observations] == [o for n in tracking.nights("TDRS-8")
                                                  for o in n]
    assert saved.pending == [PendingFit(window, "hybrid")]
    assert {o.frame for o in window.observations} == {"GCRF", "EME2000"}


# The version-1 layout (before RA/Dec), as the estimator of that version created it.
_SCHEMA_V1 = """
CREATE TABLE meta (key TEXT PRIMARY KEY, value REAL NOT NULL);
CREATE TABLE sites (
    site_id TEXT PRIMARY KEY, lat REAL NOT NULL, lon REAL NOT NULL, h REAL NOT NULL);
CREATE TABLE observations (
    id INTEGER PRIMARY KEY, object_id TEXT NOT NULL, t REAL NOT NULL,
    site_id TEXT NOT NULL, tt1 REAL NOT NULL, tt2 REAL NOT NULL, azimuth REAL NOT NULL,
    elevation REAL NOT NULL, sigma_azimuth REAL NOT NULL, sigma_elevation REAL NOT NULL);
CREATE INDEX observations_by_object ON observations (object_id, t);
CREATE TABLE tracks (
    object_id TEXT PRIMARY KEY, closed_through REAL, emitted_nights INTEGER NOT NULL,
    windows INTEGER NOT NULL, horizon REAL);
CREATE TABLE pending (
    object_id TEXT NOT NULL, sequence INTEGER NOT NULL, space TEXT NOT NULL,
    night_sizes TEXT NOT NULL, observations TEXT NOT NULL,
    PRIMARY KEY (object_id, sequence, space));
CREATE TABLE priors (
    object_id TEXT PRIMARY KEY, tt1 REAL NOT NULL, tt2 REAL NOT NULL, cartesian TEXT NOT NULL,
    covariance TEXT, method TEXT NOT NULL);
PRAGMA user_version = 1;
"""


def test_a_version_1_file_is_migrated_to_azel_observations(tmp_path):
    """A file of the az/el-only layout opens: its observations and pending windows read as
    the AZEL / geometric observations they were (pending windows estimated at their last
    observation), the file is of the current version afterwards, and new
    RA/Dec observations are stored beside the old ones."""
    old = [_obs(600.0 * k) for k in range(3)]
    with sqlite3.connect(tmp_path / FILE_NAME) as db:
        db.executescript(_SCHEMA_V1)
        db.executemany("INSERT INTO observations (object_id, t, site_id, tt1, tt2, azimuth, "
                       "elevation, sigma_azimuth, sigma_elevation) VALUES (?,?,?,?,?,?,?,?,?)",
                       [("TDRS-8", 600.0 * k, "AMOS", *o.epoch.tt_jd(), o.azimuth,
                         o.elevation, o.sigma_azimuth, o.sigma_elevation)
                        for k, o in enumerate(old)])  # fmt: skip
        rows = [["AMOS", *o.epoch.tt_jd(), o.azimuth, o.elevation, o.sigma_azimuth,
                 o.sigma_elevation] for o in old]
        db.executemany("INSERT INTO meta VALUES (?, ?)",
                       zip(("reference_tt1", "reference_tt2"), T0.tt_jd(), strict=True))
        db.execute("INSERT INTO pending VALUES (?, ?, ?, ?, ?)",
                   ("TDRS-8", 1, "hybrid", "[3]", json.dumps(rows)))
    state = StateStore(tmp_path)
    saved = state.load()
    assert [o for _, o in saved.observations] == old
    assert all(o.angle_type == "AZEL" and o.reduction == "geometric"
               for _, o in saved.observations)
    assert [o for p in saved.pending for o in p.window.observations] == old
    assert [p.window.epoch for p in saved.pending] == [None]
    tracking = _tracking()
    tracking.restore(saved.reference, saved.marks, saved.observations)
    assert tracking.add(_radec(1800.0)).accepted
    state.commit(tracking.reference, tracking.pop_changes())
    state.close()
    with sqlite3.connect(tmp_path / FILE_NAME) as db:
        assert db.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION == 6
    assert [o for _, o in StateStore(tmp_path).load().observations] == [*old, _radec(1800.0)]


def _fixed_tracking() -> TrackingStore:
    store = TrackingStore(TrackingConfig(window_mode="fixed", close_latency=0.0))
    store.set_site("AMOS", AMOS)
    return store


def test_fixed_windows_round_trip_their_boundary_and_epochs(tmp_path):
    """Fixed mode: the closed boundary and each pending window's epoch (the boundary) come
    back exactly; the restored store closes the next boundary as the uninterrupted one."""
    whole, first = _fixed_tracking(), _fixed_tracking()
    _nights(whole, range(3))
    _nights(first, range(2))
    settings = first.config.window_settings()
    state = StateStore(tmp_path, settings=settings)
    emitted = [PendingFit(w, "hybrid") for w in first.pop_ready()]
    state.commit(first.reference, first.pop_changes(), emitted)
    state.close()
    saved = StateStore(tmp_path, settings=settings).load()
    assert saved.closed_boundary == first.closed_boundary is not None
    assert [p.window for p in saved.pending] == [p.window for p in emitted]
    assert all(p.window.epoch is not None for p in saved.pending)
    second = _fixed_tracking()
    second.restore(saved.reference, saved.marks, saved.observations, saved.closed_boundary)
    _nights(second, range(2, 3))
    assert second.pop_ready() == whole.pop_ready()[1:]


def test_a_file_of_the_other_window_mode_is_refused(tmp_path):
    silence = TrackingConfig().window_settings()
    fixed = TrackingConfig(window_mode="fixed").window_settings()
    StateStore(tmp_path / "a", settings=silence).close()
    StateStore(tmp_path / "b", settings=fixed).close()
    with pytest.raises(StateStoreError, match="night_gap"):
        StateStore(tmp_path / "a", settings=fixed)
    with pytest.raises(StateStoreError, match="night_gap"):
        StateStore(tmp_path / "b", settings=silence)
    other_period = TrackingConfig(window_mode="fixed", window_period=43_200.0)
    with pytest.raises(StateStoreError, match="window_period"):
        StateStore(tmp_path / "b", settings=other_period.window_settings())


def test_a_version_5_file_reads_its_priors_as_fitted_with_the_configured_cr(tmp_path):
    """A file of version 5 (priors without ``cr``/``cr_sigma``, open burns' pre-burn estimate
    ``[epoch, state, covariance, method]``) opens: its prior and its open burn's estimate read
    with C_r None and sigma 0 (what version 5 meant), the file is of the current version
    afterwards and keeps a solved C_r written into it."""
    state, windows = _store_with_pending_windows(tmp_path)
    test, _ = _detection(_prior(60.0))
    state.finish_fit(PendingFit(windows[0], "hybrid"), _prior(60.0), open_burn=test)
    state.close()
    # the version-5 layout: today's file without the columns and JSON entries version 6 added
    with sqlite3.connect(tmp_path / FILE_NAME) as db:
        db.executescript("ALTER TABLE priors DROP COLUMN cr; "
                         "ALTER TABLE priors DROP COLUMN cr_sigma; PRAGMA user_version = 5;")
        ((text,),) = db.execute("SELECT detection FROM open_burns")
        row = json.loads(text)
        row["prior"] = row["prior"][:4]
        db.execute("UPDATE open_burns SET detection = ?", (json.dumps(row),))
    state = StateStore(tmp_path)
    saved = state.load()
    assert _equal_prior(saved.priors["TDRS-8"], _prior(60.0))  # cr None, sigma 0
    assert _equal_prior(saved.open_burns["TDRS-8"].prior, _prior(60.0))
    state.save_prior("TDRS-8", _prior(120.0, SOLVED_CR))
    state.close()
    with sqlite3.connect(tmp_path / FILE_NAME) as db:
        assert db.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION
    assert _equal_prior(StateStore(tmp_path).load().priors["TDRS-8"],
                        _prior(120.0, SOLVED_CR))  # fmt: skip
