"""Impulsive-burn estimation between a pre-burn and a post-burn estimate of one object.

:func:`estimate_burn` takes the pre-burn estimate (the prior of the detection) and a fit
that uses only post-burn observations (``ManeuverAssessment.post_fit``), both GCRF states
with covariances (``window_fit.PriorEstimate``), and the gap between the last pre-burn and
the first post-burn observation. Both are propagated across the gap with the full-force
STM in hybrid elements (``stm.propagate_trajectory``); on a grid of candidate burn epochs
``t_b`` (vectorised: one Hermite evaluation and one Jacobian call per estimate)

    P_k(t_b) = S_k(t_b) P_k S_k(t_b)^T,   S_k = d x(t_b) / d y_k = J(t_b) Phi_k(t_b, t_k)

(``J``: d(Cartesian)/d(hybrid)), and the burn epoch minimises the position mismatch

    d2(t_b) = dr^T (P_pre,rr + P_post,rr)^-1 dr,   dr = r_post(t_b) - r_pre(t_b)

(an impulsive burn leaves the position continuous; d2 ~ chi-square(3) at the true epoch).
The grid minimum is refined by a bounded Brent search between its neighbours. The burn
is then the velocity jump given that the position is continuous at ``t_b``: with
``dx = x_post(t_b) - x_pre(t_b) ~ N((0, dv), P)``, ``P = P_pre + P_post``, the conditional
(best linear unbiased) estimate ``dv = dx_v - P_vr P_rr^-1 dx_r``, covariance
``P_vv - P_vr P_rr^-1 P_rv`` (the linearised equivalent of a fit of both sides with an
impulsive dv solve-for at ``t_b``: the velocity errors of an angles-only fit are strongly
correlated with its position errors, and the constraint removes that part), rotated into
RIC by ``M = frames.ric_matrix`` of the pre-burn state (the simulator's convention).
Neglected: the uncertainty of ``t_b`` itself (the velocity difference changes along the
gap: for a tangential burn by ~2 dv n |dt| radially), of ``M`` (a rotation by position
errors / r, 1e-5 rad), and any correlation of the two estimates (they come from disjoint
observations). The process noise of the gap is not added (the estimates are propagated,
not merged).

The epoch window is where the epoch statistic is ``<= min + chi2.ppf(0.99, 1)`` (a 99 %
likelihood interval of one parameter); its 1-sigma is half the width of the ``min + 1``
interval.

Limits. Position continuity is weak for tangential burns over short gaps: the mismatch
grows only as ``dr_I ~ -3 dv_t (t - t_b)`` (secular) plus ``dr_R ~ 2 dv_t/n (1 - cos n dt)``,
so with along-track sigmas of hundreds of metres the epoch is known to hours, and the
radial component of the estimate picks up ``2 dv_t sin(n dt_b)`` from an epoch error
``dt_b``. The along-track dv is fixed mainly by the change of the drift rate,
``dv_t = n dA / 2`` (``dA`` = change of the semimajor axis), and does not depend on
``t_b``; a cross-track burn changes the inclination vector by ``dv_c / V`` and its epoch is
set by the node where the planes cross, with a 12 h ambiguity when the gap is longer.

Stationkeeping burns are tangential (east-west) or normal (north-south): a radial thrust
is inefficient for both. Under that hypothesis (``radial_free=False``) the radial dv is
known to be 0, and because a wrong epoch turns the tangential jump radial at
``2 dv_t n`` per second (7 mm/s per 1,000 s for 5 cm/s), the epoch statistic becomes
``d2 + dv_R(t_b)^2 / var(dv_R)`` (chi-square(4) at the truth), which fixes the epoch of a
tangential burn to minutes. The default keeps the direction free.

Choosing the hypothesis (``radial_free=None``). The no-radial hypothesis is nested in the
free one (one constraint, ``dv_R = 0``), so the excess of its minimum statistic over the
free minimum is chi-square(1) when it holds (the likelihood ratio of the two, to first
order); it is kept unless the excess passes ``chi2.ppf(0.99, 1)`` (``SELECT_D2``), i.e. the
data reject "no radial component" at 1 %. Measured on the weeks-long core run (session 5):
free-direction estimates of the stationkeeping E-W burns put the epoch ~2 h late and
reported radial components of 55-165 mm/s (sigma 2-8 mm/s) for burns with none; the scenario
burns with a real radial part (up to 190 mm/s) are what the test keeps free. A kept
no-radial burn is then tested the same way for the two stationkeeping directions, along
the in-track (east-west) or the cross-track (north-south) axis alone: the other two
components' squared Mahalanobis distance from 0 (chi-square(2) when that axis holds) is
gated at ``chi2.ppf(0.99, 2)`` (``AXIS_D2``), the smaller of the two axes kept if it
passes, and the estimate conditioned on them being 0 (one-night post-burn estimates leave
the cross-track part of an east-west burn at ~5 mm/s of noise, the goal's size).

The node ambiguity. A plane change (a north-south burn: dv along the orbit normal, within
``MIRROR_ANGLE`` of it) rotates the orbit about the line joining the object's position at
the burn to the Earth's centre, so the pre- and post-burn orbits cross at both ends of that
line: the same post-burn orbit follows from the opposite normal dv at the other end, half
an orbit (``pi / n``) away, exactly for a speed-preserving rotation (the stationkeeping
burn: its in-track part is ``-dv^2 / 2v``) and to second order (``dv^2 / v^2`` of the
orbit, ~1.6e-6 for 3.85 m/s, tens of metres) otherwise. When both ends lie in the gap the
data cannot tell them apart: the epoch statistic differs between the two only through how
far each lies from the data (the propagated covariances grow with it), which is no
evidence, and chose the wrong end in 2 of 4 such burns of the weeks-long benchmark (session
6). The estimate then keeps the statistic's choice but reports the other end
(``BurnEstimate.mirror``: its epoch, the local minimum of the statistic within
``MIRROR_SEARCH`` of ``t_b +- pi / n``, and its dv, conditioned as the estimate) and widens
the epoch window to span both, so that a user sees the burn's epoch and the sign of its
normal dv as the pair they are.

Time: epochs are :class:`Epoch`; durations SI seconds; GCRF (m, m/s); RIC m/s.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize_scalar
from scipy.stats import chi2

from geosync_propagator.core.elements import convert, hub_from_cartesian
from geosync_propagator.core.forces import ForceModel
from geosync_propagator.core.frames import ric_matrix
from geosync_propagator.core.timescales import Epoch

from .batch import fit_space, force_cache_size
from .stm import map_covariance, propagate_trajectory
from .window_fit import PriorEstimate, WindowFitConfig

__all__ = ["MIRROR_ANGLE", "BurnEstimate", "continuity_statistic", "estimate_burn"]

#: d2 above its minimum bounding the 99 % window of the epoch (one parameter).
WINDOW_D2 = float(chi2.ppf(0.99, 1))
#: Largest excess of the no-radial minimum over the free one that keeps the no-radial
#: hypothesis (its likelihood-ratio test at 1 %, one constraint).
SELECT_D2 = float(chi2.ppf(0.99, 1))
#: Largest squared Mahalanobis distance of the two other components from 0 that keeps a
#: one-axis burn (the test at 1 %, two constraints).
AXIS_D2 = float(chi2.ppf(0.99, 2))
#: rad, largest angle of dv from the orbit normal that makes a burn a plane change with a
#: mirror solution at the other node (module docstring, *The node ambiguity*).
MIRROR_ANGLE = float(np.radians(20.0))
#: s, half-width of the search for the mirror epoch around ``t_b +- pi / n`` (the half period
#: of a near-GEO orbit varies by minutes with its drift rate; eccentricity shifts the nodes).
MIRROR_SEARCH = 3600.0
#: ``BurnEstimate.hypothesis``: any direction, no radial part, along one RIC axis.
FREE, NO_RADIAL, IN_TRACK, CROSS_TRACK = "free", "no radial", "in-track", "cross-track"


@dataclass(frozen=True)
class BurnEstimate:
    """An impulsive burn (ManeuverEvent.msg's estimate fields).

    Attributes
    ----------
    epoch : Epoch
        Estimated burn epoch.
    sigma : float
        [s] 1-sigma of the epoch (half the width of the ``min + 1`` interval).
    window : tuple of Epoch
        The 99 % interval of the epoch (within the gap).
    dv_ric : ndarray (3,)
        [m/s] Radial, in-track, cross-track (pre-burn frame).
    dv_covariance : ndarray (3, 3)
        [m^2/s^2] Its covariance.
    statistic : float
        The epoch statistic at ``epoch``: the position mismatch (chi-square(3) for a
        consistent pair), plus the radial term with ``radial_free=False`` (chi-square(4)).
    last_pre, first_post : Epoch
        The gap searched.
    hypothesis : str
        The burn direction estimated: ``FREE``, ``NO_RADIAL``, ``IN_TRACK`` or
        ``CROSS_TRACK`` (module docstring, *Choosing the hypothesis*).
    mirror : tuple of (Epoch, ndarray (3,)) or None
        The other node's solution of a plane change (module docstring, *The node
        ambiguity*): its epoch and dv (RIC, m/s), when it lies in the gap; ``window`` then
        spans both. None otherwise.

    """

    epoch: Epoch
    sigma: float
    window: tuple[Epoch, Epoch]
    dv_ric: NDArray[np.float64]
    dv_covariance: NDArray[np.float64]
    statistic: float
    last_pre: Epoch
    first_post: Epoch
    hypothesis: str = "free"
    mirror: tuple[Epoch, NDArray[np.float64]] | None = None


class _Leg:
    """One estimate propagated across the gap, evaluated at candidate epochs."""

    def __init__(self, estimate: PriorEstimate, force: ForceModel, lo: float, hi: float,
                 step: float) -> None:  # fmt: skip
        if estimate.covariance is None:
            raise ValueError("burn estimation needs both estimates' covariances")
        self.space = fit_space("hybrid", force)
        t0 = estimate.epoch - force.epoch0
        y0 = self.space.from_cartesian(t0, estimate.cartesian)
        self.p0 = map_covariance(self.space.state_jacobian(t0, estimate.cartesian),
                                 estimate.covariance)  # fmt: skip
        self.trajectory = propagate_trajectory(self.space, force, force.epoch0, y0, t0,
                                               min(lo, t0), max(hi, t0), stm="full",
                                               step=step)  # fmt: skip

    def at(self, t: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """GCRF states (K, 6) and their covariances (K, 6, 6) at ``t`` (s since epoch0)."""
        x = self.trajectory.state_at(t)
        y = convert(x, "cartesian", "hybrid", g=self.space.clock.angle(t), mu=self.space.mu)
        s = self.space.cartesian_jacobian(t, y) @ self.trajectory.stm_at(t)
        return x, s @ self.p0 @ np.transpose(s, (0, 2, 1))


def _statistic(legs: Sequence[_Leg], t: NDArray[np.float64], radial_free: bool
               ) -> NDArray[np.float64]:  # fmt: skip
    """Return the epoch statistic (K,) at ``t``: d2 [+ radial dv^2 over its variance]."""
    d2, dv, cov, x_pre = _candidates(legs, t)
    if radial_free:
        return d2
    radial = x_pre[:, :3] / np.linalg.norm(x_pre[:, :3], axis=1)[:, None]
    dv_r = np.einsum("ki,ki->k", radial, dv)
    return d2 + dv_r**2 / np.einsum("ki,kij,kj->k", radial, cov, radial)


def _candidates(legs: Sequence[_Leg], t: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
    """Return d2, the velocity jump, its covariance and the pre-burn state at ``t`` (K,).

    Shapes (K,), (K, 3) (GCRF, m/s, given a continuous position), (K, 3, 3), (K, 6).

    ``dx = x_post - x_pre ~ N((0, dv), P)``, ``P = P_pre + P_post``: conditioning on the
    true position difference being 0 removes the part of the velocity difference that is
    correlated with the position mismatch, ``dv = dx_v - P_vr P_rr^-1 dx_r``,
    ``cov = P_vv - P_vr P_rr^-1 P_rv``.
    """
    (x1, p1), (x2, p2) = (leg.at(t) for leg in legs)
    dx, p = x2 - x1, p1 + p2
    p_rr = p[:, :3, :3]
    d2 = np.einsum("ki,ki->k", dx[:, :3], np.linalg.solve(p_rr, dx[:, :3, None])[:, :, 0])
    gain = np.transpose(np.linalg.solve(p_rr, p[:, :3, 3:]), (0, 2, 1))
    dv = dx[:, 3:] - (gain @ dx[:, :3, None])[:, :, 0]
    return d2, dv, p[:, 3:, 3:] - gain @ p[:, :3, 3:], x1


def _widened(t: NDArray[np.float64], d2: NDArray[np.float64], level: float,
             bracket: tuple[float, float], coarse: float, fine: float,
             searched: tuple[float, float]) -> tuple[float, float]:  # fmt: skip
    """Return the span of the samples with ``d2 <= level``, widened and clipped to ``searched``.

    Each edge is widened by its grid's spacing: ``fine`` inside ``bracket``, else ``coarse``.
    """
    inside = t[d2 <= level]
    lo, hi = float(inside.min()), float(inside.max())

    def spacing(edge: float) -> float:
        return fine if bracket[0] < edge < bracket[1] else coarse

    return max(lo - spacing(lo), searched[0]), min(hi + spacing(hi), searched[1])


def _one_axis(dv: NDArray[np.float64], cov: NDArray[np.float64]
              ) -> tuple[NDArray[np.float64], NDArray[np.float64], str]:  # fmt: skip
    """Return dv (RIC) and covariance given the one-axis burn the data keep, and its name.

    For the in-track and the cross-track axis: ``d2 = dv_S^T cov_SS^-1 dv_S`` of the two
    other components ``S``; the axis with the smaller ``d2`` is kept if ``d2 <= AXIS_D2``,
    and the estimate conditioned on ``dv_S = 0`` (``dv - cov_:S cov_SS^-1 dv_S``, covariance
    ``cov - cov_:S cov_SS^-1 cov_S:``; its ``S`` parts exactly 0). Else the no-radial
    estimate as it is.
    """
    best = None
    for axis, name in ((1, IN_TRACK), (2, CROSS_TRACK)):
        other = [k for k in range(3) if k != axis]
        c_ss = cov[np.ix_(other, other)]
        d2 = float(dv[other] @ np.linalg.solve(c_ss, dv[other]))
        if d2 <= AXIS_D2 and (best is None or d2 < best[0]):
            gain = np.linalg.solve(c_ss, cov[other, :]).T  # cov_:S cov_SS^-1
            kept, p = dv - gain @ dv[other], cov - gain @ cov[other, :]
            kept[other], p[other, :], p[:, other] = 0.0, 0.0, 0.0  # exactly, not round-off
            best = (d2, kept, p, name)
    return (dv, cov, NO_RADIAL) if best is None else best[1:]


def _minimum(legs: Sequence[_Leg], searched: tuple[float, float], points: int,
             radial_free: bool) -> tuple[float, float, tuple[float, float], NDArray, NDArray]:
    """Return the statistic's minimum over ``searched``: epoch, value, bracket, grid, values.

    Epochs in s since the legs' ``epoch0``; the bracket the refinement searched.
    """
    t = np.linspace(*searched, points)
    d2 = _statistic(legs, t, radial_free)
    k = int(np.argmin(d2))
    lo, hi = t[max(k - 1, 0)], t[min(k + 1, points - 1)]
    best = minimize_scalar(lambda s: float(_statistic(legs, np.array([s]), radial_free)[0]),
                           bounds=(lo, hi), method="bounded",
                           options={"xatol": 1e-3 * (t[1] - t[0])})  # fmt: skip
    t_b = float(best.x) if best.fun < d2[k] else float(t[k])
    return t_b, min(float(best.fun), float(d2[k])), (float(lo), float(hi)), t, d2


def _epoch(legs: Sequence[_Leg], searched: tuple[float, float], points: int, radial_free: bool
           ) -> tuple[float, float, tuple[float, float], float]:  # fmt: skip
    """Return the burn epoch, its sigma, 99 % window and statistic over ``searched``.

    Epochs in s since the legs' ``epoch0``; ``searched`` the interval of candidate epochs.
    """
    t_b, d2_min, (lo, hi), t, d2 = _minimum(legs, searched, points, radial_free)
    # Intervals on the coarse grid plus a fine one across the refinement's bracket (a sharp
    # minimum may have no coarse point within d2_min + 1); each edge is widened by the
    # spacing of the grid it lies on, so the sampled interval covers the true one.
    fine = np.linspace(lo, hi, points)
    t_all = np.concatenate([t, fine, [t_b]])
    d2_all = np.concatenate([d2, _statistic(legs, fine, radial_free), [d2_min]])
    one = _widened(t_all, d2_all, d2_min + 1.0, (lo, hi), float(t[1] - t[0]),
                   float(fine[1] - fine[0]), searched)  # fmt: skip
    window = _widened(t_all, d2_all, d2_min + WINDOW_D2, (lo, hi), float(t[1] - t[0]),
                      float(fine[1] - fine[0]), searched)  # fmt: skip
    sigma = 0.5 * (one[1] - one[0])
    return t_b, sigma, window, d2_min


def continuity_statistic(pre: PriorEstimate, post: PriorEstimate, force: ForceModel,
                         lo: Epoch, hi: Epoch, step: float, points: int = 65
                         ) -> tuple[Epoch, float]:  # fmt: skip
    """Return the burn epoch in ``[lo, hi]`` that best joins ``pre`` to ``post``, and its d2.

    The direction-free epoch statistic of :func:`estimate_burn` (the position mismatch
    ``d2``, module docstring) minimised over ``[lo, hi]``: to first order, the excess of the
    chi-square of one fit of both sides' data -- the pre-burn orbit, and after the burn
    that orbit plus an impulsive dv solve-for -- over the two separate fits (for linear
    models, combining the two estimates' quadratic forms under the constraint "positions
    equal at ``t_b``" adds exactly the constraint's Mahalanobis distance; the velocity
    jump is free). chi-square(3) at a known true epoch; the minimum over the interval is
    at most that.

    ``force`` propagates both (its ``epoch0`` the time origin, its cache covering both
    estimates' epochs and the interval); ``step`` (s) the RK5 step; ``points`` the grid over
    the interval before the refinement (>= 3). Raises ValueError for an empty interval or an
    estimate without covariance, ElementError when one is not a bound prograde orbit.
    """
    searched = (lo - force.epoch0, hi - force.epoch0)
    if not searched[1] > searched[0]:
        raise ValueError(f"the interval must be positive: {searched[1] - searched[0]!r} s")
    legs = [_Leg(e, force, *searched, step) for e in (pre, post)]
    t_b, d2_min = _minimum(legs, searched, points, True)[:2]
    return force.epoch0 + t_b, d2_min


def estimate_burn(
    pre: PriorEstimate,
    post: PriorEstimate,
    last_pre: Epoch,
    first_post: Epoch,
    config: WindowFitConfig | None = None,
    points: int = 193,
    radial_free: bool | None = True,
) -> BurnEstimate:
    """Estimate the burn between ``last_pre`` and ``first_post`` (module docstring).

    Parameters
    ----------
    pre, post : PriorEstimate
        The pre-burn estimate and the post-burn one (from post-burn observations only),
        each with its GCRF covariance.
    last_pre, first_post : Epoch
        The last pre-burn and the first post-burn observation: the gap searched.
    config : WindowFitConfig, optional
        Force model (``forces``, ``mass``, ``area``, ``cr``: ``pre``'s own when it has one,
        ``WindowFitConfig.for_prior``) and ``gap_step`` (s, RK5).
    points : int
        Grid points over the gap (>= 3) before the refinement.
    radial_free : bool or None
        True: the burn may have any direction (epoch by position continuity alone).
        False: the hypothesis of stationkeeping burns, tangential and normal only (no
        radial component): the epoch minimises d2 plus the radial dv's squared
        Mahalanobis distance from 0 (module docstring, *Limits*). None: chosen by the
        data (module docstring, *Choosing the hypothesis*).

    Raises
    ------
    ValueError
        An estimate without covariance, an empty gap, fewer than 3 points.
    ElementError
        An estimate is not a bound prograde orbit.

    """
    config = (config or WindowFitConfig()).for_prior(pre)
    gap = first_post - last_pre
    if not gap > 0.0:
        raise ValueError(f"the gap must be positive: {gap!r} s")
    if points < 3:
        raise ValueError(f"points must be >= 3: {points!r}")
    span = max(abs(e - last_pre) for e in (pre.epoch, post.epoch, first_post))
    force = ForceModel.from_spec(
        last_pre,
        config.forces,
        mass=config.mass,
        area=config.area,
        cr=config.cr,
        cache_size=2 * force_cache_size(span, config.gap_step),
    )
    legs = [_Leg(e, force, 0.0, gap, config.gap_step) for e in (pre, post)]
    if radial_free is None:  # the simpler hypothesis unless the data reject it (docstring)
        free, tangential = (_epoch(legs, (0.0, gap), points, h) for h in (True, False))
        simpler = tangential[3] - free[3] <= SELECT_D2
        t_b, sigma, window, d2_min = tangential if simpler else free
        hypothesis = NO_RADIAL if simpler else FREE
    else:
        t_b, sigma, window, d2_min = _epoch(legs, (0.0, gap), points, radial_free)
        hypothesis = FREE if radial_free else NO_RADIAL
    dv, cov, hypothesis = _dv_at(legs, t_b, hypothesis, radial_free is None)
    mirror = None
    if np.arccos(min(abs(dv[2]) / max(float(np.linalg.norm(dv)), 1e-300), 1.0)) <= MIRROR_ANGLE:
        t_m = _mirror_epoch(legs, gap, t_b, hypothesis != FREE)
        if t_m is not None:
            mirror = (last_pre + t_m, _dv_at(legs, t_m, hypothesis, radial_free is None)[0])
            window = (min(window[0], t_m), max(window[1], t_m))
    return BurnEstimate(
        last_pre + t_b,
        sigma,
        (last_pre + window[0], last_pre + window[1]),
        dv,
        cov,
        d2_min,
        last_pre,
        first_post,
        hypothesis,
        mirror,
    )


def _dv_at(legs: Sequence[_Leg], t: float, hypothesis: str, choose_axis: bool
           ) -> tuple[NDArray[np.float64], NDArray[np.float64], str]:  # fmt: skip
    """Return the dv (RIC, m/s), its covariance and hypothesis of a burn at ``t``.

    ``choose_axis``: the hypothesis was chosen by the data (``radial_free`` None), so a kept
    no-radial burn is tested for one stationkeeping axis (``_one_axis``).
    """
    _, dv, cov, x_pre = _candidates(legs, np.array([t]))
    m = ric_matrix(x_pre[0, :3], x_pre[0, 3:])
    dv, cov = m @ dv[0], m @ cov[0] @ m.T
    if choose_axis and hypothesis in (NO_RADIAL, CROSS_TRACK, IN_TRACK):
        return _one_axis(dv, cov)
    return dv, cov, hypothesis


def _mirror_epoch(legs: Sequence[_Leg], gap: float, t_b: float, no_radial: bool
                  ) -> float | None:  # fmt: skip
    """Epoch (s after ``last_pre``) of the other node of a plane change at ``t_b``, or None.

    The local minimum of the epoch statistic within ``MIRROR_SEARCH`` of ``t_b +- pi / n``
    (``n`` from the pre-burn state at ``t_b``) inside ``[0, gap]``, the nearer to its centre
    when both signs fit (a gap longer than an orbit).
    """
    mu = legs[0].space.mu
    a = hub_from_cartesian(legs[0].trajectory.state_at(np.array([t_b]))[0], mu)[1]
    half = np.pi * np.sqrt(a**3 / mu)
    found = []
    for centre in (t_b + half, t_b - half):
        lo, hi = max(centre - MIRROR_SEARCH, 0.0), min(centre + MIRROR_SEARCH, gap)
        if not lo < hi:
            continue
        best = minimize_scalar(
            lambda s: float(_statistic(legs, np.array([s]), not no_radial)[0]),
            bounds=(lo, hi), method="bounded", options={"xatol": 1.0})  # fmt: skip
        found.append((abs(float(best.x) - centre), float(best.x)))
    return min(found)[1] if found else None
