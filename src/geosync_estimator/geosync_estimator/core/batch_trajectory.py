"""K trajectories with their STMs on one shared fixed-step RK5 grid (lock-step fits).

``stm.propagate_trajectory`` for K objects at once: the same grid ``t0 + k step`` (one leg
back from ``t0``, one ahead), the same RK5 (``integrators.rk5_fixed`` on the (K, n) states
flattened, so each object's stage combination is the scalar one), the environment of every
stage time computed once for all objects (``force.prepare``), the rates of all objects in one
numpy evaluation (``batch_dynamics``), and the same variational equation:

* hybrid (``a_first_row_only``) with the two-body STM: the first row of Phi integrated with
  the state (12 equations per object, ``stm`` module docstring);
* otherwise (Cartesian): the state alone, then Phi from the two-body A of every stage
  (``stm.phi_at_nodes`` with an object axis). This holds every stage's A, 288 B x 6 stages x
  steps x objects (60 s steps over two days: 5 MB per object), so callers chunk large
  batches (``catalogue_fit``).

The full-force STM (``stm="full"``) is not offered here. Off the grid the states are the
quintic and the sensitivities the cubic Hermite interpolants of ``stm.Trajectory``; the
results equal K one-object propagations to round-off (tested).
"""

from __future__ import annotations

import itertools

import numpy as np
from numpy.typing import NDArray

from geosync_propagator.core.ephemeris import quintic_hermite, step_grid
from geosync_propagator.core.integrators import RK5_STAGES, rk5_fixed

from .batch_dynamics import cartesian_rates_many, hybrid_rates_many
from .state_space import StateSpace
from .stm import hermite_position_sensitivity, locate_on_grid, phi_at_nodes

__all__ = ["BatchTrajectory", "propagate_trajectories"]

F64 = NDArray[np.float64]


class BatchTrajectory:
    """States and Phi(t, t0) of K objects at shared grid nodes, and interpolated.

    Attributes
    ----------
    nodes : ndarray (M,)
        Grid times, s after the force model's ``epoch0``, increasing.
    states : ndarray (M, K, 6)
        GCRF states at the nodes, m and m/s.
    elements : ndarray (M, K, 6)
        States of the state space at the nodes.
    phi : ndarray (M, K, 6, 6)
        d(state(t_node))/d(state(t0)) in the state space (hybrid: built on request from
        ``phi_rows``, its first row, the others those of the identity).
    valid : ndarray (K,) of bool
        False for an object whose states left the space's domain (its rows are meaningless).

    """

    def __init__(self, space: StateSpace, step: float, nodes: F64, states: F64, accel: F64,
                 elements: F64, phi: F64, valid: NDArray[np.bool_]) -> None:  # fmt: skip
        """``phi`` (M, K, 6, 6), or (M, K, 6) its first rows (the rest the identity's)."""
        self.space = space
        self.step = step
        self.nodes = nodes
        self.states = states
        self._accel = accel
        self.elements = elements
        self._phi = phi
        self.valid = valid

    @property
    def phi(self) -> F64:
        """d(state(t_node))/d(state(t0)) (M, K, 6, 6) in the state space."""
        return self._phi_of(slice(None), slice(None))

    def _phi_of(self, node: NDArray[np.intp] | slice, which: NDArray[np.intp] | slice) -> F64:
        """Phi at the (node, object) pairs ``node``, ``which`` (index arrays or slices)."""
        phi = self._phi[node, which]
        if self._phi.ndim == 4:
            return phi
        out = np.broadcast_to(np.eye(6), (*phi.shape[:-1], 6, 6)).copy()
        out[..., 0, :] = phi
        return out

    def state_at(self, obj: NDArray[np.intp], t: F64) -> F64:
        """GCRF states (L, 6) of objects ``obj`` (L,) at times ``t`` (L,), quintic Hermite."""
        idx, s = locate_on_grid(self.nodes, self.step, t)
        left = (self.states[idx, obj, :3], self.states[idx, obj, 3:], self._accel[idx, obj])
        nxt = idx + 1
        right = (self.states[nxt, obj, :3], self.states[nxt, obj, 3:], self._accel[nxt, obj])
        return quintic_hermite(s, self.step, left, right)

    def position_sensitivity_at(self, obj: NDArray[np.intp], t: F64) -> F64:
        """d(GCRF position)/d(state(t0)) (L, 3, 6) of objects ``obj`` at ``t``, cubic Hermite.

        As ``stm.Trajectory.position_sensitivity_at``: ``J(t_i, y_i) Phi_i`` at the nodes
        bracketing the times (one vectorised Jacobian call for the distinct (node, object)
        pairs), interpolated.
        """
        idx, s = locate_on_grid(self.nodes, self.step, t)
        k = self.states.shape[1]
        keys = np.concatenate([idx * k + obj, (idx + 1) * k + obj])
        pairs, where = np.unique(keys, return_inverse=True)
        node, which = np.divmod(pairs, k)
        jac = self.space.cartesian_jacobian(self.nodes[node], self.elements[node, which])
        sens = jac @ self._phi_of(node, which)
        n = idx.size
        return hermite_position_sensitivity(sens[where[:n]], sens[where[n:]], s, self.step)


def propagate_trajectories(
    space: StateSpace, force, y0: F64, t0: float, t_lo: float, t_hi: float, step: float,
    cram: F64 | None,
) -> BatchTrajectory:
    """Propagate K states ``y0`` (K, 6) of ``space`` at ``t0`` over [t_lo, t_hi], with STMs.

    Parameters
    ----------
    space : StateSpace
        Hybrid (first-row two-body STM) or Cartesian (two-body STM).
    force : ForceModel
        Perturbations (``mu`` the space's); its memo is filled per block of stage times.
    y0 : ndarray (K, 6)
        States at ``t0`` in ``space``.
    t0, t_lo, t_hi : float
        Epoch of ``y0`` and the span to cover, s after ``force.epoch0``; the grid extends one
        node beyond it, as ``stm.propagate_trajectory``'s.
    step : float
        Fixed RK5 step, s.
    cram : ndarray (K,) or None
        ``C_r A / m`` per object (``batch_dynamics.srp_parameters``), None without SRP.

    """
    k = y0.shape[0]
    reduced = space.a_first_row_only
    width = 12 if reduced else 6
    valid = np.ones(k, dtype=bool)
    records: list[tuple[F64, F64]] = []  # (GCRF state, acceleration) at the nodes
    stage_t: list[float] = []  # Cartesian: every stage's (t, state), for the A matrices
    stage_y: list[F64] = []
    calls = itertools.count()

    def rhs(t: float, z: F64) -> F64:
        zz = z.reshape(k, width)
        if reduced:
            hr = hybrid_rates_many(space, t, zz[:, :6], force, cram)
            out = np.empty((k, 12))
            out[:, :6] = hr.rates
            out[:, 6:] = hr.a_row[:, :1] * zz[:, 6:]
            out[:, 7:] += hr.a_row[:, 1:]
            ok, x, accel = hr.valid, hr.cartesian, hr.acceleration
        else:
            out, ok = cartesian_rates_many(force, t, zz, cram)
            x, accel = zz, out[:, 3:6]
            stage_t.append(t)
            stage_y.append(zz)
        valid[:] &= ok
        if next(calls) % RK5_STAGES == 0:
            records.append((x, accel))
        return out.reshape(-1)

    z0 = np.concatenate([y0, np.tile([1.0, 0, 0, 0, 0, 0], (k, 1))], axis=1) if reduced else y0
    nodes = step_grid(t0, min(t0, t_lo) - step, max(t0, t_hi) + step, step)
    k0 = int(np.argmin(np.abs(nodes - t0)))

    def leg(h: float, n_steps: int, t_end: float) -> tuple[F64, list, F64 | None]:
        nonlocal calls
        for memo in (records, stage_t, stage_y):
            memo.clear()
        calls = itertools.count()
        _, zs = rk5_fixed(rhs, t0, z0.reshape(-1), h, n_steps, prepare=force.prepare)
        calls = itertools.count()
        rhs(t_end, zs[-1])  # the end node: no step starts there
        zs = zs.reshape(-1, k, width)
        if reduced:
            return zs, list(records), None
        times = np.repeat(stage_t, k)
        a = space.two_body_a_many(times, np.concatenate(stage_y)).reshape(-1, k, 6, 6)
        return zs, list(records), phi_at_nodes(a, h, n_steps)

    back, rec_back, phi_back = leg(-step, k0, float(nodes[0]))
    ahead, rec_ahead, phi_ahead = leg(step, nodes.size - 1 - k0, float(nodes[-1]))
    z = np.concatenate([back[:0:-1], ahead])
    states, accel = (np.array(c) for c in zip(*(rec_back[:0:-1] + rec_ahead), strict=True))
    if reduced:  # the first rows only (the others are the identity's)
        phi = z[:, :, 6:]
    else:
        phi = np.concatenate([phi_back[0, :0:-1], phi_ahead[0]])
    return BatchTrajectory(space, step, nodes, states, accel, z[:, :, :6], phi, valid)
