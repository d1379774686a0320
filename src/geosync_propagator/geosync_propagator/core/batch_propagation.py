"""Vectorised multi-object Cowell propagation on one shared fixed-step Runge-Kutta grid.

N objects (GCRF Cartesian states, shape (N, 6), m and m/s; SI seconds, TT, after the force
model's ``epoch0``) advance together on the fixed-step grid of ``integrators.fixed_step``
(Dormand-Prince fifth order, ``rk5``; or DOP853's eighth order, ``method="rk8"``). The
state-independent environment (GCRF -> ITRF rotation, DE421 Sun and Moon) comes from the
``ForceModel`` itself (its ``prepare`` / ``environment``, so it is the same physics and the
same floats) once per stage time for all objects; the state-dependent forces are evaluated
across objects with numpy (``batch_forces``), mirroring the scalar code term by term: the
central term ``-mu r/|r|^3`` (``dynamics.CartesianModel``), the harmonics of
``ForceModel.gravity`` rotated ITRF <-> GCRF with the stage's matrix, Sun and Moon, SRP.
The stage combinations ``y + sum a_ij k_j`` sum in another order than the scalar path's
``matmul``, and some force sums too: the results equal one-at-a-time propagations to
round-off, not bit for bit (see ``test/test_batch_propagation.py`` for the bound). With
``stm=True`` the variational equations (``batch_variational``) ride on the same stages.

The constant RIC acceleration of ``ForceModel`` is not supported (refused).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from geosync_propagator.core.batch_forces import (
    BatchPropagationError,
    gravity_acceleration_batch,
    perturbation_batch,
    perturbation_in,
    srp_acceleration_batch,
    third_body_batch,
)
from geosync_propagator.core.batch_variational import (
    acceleration_gradient_batch,
    variational_rates,
)
from geosync_propagator.core.ephemeris import quintic_hermite
from geosync_propagator.core.forces import ForceModel
from geosync_propagator.core.integrators import (
    FIXED_STEP_METHODS,
    PREPARE_BLOCK_STEPS,
    RK5,
    ButcherTableau,
    stage_times,
)

__all__ = [
    "BatchEnvironment",
    "BatchTrajectory",
    "BatchPropagationError",
    "batch_derivatives",
    "batch_environment",
    "batch_rates",
    "gravity_acceleration_batch",
    "perturbation_batch",
    "propagate_batch",
    "propagate_batch_at",
    "fixed_step_tableau",
    "rk_step_batch",
    "srp_parameters",
    "srp_acceleration_batch",
    "third_body_batch",
]

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class BatchEnvironment:
    """The state-independent environment of N objects: one time for all, or one each.

    Attributes
    ----------
    matrix : ndarray (3, 3) or (N, 3, 3), or None
        GCRF -> ITRF rotation (None without harmonics).
    sun, moon : ndarray (3,) or (N, 3), or None
        Geocentric Sun and Moon, m, GCRF.

    """

    matrix: F64 | None
    sun: F64 | None
    moon: F64 | None


def batch_environment(force: ForceModel, t: float | ArrayLike) -> BatchEnvironment:
    """Return the force model's environment at ``t`` (s after ``force.epoch0``), float or (N,).

    Memoised in the force model (``force.prepare`` the times first for many of them).
    """
    if np.ndim(t) == 0:
        env = force.environment(float(t))
        return BatchEnvironment(*(None if v is None else np.array(v) for v in
                                  (env.matrix, env.sun, env.moon)))  # fmt: skip
    envs = [force.environment(x) for x in np.asarray(t, dtype=np.float64).tolist()]
    first = envs[0]
    return BatchEnvironment(*(None if getattr(first, name) is None else
                              np.array([getattr(e, name) for e in envs])
                              for name in ("matrix", "sun", "moon")))  # fmt: skip


def batch_rates(
    force: ForceModel, env: BatchEnvironment, states: F64, cr_area_over_mass: F64 | None = None
) -> F64:
    """Cowell rates (N, 6) ``(v, -mu r/|r|^3 + a_D)`` of N GCRF states in ``env``.

    Same sum order as ``ForceModel.perturbation`` and ``CartesianModel.rates``.
    """
    r, vel = states[:, 0:3], states[:, 3:6]
    pert = perturbation_in(force, env.matrix, env.sun, env.moon, r, cr_area_over_mass)
    rn2 = r[:, 0] * r[:, 0] + r[:, 1] * r[:, 1] + r[:, 2] * r[:, 2]
    out = np.empty_like(states)
    out[:, 0:3] = vel
    out[:, 3:6] = pert - (force.mu / (rn2 * np.sqrt(rn2)))[:, None] * r
    return out


def batch_derivatives(
    force: ForceModel, t: float, states: F64, cr_area_over_mass: F64 | None = None
) -> F64:
    """Cowell rates (N, 6) ``(v, -mu r/|r|^3 + a_D)`` of N GCRF states at ``t``.

    The environment at ``t`` is the force model's (memoised; call ``force.prepare`` first
    for many ``t``); :func:`batch_rates` in it.
    """
    return batch_rates(force, batch_environment(force, t), states, cr_area_over_mass)


def rk_step_batch(
    rates: Callable[[float | F64, tuple[F64, ...]], tuple[F64, ...]],
    times: Sequence[float] | Sequence[F64],
    step: float | F64,
    pieces: tuple[F64, ...],
    tableau: ButcherTableau = RK5,
) -> tuple[F64, ...]:
    """One Runge-Kutta step (``integrators.fixed_step``'s, ``tableau``) of ``pieces``.

    Parameters
    ----------
    rates : callable
        ``rates(t, pieces) -> derivatives`` (same shapes), e.g. states (N, 6) and STMs
        (N, 6, 6) with objects on the first axis.
    times : sequence of ``tableau.stages``
        The stage times, s: floats (one grid for all) or arrays (N,) (one per object).
    step : float or ndarray (N,)
        h, s: one for all, or per object.
    pieces : tuple of ndarray
        The values at the start of the step.
    tableau : ButcherTableau
        The method (``integrators.RK5`` or ``RK8``).

    """

    def weighted(row: F64, p: F64) -> F64 | float:
        w = row * step if np.ndim(step) == 0 else np.multiply.outer(step, row)
        return w if np.ndim(step) == 0 else w.reshape((-1,) + (1,) * (p.ndim - 1) + (row.size,))

    def combine(row: F64, k: list[tuple[F64, ...]]) -> tuple[F64, ...]:
        out = []
        for index, p in enumerate(pieces):
            w = weighted(row, p)
            total = w[..., 0] * k[0][index]
            for j in range(1, row.size):
                total += w[..., j] * k[j][index]
            out.append(p + total)
        return tuple(out)

    k = [rates(times[0], pieces)]
    for i in range(1, tableau.stages):
        k.append(rates(times[i], combine(tableau.a[i - 1], k)))
    return combine(tableau.b, k)


def fixed_step_tableau(method: str) -> ButcherTableau:
    """Return the tableau of a fixed-step method name (``"rk5"``, ``"rk8"``); else refuse."""
    tableau = FIXED_STEP_METHODS.get(method)
    if tableau is None:
        raise BatchPropagationError(f"method must be one of {tuple(FIXED_STEP_METHODS)}",
                                    method)  # fmt: skip
    return tableau


def srp_parameters(force: ForceModel, mass, area, cr, n: int) -> F64 | None:
    """Per-object ``C_r A / m`` (N,), m^2/kg, as ``ForceModel`` forms it; None without SRP."""
    if not force.srp:
        return None
    if mass is None or area is None or cr is None:
        raise BatchPropagationError("srp needs mass, area and cr", (mass, area, cr))
    return _per_object("cr", cr, n) * _per_object("area", area, n) / _per_object(
        "mass", mass, n)  # fmt: skip


def _per_object(name: str, value: ArrayLike, n: int) -> F64:
    a = np.asarray(value, dtype=np.float64)
    if a.ndim == 0:
        a = np.full(n, float(a))
    if a.shape != (n,) or not np.all(np.isfinite(a) & (a > 0.0)):
        raise BatchPropagationError(f"{name} must be positive, finite, scalar or shape ({n},)",
                                    value)  # fmt: skip
    return a


def propagate_batch(
    force: ForceModel,
    states0: ArrayLike,
    step: float,
    n_steps: int,
    *,
    t0: float = 0.0,
    mass: ArrayLike | None = None,
    area: ArrayLike | None = None,
    cr: ArrayLike | None = None,
    every: int = 1,
    prepare_block: int = PREPARE_BLOCK_STEPS,
    stm: bool = False,
    method: str = "rk5",
) -> tuple[F64, F64] | tuple[F64, F64, F64]:
    """Propagate N objects together with Cowell's equations and fixed-step RK5.

    Parameters
    ----------
    force : ForceModel
        Which forces (harmonics, Sun, Moon, SRP and its shadow model), ``mu`` and the
        environment; its own ``mass``/``area``/``cr`` are not used. No RIC term.
    states0 : array_like (N, 6)
        GCRF positions (m) and velocities (m/s) at ``t0``, N >= 1.
    step : float
        RK5 step h, s (negative integrates backwards).
    n_steps : int
        Number of steps (span ``n_steps * step``).
    t0 : float
        Initial time, SI seconds (TT) after ``force.epoch0``.
    mass, area, cr : array_like, scalar or (N,), optional
        Per-object mass (kg), SRP cross-section (m^2) and C_r; required with SRP.
    every : int
        Output every ``every`` steps (the initial states are always output).
    prepare_block : int
        Steps whose environment is prepared in one vectorised pass (as ``fixed_step``).
    stm : bool
        Also integrate the variational equations (``batch_variational``) on the same
        stages and return the state transition matrices.
    method : {"rk5", "rk8"}
        Fixed-step method (``integrators.FIXED_STEP_METHODS``).

    Returns
    -------
    times : ndarray (M,)
        ``t0 + k * every * step``, s, k = 0 .. n_steps // every.
    states : ndarray (M, N, 6)
        GCRF states of every object at each output time.
    phi : ndarray (M, N, 6, 6)
        Only with ``stm``: ``Phi(t, t0) = d x(t) / d x(t0)`` (GCRF; m, m/s, s).

    Raises
    ------
    BatchPropagationError
        For a bad shape, non-finite state, bad step or counts, missing or non-positive
        SRP parameters, an unknown method, or a force model with a RIC acceleration.

    """
    y = np.array(states0, dtype=np.float64)
    if y.ndim != 2 or y.shape[1] != 6 or y.shape[0] < 1:
        raise BatchPropagationError("states0 must have shape (N, 6) with N >= 1", y.shape)
    if not np.all(np.isfinite(y)):
        raise BatchPropagationError("states0 must be finite", states0)
    h = float(step)
    if not (math.isfinite(h) and h != 0.0):
        raise BatchPropagationError("step must be finite and non-zero", step)
    if n_steps < 0 or every < 1 or prepare_block < 1:
        raise BatchPropagationError("need n_steps >= 0, every >= 1, prepare_block >= 1",
                                    (n_steps, every, prepare_block))  # fmt: skip
    if force.ric_acceleration is not None:
        raise BatchPropagationError("RIC accelerations are not supported", force.ric_acceleration)
    tableau = fixed_step_tableau(method)
    n = y.shape[0]
    cram = srp_parameters(force, mass, area, cr, n)
    n_out = n_steps // every + 1
    pieces = (y, np.broadcast_to(np.eye(6), (n, 6, 6)).copy()) if stm else (y,)
    out = tuple(np.empty((n_out, *p.shape)) for p in pieces)
    for record, p in zip(out, pieces, strict=True):
        record[0] = p

    def rates(t: float, values: tuple[F64, ...]) -> tuple[F64, ...]:
        env = batch_environment(force, t)
        x = batch_rates(force, env, values[0], cram)
        return (x, variational_rates(force, env, values[1], values[0][:, :3])) if stm else (x,)

    for j in range(1, n_steps + 1):
        if (j - 1) % prepare_block == 0:
            force.prepare(stage_times(t0, h, min(prepare_block, n_steps - j + 1), j - 1, tableau))
        times = stage_times(t0, h, 1, j - 1, tableau)[0].tolist()
        pieces = rk_step_batch(rates, times, h, pieces, tableau)
        if j % every == 0:
            for record, p in zip(out, pieces, strict=True):
                record[j // every] = p
    return (t0 + np.arange(n_out) * (every * h), *out)


class BatchTrajectory:
    """N objects propagated once on the grid ``t0 + k step``, evaluable at any later time.

    :func:`propagate_batch` (``step`` > 0) over ``n_steps``, then the quintic Hermite of
    ``ephemeris.HermiteTrajectory`` inside each step (position, velocity and Cowell
    acceleration at both ends; error ``h^6/46080 |r^(6)| ~ (n h)^6 r / 46080``: 6e-6 m at
    GEO for 600 s, 4.4e-3 m for 1800 s). With
    ``stm`` the transition matrices ride along: their position rows have the velocity rows
    as first and ``G Phi_r`` (``batch_variational``) as second derivative, so the same
    interpolant with the same relative error serves them.

    Parameters
    ----------
    force, states0, t0, mass, area, cr
        As :func:`propagate_batch`.
    step : float
        Grid step h > 0, s.
    n_steps : int
        Grid steps (covers ``[t0, t0 + n_steps h]``), >= 1.
    stm : bool
        Also ``Phi(t, t0)``.
    method : {"rk5", "rk8"}
        As :func:`propagate_batch`.

    """

    def __init__(self, force: ForceModel, states0: ArrayLike, step: float, n_steps: int, *,
                 t0: float = 0.0, mass: ArrayLike | None = None,
                 area: ArrayLike | None = None, cr: ArrayLike | None = None,
                 stm: bool = False, method: str = "rk5") -> None:  # fmt: skip
        if not (math.isfinite(float(step)) and step > 0.0) or n_steps < 1:
            raise BatchPropagationError("need a positive finite step and n_steps >= 1",
                                        (step, n_steps))  # fmt: skip
        self.t0, self.step, self.n_steps, self.stm = float(t0), float(step), n_steps, stm
        result = propagate_batch(force, states0, self.step, n_steps, t0=t0, mass=mass,
                                 area=area, cr=cr, stm=stm, method=method)  # fmt: skip
        self.nodes, self.states = result[0], result[1]
        n = self.states.shape[1]
        cram = srp_parameters(force, mass, area, cr, n)
        force.prepare(self.nodes)
        position, velocity, acceleration = [], [], []
        for j, t in enumerate(self.nodes.tolist()):
            env = batch_environment(force, t)
            x = self.states[j]
            p, v, a = [x[:, :3]], [x[:, 3:]], [batch_rates(force, env, x, cram)[:, 3:]]
            if stm:
                phi = result[2][j]
                gphi = np.einsum("nij,njk->nik", acceleration_gradient_batch(force, env, x[:, :3]),
                                 phi[:, :3])  # fmt: skip
                p.append(phi[:, :3].reshape(n, 18))
                v.append(phi[:, 3:].reshape(n, 18))
                a.append(gphi.reshape(n, 18))
            position.append(np.concatenate(p, axis=1).ravel())
            velocity.append(np.concatenate(v, axis=1).ravel())
            acceleration.append(np.concatenate(a, axis=1).ravel())
        self._p, self._v, self._a = np.array(position), np.array(velocity), np.array(acceleration)
        self.objects = n

    def __call__(self, t_eval: ArrayLike) -> tuple[F64, F64 | None]:
        """States (K, N, 6) and, with ``stm``, ``Phi(t, t0)`` (K, N, 6, 6) at ``t_eval`` (s).

        Raises
        ------
        BatchPropagationError
            For times outside ``[t0, t0 + n_steps step]`` (within 1 ns) or not finite.

        """
        times = np.asarray(t_eval, dtype=np.float64).reshape(-1)
        h, n = self.step, self.objects
        end = self.nodes[-1]
        if not np.all(np.isfinite(times)) or (times.size and (
                times.min() < self.t0 - 1e-9 or times.max() > end + 1e-9)):  # fmt: skip
            raise BatchPropagationError(f"t_eval must be finite and in [{self.t0}, {end}] s",
                                        t_eval)  # fmt: skip
        idx = np.clip(((times - self.t0) // h).astype(int), 0, self.n_steps - 1)
        s = (times - self.nodes[idx]) / h
        left = (self._p[idx], self._v[idx], self._a[idx])
        right = (self._p[idx + 1], self._v[idx + 1], self._a[idx + 1])
        width = 21 if self.stm else 3
        out = quintic_hermite(s, h, left, right).reshape(times.size, 2, n, width)
        states = np.concatenate([out[:, 0, :, :3], out[:, 1, :, :3]], axis=2)
        if not self.stm:
            return states, None
        phi = np.concatenate([out[:, 0, :, 3:].reshape(-1, n, 3, 6),
                              out[:, 1, :, 3:].reshape(-1, n, 3, 6)], axis=2)  # fmt: skip
        return states, phi


def propagate_batch_at(
    force: ForceModel,
    states0: ArrayLike,
    step: float,
    t_eval: ArrayLike,
    *,
    t0: float = 0.0,
    mass: ArrayLike | None = None,
    area: ArrayLike | None = None,
    cr: ArrayLike | None = None,
) -> F64:
    """GCRF states (K, N, 6) of N objects at any times ``t_eval`` >= ``t0`` (s, K of them).

    A :class:`BatchTrajectory` on the grid ``t0 + k step`` (``step`` > 0) up to the last
    requested time. Other parameters as :func:`propagate_batch`.
    """
    times = np.asarray(t_eval, dtype=np.float64).reshape(-1)
    if not np.all(np.isfinite(times)) or (times.size and times.min() < t0):
        raise BatchPropagationError("t_eval must be finite and >= t0", t_eval)
    if not (math.isfinite(float(step)) and step > 0.0):
        raise BatchPropagationError("step must be positive and finite", step)
    h = float(step)
    n_steps = max(1, math.ceil((float(times.max(initial=t0)) - t0) / h - 1e-12))
    trajectory = BatchTrajectory(force, states0, h, n_steps, t0=t0, mass=mass, area=area, cr=cr)
    return trajectory(times)[0]
