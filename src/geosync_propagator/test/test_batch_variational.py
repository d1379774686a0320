"""Batched STMs (core.batch_variational, propagate_batch(stm=True), BatchTrajectory) and
objects at different epochs (core.batch_epochs)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from propagator_support import geo_states, tableau_roundoff_factor

from geosync_propagator.core.batch_epochs import propagate_to_epoch
from geosync_propagator.core.batch_propagation import (
    BatchPropagationError,
    BatchTrajectory,
    batch_environment,
    batch_rates,
    propagate_batch,
)
from geosync_propagator.core.batch_variational import acceleration_gradient_batch
from geosync_propagator.core.constants import A_GEO, GM_DEFAULT
from geosync_propagator.core.dynamics import SiderealClock, make_model
from geosync_propagator.core.ephemeris import FD_DELTA, transition_matrices
from geosync_propagator.core.forces import ForceModel
from geosync_propagator.core.integrators import RK5
from geosync_propagator.core.timescales import Epoch

EPOCH0 = Epoch.from_utc_iso("2005-07-02T00:00:00Z")  # no GEO eclipses in July
FORCES = "twobody,gravity4x4,sun,moon,srp"
U = np.finfo(np.float64).eps / 2
N_MEAN = math.sqrt(GM_DEFAULT / A_GEO**3)
MASS = np.array([1733.4973, 2000.0, 500.0])
AREA = np.array([65.65, 40.0, 20.0])
CR = np.array([1.38251, 1.5, 1.3])
# Relative error of the variational equations' G (batch_variational docstring): SRP
# gradient left out (1.2e-9 of two-body in sunlight) and the harmonic differences (< 1e-10).
G_RELATIVE = 1.3e-9


def _roundoff(step: float, n_steps: int) -> float:
    """m: bound on a propagation's position round-off (test_batch_propagation's argument:
    C u h |v| and C h (u |a| + force-term round-off) per step, grown by the Kepler STM)."""
    span = step * n_steps
    factor = tableau_roundoff_factor(RK5, step)
    eps_r = factor * U * step * 3.08e3
    eps_v = factor * step * (U * 0.224 + (2 * 72 + 2) * U * 3e-5)
    return n_steps * (eps_r * (1 + 1.5 * N_MEAN * span) + eps_v * (2 / N_MEAN + 1.5 * span))


def _stm_tolerance(phi: np.ndarray, roundoff_m: float) -> np.ndarray:
    """(..., 6, 6): central differences of two runs, each within ``roundoff_m`` (velocity
    rows 2 n times that), over 2 delta; truncation delta^2 |x'''| / 6 ~ (delta / r)^2 |Phi|
    = 6e-16 |Phi| (negligible); plus the variational equations' own G error, relative
    G_RELATIVE (it enters Phi linearly)."""
    rows = np.array([1.0, 1.0, 1.0, 2 * N_MEAN, 2 * N_MEAN, 2 * N_MEAN])[:, None]
    fd = 2 * roundoff_m * rows / (2 * FD_DELTA[None, :])
    return fd + G_RELATIVE * np.max(np.abs(phi), axis=(-2, -1), keepdims=True)


def test_gradient_matches_central_differences_of_the_rates() -> None:
    force = ForceModel.from_spec(EPOCH0, FORCES, mass=1.0, area=1.0, cr=1.0)
    r = geo_states(3)[:, :3]
    force.prepare(np.array([0.0]))
    env = batch_environment(force, 0.0)
    g = acceleration_gradient_batch(force, env, r)
    cram = CR * AREA / MASS
    h = 10.0  # m: truncation (h / r)^2 |G| ~ 6e-14 |G|, round-off u |a| / h = 2.5e-18 s^-2
    numeric = np.empty_like(g)
    for j in range(3):
        d = np.zeros((3, 6))
        d[:, j] = h
        states = np.hstack([r, np.zeros_like(r)])
        plus = batch_rates(force, env, states + d, cram)[:, 3:]
        minus = batch_rates(force, env, states - d, cram)[:, 3:]
        numeric[:, :, j] = (plus - minus) / (2 * h)
    scale = 2 * GM_DEFAULT / A_GEO**3
    assert np.max(np.abs(g - numeric)) <= G_RELATIVE * scale + 4 * U * 0.224 / h


def test_stm_equals_central_differences_of_propagate_batch() -> None:
    step, n_steps = 600.0, 144  # one day
    states0 = geo_states(3)
    force = ForceModel.from_spec(EPOCH0, FORCES, mass=1.0, area=1.0, cr=1.0)
    kw = {"mass": MASS, "area": AREA, "cr": CR}
    _, _, phi = propagate_batch(force, states0, step, n_steps, stm=True, every=n_steps, **kw)
    numeric = np.empty((3, 6, 6))
    for j, delta in enumerate(FD_DELTA):
        dx = np.zeros(6)
        dx[j] = delta
        _, plus = propagate_batch(force, states0 + dx, step, n_steps, every=n_steps, **kw)
        _, minus = propagate_batch(force, states0 - dx, step, n_steps, every=n_steps, **kw)
        numeric[:, :, j] = (plus[-1] - minus[-1]) / (2 * delta)
    tolerance = _stm_tolerance(phi[-1], _roundoff(step, n_steps))
    assert np.all(np.abs(phi[-1] - numeric) <= tolerance)
    assert np.all(phi[0] == np.eye(6))


def test_stm_equals_one_object_transition_matrices() -> None:
    step = 600.0
    states0 = geo_states(2)
    t_eval = np.array([0.0, 1800.0, 4321.5, 43_199.0, 43_200.0])
    force = ForceModel.from_spec(EPOCH0, FORCES, mass=1.0, area=1.0, cr=1.0)
    trajectory = BatchTrajectory(force, states0, step, 72, mass=MASS[:2], area=AREA[:2],
                                 cr=CR[:2], stm=True)  # fmt: skip
    states, phi = trajectory(t_eval)
    model = make_model("cartesian", SiderealClock(0.0))
    # transition_matrices: central differences of one-object Hermite propagations. Node
    # states: each within _roundoff of the batch; Hermite weights (test_batch_propagation)
    # bound the interpolated difference by 2 (1 + h/4 * 2 n) times that.
    roundoff = 2 * (1 + step / 4 * 2 * N_MEAN) * _roundoff(step, 72)
    for i in range(2):
        single = ForceModel.from_spec(EPOCH0, FORCES, mass=MASS[i], area=AREA[i], cr=CR[i])
        _, reference = transition_matrices(model, single, states0[i], t_eval, step=step)
        assert np.all(np.abs(phi[:, i] - reference) <= _stm_tolerance(phi[:, i], roundoff))
    # at the nodes the interpolant returns the integrated values exactly
    _, _, nodes_phi = propagate_batch(force, states0, step, 72, mass=MASS[:2], area=AREA[:2],
                                      cr=CR[:2], stm=True)  # fmt: skip
    assert np.array_equal(phi[-1], nodes_phi[-1])
    assert np.array_equal(phi[1], nodes_phi[3])


def test_objects_at_different_epochs_join_the_grid() -> None:
    step = 600.0
    states0 = geo_states(3)
    epochs = np.array([-3000.0, -1234.5, 777.0])  # on, off and after the target's grid
    force = ForceModel.from_spec(EPOCH0, FORCES, mass=1.0, area=1.0, cr=1.0)
    y, phi = propagate_to_epoch(force, states0, epochs, 0.0, step, mass=MASS, area=AREA, cr=CR)
    for i, t in enumerate(epochs):
        # the same method by hand: one step onto the grid t = k h, then whole steps
        node = math.ceil(t / step) * step if t < 0 else math.floor(t / step) * step
        kw = {"mass": MASS[i], "area": AREA[i], "cr": CR[i], "stm": True}
        x, p = states0[i : i + 1], np.eye(6)
        if node != t:
            _, xs, ps = propagate_batch(force, x, node - t, 1, t0=t, **kw)
            x, p = xs[-1], ps[-1, 0]
        k = round(abs(node) / step)
        _, xs, ps = propagate_batch(force, x, -math.copysign(step, node), k, t0=node, **kw)
        # states: the same operations on the same operands. STMs: the ride integrates
        # Phi from the alignment step's Phi_a, the reference multiplies after: per step
        # each entry takes <= 12 roundings (6 weighted stage terms, 5 stage sums, 1 step
        # sum), each relative u of the terms summed: the entries of the column in its own
        # block, and the stage terms a_ij h k_j (sum |a_ij| <= 25 for Dormand-Prince)
        # with k = Phi_v for position rows and G Phi_r (|G| <= 2 mu / r^3) for velocity
        # rows; grown by at most |Phi(T, t_j)| <= |Phi(T)|; plus the final product's 6 u
        # (Higham eq. 3.5).
        assert np.array_equal(y[i], xs[-1, 0])
        reference = ps[-1, 0] @ p
        magnitude = np.abs(ps[-1, 0]) @ np.abs(p)
        r_max, v_max = magnitude[:3].max(axis=0), magnitude[3:].max(axis=0)
        g_max = 2 * GM_DEFAULT / A_GEO**3
        block = np.concatenate(
            [
                np.broadcast_to(r_max + 25 * step * v_max, (3, 6)),
                np.broadcast_to(v_max + 25 * step * g_max * r_max, (3, 6)),
            ]
        )
        assert np.all(np.abs(phi[i] - reference) <= (12 * k + 6) * U * block)


def test_bad_epochs_refused() -> None:
    force = ForceModel.from_spec(EPOCH0, "twobody")
    with pytest.raises(BatchPropagationError):
        propagate_to_epoch(force, geo_states(2), [0.0], 0.0, 600.0)
    with pytest.raises(BatchPropagationError):
        propagate_to_epoch(force, geo_states(1), [math.nan], 0.0, 600.0)
    with pytest.raises(BatchPropagationError):
        propagate_to_epoch(force, geo_states(1), [0.0], 0.0, -1.0)
