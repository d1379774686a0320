"""N objects at N different epochs brought to one epoch together, with their STMs.

Each object first takes one Runge-Kutta step of its own length onto the grid ``t_target - k h``
(shorter than h; stage times and environment per object, ``batch_propagation``'s
per-object ``BatchEnvironment``), then rides that grid with every other object that has
joined it: at grid step k only the objects whose epoch lies beyond ``t_target -/+ k h``
are advanced, so the state-independent environment of a grid stage is computed once for
all of them. Objects newer than ``t_target`` are taken backwards the same way. Each
object sees exactly the Runge-Kutta method of its own ``propagate_batch`` run from its epoch on
its own grid, apart from where its grid lies: the truncation error is the same order.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from geosync_propagator.core.batch_propagation import (
    BatchPropagationError,
    batch_environment,
    batch_rates,
    fixed_step_tableau,
    rk_step_batch,
    srp_parameters,
)
from geosync_propagator.core.batch_variational import variational_rates
from geosync_propagator.core.forces import ForceModel
from geosync_propagator.core.integrators import ButcherTableau, stage_times

__all__ = ["propagate_to_epoch"]

F64 = NDArray[np.float64]


def propagate_to_epoch(
    force: ForceModel,
    states: ArrayLike,
    epochs: ArrayLike,
    t_target: float,
    step: float,
    *,
    mass: ArrayLike | None = None,
    area: ArrayLike | None = None,
    cr: ArrayLike | None = None,
    method: str = "rk5",
) -> tuple[F64, F64]:
    """GCRF states (N, 6) at ``t_target`` and ``Phi(t_target, t_i)`` (N, 6, 6).

    Parameters
    ----------
    force : ForceModel
        As ``batch_propagation.propagate_batch``.
    states : array_like (N, 6)
        GCRF positions (m) and velocities (m/s), object i at ``epochs[i]``.
    epochs : array_like (N,)
        s (TT) after ``force.epoch0`` of each state.
    t_target : float
        The common epoch, s after ``force.epoch0``.
    step : float
        Grid step h > 0, s.
    mass, area, cr : array_like, scalar or (N,), optional
        As ``propagate_batch``.
    method : {"rk5", "rk8"}
        As ``propagate_batch``.

    Raises
    ------
    BatchPropagationError
        For bad shapes, non-finite values or a non-positive step.

    """
    y = np.array(states, dtype=np.float64)
    t = np.asarray(epochs, dtype=np.float64).reshape(-1)
    h = float(step)
    if y.ndim != 2 or y.shape[1] != 6 or y.shape[0] != t.size or t.size < 1:
        raise BatchPropagationError("states (N, 6) and epochs (N,) must match", (y.shape, t.size))
    if not (np.all(np.isfinite(y)) and np.all(np.isfinite(t)) and math.isfinite(t_target)):
        raise BatchPropagationError("states, epochs and t_target must be finite", t_target)
    if not (math.isfinite(h) and h > 0.0):
        raise BatchPropagationError("step must be positive and finite", step)
    if force.ric_acceleration is not None:
        raise BatchPropagationError("RIC accelerations are not supported", force.ric_acceleration)
    tableau = fixed_step_tableau(method)
    n = t.size
    cram = srp_parameters(force, mass, area, cr, n)
    phi = np.broadcast_to(np.eye(6), (n, 6, 6)).copy()
    for sign in (1.0, -1.0):
        group = np.flatnonzero(t <= t_target) if sign > 0 else np.flatnonzero(t > t_target)
        if group.size:
            y[group], phi[group] = _to_target(force, y[group], t[group], t_target, sign * h,
                                              None if cram is None else cram[group],
                                              tableau)  # fmt: skip
    return y, phi


def _to_target(force: ForceModel, y: F64, t: F64, t_target: float, h: float,
               cram: F64 | None, tableau: ButcherTableau) -> tuple[F64, F64]:  # fmt: skip
    """One group, all on the side of ``t_target`` that ``h`` (signed) walks from."""
    joins = np.floor((t_target - t) / h + 1e-12).astype(int)  # whole grid steps left
    joins = np.maximum(joins, 0)
    order = np.argsort(-joins, kind="stable")
    y, t, joins = y[order], t[order], joins[order]
    cram = None if cram is None else cram[order]
    n = t.size
    phi = np.broadcast_to(np.eye(6), (n, 6, 6)).copy()
    k_max = int(joins[0])
    grid0 = t_target - k_max * h
    node = grid0 + (k_max - joins) * h  # each object's first grid node, the loop's floats
    first = node - t  # the alignment steps, |first| < |h|
    first_times = t[None, :] + tableau.c[:, None] * first[None, :]  # (stages, N)
    force.prepare(first_times.ravel())

    def rates(times, pieces: tuple[F64, ...], cram=cram) -> tuple[F64, ...]:
        env = batch_environment(force, times)
        x = pieces[0]
        return batch_rates(force, env, x, cram), variational_rates(force, env, pieces[1], x[:, :3])

    y, phi = rk_step_batch(rates, list(first_times), first, (y, phi), tableau)
    for j in range(1, k_max + 1):  # grid step from grid0 + (j-1) h to grid0 + j h
        active = int(np.count_nonzero(joins >= k_max - j + 1))
        times = stage_times(grid0, h, 1, j - 1, tableau)[0]
        force.prepare(times)
        sub_cram = None if cram is None else cram[:active]

        def sub_rates(s, p, sub_cram=sub_cram) -> tuple[F64, ...]:
            return rates(s, p, sub_cram)

        y[:active], phi[:active] = rk_step_batch(sub_rates, times.tolist(), h,
                                                 (y[:active], phi[:active]), tableau)  # fmt: skip
    inverse = np.empty_like(order)
    inverse[order] = np.arange(n)
    return y[inverse], phi[inverse]
