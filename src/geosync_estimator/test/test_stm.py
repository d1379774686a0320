"""Hybrid two-body STM structure, large hybrid steps, a priori information and LM damping."""

from __future__ import annotations

import math

import numpy as np
import pytest

from geosync_estimator.core.batch import STATUS_OK, BatchSettings, fit_batch, force_cache_size
from geosync_estimator.core.state_space import make_space
from geosync_estimator.core.stm import propagate_trajectory
from geosync_propagator.core.dynamics import SiderealClock
from geosync_propagator.core.forces import ForceModel
from geosync_propagator.core.frames import greenwich_sidereal_angle
from geosync_propagator.core.timescales import Epoch

Y_HYBRID = np.array([3.239042, 2e-6, 2.03e-4, -6.17e-5, -2.2723e-2, -2.496e-3])  # Table 3


U = np.finfo(np.float64).eps / 2  # unit round-off, 2^-53
# DP5 weights: sum |b_i| = 35/384 + 500/1113 + 125/192 + 2187/6784 + 11/84
SUM_ABS_B = 1.645


def _chained_bound(phi: np.ndarray, inject: np.ndarray) -> np.ndarray:
    """First-order component-wise bound on the error of ``Phi_k = M_{k-1} ... M_0`` when step
    j's map carries an error ``|dM_j| <= inject[j]`` (6, 6)::

        dPhi_k = sum_{j<k} Phi(t_k, t_{j+1}) dM_j Phi_j,
        |dPhi_k| <= sum_{j<k} |Phi_k Phi_{j+1}^-1| inject[j] |Phi_j|

    For an error vector ``inject[j]`` (6,) committed on the state at t_{j+1} it is the
    state's error ``sum_{j<k} |Phi_k Phi_{j+1}^-1| inject[j]`` (states carry their errors
    along with the same Phi). ``phi`` (n + 1, 6, 6) from the identity; returns (n + 1, ...).
    """
    inv = np.linalg.inv(phi)
    out = np.zeros((phi.shape[0],) + inject.shape[1:])
    for k in range(1, phi.shape[0]):
        carry = np.abs(phi[k] @ inv[1:k + 1])  # |Phi(t_k, t_{j+1})|, j = 0 .. k-1
        if inject.ndim == 2:
            out[k] = np.einsum("jab,jb->a", carry, inject[:k])
        else:
            out[k] = np.einsum("jab,jbc,jcd->ad", carry, inject[:k], np.abs(phi[:k]))
    return out


def _space_force(spec: str = "twobody"):
    epoch = Epoch.from_utc_iso("2005-07-02T00:00:00")
    force = ForceModel.from_spec(epoch, spec, mass=1733.4973, area=65.65, cr=1.38251,
                                 cache_size=force_cache_size(86_400.0, 600.0))
    clock = SiderealClock(greenwich_sidereal_angle(epoch))
    return epoch, force, make_space("hybrid", clock, force.mu)


@pytest.mark.parametrize("spec", ["twobody", "gravity4x4,sun,moon,srp"])
def test_first_row_stm_equals_full_variational_equation(spec):
    """Phi of the 6 first-row equations = Phi of the 36-equation form (same A, same RK5)."""
    epoch, force, space = _space_force(spec)
    kw = {"stm": "two-body", "step": 600.0}
    fast = propagate_trajectory(space, force, epoch, Y_HYBRID, 0.0, -3600.0, 86_400.0, **kw)
    slow = propagate_trajectory(space, force, epoch, Y_HYBRID, 0.0, -3600.0, 86_400.0,
                                first_row=False, **kw)  # fmt: skip
    k0 = int(np.argmin(np.abs(slow.nodes)))  # t0 = 0: one leg back, one ahead from there
    state_bound, bound = np.empty((slow.nodes.size, 6)), np.empty((slow.nodes.size, 6, 6))
    for leg in (slice(k0, None), slice(k0, None, -1)):
        state_bound[leg], bound[leg] = _joint_vs_chained_bounds(space, slow, leg)
    assert np.all(np.abs(fast.elements - slow.elements) <= state_bound)
    assert np.all(np.abs(fast.phi - slow.phi) <= bound)
    assert np.array_equal(fast.phi[:, 1:], np.broadcast_to(np.eye(6)[1:], fast.phi[:, 1:].shape))
    # stm_at: cubic Hermite of the adjacent nodes' Phi (basis h00 + h01 = 1, both >= 0) and
    # step * A Phi (|h10|, |h11| <= 4/27): its error <= the larger node bound plus
    # 2 * 4/27 * step * |d(A Phi)|, with |d(A Phi)| <= |A| bound + gamma_6 |A| |Phi|.
    abs_a = np.abs([space.two_body_a(t, y) for t, y in zip(slow.nodes, slow.elements,
                                                          strict=True)])  # fmt: skip
    d_rate = abs_a @ bound + 6 * U * abs_a @ np.abs(slow.phi)
    node_err = np.maximum(bound[:-1], bound[1:]) + 8 / 27 * 600.0 * np.maximum(d_rate[:-1],
                                                                              d_rate[1:])
    t = np.linspace(-3000.0, 86_000.0, 37)
    i = np.searchsorted(slow.nodes, t) - 1
    assert np.all(np.abs(fast.stm_at(t) - slow.stm_at(t)) <= node_err[i])


def test_first_row_closed_form_two_body():
    """Unperturbed: phi_00 = r(t0)^2 / r(t)^2 and phi_01 ~ -3/2 n (t - t0) (stm docstring);
    the whole row against central differences of the propagated longitude."""
    epoch, force, space = _space_force()
    traj = propagate_trajectory(space, force, epoch, Y_HYBRID, 0.0, 0.0, 86_400.0, step=600.0)
    r = np.linalg.norm(traj.states[:, :3], axis=1)
    r0 = np.linalg.norm(space.to_cartesian(0.0, Y_HYBRID)[:3])
    # RK5 truncation: phi_00 - 1 varies by ~2e ~ 4e-4 over the period; the global error of
    # a 5th-order method is ~ (n h)^5 = (7.3e-5 * 600)^5 = 1.6e-7 of that: 6e-11 < 1e-10
    assert np.allclose(traj.phi[:, 0, 0], (r0 / r) ** 2, rtol=0.0, atol=1e-10)
    n = math.sqrt(force.mu / 42_164_172.0**3)
    dt = traj.nodes - traj.t0
    assert np.allclose(traj.phi[:, 0, 1], -1.5 * n * dt, rtol=2e-2, atol=1e-3)
    fd = np.empty((traj.nodes.size, 6))
    for j in range(6):
        d = np.zeros(6)
        d[j] = 1e-7
        up, dn = (propagate_trajectory(space, force, epoch, Y_HYBRID + s * d, 0.0, 0.0,
                                       86_400.0, step=600.0).elements[:, 0]
                  for s in (1.0, -1.0))  # fmt: skip
        fd[:, j] = (up - dn) / 2e-7
    # round-off: lambda ~ 3.2 carries ~ 1 ulp (4.4e-16) per step, 145 steps -> 6.4e-14, over
    # 2e-7: 3.2e-7; truncation h^2 phi_xxx / 6 with h = 1e-7: ~1e-14 * O(10): negligible
    assert np.abs(traj.phi[:, 0, :] - fd).max() < 1e-6


def test_hybrid_600_s_fit_matches_60_s_fit(twobody_noisy, start_factory):
    """The hybrid default step (600 s) changes the two-night solution by < 1 mm."""
    sc = twobody_noisy
    start = start_factory(sc.truth)
    fits = [fit_batch(sc.observations, "hybrid", sc.force, sc.epoch, start,
                      BatchSettings(step=step, step_tol=1e-5)) for step in (None, 60.0)]
    assert all(f.converged for f in fits)
    assert np.linalg.norm(fits[0].cartesian[:3] - fits[1].cartesian[:3]) < 1e-3
    assert np.linalg.norm(fits[0].cartesian[3:] - fits[1].cartesian[3:]) < 1e-7


@pytest.mark.slow
def test_hybrid_600_s_fit_matches_60_s_fit_full_force(full_noisy, start_factory):
    sc = full_noisy
    start = start_factory(sc.truth)
    fits = [fit_batch(sc.observations, "hybrid", sc.force, sc.epoch, start,
                      BatchSettings(step=step, step_tol=1e-5)) for step in (None, 60.0)]
    assert all(f.converged for f in fits)
    assert np.linalg.norm(fits[0].cartesian[:3] - fits[1].cartesian[:3]) < 1e-3


def test_apriori_information_pulls_toward_apriori(twobody_noisy, start_factory):
    """A priori covariance = information: a tight prior pins the solution at the prior and
    shrinks the covariance below it; a loose prior leaves the data-only solution."""
    sc = twobody_noisy
    start = start_factory(sc.truth)
    free = fit_batch(sc.observations, "cartesian", sc.force, sc.epoch, start)
    prior = sc.truth + np.array([30.0, -20.0, 10.0, 2e-3, -1e-3, 1e-3])
    tight = np.diag([1e-2] * 3 + [1e-8] * 3)  # 10 cm, 0.1 mm/s
    pinned = fit_batch(sc.observations, "cartesian", sc.force, sc.epoch, start,
                       apriori_covariance=tight, apriori_cartesian=prior)  # fmt: skip
    assert pinned.converged
    assert np.linalg.norm(pinned.cartesian[:3] - prior[:3]) < 0.5
    assert np.all(np.diag(pinned.covariance) <= np.diag(tight))
    loose = fit_batch(sc.observations, "cartesian", sc.force, sc.epoch, start,
                      apriori_covariance=np.diag([1e12] * 3 + [1e6] * 3),
                      apriori_cartesian=prior)  # fmt: skip
    assert np.linalg.norm(loose.cartesian[:3] - free.cartesian[:3]) < 1e-2
    # information adds: P^-1 = P_data^-1 + P_ap^-1 (in the same space, linear problem)
    mid = np.diag([100.0**2] * 3 + [0.01**2] * 3)
    fused = fit_batch(sc.observations, "cartesian", sc.force, sc.epoch, start,
                      apriori_covariance=mid, apriori_cartesian=prior)  # fmt: skip
    expect = np.linalg.inv(np.linalg.inv(free.covariance) + np.linalg.inv(mid))
    assert np.allclose(fused.covariance, expect, rtol=1e-3, atol=0.0)
    with pytest.raises(ValueError, match="positive definite"):
        fit_batch(sc.observations, "cartesian", sc.force, sc.epoch, start,
                  apriori_covariance=-np.eye(6))  # fmt: skip


def test_levenberg_marquardt_path(twobody_noisy, twobody_scenario, start_factory):
    """LM reaches the Gauss-Newton minimum; from a 40 deg longitude start it converges in the
    hybrid space with a non-increasing cost, and in Cartesian (where Gauss-Newton diverges,
    test_diverging_start_reported_as_diverged) it rejects every cost increase instead."""
    sc = twobody_noisy
    start = start_factory(sc.truth)
    gn = fit_batch(sc.observations, "hybrid", sc.force, sc.epoch, start,
                   BatchSettings(step_tol=1e-5))  # fmt: skip
    lm = fit_batch(sc.observations, "hybrid", sc.force, sc.epoch, start,
                   BatchSettings(levenberg_marquardt=True, step_tol=1e-5))  # fmt: skip
    assert gn.converged and lm.converged
    assert np.linalg.norm(gn.cartesian[:3] - lm.cartesian[:3]) < 1e-3
    far = twobody_scenario
    c, s = math.cos(math.radians(40.0)), math.sin(math.radians(40.0))
    rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    start = np.concatenate([rot @ far.truth[:3] * 1.02, rot @ far.truth[3:]])
    for space, iterations in (("hybrid", 40), ("cartesian", 6)):
        res = fit_batch(far.observations, space, far.force, far.epoch, start,
                        BatchSettings(levenberg_marquardt=True, max_iterations=iterations,
                                      k_sigma=None))  # fmt: skip
        # LM accepts a step only if its cost (batch ``cost``) is lower; a rejected one keeps
        # the evaluation, whose RMS is then recomputed from the same bits. ``weighted_rms``
        # sums the same ~10^3 squares in its own order: gamma_1000 ~ 1.1e-13 < 1e-12
        assert all(b <= a * (1 + 1e-12) for a, b in zip(res.history, res.history[1:],
                                                        strict=False))  # fmt: skip
        if space == "hybrid":
            assert res.status == STATUS_OK, res.message
            assert np.linalg.norm(res.cartesian[:3] - far.truth[:3]) < 1e-2
        else:
            assert res.status != STATUS_OK and res.history[-1] <= res.history[0]


def test_cartesian_two_body_a_vectorised_equals_outer_product_form():
    """``two_body_a_many`` (N, 6, 6) gives, row by row, the bits of ``two_body_a``, and
    ``[[0, I], [mu/r^3 (3 r r^T / r^2 - I), 0]]`` written with np.outer within 1e-15 of
    its largest entry (|r|^2 by einsum, not r @ r: the diagonal's cancellation shows it)."""
    space = make_space("cartesian", SiderealClock(0.0), 3.986004418e14)
    rng = np.random.default_rng(5)
    y = np.concatenate([rng.normal(0.0, 3e7, (20, 3)), rng.normal(0.0, 3e3, (20, 3))], axis=1)
    many = space.two_body_a_many(np.zeros(20), y)
    for yi, ai in zip(y, many, strict=True):
        r = yi[:3]
        rn2 = float(r @ r)
        k = space.mu / (rn2 * math.sqrt(rn2))
        expected = np.zeros((6, 6))
        expected[0:3, 3:6] = np.eye(3)
        expected[3:6, 0:3] = (3.0 * k / rn2) * np.outer(r, r) - k * np.eye(3)
        assert np.array_equal(ai, space.two_body_a(0.0, yi))
        assert np.abs(ai - expected).max() <= 1e-15 * np.abs(expected[3:6]).max()


def _joint_vs_chained_bounds(space, traj, k: slice) -> tuple[np.ndarray, np.ndarray]:
    """Round-off bounds on the state (n + 1, 6) and Phi (n + 1, 6, 6) at the nodes
    ``traj.nodes[k]`` of one integration leg (t0 first, in the order integrated) between
    two RK5 integrations of the same equations that differ only in the length of the
    integrated vector (6, 12 or 42) or in Phi being chained from step maps.

    States: both round alike except the BLAS sums ``b @ k`` and ``a_i @ k`` of
    ``rk5_fixed`` (their order depends on the vector length and the CPU's kernel): per step
    ``|d(b @ k)| <= gamma_6 sum|b_i||h k_i|`` with ``|h k_i| <= 2 |y_{j+1} - y_j|`` (the
    rates change by ~n h << 1 of themselves over a step), each side once, plus the
    re-rounded sum ``y + b @ k`` (u |y| each side); Phi carries them on.
    Phi: per map, one RK5 step of ``Phi' = A Phi`` from I, first order in u: the 6-term
    ``A @ m`` (gamma_6) of each stage, its <= 6-term stage sum (gamma_6), the 7-term b sum
    (gamma_7) and the add (gamma_1) -> gamma_20, once on each side, and the chaining
    product ``M_j Phi_j`` (gamma_6): 46 u of ``|M_j|``. Plus A's change with the state's
    error: the two-body A goes as r^-3 and r r^T / r^2, relative change <= 5 |dr| / |r|
    (dr: the state bound mapped to GCRF position).
    """
    phi, nodes_y = traj.phi[k], traj.elements[k]
    dy = np.abs(np.diff(nodes_y, axis=0))
    state_bound = _chained_bound(phi, 2 * U * (np.abs(nodes_y[1:]) + 6 * SUM_ABS_B * 2 * dy))
    jac = np.abs(space.cartesian_jacobian(traj.nodes[k], nodes_y)[:, :3])
    dr = np.linalg.norm(np.einsum("kab,kb->ka", jac, state_bound), axis=1)
    rel_a = 5 * dr / np.linalg.norm(traj.states[k, :3], axis=1)
    eps_map = 46 * U + np.maximum(rel_a[:-1], rel_a[1:])
    maps = phi[1:] @ np.linalg.inv(phi[:-1])
    return state_bound, _chained_bound(phi, eps_map[:, None, None] * np.abs(maps))


@pytest.mark.parametrize(("name", "stm"), [("cartesian", "two-body"), ("cartesian", "full"),
                                           ("hybrid", "full")])  # fmt: skip
def test_step_map_stm_equals_joint_variational_integration(name, stm):
    """Phi chained from per-step RK5 maps M_j (``stm.phi_at_nodes``) equals RK5 of the
    42 joint equations (y, Phi) with the same A at every stage, within the round-off bound
    derived below (the two are equal in real arithmetic).

    "The same A": the full STM's perturbation part ``A_num - A_2b`` is a forward difference
    with steps ``fd_steps``, whose round-off ``~ u |rates| / fd_step`` (u |v| / 1e-4 m/s ~
    3e-9 relative for the Cartesian velocity columns) is not a smooth function of the state:
    the 42-equation state differs from the 6-equation one by an ulp (``rk5_fixed``'s
    ``b @ k`` is a BLAS dot whose summation order depends on the vector length and the
    CPU's kernel), which redraws that round-off and moved Phi by 2e-11 of its scale on one
    machine and not another. The reference therefore holds the perturbation part evaluated
    at the trajectory's own node states (the bits the step maps used), as the claim says.
    """
    from geosync_estimator.core.stm import _numerical_a
    from geosync_propagator.core.integrators import RK5_STAGES, rk5_fixed

    epoch, force, hybrid = _space_force("gravity4x4,sun,moon,srp")
    space = make_space(name, hybrid.clock, force.mu)
    y0 = space.from_cartesian(0.0, hybrid.to_cartesian(0.0, Y_HYBRID))
    step = 600.0 if name == "hybrid" else 300.0
    traj = propagate_trajectory(space, force, epoch, y0, 0.0, 0.0, 43_200.0, stm=stm,
                                step=step)  # fmt: skip
    nodes_y = traj.elements[1:]  # the grid runs t0 - step .. t_hi + step; from t0 on
    calls, held = [0], {}

    def joint(t, z):
        y, phi = z[:6], z[6:].reshape(6, 6)
        f0 = space.model.rates(t, y, force)
        a = space.two_body_a(t, y)
        if stm == "full":
            if calls[0] % RK5_STAGES == 0:  # A_num - A_2b held from each step's first stage
                yn = nodes_y[calls[0] // RK5_STAGES]
                num = _numerical_a(space.model, force, t, yn, space.model.rates(t, yn, force),
                                   space.fd_steps)  # fmt: skip
                held[0] = num - space.two_body_a(t, yn)
            a = a + held[0]
        calls[0] += 1
        return np.concatenate([f0, (a @ phi).reshape(-1)])

    n = traj.nodes.size - 2
    _, zs = rk5_fixed(joint, 0.0, np.concatenate([y0, np.eye(6).reshape(-1)]), step, n,
                      prepare=force.prepare)  # fmt: skip
    phi = traj.phi[1:]
    state_bound, bound = _joint_vs_chained_bounds(space, traj, slice(1, None))
    assert np.all(np.abs(nodes_y - zs[:, :6]) <= state_bound)
    err = np.abs(zs[:, 6:].reshape(-1, 6, 6) - phi)
    assert np.all(err <= bound), (err / np.maximum(bound, 1e-300)).max()


@pytest.mark.parametrize(("name", "stm", "first_row"), [
    ("hybrid", "two-body", True), ("hybrid", "two-body", False), ("hybrid", "full", False),
    ("cartesian", "two-body", False), ("cartesian", "full", False)])
def test_node_values_from_stage_evaluations_equal_recomputed(name, stm, first_row):
    """The nodes' state, acceleration and Phi rate are kept from each step's first stage
    (no re-evaluation); they equal ``to_cartesian``, ``force.acceleration`` and ``A Phi``
    recomputed at the node (Cowell: the rates' acceleration), bit for bit (the first-row
    Phi rate: A Phi summed in another order, within 2 ulp)."""
    epoch, force, hybrid = _space_force("gravity4x4,sun,moon,srp")
    space = make_space(name, hybrid.clock, force.mu)
    y0 = space.from_cartesian(0.0, hybrid.to_cartesian(0.0, Y_HYBRID))
    step = 600.0 if name == "hybrid" else 300.0
    traj = propagate_trajectory(space, force, epoch, y0, 0.0, -1800.0, 7200.0, stm=stm,
                                step=step, first_row=first_row)  # fmt: skip
    for i, t in enumerate(traj.nodes.tolist()):
        y = traj.elements[i]
        x = space.to_cartesian(t, y)
        assert np.array_equal(traj.states[i], x)
        acc = (space.model.rates(t, y, force)[3:6] if name == "cartesian"
               else force.acceleration(t, x[:3], x[3:]))  # fmt: skip
        assert np.array_equal(traj._accel[i], acc)
        if stm == "two-body":
            rate = space.two_body_a(t, y) @ traj.phi[i]
            assert np.allclose(traj._phi_dot[i], rate, rtol=4.5e-16, atol=1e-300)
    f, x, pert, a0 = space.rates_and_a_row(0.0, y0, force)
    assert np.array_equal(f, space.model.rates(0.0, y0, force))
    assert np.array_equal(x, space.to_cartesian(0.0, y0))
    assert np.array_equal(pert, force.perturbation(0.0, x[:3], x[3:]))
    assert np.array_equal(a0, space.two_body_a(0.0, y0)[0])


@pytest.mark.parametrize("name", [pytest.param("cartesian", marks=pytest.mark.slow), "hybrid"])
def test_full_stm_equals_central_differences_of_full_force_propagation(name):
    """``stm="full"`` Phi at every node over 12 h = central differences of the full-force
    propagation (4x4 gravity, Sun, Moon, SRP), within the two methods' error budgets:

    * the STM's A: forward differences (``fd_steps``) truncated (estimated by Richardson,
      ``2 |A(h) - A(h/2)|``) and rounded (``2 u |rates| / (h/2)`` per column), and the
      perturbation part held over the step (its change to the next node); the step map
      error is ``|h| dA`` to first order, carried by ``_chained_bound``;
    * the differences: truncation ``|D(2d) - D(d)| / 3`` (central, O(d^2)) and the
      propagated states' round-off (``n_steps`` RK5 steps of ~2 u |y| each) over 2 d.

    Steps d: truncation ~ d^2 |y'''| / (6 s^3) against round-off n u s / d for a state of
    scale s (the orbit's nonlinearity scale: |r| for position, |v| for velocity, 1 for the
    hybrid elements) -> d ~ s (3 n u)^(1/3) ~ 5e-5 s; we take 1e-4 s.
    """
    from geosync_estimator.core.stm import _numerical_a

    epoch, force, hybrid = _space_force("gravity4x4,sun,moon,srp")
    space = make_space(name, hybrid.clock, force.mu)
    step = space.default_step
    y0 = space.from_cartesian(0.0, hybrid.to_cartesian(0.0, Y_HYBRID))
    span = 43_200.0

    def run(y, stm="two-body"):
        return propagate_trajectory(space, force, epoch, y, 0.0, 0.0, span, stm=stm,
                                    step=step, first_row=False)  # fmt: skip

    full = run(y0, "full")
    k = slice(1, None)  # from t0 on
    t, ys, phi = full.nodes[k], full.elements[k], full.phi[k]
    scale = (np.array([np.linalg.norm(ys[0, :3])] * 3 + [np.linalg.norm(ys[0, 3:])] * 3)
             if name == "cartesian" else np.ones(6))  # fmt: skip
    d = 1e-4 * scale

    def central(delta):
        out = np.empty_like(phi)
        for j in range(6):
            e = np.zeros(6)
            e[j] = delta[j]
            out[:, :, j] = (run(y0 + e).elements[k] - run(y0 - e).elements[k]) / (2 * delta[j])
        return out

    fd, fd2 = central(d), central(2 * d)
    n_steps = t.size - 1
    fd_err = (np.abs(fd2 - fd) / 3
              + (2 * n_steps * U * np.abs(ys))[:, :, None] / d)  # fmt: skip
    # the STM's A error at each node, (n + 1, 6, 6)
    h_fd = space.fd_steps
    da = np.empty_like(phi)
    pert = np.empty_like(phi)
    for i, (ti, yi) in enumerate(zip(t.tolist(), ys, strict=True)):
        f0 = space.model.rates(ti, yi, force)
        a_h = _numerical_a(space.model, force, ti, yi, f0, h_fd)
        a_h2 = _numerical_a(space.model, force, ti, yi, f0, h_fd / 2)
        pert[i] = a_h - space.two_body_a(ti, yi)
        da[i] = 2 * np.abs(a_h - a_h2) + 2 * U * np.abs(f0)[:, None] / (h_fd / 2)
    da[:-1] += np.abs(np.diff(pert, axis=0))  # holding the perturbation part over a step
    maps = phi[1:] @ np.linalg.inv(phi[:-1])
    stm_err = _chained_bound(phi, np.abs(maps) @ (abs(step) * da[:-1]))
    bound = stm_err + fd_err
    assert np.all(np.abs(phi - fd) <= bound), (np.abs(phi - fd) / bound).max()
    # and the bound tells the full STM from the two-body one (perturbation part ~1e-5 of A)
    assert np.any(np.abs(run(y0).phi[k] - fd) > bound)
