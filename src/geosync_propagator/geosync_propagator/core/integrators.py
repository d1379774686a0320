"""Integrators: fixed-step fifth-order Runge-Kutta and the adaptive DOP853 reference.

``rk5``: the fifth-order solution of the Dormand-Prince 5(4) pair (Dormand & Prince 1980,
J. Comput. Appl. Math. 6, 19-26, Table 2, the ``b`` row), used as a fixed-step method with
no error control: six stages per step (the seventh, FSAL stage only serves the embedded
fourth-order estimate and is not needed). The paper uses "a fifth-order Runge-Kutta
fixed-step integrator" without naming the tableau.

``rk8``: the eighth-order solution of DOP853 (Hairer, Norsett & Wanner, *Solving Ordinary
Differential Equations I*, 2nd ed., sec. II.10; Hairer's ``dop853.f``; the coefficients are
those of scipy's ``dop853_coefficients``, pasted as floats) as a fixed-step method: 12
stages per step, no error control. At GEO with Cowell's equations it reaches a given
accuracy with far fewer force evaluations than ``rk5`` (bench/bench_catalogue_propagation.py).

``dop853``: scipy ``solve_ivp(method="DOP853")`` (Hairer, Norsett & Wanner, 8th order with
adaptive steps) with tight tolerances; absolute tolerances are given in metres and mapped
to each state space through the model's ``atol_scale`` (metres per unit of each element).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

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

# DOP853, the 12 stages of the eighth-order solution (module docstring).
RK8_C = np.array([0.0, 0.05260015195876773, 0.0789002279381516, 0.1183503419072274,
                  0.2816496580927726, 0.3333333333333333, 0.25, 0.3076923076923077,
                  0.6512820512820513, 0.6, 0.8571428571428571, 1.0])  # fmt: skip
RK8_A = (
    np.array([0.05260015195876773]),
    np.array([0.0197250569845379, 0.0591751709536137]),
    np.array([0.02958758547680685, 0.0, 0.08876275643042054]),
    np.array([0.2413651341592667, 0.0, -0.8845494793282861, 0.924834003261792]),
    np.array([0.037037037037037035, 0.0, 0.0, 0.17082860872947386, 0.12546768756682242]),
    np.array([0.037109375, 0.0, 0.0, 0.17025221101954405, 0.06021653898045596,
              -0.017578125]),
    np.array([0.03709200011850479, 0.0, 0.0, 0.17038392571223998, 0.10726203044637328,
              -0.015319437748624402, 0.008273789163814023]),
    np.array([0.6241109587160757, 0.0, 0.0, -3.3608926294469414, -0.868219346841726,
              27.59209969944671, 20.154067550477894, -43.48988418106996]),
    np.array([0.47766253643826434, 0.0, 0.0, -2.4881146199716677, -0.590290826836843,
              21.230051448181193, 15.279233632882423, -33.28821096898486,
              -0.020331201708508627]),
    np.array([-0.9371424300859873, 0.0, 0.0, 5.186372428844064, 1.0914373489967295,
              -8.149787010746927, -18.52006565999696, 22.739487099350505, 2.4936055526796523,
              -3.0467644718982196]),
    np.array([2.273310147516538, 0.0, 0.0, -10.53449546673725, -2.0008720582248625,
              -17.9589318631188, 27.94888452941996, -2.8589982771350235, -8.87285693353063,
              12.360567175794303, 0.6433927460157636]),
)  # fmt: skip
RK8_B = np.array([0.054293734116568765, 0.0, 0.0, 0.0, 0.0, 4.450312892752409,
                  1.8915178993145003, -5.801203960010585, 0.3111643669578199,
                  -0.1521609496625161, 0.20136540080403034, 0.04471061572777259])  # fmt: skip


@dataclass(frozen=True)
class ButcherTableau:
    """An explicit Runge-Kutta method: nodes ``c`` (s,), rows of ``a``, weights ``b`` (s,)."""

    c: NDArray[np.float64]
    a: tuple[NDArray[np.float64], ...]
    b: NDArray[np.float64]

    @property
    def stages(self) -> int:
        """Evaluations of f per step."""
        return self.c.size


RK5 = ButcherTableau(RK5_C, RK5_A, RK5_B)
RK8 = ButcherTableau(RK8_C, RK8_A, RK8_B)
FIXED_STEP_METHODS = {"rk5": RK5, "rk8": RK8}

RK5_STAGES = 6  # evaluations of f per ``rk5_fixed`` step
INTEGRATORS = ("rk5", "rk8", "dop853")
RTOL_REFERENCE = 3e-14  # -, DOP853 relative tolerance (scipy floors rtol at 100 eps)
ATOL_REFERENCE_M = 1e-9  # m, DOP853 absolute tolerance (position-equivalent)


PREPARE_BLOCK_STEPS = 256  # steps per ``prepare`` call in ``rk5_fixed`` (1536 stage times)


def stage_times(
    t0: float, step: float, n_steps: int, first: int = 0, tableau: ButcherTableau = RK5
) -> NDArray[np.float64]:
    """Return the times (n_steps, stages), s, at which :func:`fixed_step` evaluates ``f``.

    Row m is step ``j = first + m + 1``: ``t0 + (j-1) h + c_i h``, computed with the loop's
    expressions (so the floats are identical to the loop's).
    """
    h = float(step)
    return (t0 + np.arange(first, first + n_steps) * h)[:, None] + (tableau.c * h)[None, :]


def rk5_stage_times(t0: float, step: float, n_steps: int, first: int = 0) -> NDArray[np.float64]:
    """:func:`stage_times` of ``rk5_fixed`` (n_steps, 6), s."""
    return stage_times(t0, step, n_steps, first, RK5)


def rk5_fixed(
    f: RHS, t0: float, y0: ArrayLike, step: float, n_steps: int, every: int = 1,
    prepare: Callable[[NDArray[np.float64]], object] | None = None,
    prepare_block: int = PREPARE_BLOCK_STEPS,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:  # fmt: skip
    """Fixed-step Dormand-Prince fifth-order integration: :func:`fixed_step` with ``RK5``."""
    return fixed_step(f, t0, y0, step, n_steps, every, prepare, prepare_block, RK5)


def fixed_step(
    f: RHS, t0: float, y0: ArrayLike, step: float, n_steps: int, every: int = 1,
    prepare: Callable[[NDArray[np.float64]], object] | None = None,
    prepare_block: int = PREPARE_BLOCK_STEPS, tableau: ButcherTableau = RK5,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:  # fmt: skip
    """Fixed-step explicit Runge-Kutta integration with ``tableau`` (``RK5`` or ``RK8``).

    Parameters
    ----------
    f : callable
        ``f(t, y) -> dy/dt`` with y of shape (n,). Called ``tableau.stages`` times per step
        in step order, the first of each step at the step's start time and state exactly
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
        times, ``stage_times(t0, step, n, first, tableau)`` ((n, stages), n <=
        ``prepare_block``), e.g. ``ForceModel.prepare`` to compute the state-independent
        forces of the block in one pass. Streaming by blocks keeps the cost per stage flat
        for any span: a memo holding ``stages * prepare_block`` times suffices.
    prepare_block : int
        Steps per ``prepare`` call (default ``PREPARE_BLOCK_STEPS`` = 256).
    tableau : ButcherTableau
        The method (default ``RK5``).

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
    stages = tableau.stages
    k = np.empty((stages, y.size))
    n_out = n_steps // every + 1
    states = np.empty((n_out, y.size))
    states[0] = y
    h = float(step)
    ch = tableau.c * h
    a = [row * h for row in tableau.a]
    b = tableau.b * h
    for j in range(1, n_steps + 1):
        if prepare is not None and (j - 1) % prepare_block == 0:
            prepare(stage_times(t0, h, min(prepare_block, n_steps - j + 1), j - 1, tableau))
        t = t0 + (j - 1) * h
        k[0] = f(t, y)
        for i in range(1, stages):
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

    For ``rk5``/``rk8`` every ``t_out - t0`` must be a whole number of steps, all on one
    side of t0. For ``dop853`` ``t_out`` must be monotonic from t0; ``atol`` is per
    component. ``prepare`` (fixed-step only) is passed to :func:`fixed_step`.
    """
    times = np.asarray(t_out, dtype=np.float64).reshape(-1)
    y0 = np.asarray(y0, dtype=np.float64)
    dt = times - t0
    if integrator in FIXED_STEP_METHODS:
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
        tableau = FIXED_STEP_METHODS[integrator]
        _, states = fixed_step(f, t0, y0, direction * step, int(idx.max(initial=0)),
                               prepare=prepare, tableau=tableau)  # fmt: skip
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
        ``"rk5"``, ``"rk8"`` (fixed step) or ``"dop853"`` (adaptive).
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
