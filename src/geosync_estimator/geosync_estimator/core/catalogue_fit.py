"""Batch fits of many objects in lock-step: one shared grid, one measurement pass per iteration.

:func:`fit_batch_many` runs one ``optimiser.Optimiser`` per object (each with its own
convergence, editing and status, exactly as ``batch.fit_batch``) and evaluates the trials of
all still-active objects together:

* one propagation of all their states on ONE shared RK5 grid (``batch_trajectory``: the
  grid ``epoch + k step`` covering every object's observations, the state-independent
  environment once per stage time, the rates of all objects in one numpy evaluation);
* one prediction of all observations (``measurements.MeasurementModel`` of the
  concatenated observations, built once: the Earth rotation once per distinct epoch,
  site states and reductions once per observation, not per iteration). An object that is
  no longer active (converged, failed) keeps its observations in that model at its last
  transmit states, whose light time converges at once; its results are not used.

Objects that converge or fail drop out of the batch; once fewer than ``lock_step_min``
(default ``LOCK_STEP_MIN``) are active, their trials are evaluated one at a time (cheaper
than a small batch). Each result equals ``fit_batch`` of the same inputs to round-off: the
one-object and the batched paths differ only in the order of floating-point sums (RK5
stage combination, perturbation recovery, light-time iteration count), see
``test_catalogue_fit.py`` for the bound. A solved or considered C_r doubles the batch:
each object is propagated also with ``C_r + CR_STEP`` (in the same run, sharing the
per-call cost), its partial the difference as in ``FitSetup.evaluate``; SRP is linear in
C_r, so each object's ``C_r A / m`` in the batched SRP term plays ``stm.SrpScaledForce``'s
part. Each object's own C_r (``FitProblem.cr``: a fixed value, or the a priori and start
of a solved one) enters the same way, so objects of different C_r share one batch and one
force model. With the full-force STM or a RIC acceleration in the force model, the objects
still iterate in lock-step but each trial is evaluated one object at a time
(``FitSetup.evaluate``). Cartesian batches are propagated in chunks of at most
``CARTESIAN_CHUNK`` objects (their STM needs every stage's A, ``batch_trajectory``).

``FitResult.fit_seconds`` of a lock-step fit is the wall time from the start of the call to
that object's result.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from geosync_propagator.core.elements import ElementError
from geosync_propagator.core.timescales import Epoch

from .batch_dynamics import srp_parameters
from .batch_trajectory import propagate_trajectories
from .fit_result import FitResult, assemble_result
from .fit_setup import CR_STEP, BatchSettings, EstimationError, FitSetup
from .measurements import MeasurementModel, ModelPrediction, Observations
from .optimiser import Evaluation, Optimiser

__all__ = ["CARTESIAN_CHUNK", "LOCK_STEP_MIN", "FitProblem", "fit_batch_many",
           "fit_batch_many_with_starts"]

CARTESIAN_CHUNK = 64  # objects per Cartesian propagation (~5 MB of stage A's each, 2 days)
# Fewer active objects than this are evaluated one at a time: a batched rate evaluation
# costs ~1.7 ms whatever K up to ~64 (numpy call overhead), the one-object one ~0.13 ms
# (full default force model, this machine), so the batch pays from ~13 objects on.
LOCK_STEP_MIN = 16

Outcome = Evaluation | Exception  # an evaluation, or why the parameters cannot be evaluated


@dataclass(frozen=True)
class FitProblem:
    """One object's fit in a lock-step batch (the per-object arguments of ``fit_batch``).

    Attributes
    ----------
    observations : Observations
        The object's window.
    initial_cartesian : array_like (6,)
        Starting GCRF state at the shared epoch, m and m/s.
    apriori_covariance : array_like (6, 6), optional
        A priori covariance in ``fit_space`` coordinates at the epoch.
    apriori_cartesian : array_like (6,), optional
        A priori GCRF state (default ``initial_cartesian``).
    cr : float, optional
        The object's own SRP coefficient, dimensionless (None: the force model's): its fit
        is ``fit_batch``'s with a force model of that C_r (``FitSetup.of``).

    """

    observations: Observations
    initial_cartesian: ArrayLike
    apriori_covariance: ArrayLike | None = None
    apriori_cartesian: ArrayLike | None = None
    cr: float | None = None


class _OneByOne:
    """Evaluates each object's trial alone (``FitSetup.evaluate``; its model built once)."""

    def __init__(self, setups: dict[int, FitSetup]) -> None:
        self._setups = setups
        self._models: dict[int, MeasurementModel] = {}

    def evaluate(self, trials: dict[int, NDArray[np.float64]]) -> dict[int, Outcome]:
        out: dict[int, Outcome] = {}
        for i, params in trials.items():
            setup = self._setups[i]
            if i not in self._models:
                self._models[i] = MeasurementModel(setup.observations, setup.force.eop_policy)
            try:
                out[i] = setup.evaluate(self._models[i], params)
            except (ElementError, ValueError) as err:
                out[i] = err
        return out


class _LockStep:
    """Evaluates the trials of many objects together (module docstring)."""

    def __init__(self, setups: dict[int, FitSetup], chunk: int | None, least: int) -> None:
        self._setups = setups
        self._alone = _OneByOne(setups)
        self._least = least
        first = next(iter(setups.values()))
        self._space, self._force, self._t0 = first.space, first.force, first.t0
        self._step, self._chunk = first.step, chunk
        self._with_cr = first.settings.solve_cr or first.settings.consider_cr
        # each object's C_r in the SRP term: solved or considered, or an object's own
        self._per_object_cr = self._with_cr or any(s.own_cr is not None
                                                   for s in setups.values())  # fmt: skip
        ids = list(setups)
        sizes = [len(setups[i].observations) for i in ids]
        ends = np.cumsum(sizes)
        self._rows = {i: slice(int(e - n), int(e)) for i, n, e in zip(ids, sizes, ends,
                                                                       strict=True)}  # fmt: skip
        self._t_obs = np.concatenate([setups[i].t_obs for i in ids])
        self._model = MeasurementModel(_concatenate([setups[i].observations for i in ids]),
                                       self._force.eop_policy)  # fmt: skip
        # states of observations whose object is not evaluated: any finite state serves
        self._parked = np.concatenate([np.tile(setups[i].x_start, (n, 1))
                                       for i, n in zip(ids, sizes, strict=True)])  # fmt: skip

    def evaluate(self, trials: dict[int, NDArray[np.float64]]) -> dict[int, Outcome]:
        if len(trials) < self._least:
            return self._alone.evaluate(trials)
        out: dict[int, Outcome] = {}
        ids = list(trials)
        chunk = self._chunk or len(ids)
        trajs = []
        # row -> (propagation, object in it) of every observation whose object is predicted
        piece = np.full(self._t_obs.size, -1, dtype=np.intp)
        slot = np.zeros(self._t_obs.size, dtype=np.intp)
        for start in range(0, len(ids), chunk):
            part = ids[start:start + chunk]
            y0 = np.array([trials[i][:6] for i in part])
            span = (min(self._setups[i].span[0] for i in part),
                    max(self._setups[i].span[1] for i in part))  # fmt: skip
            cr = self._cr(part, trials)
            cram = srp_parameters(self._force, len(part), cr)
            if self._with_cr:  # and the C_r partial's second trajectories, in the same run
                y0 = np.concatenate([y0, y0])
                cram = np.concatenate([cram, srp_parameters(self._force, len(part),
                                                            cr + CR_STEP)])  # fmt: skip
            traj = propagate_trajectories(self._space, self._force, y0, self._t0, *span,
                                          self._step, cram)  # fmt: skip
            shift = len(part) if self._with_cr else None
            valid = traj.valid[:len(part)] & (traj.valid[len(part):] if shift else True)
            for k, i in enumerate(part):
                if valid[k]:
                    piece[self._rows[i]], slot[self._rows[i]] = len(trajs), k
                else:
                    out[i] = ElementError("state", float("nan"), "left the state space")
            trajs.append((traj, shift))

        def states_at(index: NDArray[np.intp], offsets: NDArray[np.float64]) -> NDArray:
            states = self._parked[index].copy()
            for n, (traj, _) in enumerate(trajs):
                sel = piece[index] == n
                states[sel] = traj.state_at(slot[index[sel]], self._t_obs[index[sel]]
                                            + offsets[sel])  # fmt: skip
            return states

        evaluated = [i for i in ids if i not in out]
        try:
            pred = self._model.predict(states_at)
        except ValueError:  # e.g. a light time that does not converge: find whose, alone
            return {**out, **self._alone.evaluate({i: trials[i] for i in evaluated})}
        t_tr = self._t_obs - pred.light_time
        sens = np.zeros((self._t_obs.size, 3, 6))
        d_r = np.zeros((self._t_obs.size, 3)) if self._with_cr else None
        for n, (traj, shifted) in enumerate(trajs):
            sel = np.flatnonzero(piece == n)
            sens[sel] = traj.position_sensitivity_at(slot[sel], t_tr[sel])
            if shifted is not None:  # the C_r + CR_STEP twin of object k is k + shifted
                d_r[sel] = (traj.state_at(slot[sel] + shifted, t_tr[sel])[:, :3]
                            - traj.state_at(slot[sel], t_tr[sel])[:, :3]) / CR_STEP
        for i in evaluated:
            rows = self._rows[i]
            self._parked[rows] = pred.state_transmit[rows]
            sub = ModelPrediction(pred.computed[rows], pred.wrt_position[rows], pred.rates[rows],
                                  pred.light_time[rows], pred.state_transmit[rows])
            out[i] = self._setups[i].evaluation(trials[i], sub, sens[rows],
                                                None if d_r is None else d_r[rows])
        return out

    def _cr(self, part: list[int], trials: dict[int, NDArray[np.float64]]) -> NDArray | None:
        """C_r of each object of ``part`` (``FitSetup.cr``; None there: the force model's).

        None (the force model's for all) when no object has a C_r of its own.
        """
        if not self._per_object_cr:
            return None
        crs = [self._setups[i].cr(trials[i]) for i in part]
        return np.array([float(self._force.cr) if c is None else c for c in crs])


def _concatenate(parts: Sequence[Observations]) -> Observations:
    """All observations of ``parts`` in order (labels kept; one ``Observations``)."""
    return Observations.build(
        [e for p in parts for e in p.epochs],
        np.concatenate([p.angle_1 for p in parts]), np.concatenate([p.angle_2 for p in parts]),
        np.concatenate([p.sigma_1 for p in parts]), np.concatenate([p.sigma_2 for p in parts]),
        [s for p in parts for s in p.site_list], [t for p in parts for t in p.angle_types],
        [f for p in parts for f in p.frames], [r for p in parts for r in p.reductions])


def _lock_step_possible(settings: BatchSettings, force) -> bool:
    return settings.stm == "two-body" and getattr(force, "ric_acceleration", None) is None


def fit_batch_many(problems: Sequence[FitProblem], space_name: str, force, epoch: Epoch,
                   settings: BatchSettings | None = None, *,
                   lock_step_min: int = LOCK_STEP_MIN) -> list[FitResult | EstimationError]:
    """Fit many objects at one epoch in lock-step (module docstring).

    Parameters
    ----------
    problems : sequence of FitProblem
        One per object.
    space_name : {"hybrid", "cartesian"}
        State space of every fit.
    force : ForceModel
        The force model of every object (its ``epoch0`` the time origin; give it a
        ``cache_size`` covering the union of the windows, ``batch.force_cache_size``), with
        each problem's own C_r (``FitProblem.cr``) in place of its ``cr``.
    epoch : Epoch
        The estimates' shared epoch.
    settings : BatchSettings, optional
        Options of every fit.
    lock_step_min : int
        Evaluate together only while at least this many objects are active (>= 1).

    Returns
    -------
    list of FitResult or EstimationError
        In the order of ``problems``: ``fit_batch``'s result for each, or the
        ``EstimationError`` (e.g. ``InsufficientDataError``) it would have raised.

    """
    return [fit for fit, _ in fit_batch_many_with_starts(problems, space_name, force, epoch,
                                                         settings, lock_step_min=lock_step_min)]


def fit_batch_many_with_starts(
    problems: Sequence[FitProblem], space_name: str, force, epoch: Epoch,
    settings: BatchSettings | None = None, *, lock_step_min: int = LOCK_STEP_MIN,
) -> list[tuple[FitResult | EstimationError, Evaluation | Exception | None]]:
    """:func:`fit_batch_many`, with each fit's first evaluation (at its starting state).

    The evaluation (residuals and design over sigmas, ``optimiser.Evaluation``) is the one
    the fit started from, computed in the same lock-step pass; it is the reason the start
    cannot be evaluated (an exception) if that failed, None if the fit could not be set up.
    """
    started = time.perf_counter()
    settings = settings or BatchSettings()
    if lock_step_min < 1:
        raise EstimationError("lock_step_min must be >= 1", lock_step_min)
    out: list[FitResult | EstimationError | None] = [None] * len(problems)
    starts: list[Evaluation | Exception | None] = [None] * len(problems)
    setups: dict[int, FitSetup] = {}
    for i, p in enumerate(problems):
        try:
            setups[i] = FitSetup.of(p.observations, space_name, force, epoch,
                                    p.initial_cartesian, settings, p.apriori_covariance,
                                    p.apriori_cartesian, p.cr)  # fmt: skip
        except EstimationError as err:
            out[i] = err
    if setups:
        if _lock_step_possible(settings, force):
            chunk = CARTESIAN_CHUNK if space_name == "cartesian" else None
            evaluator: _OneByOne | _LockStep = _LockStep(setups, chunk, lock_step_min)
        else:
            evaluator = _OneByOne(setups)
        opts: dict[int, Optimiser] = {}
        for i, first in evaluator.evaluate({i: s.params0 for i, s in setups.items()}).items():
            starts[i] = first
            if isinstance(first, Evaluation):
                s = setups[i]
                opts[i] = Optimiser(settings, s.space, s.apriori, s.information, first)
            else:
                error = EstimationError(f"cannot evaluate the starting state ({first})",
                                        setups[i].x_start)  # fmt: skip
                error.__cause__ = first
                out[i] = error
        active = [i for i, o in opts.items() if not o.done]
        while active:
            for i, ev in evaluator.evaluate({i: opts[i].propose() for i in active}).items():
                opts[i].accept(ev if isinstance(ev, Evaluation) else None)
            active = [i for i in active if not opts[i].done]
        for i, opt in opts.items():
            out[i] = assemble_result(setups[i], opt, started)
    return list(zip(out, starts, strict=True))  # type: ignore[arg-type]
