"""Equations of motion in six state spaces, all driven by one perturbing acceleration.

Every model has ``name``, ``mu``, ``atol_scale``, ``from_cartesian(t, x)``,
``to_cartesian(t, y)`` and ``rates(t, y, perturbation)``; ``t`` is seconds since the
reference epoch of the perturbation model and of the ``SiderealClock``. An element model
computes the GCRF Cartesian state from its elements, asks ``perturbation(t, r, v)`` for the
perturbing acceleration (GCRF, m/s^2, central term excluded), projects it on the LVLH axes
(radial ``a_r``, along-track ``a_t`` = (h x r)/|h x r|, normal ``a_h``) and applies its
variational equations:

``cartesian``                       Cowell, ``r'' = -mu r/r^3 + a_D``
``keplerian``                       Gauss variational equations (Battin 1999, Sec. 10.4)
``synchronous``                     exact, the paper's Eqs. (3a-f) with (4a-c), corrected
``synchronous-small-inclination``   Eqs. (5a-f), corrected
``synchronous-linearized``          Eqs. (6a-f), corrected
``hybrid``                          exact, Eqs. (8a-f), corrected

The corrections (derived in docs/equations.md, proven in test_dynamics.py): the factor of
Eqs. (3b), (5b), (8b) is ``2 A (delta_a + 1)^2 / h``; the a_h term of (5a) has a minus sign,
``-(r/2h)(iy sin s + ix cos s) a_h``; (6a) reads ``2 n (ex cos s + ey sin s)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from .constants import A_GEO, GM_DEFAULT, OMEGA_EARTH
from .elements import (
    Hub,
    cartesian_and_frame_from_hub,
    from_hub,
    hub_from_cartesian,
    hub_from_hybrid,
    hub_from_keplerian,
    hub_from_synchronous,
)

Vector = NDArray[np.float64]


class Perturbation(Protocol):
    """What the dynamics need from a force model (``forces.ForceModel`` satisfies it)."""

    mu: float  # m^3/s^2, GM of the central (Kepler) term

    def perturbation(self, t: float, r: Vector, v: Vector) -> Vector:
        """Perturbing acceleration (GCRF, m/s^2) at t (s since epoch), r (m), v (m/s)."""
        ...


@dataclass(frozen=True)
class SiderealClock:
    """Greenwich sidereal angle G(t) = g0 + omega t (the paper's Eq. 1h).

    Parameters
    ----------
    g0 : float
        G at the reference epoch (rad), e.g. ``frames.greenwich_sidereal_angle(epoch0)``.
    omega : float
        Mean Earth rotation rate omega_E (rad/s).

    """

    g0: float
    omega: float = OMEGA_EARTH

    def angle(self, t: float) -> float:
        """G (rad) at t seconds since the reference epoch."""
        return self.g0 + self.omega * t


class CartesianModel:
    """Cowell's formulation in GCRF: state ``x y z vx vy vz`` (m, m/s)."""

    name = "cartesian"

    def __init__(self, clock: SiderealClock, mu: float = GM_DEFAULT) -> None:
        self.clock = clock
        self.mu = mu
        n = math.sqrt(mu / A_GEO**3)
        self.atol_scale = np.array([1.0, 1.0, 1.0, 1.0 / n, 1.0 / n, 1.0 / n])

    def from_cartesian(self, t: float, x: Vector) -> Vector:
        """Return the state itself (copied)."""
        return np.array(x, dtype=np.float64)

    def to_cartesian(self, t: float, y: Vector) -> Vector:
        """Return the state itself (copied)."""
        return np.array(y, dtype=np.float64)

    def rates(self, t: float, y: Vector, force: Perturbation) -> Vector:
        """dx/dt = (v, -mu r / r^3 + a_D) (m/s, m/s^2)."""
        return self._evaluate(t, y, force)[0]

    def rates_and_cartesian(
        self, t: float, y: Vector, force: Perturbation
    ) -> tuple[Vector, Vector, Vector]:
        """``rates``, the GCRF state (a copy of ``y``) and the perturbation ``a_D`` (m/s^2)."""
        out, pert = self._evaluate(t, y, force)
        return out, np.array(y, dtype=np.float64), pert

    def _evaluate(self, t: float, y: Vector, force: Perturbation) -> tuple[Vector, Vector]:
        r, v = y[0:3], y[3:6]
        rn2 = float(r @ r)
        out = np.empty(6)
        out[0:3] = v
        pert = force.perturbation(t, r, v)
        out[3:6] = pert - (self.mu / (rn2 * math.sqrt(rn2))) * r
        return out, pert


class _ElementModel:
    """Shared machinery: elements -> hub -> Cartesian + LVLH projection -> element rates."""

    name = ""
    set_name = ""
    atol_scale = np.array([A_GEO] * 6)  # m per unit of each element (for absolute tolerances)

    def __init__(self, clock: SiderealClock, mu: float = GM_DEFAULT) -> None:
        self.clock = clock
        self.mu = mu

    def _hub(self, g: float, y: Vector) -> Hub:
        raise NotImplementedError

    def _element_rates(self, y, hub, g, cs, sn, r, p, h, ar, at, ah) -> list[float]:
        raise NotImplementedError

    def from_cartesian(self, t: float, x: Vector) -> Vector:
        """Elements at t (s since epoch) from a GCRF state (m, m/s)."""
        g = self.clock.angle(t)
        return np.array(from_hub(hub_from_cartesian(x, self.mu), self.set_name, g, self.mu))

    def to_cartesian(self, t: float, y: Vector) -> Vector:
        """GCRF state (m, m/s) at t (s since epoch) from the elements."""
        g = self.clock.angle(t)
        return np.array(cartesian_and_frame_from_hub(self._hub(g, y), self.mu)[0])

    def rates(self, t: float, y: Vector, force: Perturbation) -> Vector:
        """Element rates (units of the set per second) under ``force.perturbation``."""
        return np.array(self._evaluate(t, y, force)[0])

    def rates_and_cartesian(
        self, t: float, y: Vector, force: Perturbation
    ) -> tuple[Vector, Vector, Vector]:
        """``rates``, and the GCRF state (6,) and perturbation (3,, m/s^2) it computed.

        The same bits as ``rates``, ``to_cartesian`` and ``force.perturbation`` called
        separately, for the price of ``rates`` alone (e.g. for a trajectory's nodes).
        """
        rates, x, pert, _ = self._evaluate(t, y, force)
        return np.array(rates), x, pert

    def _evaluate(self, t: float, y: Vector, force: Perturbation) -> tuple[
            list[float], Vector, Vector, tuple[Hub, float, float, float, float, float]]:
        """Rates, GCRF state, perturbation and ``(hub, cos s, sin s, r, p, h)``."""
        g = self.clock.angle(t)
        y = y.tolist()
        hub = self._hub(g, y)
        state, fr, r, p = cartesian_and_frame_from_hub(hub, self.mu)
        x = np.array(state)
        pert = force.perturbation(t, x[0:3], x[3:6])
        ax, ay, az = pert.tolist()
        af = ax * fr[0] + ay * fr[1] + az * fr[2]
        ag = ax * fr[3] + ay * fr[4] + az * fr[5]
        ah = ax * fr[6] + ay * fr[7] + az * fr[8]
        cs, sn = math.cos(hub[0]), math.sin(hub[0])
        ar, at = cs * af + sn * ag, cs * ag - sn * af
        h = math.sqrt(self.mu * p)  # Eq. (4c)
        rates = self._element_rates(y, hub, g, cs, sn, r, p, h, ar, at, ah)
        return rates, x, pert, (hub, cs, sn, r, p, h)


def _in_plane_rates(
    da: float, ex: float, ey: float, cs: float, sn: float, r: float, p: float, h: float,
    c_h: float, ar: float, at: float, ah: float, omega: float,
) -> list[float]:  # fmt: skip
    """Rates of lambda, delta_a, ex, ey: Eqs. (3a-d) = (8a-d), corrected (3b)/(8b).

    ``c_h`` is the out-of-plane coupling ``tan(i/2) sin(argp + nu)``, which is
    ``q2 sin s - q1 cos s`` exactly (8a) and ``-(iy sin s + ix cos s)/2`` for small i (5a).
    """
    rh = r / h
    pr = p / r
    return [
        h / (r * r) + rh * c_h * ah - omega,
        2.0 * A_GEO * (da + 1.0) ** 2 / h * ((ex * sn - ey * cs) * ar + pr * at),
        rh * (pr * sn * ar + (ex + (1.0 + pr) * cs) * at - ey * c_h * ah),
        rh * (-pr * cs * ar + (ey + (1.0 + pr) * sn) * at + ex * c_h * ah),
    ]


class HybridModel(_ElementModel):
    """Exact hybrid model, Eqs. (8a-f) with (4a-c); state ``lambda delta_a ex ey q1 q2``."""

    name = "hybrid"
    set_name = "hybrid"
    atol_scale = np.array([A_GEO, A_GEO, A_GEO, A_GEO, 2.0 * A_GEO, 2.0 * A_GEO])

    def _hub(self, g: float, y: Vector) -> Hub:
        return hub_from_hybrid(y, g)

    def _element_rates(self, y, hub, g, cs, sn, r, p, h, ar, at, ah) -> list[float]:
        _, _, _, _, q1, q2 = hub
        out = _in_plane_rates(y[1], y[2], y[3], cs, sn, r, p, h, q2 * sn - q1 * cs, ar, at, ah,
                              self.clock.omega)  # fmt: skip
        c = r / (2.0 * h) * (1.0 + q1 * q1 + q2 * q2) * ah
        out += [c * sn, c * cs]  # Eqs. (8e, 8f)
        return out

    def two_body_a_matrix(self, t: float, y: Vector) -> NDArray[np.float64]:
        """Return A = d(rates)/d(elements) for two-body motion (Eqs. 10b-e corrected), (6, 6).

        Only the first row is non-zero. The paper's printed (10d) and (10e) are swapped:
        d(lambda')/d(ex) = h/(r^2 p) (3 A (delta_a+1) ex + 2 r cos s) and
        d(lambda')/d(ey) = h/(r^2 p) (3 A (delta_a+1) ey + 2 r sin s).
        """
        hub = hub_from_hybrid(y, self.clock.angle(t))
        s, a, ex, ey, _, _ = hub
        cs, sn = math.cos(s), math.sin(s)
        p = a * (1.0 - ex * ex - ey * ey)
        r = p / (1.0 + ex * cs + ey * sn)
        h = math.sqrt(self.mu * p)
        out = np.zeros((6, 6))
        out[0] = _hybrid_a_row(float(y[1]), hub, cs, sn, r, p, h)
        return out

    def rates_and_a_row(
        self, t: float, y: Vector, force: Perturbation
    ) -> tuple[Vector, Vector, Vector, Vector]:
        """``rates_and_cartesian`` and the first row (6,) of ``two_body_a_matrix``.

        One evaluation of the hub, r, p and h serves both (the same bits as the two
        methods called separately).
        """
        rates, x, pert, (hub, cs, sn, r, p, h) = self._evaluate(t, y, force)
        return np.array(rates), x, pert, _hybrid_a_row(float(y[1]), hub, cs, sn, r, p, h)


def _hybrid_a_row(da: float, hub: Hub, cs: float, sn: float, r: float, p: float, h: float
                  ) -> Vector:  # fmt: skip
    """First row of the hybrid two-body A (Eqs. 10b-e corrected), (6,)."""
    _, a, ex, ey, _, _ = hub
    hr2p = h / (r * r * p)
    return np.array([
        2.0 * h / (r * p) * (ey * cs - ex * sn),  # (10b)
        -1.5 * h / (r * r * (1.0 + da)),  # (10c)
        hr2p * (3.0 * a * ex + 2.0 * r * cs),
        hr2p * (3.0 * a * ey + 2.0 * r * sn),
        0.0,
        0.0,
    ])  # fmt: skip


class SynchronousModel(_ElementModel):
    """Synchronous-element model, exact (3a-f) or small-inclination (5a-f).

    Eqs. (3e-f) are evaluated in a form free of the 0/0 at i = 0 (kappa = i / sin i,
    m = (kappa - 1)/i^2 = 1/6 + 7 i^2/360 + ...)::

        ix' =  (r/h) [sin s (1 + m iy^2) + cos s m ix iy] a_h
        iy' = -(r/h) [cos s (1 + m ix^2) + sin s m ix iy] a_h

    The small-inclination model (5a-f) is the same code with sin i = tan i = i, cos i = 1:
    m = 0 and tan(i/2) sin(argp + nu) = -(iy sin s + ix cos s)/2.
    """

    set_name = "synchronous"

    def __init__(
        self, clock: SiderealClock, mu: float = GM_DEFAULT, small_inclination: bool = False
    ) -> None:
        super().__init__(clock, mu)
        self.small_inclination = small_inclination
        self.name = "synchronous-small-inclination" if small_inclination else "synchronous"

    def _hub(self, g: float, y: Vector) -> Hub:
        return hub_from_synchronous(y, g)

    def _element_rates(self, y, hub, g, cs, sn, r, p, h, ar, at, ah) -> list[float]:
        ix, iy = y[4], y[5]
        if self.small_inclination:
            c_h, m = -0.5 * (iy * sn + ix * cs), 0.0
        else:
            c_h, m = hub[5] * sn - hub[4] * cs, _kappa_minus_one_over_i2(math.hypot(ix, iy))
        out = _in_plane_rates(y[1], y[2], y[3], cs, sn, r, p, h, c_h, ar, at, ah,
                              self.clock.omega)  # fmt: skip
        rh = r / h * ah
        out += [rh * (sn * (1.0 + m * iy * iy) + cs * m * ix * iy),
                -rh * (cs * (1.0 + m * ix * ix) + sn * m * ix * iy)]  # fmt: skip
        return out


def _kappa_minus_one_over_i2(i: float) -> float:
    """(i / sin i - 1) / i^2, finite at i = 0 (series below 1e-3 rad)."""
    if i < 1e-3:
        return 1.0 / 6.0 + 7.0 * i * i / 360.0
    return (i / math.sin(i) - 1.0) / (i * i)


class LinearizedSynchronousModel(_ElementModel):
    """Small-eccentricity linearised synchronous model, Eqs. (6a-f), corrected (6a).

    With a = A (1 + delta_a), n = sqrt(mu/a^3), b = sqrt(a/mu), w = ex cos s + ey sin s::

        lambda'  = -(b/2)(iy sin s + ix cos s) a_h + (n - omega_E) + 2 n w
        delta_a' = 2/(A n) [(1 + w) a_t + (ex sin s - ey cos s) a_r]
        ex'      = b [sin s a_r + (cos s (2 - w) + ex) a_t]
        ey'      = b [-cos s a_r + (sin s (2 - w) + ey) a_t]
        ix'      = b (1 - w) sin s a_h
        iy'      = -b (1 - w) cos s a_h
    """

    name = "synchronous-linearized"
    set_name = "synchronous"

    def _hub(self, g: float, y: Vector) -> Hub:
        return hub_from_synchronous(y, g)

    def _element_rates(self, y, hub, g, cs, sn, r, p, h, ar, at, ah) -> list[float]:
        ex, ey, ix, iy = y[2], y[3], y[4], y[5]
        a = hub[1]
        b = math.sqrt(a / self.mu)
        n = 1.0 / (a * b)
        w = ex * cs + ey * sn
        return [
            -0.5 * b * (iy * sn + ix * cs) * ah + (n - self.clock.omega) + 2.0 * n * w,
            2.0 / (A_GEO * n) * ((1.0 + w) * at + (ex * sn - ey * cs) * ar),
            b * (sn * ar + (cs * (2.0 - w) + ex) * at),
            b * (-cs * ar + (sn * (2.0 - w) + ey) * at),
            b * (1.0 - w) * sn * ah,
            -b * (1.0 - w) * cs * ah,
        ]


class KeplerianModel(_ElementModel):
    """Gauss variational equations for ``a e i raan argp mean_anomaly`` (Battin 1999).

    Singular at e = 0 (argp, M) and i = 0 (raan, argp); use it for e, i well away from 0.
    """

    name = "keplerian"
    set_name = "keplerian"
    atol_scale = np.array([1.0, A_GEO, A_GEO, A_GEO, A_GEO, A_GEO])

    def _hub(self, g: float, y: Vector) -> Hub:
        return hub_from_keplerian(y)

    def _element_rates(self, y, hub, g, cs, sn, r, p, h, ar, at, ah) -> list[float]:
        a, e, inc, raan, argp = y[0], y[1], y[2], y[3], y[4]
        nu = hub[0] - raan - argp
        theta = hub[0] - raan
        cn, snu = math.cos(nu), math.sin(nu)
        ct, st = math.cos(theta), math.sin(theta)
        si, ci = math.sin(inc), math.cos(inc)
        n = math.sqrt(self.mu / a**3)
        b = a * math.sqrt(1.0 - e * e)
        raan_dot = r * st / (h * si) * ah
        return [
            2.0 * a * a / h * (e * snu * ar + p / r * at),
            (p * snu * ar + ((p + r) * cn + r * e) * at) / h,
            r * ct / h * ah,
            raan_dot,
            (-p * cn * ar + (p + r) * snu * at) / (h * e) - ci * raan_dot,
            n + b / (a * h * e) * ((p * cn - 2.0 * r * e) * ar - (p + r) * snu * at),
        ]


MODEL_NAMES = (
    "cartesian",
    "keplerian",
    "synchronous",
    "synchronous-small-inclination",
    "synchronous-linearized",
    "hybrid",
)


def make_model(name: str, clock: SiderealClock, mu: float = GM_DEFAULT):
    """Build the state-space model called ``name`` (one of ``MODEL_NAMES``).

    Parameters
    ----------
    name : str
        Model name.
    clock : SiderealClock
        Sidereal angle G(t) for the synchronous/hybrid sets (ignored by the others).
    mu : float
        Central-term GM (m^3/s^2); must equal the force model's ``mu``.

    """
    if name == "cartesian":
        return CartesianModel(clock, mu)
    if name == "keplerian":
        return KeplerianModel(clock, mu)
    if name == "synchronous":
        return SynchronousModel(clock, mu)
    if name == "synchronous-small-inclination":
        return SynchronousModel(clock, mu, small_inclination=True)
    if name == "synchronous-linearized":
        return LinearizedSynchronousModel(clock, mu)
    if name == "hybrid":
        return HybridModel(clock, mu)
    raise ValueError(f"unknown model {name!r}; expected one of {MODEL_NAMES}")
