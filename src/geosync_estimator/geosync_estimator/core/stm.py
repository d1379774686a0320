"""Trajectory with state transition matrix, covariance mapping and unscented propagation.

The batch propagates the epoch state in the state space's own model (hybrid Eqs. 8a-f or
Cowell) with the fixed-step RK5 of ``integrators.rk5_fixed`` on the grid ``t0 + k step``,
jointly with the variational equation (the paper's Eq. 9)::

    dPhi/dt = A(t, y(t)) Phi,   Phi(t0, t0) = I

``A`` is either

* ``"two-body"``: the state space's two-body matrix along the propagated (perturbed)
  trajectory, as in the paper (Eqs. 10b-e for the hybrid set), or
* ``"full"``: ``d(rates)/d(state)`` of the full force model: the analytic two-body part at
  every stage plus the perturbation part ``A_num - A_two_body``, where ``A_num`` are
  forward differences of ``model.rates`` with the space's ``fd_steps``, evaluated at the
  first stage of each step and held over the step. The perturbation part is ~1e-5 of A
  and changes by ~n h = 4e-3 of itself over a 60 s step, so holding it costs ~4e-8
  relative in A, and the full STM costs six extra rate evaluations per step, not per stage.

Except in the hybrid first-row form (below) Phi is not integrated with the state: A
depends on the trajectory only, so the state alone is integrated (6 equations, the bits of
a plain propagation) while every stage's (t, y) is kept; each RK5 step of the linear
equation then is a 6x6 map ``Phi_{j+1} = M_j Phi_j``, all ``M_j`` of a leg come from one
vectorised RK5 step from the identity (``phi_at_nodes``), and 6x6 products chain them.
In real arithmetic this is the joint 42-equation RK5; in floats it agrees with it to ~7e-15
of each entry's scale when the perturbation part of A is held at the same states (tested
against a bound derived from the per-step round-off carried by Phi) and moves the fits by
< 2e-6 formal sigma.

Hybrid two-body STM in closed form. The two-body A of the hybrid set has only its first
row (``lambda' = h / r(s)^2 - omega_E`` with ``s = lambda + G(t)``; the other five
elements are constant), so ``Phi`` is the identity except its first row ``phi``, which obeys
the scalar equations ``phi_0' = A_00 phi_0`` and ``phi_j' = A_00 phi_j + A_0j`` (j >= 1),
i.e. ``phi_0(t) = exp(int A_00)`` and ``phi_j(t) = phi_0(t) int_t0^t A_0j / phi_0``. On an
unperturbed orbit ``phi_0 = ds(t)/ds(t0) = s'(t)/s'(t0) = r(t0)^2 / r(t)^2`` (an
autonomous 1-D flow) and ``phi_1 ~ -3/2 n (t - t0)`` (the drift a delta_a error causes).
Along the perturbed trajectory (the paper's choice) the 6 first-row equations are
integrated with the state (12 equations instead of 42, no 6x6 products); ``first_row=False``
integrates the full 6x6 equation, which must give the same matrix (tested).

Off the grid (observation and light-time transmit times) the GCRF state is a quintic
Hermite interpolant of position, velocity and acceleration (``ephemeris.quintic_hermite``;
error ~4e-11 m at GEO with 60 s steps, ~ r (n h)^6 / 46080 ~ 6e-6 m with 600 s) and Phi a
cubic Hermite interpolant of Phi and ``A Phi`` (error ~ (n h)^4 / 384: 1e-12 relative at
60 s, 1e-8 at 600 s). The force environment of all RK5 stage times is computed up front
with ``force.prepare`` (one vectorised ERFA / ephemeris pass per integration leg).

Nothing is evaluated twice at a node: the first RK5 stage of step j is at node j, so its
evaluation (``model.rates_and_cartesian``, or ``space.rates_and_a_row`` for the first-row
form, which shares the hub, r, p and h between the rates and A) supplies the node's GCRF
state, acceleration and A (the full STM's perturbation part ``A_num - A_two_body`` is
taken there and held over the step); only the two end nodes are evaluated apart. The
results are the bits of recomputing them (tested; the first-row A Phi within 2 ulp).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from geosync_propagator.core.ephemeris import quintic_hermite, step_grid
from geosync_propagator.core.integrators import RK5_STAGES, propagate, rk5_fixed
from geosync_propagator.core.srp import srp_acceleration_xyz
from geosync_propagator.core.timescales import Epoch

from .state_space import StateSpace

__all__ = [
    "STM_KINDS",
    "SrpScaledForce",
    "Trajectory",
    "hermite_position_sensitivity",
    "locate_on_grid",
    "map_covariance",
    "phi_at_nodes",
    "propagate_covariance",
    "propagate_trajectory",
    "unscented_covariance",
]

StmKind = Literal["two-body", "full"]
STM_KINDS = ("two-body", "full")
Vector = NDArray[np.float64]


class SrpScaledForce:
    """A force model with its solar radiation pressure coefficient changed to ``cr``.

    Cannonball SRP is linear in C_r (``srp`` module: ``a = nu P C_r (A/m) ...``), so the
    model with coefficient ``cr`` is ``force`` plus ``(cr / force.cr - 1)`` times its own SRP
    term, evaluated from the same memoised environment (the Sun's position); every other
    attribute (``mu``, ``epoch0``, ``prepare``, ...) is ``force``'s. This lets a fit vary C_r
    without rebuilding the force model and its memo.

    Parameters
    ----------
    force : ForceModel
        A model with SRP enabled (``force.srp``; its ``cr``, ``area``, ``mass``).
    cr : float
        The reflectivity coefficient to model, dimensionless (finite).

    """

    def __init__(self, force, cr: float) -> None:
        if not getattr(force, "srp", False):
            raise ValueError("C_r needs a force model with SRP enabled")
        if not math.isfinite(cr):
            raise ValueError(f"C_r must be finite, got {cr!r}")
        self._force = force
        self.cr = float(cr)
        self._scale = self.cr / float(force.cr) - 1.0
        self._cr_a_m = float(force.cr) * float(force.area) / float(force.mass)

    def __getattr__(self, name: str):
        return getattr(self._force, name)

    def __reduce__(self) -> tuple[type, tuple[object, float]]:
        """Rebuild from the force model and the C_r (a fit worker returns one).

        Pickle's default rebuild looks up ``__setstate__`` before ``_force`` is set, which
        would recurse through ``__getattr__``.
        """
        return type(self), (self._force, self.cr)

    def perturbation(self, t: float, r: Vector, v: Vector) -> Vector:
        """``force.perturbation`` with the SRP term scaled to ``cr`` (m/s^2, GCRF)."""
        sun = self._force.environment(float(t)).sun
        x, y, z = np.asarray(r, dtype=np.float64).tolist()
        srp = srp_acceleration_xyz(x, y, z, *sun, self._cr_a_m, self._force.shadow)
        return self._force.perturbation(t, r, v) + self._scale * np.array(srp)


def _cubic_hermite_basis(s: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
    """Cubic Hermite basis h00, h10, h01, h11 at fraction ``s`` of a step (h10, h11 per h)."""
    return ((1 + 2 * s) * (1 - s) ** 2, s * (1 - s) ** 2, s * s * (3 - 2 * s), s * s * (s - 1))


def locate_on_grid(nodes: Vector, step: float, t: Vector) -> tuple[NDArray[np.intp], Vector]:
    """Step index (N,) of each time ``t`` (N,) on the grid ``nodes`` and its fraction in it.

    Raises
    ------
    ValueError
        If a time lies outside ``[nodes[0], nodes[-1]]`` (1 ns tolerance).

    """
    if np.any(t < nodes[0] - 1e-9) or np.any(t > nodes[-1] + 1e-9):
        raise ValueError(f"time outside the propagated span [{nodes[0]}, {nodes[-1]}] s")
    idx = np.clip(((t - nodes[0]) // step).astype(int), 0, nodes.size - 2)
    return idx, (t - nodes[idx]) / step


def hermite_position_sensitivity(left: NDArray[np.float64], right: NDArray[np.float64],
                                 s: Vector, step: float) -> NDArray[np.float64]:  # fmt: skip
    """d(position)/d(y0) (N, 3, 6) at fraction ``s`` of a step, cubic Hermite.

    ``left`` / ``right`` (N, 6, 6): ``d(state)/d(y0)`` at the step's two nodes, whose top
    rows are the values and bottom rows their time derivatives
    (``Trajectory.position_sensitivity_at``).
    """
    h00, h10, h01, h11 = _cubic_hermite_basis(s[:, None, None])
    return (h00 * left[:, :3] + h10 * step * left[:, 3:]
            + h01 * right[:, :3] + h11 * step * right[:, 3:])  # fmt: skip

class Trajectory:
    """States and Phi(t, t0) of one propagation, at grid nodes and interpolated.

    Attributes
    ----------
    epoch0 : Epoch
        Reference epoch of ``t`` (the force model's ``epoch0``).
    t0 : float
        Epoch of the propagated state (s since ``epoch0``).
    nodes : ndarray (M,)
        Grid times (s), increasing.
    states : ndarray (M, 6)
        GCRF states at the nodes.
    elements : ndarray (M, 6)
        States of the state space at the nodes.
    phi : ndarray (M, 6, 6)
        d(state(t_node))/d(state(t0)) in the state space.

    """

    def __init__(self, space: StateSpace, epoch0: Epoch, t0: float, step: float, nodes, states,
                 accel, elements, phi, phi_dot) -> None:  # fmt: skip
        self.space = space
        self._sens = np.full((nodes.size, 6, 6), np.nan)  # d(GCRF state)/d(y0), lazily
        self.epoch0 = epoch0
        self.t0 = t0
        self.step = step
        self.nodes = nodes
        self.states = states
        self._accel = accel
        self.elements = elements
        self.phi = phi
        self._phi_dot = phi_dot

    def _locate(self, t: Vector) -> tuple[NDArray[np.intp], Vector]:
        return locate_on_grid(self.nodes, self.step, t)

    def state_at(self, t: ArrayLike) -> Vector:
        """GCRF states (N, 6) at times t (s since ``epoch0``), quintic Hermite."""
        t = np.asarray(t, dtype=np.float64).reshape(-1)
        idx, s = self._locate(t)
        left = (self.states[idx, :3], self.states[idx, 3:], self._accel[idx])
        right = (self.states[idx + 1, :3], self.states[idx + 1, 3:], self._accel[idx + 1])
        return quintic_hermite(s, self.step, left, right)

    def stm_at(self, t: ArrayLike) -> NDArray[np.float64]:
        """Phi(t, t0) (N, 6, 6) in the state space, cubic Hermite."""
        t = np.asarray(t, dtype=np.float64).reshape(-1)
        idx, s = self._locate(t)
        h00, h10, h01, h11 = _cubic_hermite_basis(s[:, None, None])
        h = self.step
        return (h00 * self.phi[idx] + h10 * h * self._phi_dot[idx]
                + h01 * self.phi[idx + 1] + h11 * h * self._phi_dot[idx + 1])  # fmt: skip

    def position_sensitivity_at(self, t: ArrayLike) -> NDArray[np.float64]:
        """d(GCRF position(t))/d(state(t0)) (N, 3, 6), m per unit of the state, cubic Hermite.

        At the nodes ``S = J(t_i, y_i) Phi_i`` (``J = space.cartesian_jacobian``) gives both
        the value ``dr/dy0`` (top rows) and its time derivative ``dv/dy0`` (bottom rows), so
        one Jacobian per node bracketing an observation replaces one per observation
        (interpolation error ~ (n h)^4 / 384: 1e-8 relative at 600 s). With the two-body
        STM ``dv/dy0`` is the same approximation as ``dr/dy0``.
        """
        t = np.asarray(t, dtype=np.float64).reshape(-1)
        idx, s = self._locate(t)
        need = np.unique(np.concatenate([idx, idx + 1]))
        need = need[np.isnan(self._sens[need, 0, 0])]
        if need.size:  # one vectorised Jacobian call for all the new nodes
            jac = self.space.cartesian_jacobian(self.nodes[need], self.elements[need])
            self._sens[need] = jac @ self.phi[need]
        return hermite_position_sensitivity(self._sens[idx], self._sens[idx + 1], s, self.step)

    def provider(self, epochs: Sequence[Epoch], offsets_s: Vector) -> Vector:
        """``observation.StateProvider``: GCRF states at ``epochs[k] + offsets_s[k]``."""
        t = np.array([e - self.epoch0 for e in epochs]) + offsets_s
        return self.state_at(t)


def _numerical_a(model, force, t: float, y: Vector, f0: Vector, steps: Vector) -> Vector:
    """Forward-difference ``d(rates)/d(y)`` of the full model, (6, 6)."""
    out = np.empty((6, 6))
    for j in range(6):
        yj = y.copy()
        yj[j] += steps[j]
        out[:, j] = (model.rates(t, yj, force) - f0) / steps[j]
    return out


def phi_at_nodes(a: NDArray[np.float64], h: float, n_steps: int) -> NDArray[np.float64]:
    """Phi and A Phi at the nodes of one leg, (2, n_steps + 1, [K,] 6, 6), from stage A's.

    ``a`` (6 n_steps + 1, [K,] 6, 6): A at every RK5 stage of the leg in call order, then
    at the end node (K objects of a batch each have their own). The variational equation
    is linear, so one RK5 step maps Phi_j to ``Phi_{j+1} = M_j Phi_j`` with ``M_j`` the RK5
    step of ``Phi' = A Phi`` from the identity (exactly, in real arithmetic). All the
    ``M_j`` come from one vectorised ``rk5_fixed`` step over every step of the leg (the
    same tableau), then 6x6 products chain them.
    """
    batch = a.shape[1:-2]  # objects propagated together (``batch_trajectory``), or none
    stage_a = a[: RK5_STAGES * n_steps].reshape(n_steps, RK5_STAGES, *batch, 6, 6)
    stage = itertools.count()

    def linear(_t: float, m: Vector) -> Vector:
        return (stage_a[:, next(stage)] @ m.reshape(n_steps, *batch, 6, 6)).reshape(-1)

    eye = np.broadcast_to(np.eye(6), (n_steps, *batch, 6, 6)).reshape(-1)
    maps = rk5_fixed(linear, 0.0, eye, h, 1)[1][-1].reshape(n_steps, *batch, 6, 6)
    phi = np.empty((n_steps + 1, *batch, 6, 6))
    phi[0] = np.eye(6)
    for j in range(n_steps):
        np.matmul(maps[j], phi[j], out=phi[j + 1])
    # A at each node: the first stage of its step, the end node last
    node_a = np.concatenate([stage_a[:, 0], a[-1:]])
    return np.stack([phi, node_a @ phi])


def propagate_trajectory(
    space: StateSpace,
    force,
    epoch0: Epoch,
    y0: ArrayLike,
    t0: float,
    t_lo: float,
    t_hi: float,
    *,
    stm: StmKind = "two-body",
    step: float = 60.0,
    first_row: bool = True,
) -> Trajectory:
    """Propagate ``y0`` (state space, at t0) over [t_lo, t_hi] with its STM.

    Parameters
    ----------
    space : StateSpace
        Parametrisation and model.
    force : ForceModel
        Perturbations (its ``mu`` must be the space's). If it has ``prepare`` (the
        ``ForceModel`` has), the environment of every RK5 stage time is computed in one
        vectorised pass before each integration leg.
    epoch0 : Epoch
        The force model's reference epoch (``t`` = seconds since it).
    y0 : array_like (6,)
        State at t0 in the space.
    t0, t_lo, t_hi : float
        Epoch of y0 and span to cover (s); the grid extends one node beyond the span.
    stm : {"two-body", "full"}
        A matrix of the variational equation (module docstring).
    step : float
        Fixed RK5 step, s (the paper: 60 s; hybrid elements tolerate 600 s).
    first_row : bool
        With ``stm="two-body"`` in a space whose two-body A has only its first row
        (``space.a_first_row_only``, the hybrid set), integrate only the first row of Phi
        (6 instead of 36 equations, module docstring); False integrates the full 6x6
        equation (kept to verify the reduced one).

    """
    if stm not in STM_KINDS:
        raise ValueError(f"unknown STM kind {stm!r}; expected one of {STM_KINDS}")
    model = space.model
    y0 = np.asarray(y0, dtype=np.float64)
    steps = space.fd_steps
    reduced = stm == "two-body" and first_row and space.a_first_row_only

    # (rates, GCRF state, perturbation) of each step's first stage, i.e. at each node
    records: list[tuple[Vector, Vector, Vector]] = []
    stage_t: list[float] = []  # every evaluation (t, y) of a leg: the A matrices' arguments
    stage_y: list[Vector] = []
    held: list[Vector] = []  # full STM: A_num - A_two_body at each node of a leg
    calls = itertools.count()

    def rhs(t: float, y: Vector) -> Vector:
        f0, x, pert = model.rates_and_cartesian(t, y, force)
        stage_t.append(t)
        stage_y.append(y)
        if next(calls) % RK5_STAGES == 0:
            records.append((f0, x, pert))
            if stm == "full":
                held.append(_numerical_a(model, force, t, y, f0, steps) - space.two_body_a(t, y))
        return f0

    def rhs_row(t: float, z: Vector) -> Vector:
        # Phi = I except row 0 (= z[6:12]); (A Phi)[0] = A00 Phi[0] + A[0] with A[0, 0] -> 0
        f0, x, pert, a0 = space.rates_and_a_row(t, z[:6], force)
        out = np.empty(12)
        out[:6] = f0
        out[6:] = a0[0] * z[6:]
        out[7:] += a0[1:]
        if next(calls) % RK5_STAGES == 0:
            records.append((out, x, pert))
        return out

    nodes = step_grid(t0, min(t0, t_lo) - step, max(t0, t_hi) + step, step)
    if reduced:
        f, z0 = rhs_row, np.concatenate([y0, [1.0, 0, 0, 0, 0, 0]])
    else:
        f, z0 = rhs, y0
    prepare = getattr(force, "prepare", None)
    k0 = int(np.argmin(np.abs(nodes - t0)))

    def leg(h: float, n_steps: int, t_end: float) -> tuple[Vector, list, Vector | None]:
        """States of one leg from t0, the records of its nodes (t0 first) and Phi.

        Phi and A Phi at the leg's nodes, (2, n_steps + 1, 6, 6); None when ``reduced``.
        """
        nonlocal calls
        for memo in (records, stage_t, stage_y, held):
            memo.clear()
        calls = itertools.count()
        _, zs = rk5_fixed(f, t0, z0, h, n_steps, prepare=prepare)
        # rk5_fixed calls f RK5_STAGES times per step, the first at the step's start node
        calls = itertools.count()
        f(t_end, zs[-1])  # the end node: no step starts there
        if reduced:
            return zs, list(records), None
        a = space.two_body_a_many(np.array(stage_t), np.array(stage_y))
        if stm == "full":  # each node's perturbation part, held over its step
            a += np.repeat(np.array(held), RK5_STAGES, axis=0)[: a.shape[0]]
        return zs, list(records), phi_at_nodes(a, h, n_steps)

    back, rec_back, phi_back = leg(-step, k0, float(nodes[0]))
    ahead, rec_ahead, phi_ahead = leg(step, nodes.size - 1 - k0, float(nodes[-1]))
    z = np.concatenate([back[:0:-1], ahead])
    derivs, states, pert = (np.array(c) for c in zip(*(rec_back[:0:-1] + rec_ahead),
                                                     strict=True))  # fmt: skip
    elements = z[:, :6]
    if reduced:
        phi = np.tile(np.eye(6), (nodes.size, 1, 1))
        phi[:, 0, :] = z[:, 6:]
        phi_dot = np.zeros_like(phi)  # A has its first row only
        phi_dot[:, 0, :] = derivs[:, 6:]
    else:
        phi, phi_dot = np.concatenate([phi_back[:, :0:-1], phi_ahead], axis=1)
    if space.name == "cartesian":
        accel = derivs[:, 3:6]
    else:  # ForceModel.acceleration's bits: central term + the perturbation the rates used
        r = states[:, :3]
        rn = np.sqrt([float(ri @ ri) for ri in r])  # r @ r as there (einsum: 1 ulp off)
        accel = (-force.mu / (rn * rn * rn))[:, None] * r + pert
    return Trajectory(space, epoch0, t0, step, nodes, states, accel, elements, phi, phi_dot)


def propagate_covariance(phi: NDArray[np.float64], covariance0: ArrayLike) -> Vector:
    """``P_k = Phi P Phi^T`` (the paper's Eq. 11) for (6, 6) or (N, 6, 6) ``phi``."""
    p0 = np.asarray(covariance0, dtype=np.float64)
    p = phi @ p0 @ np.swapaxes(phi, -1, -2)
    return 0.5 * (p + np.swapaxes(p, -1, -2))


def map_covariance(jacobian: NDArray[np.float64], covariance: ArrayLike) -> Vector:
    """``J P J^T`` (symmetrised): a covariance in another parametrisation."""
    return propagate_covariance(jacobian, covariance)


def unscented_covariance(
    space: StateSpace,
    force,
    y0: ArrayLike,
    covariance0: ArrayLike,
    t0: float,
    t1: float,
    *,
    step: float = 60.0,
    alpha: float = 1.0,
    beta: float = 2.0,
    kappa: float = 0.0,
) -> tuple[Vector, Vector]:
    """Mean and covariance at t1 by the unscented transform through the full dynamics.

    Sigma points ``y0 +/- sqrt((n + lam) P0)`` columns (Julier & Uhlmann; Wan & van der
    Merwe's scaled form, ``lam = alpha^2 (n + kappa) - n``), each propagated with the full
    nonlinear model of ``space`` (the paper's Table 2 comparison uses such a propagation).
    Deviations are taken with ``space.difference`` (longitude wrap).

    Returns
    -------
    mean : ndarray (6,)
        Weighted mean state at t1 (in the space).
    covariance : ndarray (6, 6)
        Covariance at t1.

    """
    y0 = np.asarray(y0, dtype=np.float64)
    p0 = np.asarray(covariance0, dtype=np.float64)
    n = y0.size
    lam = alpha * alpha * (n + kappa) - n
    root = np.linalg.cholesky((n + lam) * p0)
    points = [y0] + [space.add(y0, s * root[:, j]) for s in (1.0, -1.0) for j in range(n)]
    n_steps = round((t1 - t0) / step)
    if not math.isclose(n_steps * step, t1 - t0, rel_tol=0.0, abs_tol=1e-9):
        raise ValueError(f"t1 - t0 = {t1 - t0} s is not a whole number of {step} s steps")
    finals = []
    for point in points:
        x = propagate(space.model, force, point, [t1], initial="model", t0=t0, step=step)[0]
        finals.append(space.from_cartesian(t1, x))
    w_m = np.full(2 * n + 1, 0.5 / (n + lam))
    w_c = w_m.copy()
    w_m[0] = lam / (n + lam)
    w_c[0] = w_m[0] + (1.0 - alpha * alpha + beta)
    dev = np.array([space.difference(f, finals[0]) for f in finals])
    mean_dev = w_m @ dev
    mean = space.add(finals[0], mean_dev)
    centred = dev - mean_dev
    cov = (w_c[:, None] * centred).T @ centred
    return mean, 0.5 * (cov + cov.T)
