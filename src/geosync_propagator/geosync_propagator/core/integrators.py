"""Integrators: fixed-step fifth-order Runge-Kutta and the adaptive DOP853 reference.

``rk5``: the fifth-order solution of the Dormand-Prince 5(4) pair (Dormand & Prince 1980,
J. Comput. Appl. Math. 6, 19-26, Table 2, the ``b`` row), used as a fixed-step method with
no error control: six stages per step (the seventh, FSAL stage only serves the embedded
fourth-order estimate and is not needed). The paper uses "a fifth-order Runge-Kutta
fixed-step integrator" without naming the tableau.

``dop853``: scipy ``solve_ivp(method="DOP853")`` (Hairer, Norsett & Wanner, 8th order with
adaptive steps) with tight tolerances; absolute tolerances are given in metres and mapped
to each state space through the model's ``atol_scale`` (metres per unit of each element).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import solve_ivp

from .dynamics import Perturbation

RHS = Callable[[float, NDArray[np.float64]], NDArray[np.float64]]

# Dormand-Prince 5(4) (Table 2 of the paper above): nodes c, coupling a (rows of the strictly
# lower triangle), fifth-order weights b. Public: the batched propagation uses the same tableau.
RK5_C = np.array([0.0, 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0, 1.0])
RK5_A = (
    np.array([1.0 / 5.0]),
    np.array([3.0 / 40.0, 9.0 / 40.0]),
    np.array([44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0]),
    np.array([19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0]),
    np.array([9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0,
              -5103.0 / 18656.0]),
)  # fmt: skip
RK5_B = np.array([35.0 / 384.0, 0.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0,
               11.0 / 84.0])  # fmt: skip

RK5_STAGES = 6  # evaluations of f per ``rk5_fixed`` step
INTEGRATORS = ("rk5", "dop853")
RTOL_REFERENCE = 3e-14  # -, DOP853 relative tolerance (scipy floors rtol at 100 eps)
ATOL_REFERENCE_M = 1e-9  # m, DOP853 absolute tolerance (position-equivalent)


PREPARE_BLOCK_STEPS = 256  # steps per ``prepare`` call in ``rk5_fixed`` (1536 stage times)


def rk5_stage_times(
    t0: float, step: float, n_steps: int, first: int = 0
) -> NDArray[np.float64]:
    """Return the times (n_steps, 6), s, at which ``rk5_fixed`` evaluates ``f``, exactly.

    Row m is step ``j = first + m + 1``: ``t0 + (j-1) h + c_i h``, computed with the loop's
    expressions (so the floats are identical to the loop's).
    """
    h = float(step)
    return (t0 + np.arange(first, first + n_steps) * h)[:, None] + (RK5_C * h)[None, :]


def rk5_fixed(
    f: RHS, t0: float, y0: ArrayLike, step: float, n_steps: int, every: int = 1,
    prepare: Callable[[NDArray[np.float64]], object] | None = None,
    prepare_block: int = PREPARE_BLOCK_STEPS,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:  # fmt: skip
    """Fixed-step Dormand-Prince fifth-order integration.

    Parameters
    ----------
    f : callable
        ``f(t, y) -> dy/dt`` with y of shape (n,). Called ``RK5_STAGES`` times per step in
        step order, the first of each step at the step's start time and state exactly
        (callers may keep that evaluation as the derivative at that node).
    t0 : float
        Initial time (s).
    y0 : array_like (n,)
        Initial state.
    step : float
        Step h (s); negative integrates backwards.
    n_steps : int
        Number of steps (span = n_steps * step).
    every : int
        Output every ``every`` steps (the initial state is always output).
    prepare : callable, optional
        Called before each block of ``prepare_block`` steps with that block's stage
        times, ``rk5_stage_times(t0, step, n, first)`` ((n, 6), n <= ``prepare_block``),
        e.g. ``ForceModel.prepare`` to compute the state-independent forces of the
        block in one pass. Streaming by blocks keeps the cost per stage flat for any
        span: a memo holding ``6 * prepare_block`` times (1536 by default) suffices.
    prepare_block : int
        Steps per ``prepare`` call (default ``PREPARE_BLOCK_STEPS`` = 256).

    Returns
    -------
    times : ndarray (M,)
        ``t0 + k * every * step``, k = 0 .. n_steps // every.
    states : ndarray (M, n)

    """
    if n_steps < 0 or every < 1 or prepare_block < 1:
        raise ValueError(f"need n_steps >= 0, every >= 1 and prepare_block >= 1, got "
                         f"{n_steps}, {every}, {prepare_block}")  # fmt: skip
    y = np.array(y0, dtype=np.float64)
    k = np.empty((6, y.size))
    n_out = n_steps // every + 1
    states = np.empty((n_out, y.size))
    states[0] = y
    h = float(step)
    ch = RK5_C * h
    a = [row * h for row in RK5_A]
    b = RK5_B * h
    for j in range(1, n_steps + 1):
        if prepare is not None and (j - 1) % prepare_block == 0:
            prepare(rk5_stage_times(t0, h, min(prepare_block, n_steps - j + 1), j - 1))
        t = t0 + (j - 1) * h
        k[0] = f(t, y)
        for i in range(1, 6):
            k[i] = f(t + ch[i], y + a[i - 1] @ k[:i])
        y = y + b @ k
        if j % every == 0:
            states[j // every] = y
    return t0 + np.arange(n_out) * (every * h), states


def integrate(
    f: RHS,
    y0: ArrayLike,
    t_out: ArrayLike,
    *,
    t0: float = 0.0,
    integrator: str = "rk5",
    step: float = 60.0,
    atol: ArrayLike = 1e-6,
    rtol: float = RTOL_REFERENCE,
    prepare: Callable[[NDArray[np.float64]], object] | None = None,
) -> NDArray[np.float64]:
    """States (len(t_out), n) of ``dy/dt = f(t, y)``, ``y(t0) = y0``, at times ``t_out`` (s).

    For ``rk5`` every ``t_out - t0`` must be a whole number of steps, all on one side of t0.
    For ``dop853`` ``t_out`` must be monotonic from t0; ``atol`` is per component.
    ``prepare`` (``rk5`` only) is passed to :func:`rk5_fixed`.
    """
    times = np.asarray(t_out, dtype=np.float64).reshape(-1)
    y0 = np.asarray(y0, dtype=np.float64)
    dt = times - t0
    if integrator == "rk5":
        if not step > 0.0:
            raise ValueError(f"step must be positive, got {step}")
        direction = -1.0 if np.any(dt < 0.0) else 1.0
        kk = np.rint(dt / step)
        if np.any(direction * dt < 0.0):
            raise ValueError("t_out must lie on one side of t0 for the fixed-step integrator")
        bad = np.abs(kk * step - dt) > 1e-9 * np.maximum(1.0, np.abs(dt))
        if np.any(bad):
            raise ValueError(f"t_out {times[bad][0]!r} is not t0 + a whole number of steps")
        idx = np.abs(kk).astype(int)
        _, states = rk5_fixed(f, t0, y0, direction * step, int(idx.max(initial=0)),
                              prepare=prepare)  # fmt: skip
        return states[idx]
    if integrator == "dop853":
        t_end = float(times[np.argmax(np.abs(dt))]) if times.size else t0
        if math.isclose(t_end, t0, rel_tol=0.0, abs_tol=0.0):
            return np.tile(y0, (times.size, 1))
        sol = solve_ivp(f, (t0, t_end), y0, method="DOP853", t_eval=times, rtol=rtol,
                        atol=np.broadcast_to(atol, y0.shape))  # fmt: skip
        if not sol.success:
            raise RuntimeError(f"DOP853 failed: {sol.message}")
        return sol.y.T
    raise ValueError(f"unknown integrator {integrator!r}; expected one of {INTEGRATORS}")


def propagate(
    model,
    force: Perturbation,
    state0: ArrayLike,
    t_out: ArrayLike,
    *,
    initial: str = "cartesian",
    t0: float = 0.0,
    integrator: str = "rk5",
    step: float = 60.0,
    atol_m: float = ATOL_REFERENCE_M,
    rtol: float = RTOL_REFERENCE,
) -> NDArray[np.float64]:
    """Propagate in ``model``'s state space; return GCRF Cartesian states on ``t_out``.

    Parameters
    ----------
    model : dynamics model
        From ``dynamics.make_model``; its ``mu`` must equal ``force.mu``.
    force : Perturbation
        Perturbing acceleration, e.g. ``forces.ForceModel``.
    state0 : array_like (6,)
        Initial state at t0: GCRF (m, m/s) if ``initial="cartesian"``, else the model's
        own elements (``initial="model"``).
    t_out : array_like (N,)
        Output times (s since the reference epoch).
    initial : str
        ``"cartesian"`` or ``"model"``: how ``state0`` is expressed.
    t0 : float
        Initial time (s since the reference epoch).
    integrator : str
        ``"rk5"`` (fixed step) or ``"dop853"`` (adaptive).
    step : float
        RK5 step (s).
    atol_m : float
        DOP853 absolute tolerance in metres, mapped through ``model.atol_scale``.
    rtol : float
        DOP853 relative tolerance.

    Returns
    -------
    ndarray (N, 6)
        GCRF position (m) and velocity (m/s) at each output time.

    """
    if not math.isclose(model.mu, force.mu, rel_tol=1e-15, abs_tol=0.0):
        raise ValueError(f"model mu {model.mu!r} differs from force-model mu {force.mu!r}")
    if initial == "cartesian":
        y0 = model.from_cartesian(t0, np.asarray(state0, dtype=np.float64))
    elif initial == "model":
        y0 = np.asarray(state0, dtype=np.float64)
    else:
        raise ValueError(f"initial must be 'cartesian' or 'model', got {initial!r}")
    rates = model.rates

    def f(t: float, y: NDArray[np.float64]) -> NDArray[np.float64]:
        return rates(t, y, force)

    times = np.asarray(t_out, dtype=np.float64).reshape(-1)
    ys = integrate(f, y0, times, t0=t0, integrator=integrator, step=step,
                   atol=atol_m / model.atol_scale, rtol=rtol,
                   prepare=getattr(force, "prepare", None))  # fmt: skip
    to_cart = model.to_cartesian
    return np.array([to_cart(t, y) for t, y in zip(times.tolist(), ys, strict=True)]).reshape(
        -1, 6
    )
