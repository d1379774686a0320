"""States and covariances at arbitrary times: fixed-step propagation + quintic Hermite.

The fixed-step integrator only lands on ``t0 + k * step``. For requests at any time (an
ephemeris service, observation epochs) the state is propagated on the step grid on both sides
of ``t0`` and interpolated with a quintic Hermite polynomial that matches position, velocity
and acceleration at both ends of each step. Its interpolation error is bounded by
``h^6 / 46080 * max|d^6 r/dt^6|`` (about ``h^6 n^6 r / 46080``: 6e-12 m at GEO for h = 60 s,
6e-6 m for h = 600 s), far below the integration error.

The state transition matrix ``Phi(t, t0) = d x(t) / d x(t0)`` (GCRF Cartesian) is formed by
central differences of whole propagations, so it contains every force in the model.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .integrators import propagate

# Central-difference displacements of the initial GCRF state: 1 m and 1 mm/s. The truncation
# error is O(delta^2 * third derivative) ~ 1e-12 relative at GEO; round-off ~ eps * r / delta
# ~ 1e-8 relative for delta = 1 m, both negligible for covariance mapping.
FD_DELTA = np.array([1.0, 1.0, 1.0, 1e-3, 1e-3, 1e-3])


def step_grid(t0: float, t_lo: float, t_hi: float, step: float) -> NDArray[np.float64]:
    """Nodes t0 + k*step covering [t_lo, t_hi] (t_lo <= t0 <= t_hi)."""
    k_lo = -math.ceil((t0 - t_lo) / step - 1e-12)
    k_hi = math.ceil((t_hi - t0) / step - 1e-12)
    return t0 + np.arange(k_lo, k_hi + 1) * step


def quintic_hermite(s: NDArray[np.float64], h: float, y0, y1) -> NDArray[np.float64]:
    """Position and velocity at fraction ``s`` of a step from (p, v, a) at both ends."""
    p0, v0, a0 = y0
    p1, v1, a1 = y1
    s2, s3 = s * s, s * s * s
    s4, s5 = s3 * s, s3 * s2
    basis = (
        1 - 10 * s3 + 15 * s4 - 6 * s5,
        h * (s - 6 * s3 + 8 * s4 - 3 * s5),
        h * h * (0.5 * s2 - 1.5 * s3 + 1.5 * s4 - 0.5 * s5),
        10 * s3 - 15 * s4 + 6 * s5,
        h * (-4 * s3 + 7 * s4 - 3 * s5),
        h * h * (0.5 * s3 - s4 + 0.5 * s5),
    )
    dbasis = (
        (-30 * s2 + 60 * s3 - 30 * s4) / h,
        1 - 18 * s2 + 32 * s3 - 15 * s4,
        h * (s - 4.5 * s2 + 6 * s3 - 2.5 * s4),
        (30 * s2 - 60 * s3 + 30 * s4) / h,
        -12 * s2 + 28 * s3 - 15 * s4,
        h * (1.5 * s2 - 4 * s3 + 2.5 * s4),
    )
    values = (p0, v0, a0, p1, v1, a1)
    position = sum(b[:, None] * x for b, x in zip(basis, values, strict=True))
    velocity = sum(b[:, None] * x for b, x in zip(dbasis, values, strict=True))
    return np.hstack([position, velocity])


class HermiteTrajectory:
    """A trajectory propagated once on the step grid over [t_lo, t_hi], evaluable anywhere.

    Parameters
    ----------
    model : dynamics model
        State space to integrate in (``dynamics.make_model``), e.g. hybrid.
    force : ForceModel
        Perturbations; ``force.acceleration`` gives the nodes' accelerations.
    x0 : array_like (6,)
        GCRF position (m) and velocity (m/s) at ``t0``.
    t_lo, t_hi : float
        Span to cover (s since the force model's epoch); widened to include ``t0``.
    t0 : float
        Epoch of ``x0`` (s).
    step : float
        Fixed RK5 step (s).

    """

    def __init__(self, model, force, x0: ArrayLike, t_lo: float, t_hi: float, *,
                 t0: float = 0.0, step: float = 60.0) -> None:
        if not (math.isfinite(t_lo) and math.isfinite(t_hi)):
            raise ValueError(f"trajectory span [{t_lo}, {t_hi}] is not finite")
        if not step > 0.0:
            raise ValueError(f"step must be positive, got {step}")
        self.step = float(step)
        nodes = step_grid(t0, min(t0, t_lo), max(t0, t_hi), step)
        back, ahead = nodes[nodes <= t0][::-1], nodes[nodes >= t0]
        states = np.empty((nodes.size, 6))
        states[: back.size] = propagate(model, force, x0, back, t0=t0, step=step)[::-1]
        states[back.size - 1:] = propagate(model, force, x0, ahead, t0=t0, step=step)
        self.nodes, self.states = nodes, states
        self.accelerations = np.array(
            [force.acceleration(t, x[:3], x[3:]) for t, x in zip(nodes, states, strict=True)])

    def __call__(self, t_eval: ArrayLike) -> NDArray[np.float64]:
        """GCRF states (N, 6) at ``t_eval`` (s), which must lie within the covered span."""
        times = np.asarray(t_eval, dtype=np.float64).reshape(-1)
        if not np.all(np.isfinite(times)):
            raise ValueError("t_eval contains non-finite times")
        nodes = self.nodes
        if times.size and (times.min() < nodes[0] - 1e-9 or times.max() > nodes[-1] + 1e-9):
            raise ValueError(f"times outside the propagated span [{nodes[0]}, {nodes[-1]}] s")
        if nodes.size == 1:
            return np.tile(self.states[0], (times.size, 1))
        idx = np.clip(((times - nodes[0]) // self.step).astype(int), 0, nodes.size - 2)
        s = (times - nodes[idx]) / self.step
        x, a = self.states, self.accelerations
        left = (x[idx, :3], x[idx, 3:], a[idx])
        right = (x[idx + 1, :3], x[idx + 1, 3:], a[idx + 1])
        return quintic_hermite(s, self.step, left, right)


def propagate_states(
    model,
    force,
    x0: ArrayLike,
    t_eval: ArrayLike,
    *,
    t0: float = 0.0,
    step: float = 60.0,
) -> NDArray[np.float64]:
    """GCRF states (N, 6) at any times ``t_eval`` (s, either side of ``t0``, any order).

    See :class:`HermiteTrajectory` for the parameters.
    """
    times = np.asarray(t_eval, dtype=np.float64).reshape(-1)
    if times.size == 0:
        return np.empty((0, 6))
    if not np.all(np.isfinite(times)):
        raise ValueError("t_eval contains non-finite times")
    trajectory = HermiteTrajectory(model, force, x0, float(times.min()), float(times.max()),
                                   t0=t0, step=step)  # fmt: skip
    return trajectory(times)


def transition_matrices(
    model, force, x0: ArrayLike, t_eval: ArrayLike, *, t0: float = 0.0, step: float = 60.0
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """States (N, 6) and ``Phi(t, t0)`` (N, 6, 6) in GCRF Cartesian, by central differences.

    Costs 13 propagations. ``Phi[k] @ dx0`` maps a GCRF state deviation (m, m/s) at ``t0``
    to ``t_eval[k]``.
    """
    x0 = np.asarray(x0, dtype=np.float64)
    nominal = propagate_states(model, force, x0, t_eval, t0=t0, step=step)
    phi = np.empty((nominal.shape[0], 6, 6))
    for j, delta in enumerate(FD_DELTA):
        dx = np.zeros(6)
        dx[j] = delta
        plus = propagate_states(model, force, x0 + dx, t_eval, t0=t0, step=step)
        minus = propagate_states(model, force, x0 - dx, t_eval, t0=t0, step=step)
        phi[:, :, j] = (plus - minus) / (2.0 * delta)
    return nominal, phi


def propagate_covariance(
    phi: NDArray[np.float64], covariance0: ArrayLike
) -> NDArray[np.float64]:
    """``P(t) = Phi P0 Phi^T`` for each matrix of ``phi`` (N, 6, 6); symmetrised."""
    p0 = np.asarray(covariance0, dtype=np.float64).reshape(6, 6)
    p = phi @ p0 @ np.swapaxes(phi, 1, 2)
    return 0.5 * (p + np.swapaxes(p, 1, 2))
