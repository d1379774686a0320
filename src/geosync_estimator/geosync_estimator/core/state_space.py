"""State spaces of the batch estimator (Orekit's ``PropagatorBuilder`` idea).

A state space is everything the one batch loop needs to know about a parametrisation:
its propagator model (``dynamics.make_model`` name), conversions to and from GCRF
Cartesian, the analytic Jacobians between the two, its two-body ``A`` matrix, finite-
difference steps, and how to add a correction (the hybrid longitude wraps).

``t`` is SI seconds since the force model's ``epoch0``; the sidereal angle is the
``SiderealClock`` of the propagator (``G = g0 + omega_E t``, the paper's Eq. 1h).

* :class:`HybridSpace`: ``lambda delta_a ex ey q1 q2`` (the paper's Eq. 7c), integrated with
  Eqs. (8a-f); the two-body A has only its first row (Eqs. 10b-e, corrected, see
  ``HybridModel.two_body_a_matrix``).
* :class:`CartesianSpace`: GCRF ``x y z vx vy vz`` (m, m/s), Cowell; the two-body A is
  ``[[0, I], [G(r), 0]]`` with the gravity gradient ``G = mu/r^3 (3 r r^T / r^2 - I)``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from geosync_propagator.core.dynamics import SiderealClock, make_model
from geosync_propagator.core.elements import COMPONENTS, LAMBDA, TWO_PI
from geosync_propagator.core.jacobians import cartesian_wrt_hybrid, hybrid_wrt_cartesian

__all__ = ["SPACES", "CartesianSpace", "HybridSpace", "StateSpace", "make_space"]

Vector = NDArray[np.float64]
Matrix = NDArray[np.float64]


class StateSpace:
    """Interface shared by the state spaces (see module docstring)."""

    name = ""
    components: tuple[str, ...] = ()
    fd_steps: Vector = np.zeros(6)  # forward-difference steps for the numerical A matrix
    a_first_row_only = False  # the two-body A has non-zeros in its first row only
    default_step = 60.0  # s, fixed RK5 step of the batch (BatchSettings.step=None)

    def __init__(self, clock: SiderealClock, mu: float) -> None:
        self.clock = clock
        self.mu = float(mu)
        self.model = make_model(self.name, clock, self.mu)

    def from_cartesian(self, t: float, x: Vector) -> Vector:
        """State (6,) at t from a GCRF state (m, m/s)."""
        return self.model.from_cartesian(t, np.asarray(x, dtype=np.float64))

    def to_cartesian(self, t: float, y: Vector) -> Vector:
        """GCRF state (6,) at t."""
        return self.model.to_cartesian(t, np.asarray(y, dtype=np.float64))

    def cartesian_jacobian(self, t: float | Vector, y: Vector) -> Matrix:
        """d(GCRF state)/d(state) at fixed t, (6, 6); (N, 6, 6) for (N,) t and (N, 6) y."""
        raise NotImplementedError

    def state_jacobian(self, t: float, x: Vector) -> Matrix:
        """d(state)/d(GCRF state) at fixed t, (6, 6) (derived independently, not inverted)."""
        raise NotImplementedError

    def two_body_a(self, t: float, y: Vector) -> Matrix:
        """Return A = d(rates)/d(state) of the two-body problem, (6, 6)."""
        raise NotImplementedError

    def two_body_a_many(self, t: Vector, y: Vector) -> Matrix:
        """``two_body_a`` at (N,) times and (N, 6) states, (N, 6, 6).

        Row by row here; spaces may override it (vectorised, the same bits).
        """
        return np.array([self.two_body_a(ti, yi) for ti, yi in zip(t.tolist(), y, strict=True)])

    def rates_and_a_row(self, t: float, y: Vector, force) -> tuple[Vector, ...]:
        """``model.rates_and_cartesian(t, y, force)`` and the first row of ``two_body_a``.

        Spaces may override it (one evaluation serving both).
        """
        f, x, pert = self.model.rates_and_cartesian(t, y, force)
        return f, x, pert, self.two_body_a(t, y)[0]

    def add(self, y: Vector, dy: Vector) -> Vector:
        """``y + dy`` kept in the set's domain conventions."""
        return np.asarray(y, dtype=np.float64) + dy

    def difference(self, y1: Vector, y0: Vector) -> Vector:
        """``y1 - y0`` (angles wrapped to (-pi, pi])."""
        return np.asarray(y1, dtype=np.float64) - np.asarray(y0, dtype=np.float64)


class HybridSpace(StateSpace):
    """Hybrid elements ``lambda delta_a ex ey q1 q2`` (rad, -, -, -, -, -)."""

    name = "hybrid"
    components = COMPONENTS["hybrid"]
    # 1e-7 of each element is ~4 m at GEO: truncation ~1e-7 relative, round-off ~1e-9.
    fd_steps = np.full(6, 1e-7)
    a_first_row_only = True
    # The elements change slowly: 600 s RK5 steps stay within 4e-6 m of the reference over
    # two days (bench/bench_propagation.py; the paper's Fig. 8), 10x fewer force calls.
    default_step = 600.0

    def cartesian_jacobian(self, t: float | Vector, y: Vector) -> Matrix:
        """``jacobians.cartesian_wrt_hybrid`` (top rows: the paper's dR_ECI/dX, Eq. 18)."""
        return cartesian_wrt_hybrid(y, self.clock.angle(t), self.mu)

    def state_jacobian(self, t: float, x: Vector) -> Matrix:
        """``jacobians.hybrid_wrt_cartesian``."""
        return hybrid_wrt_cartesian(x, self.mu)

    def two_body_a(self, t: float, y: Vector) -> Matrix:
        """``HybridModel.two_body_a_matrix`` (first row only, Eqs. 10b-e corrected)."""
        return self.model.two_body_a_matrix(t, y)

    def rates_and_a_row(self, t: float, y: Vector, force) -> tuple[Vector, ...]:
        """``HybridModel.rates_and_a_row``: rates, state, perturbation and A[0], one pass."""
        return self.model.rates_and_a_row(t, y, force)

    def add(self, y: Vector, dy: Vector) -> Vector:
        """``y + dy`` with lambda reduced to [0, 2 pi)."""
        out = np.asarray(y, dtype=np.float64) + dy
        out[LAMBDA] = math.fmod(out[LAMBDA], TWO_PI) % TWO_PI
        return out

    def difference(self, y1: Vector, y0: Vector) -> Vector:
        """``y1 - y0`` with the longitude difference in (-pi, pi]."""
        out = np.asarray(y1, dtype=np.float64) - np.asarray(y0, dtype=np.float64)
        out[LAMBDA] = -math.remainder(-out[LAMBDA], TWO_PI)
        return out


class CartesianSpace(StateSpace):
    """GCRF position and velocity ``x y z vx vy vz`` (m, m/s)."""

    name = "cartesian"
    components = COMPONENTS["cartesian"]
    # 1 m and 1e-4 m/s (~1.4 m over 1/n): truncation ~1e-8, round-off ~1e-8 relative.
    fd_steps = np.array([1.0, 1.0, 1.0, 1e-4, 1e-4, 1e-4])

    def cartesian_jacobian(self, t: float | Vector, y: Vector) -> Matrix:
        """Identity (a read-only broadcast view for (N, 6) y)."""
        return np.broadcast_to(np.eye(6), np.shape(y)[:-1] + (6, 6))

    def state_jacobian(self, t: float, x: Vector) -> Matrix:
        """Identity."""
        return np.eye(6)

    def two_body_a(self, t: float, y: Vector) -> Matrix:
        """``[[0, I], [mu/r^3 (3 u u^T - I), 0]]`` with ``u = r/|r|``."""
        return self.two_body_a_many(np.array([t]), np.asarray(y, dtype=np.float64)[None])[0]

    def two_body_a_many(self, t: Vector, y: Vector) -> Matrix:
        """``two_body_a`` at (N,) times and (N, 6) states, vectorised, (N, 6, 6)."""
        r = np.asarray(y, dtype=np.float64)[:, 0:3]
        rn2 = np.einsum("ni,ni->n", r, r)
        k = self.mu / (rn2 * np.sqrt(rn2))
        out = np.repeat(_CARTESIAN_A_TEMPLATE[None], r.shape[0], axis=0)
        grad = out[:, 3:6, 0:3]
        np.multiply((3.0 * k / rn2)[:, None, None], r[:, :, None] * r[:, None, :], out=grad)
        grad[:, _DIAG3[0], _DIAG3[1]] -= k[:, None]
        return out


_CARTESIAN_A_TEMPLATE = np.block([[np.zeros((3, 3)), np.eye(3)], [np.zeros((3, 6))]])
_DIAG3 = (np.arange(3), np.arange(3))

SPACES = {"hybrid": HybridSpace, "cartesian": CartesianSpace}


def make_space(name: str, clock: SiderealClock, mu: float) -> StateSpace:
    """Build the state space called ``name`` (``"hybrid"`` or ``"cartesian"``)."""
    if name not in SPACES:
        raise ValueError(f"unknown state space {name!r}; expected one of {tuple(SPACES)}")
    return SPACES[name](clock, mu)
