"""Vectorised multi-object propagation (geosync_propagator.core.batch_propagation)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from propagator_support import geo_states, tableau_roundoff_factor

from geosync_propagator.core.batch_propagation import (
    BatchPropagationError,
    gravity_acceleration_batch,
    perturbation_batch,
    propagate_batch,
    propagate_batch_at,
)
from geosync_propagator.core.constants import A_GEO, GM_DEFAULT
from geosync_propagator.core.dynamics import SiderealClock, make_model
from geosync_propagator.core.ephemeris import HermiteTrajectory
from geosync_propagator.core.forces import ForceModel
from geosync_propagator.core.gravity import SphericalHarmonicGravity, egm96_path, load_gfc
from geosync_propagator.core.integrators import FIXED_STEP_METHODS, RK8, fixed_step, propagate
from geosync_propagator.core.timescales import Epoch

EPOCH0 = Epoch.from_utc_iso("2005-07-02T00:00:00Z")  # paper Table 1
FORCES = "twobody,gravity4x4,sun,moon,srp"
U = np.finfo(np.float64).eps / 2  # unit round-off
N_MEAN = math.sqrt(GM_DEFAULT / A_GEO**3)  # rad/s, GEO mean motion
# four GEO objects: mass (kg), SRP area (m^2), C_r -> A/m from 0.005 to 0.5 m^2/kg
MASS = np.array([1733.4973, 2000.0, 500.0, 100.0])
AREA = np.array([65.65, 40.0, 20.0, 50.0])
CR = np.array([1.38251, 1.5, 1.3, 1.8])


def test_gravity_batch_equals_scalar_point_by_point() -> None:
    gravity = SphericalHarmonicGravity(load_gfc(egm96_path()), 8, 6, GM_DEFAULT)
    rng = np.random.default_rng(11)
    points = rng.normal(size=(50, 3))
    points *= (rng.uniform(7e6, 5e7, 50) / np.linalg.norm(points, axis=1))[:, None]
    points[0] = [0.0, 0.0, 7e6]  # on the pole
    batch = gravity_acceleration_batch(gravity, points)
    scalar = np.array([gravity.acceleration(p) for p in points])
    # The V/W recursion applies the scalar path's IEEE operations to the same operands (bit
    # for bit); the term sum of eq. (3.33) is one product with ``term_matrix`` instead of the
    # scalar loop's order. Two orders of a sum of T terms differ by at most 2 gamma_T times
    # the sum of the terms' magnitudes (Higham 2002, eq. 3.5), T = 2 * rows * cols, plus one
    # rounding of the scale factor each.
    vw = gravity.recursion_many(points).reshape(-1, points.shape[0])
    magnitude = np.abs(gravity.term_matrix) @ np.abs(vw) * (gravity.gm / gravity.radius**2)
    terms = gravity.term_matrix.shape[1]
    bound = (2 * terms + 2) * U * magnitude.T
    assert np.all(np.abs(batch - scalar) <= bound)


def test_perturbation_batch_equals_force_model_perturbation() -> None:
    """``perturbation_batch`` of 4 GEO objects (own C_r A/m) = ``ForceModel.perturbation``."""
    states0 = geo_states(4)
    force = ForceModel.from_spec(EPOCH0, FORCES, mass=1.0, area=1.0, cr=1.0)
    t = 3600.0
    batch = perturbation_batch(force, t, states0[:, :3], CR * AREA / MASS)
    # The same terms in the same order, each element-wise the scalar arithmetic (the shadow
    # function's arcsin/arccos may differ by an ulp, but these objects are in full Sun on
    # 2005-07-02, far from eclipse season: nu = 1 exactly) except: the harmonics' term sum
    # in another order, <= (2 T + 2) u of the terms' magnitudes (T = 72 for 4x4, each term
    # below |a_J2| < 3e-5 m/s^2 at GEO, test_gravity_batch_equals_scalar_point_by_point);
    # the two 3x3 rotations by matmul, 3-term dot products summed in another order, <= 2 x
    # 3 u |a_harmonic| each (|m_ij| <= 1), the rotated position's 3 u |r| reaching the
    # acceleration through a gradient < 1e-12 s^-2 (< 1e-19 m/s^2: negligible); C_r A/m
    # rounded in another order (cr * area / mass both ways here: 0), so 3e-5 m/s^2 bounds:
    bound = ((2 * 72 + 2) + 12) * U * 3e-5
    for i in range(4):
        single = ForceModel.from_spec(EPOCH0, FORCES, mass=MASS[i], area=AREA[i], cr=CR[i])
        scalar = single.perturbation(t, states0[i, :3], states0[i, 3:])
        assert np.linalg.norm(scalar) > 5e-6  # J2 alone at GEO: a real perturbation
        assert np.max(np.abs(batch[i] - scalar)) <= bound


@pytest.mark.parametrize(("method", "step", "n_steps"), [("rk5", 600.0, 288),
                                                         ("rk8", 2880.0, 60)])  # fmt: skip
def test_batch_equals_one_at_a_time(method: str, step: float, n_steps: int) -> None:
    states0 = geo_states(4)
    force = ForceModel.from_spec(EPOCH0, FORCES, mass=1.0, area=1.0, cr=1.0)
    times, batch = propagate_batch(force, states0, step, n_steps, mass=MASS, area=AREA, cr=CR,
                                   method=method)  # fmt: skip
    assert batch.shape == (n_steps + 1, 4, 6)
    model = make_model("cartesian", SiderealClock(0.0))
    # Only summation orders differ (tensordot vs matmul; tableau_roundoff_factor) and the batched
    # force terms by round-off: the harmonics' term sum in another order (<= (2 T + 2) u of
    # the terms' magnitudes, T = 72 for 4x4, each term below |a_J2| = 8.3e-6 m/s^2 at GEO)
    # and the 3x3 rotations by matmul (3 u |r| in position, through a gravity gradient
    # < 1e-12 s^-2: negligible); 3e-5 m/s^2 bounds every perturbation at GEO. Per step that
    # is eps_r = C u h |v| in position and eps_v in velocity (|v| = 3.08 km/s,
    # |a| = 0.224 m/s^2 at GEO). An error made at t_j grows by the end T, Kepler STM, by
    # at most 1 + 1.5 n (T - t_j) (position) and 2/n + 1.5 (T - t_j) (velocity -> along-
    # track drift). Summed over the steps with the worst case T - t_j = T:
    factor = tableau_roundoff_factor(FIXED_STEP_METHODS[method], step)
    span = step * n_steps
    eps_force = (2 * 72 + 2) * U * 3e-5
    eps_r, eps_v = factor * U * step * 3.08e3, factor * step * (U * 0.224 + eps_force)
    bound_r = n_steps * (eps_r * (1 + 1.5 * N_MEAN * span) + eps_v * (2 / N_MEAN + 1.5 * span))
    bound_v = 2 * N_MEAN * bound_r  # orbital motion: velocity error <= 2 n x position error
    for i in range(4):
        single = ForceModel.from_spec(EPOCH0, FORCES, mass=MASS[i], area=AREA[i], cr=CR[i])
        reference = propagate(model, single, states0[i], times, step=step, integrator=method)
        assert np.max(np.abs(batch[:, i, :3] - reference[:, :3])) <= bound_r  # 0.2 / 6 mm
        assert np.max(np.abs(batch[:, i, 3:] - reference[:, 3:])) <= bound_v
    # the objects really feel their own A/m: SRP of 0.5 vs 0.005 m^2/kg moves them apart
    twin = np.repeat(states0[:1], 2, axis=0)
    _, split = propagate_batch(force, twin, 600.0, 144, mass=MASS[[0, 3]], area=AREA[[0, 3]],
                               cr=CR[[0, 3]])  # fmt: skip
    assert np.linalg.norm(split[-1, 0, :3] - split[-1, 1, :3]) > 1e3 * bound_r


def test_states_at_any_time_equal_hermite_trajectory() -> None:
    step, states0 = 600.0, geo_states(3)
    t_eval = np.array([0.0, 137.0, 600.0, 4321.5, 20_000.0, 43_199.0, 43_200.0])
    force = ForceModel.from_spec(EPOCH0, FORCES, mass=1.0, area=1.0, cr=1.0)
    batch = propagate_batch_at(force, states0, step, t_eval, mass=MASS[:3], area=AREA[:3],
                               cr=CR[:3])  # fmt: skip
    assert batch.shape == (7, 3, 6)
    model = make_model("cartesian", SiderealClock(0.0))
    n_steps = 72  # 12 h
    span = step * n_steps
    # node states differ by the propagation bound of test_batch_equals_one_at_a_time (72
    # steps here); the Hermite weights of positions are in [0, 1] and sum to 1, those of
    # velocities <= h/4, of accelerations <= h^2/100, and the node accelerations differ by
    # a few u |a| (central term formed as -mu/r^3 r + a_D there, a_D - mu/r^3 r here); the
    # per-step round-off as in test_batch_equals_one_at_a_time:
    factor = tableau_roundoff_factor(FIXED_STEP_METHODS["rk5"], step)
    eps_force = (2 * 72 + 2) * U * 3e-5
    eps_r, eps_v = factor * U * step * 3.08e3, factor * step * (U * 0.224 + eps_force)
    bound_r = n_steps * (eps_r * (1 + 1.5 * N_MEAN * span) + eps_v * (2 / N_MEAN + 1.5 * span))
    bound_v = 2 * N_MEAN * bound_r
    bound = 2 * (bound_r + step / 4 * bound_v + step**2 / 100 * 8 * U * 0.224)
    for i in range(3):
        single = ForceModel.from_spec(EPOCH0, FORCES, mass=MASS[i], area=AREA[i], cr=CR[i])
        reference = HermiteTrajectory(model, single, states0[i], 0.0, span, step=step)(t_eval)
        assert np.max(np.abs(batch[:, i, :3] - reference[:, :3])) <= bound
    with pytest.raises(BatchPropagationError):
        propagate_batch_at(force, states0, step, [-1.0], mass=MASS[:3], area=AREA[:3],
                           cr=CR[:3])  # fmt: skip


def test_rk8_is_eighth_order() -> None:
    # quadrature y' = p t^(p-1) on [0, 1]: an order-8 method is exact for p <= 8 (round-off:
    # 4 steps x 12 stages of terms below |b| 5.8 -> 300 u), not for p = 9
    for power, exact in ((8, True), (9, False)):
        _, y = fixed_step(lambda t, _y, p=power: np.array([p * t ** (p - 1)]), 0.0, [0.0], 0.25,
                          4, tableau=RK8)  # fmt: skip
        error = abs(y[-1, 0] - 1.0)
        assert (error <= 300 * U) if exact else (error > 1e-9)


def test_single_object_and_every() -> None:
    force = ForceModel.from_spec(EPOCH0, "twobody,gravity2x0,moon")
    state = geo_states(1)
    times, states = propagate_batch(force, state, 300.0, 12, every=4)
    assert np.array_equal(times, np.array([0.0, 1200.0, 2400.0, 3600.0]))
    _, every_step = propagate_batch(force, state, 300.0, 12)
    # the same arithmetic on the same inputs: output thinning changes nothing
    assert np.array_equal(states, every_step[::4])
    assert np.array_equal(states[0], state)


@pytest.mark.parametrize(
    ("states", "kwargs"),
    [
        (np.zeros((3, 5)), {}),
        (np.zeros(6), {}),
        (np.zeros((0, 6)), {}),
        (np.full((2, 6), np.nan), {}),
        (geo_states(2), {"step": 0.0}),
        (geo_states(2), {"n_steps": -1}),
        (geo_states(2), {"srp": True}),
        (geo_states(2), {"srp": True, "mass": [1.0, -1.0], "area": 1.0, "cr": 1.0}),
        (geo_states(2), {"srp": True, "mass": [1.0, 1.0, 1.0], "area": 1.0, "cr": 1.0}),
    ],
)
def test_bad_input_refused(states: np.ndarray, kwargs: dict) -> None:
    options = dict(kwargs)
    spec = "twobody,srp" if options.pop("srp", False) else "twobody"
    force = ForceModel.from_spec(EPOCH0, spec, mass=1.0, area=1.0, cr=1.0)
    step, n_steps = options.pop("step", 60.0), options.pop("n_steps", 2)
    with pytest.raises(BatchPropagationError):
        propagate_batch(force, states, step, n_steps, **options)


def test_ric_force_model_refused() -> None:
    force = ForceModel(EPOCH0, ric_acceleration=[0.0, 1e-9, 0.0])
    with pytest.raises(BatchPropagationError, match="RIC"):
        propagate_batch(force, geo_states(1), 60.0, 1)
