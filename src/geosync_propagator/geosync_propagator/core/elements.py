"""Element sets and conversions: Cartesian, Keplerian, synchronous and hybrid.

State conventions (one state is ``(6,)``; a stack of states is ``(N, 6)``):

``cartesian``
    ``x y z vx vy vz`` -- GCRF position (m) and velocity (m/s).
``keplerian``
    ``a e i raan argp mean_anomaly`` -- m, -, rad, rad, rad, rad (angles in [0, 2 pi)).
``synchronous``
    ``lambda delta_a ex ey ix iy`` -- the paper's Eqs. (1a-f): ``lambda = s - G`` (rad, true
    longitude minus the Greenwich sidereal angle), ``delta_a = (a - A)/A``,
    ``ex + j ey = e exp(j (argp + raan))``, ``ix + j iy = i exp(j (raan - pi/2))``.
``hybrid``
    ``lambda delta_a ex ey q1 q2`` -- Eqs. (7a-c): ``q1 = tan(i/2) sin(raan)``,
    ``q2 = tan(i/2) cos(raan)``.

All four sets are expressed on the GCRF axes; ``g`` is the sidereal angle G(t) (rad) that
relates the true longitude ``s`` to ``lambda`` (Eq. 1g). ``A`` is the nominal geosynchronous
semimajor axis ``A_GEO`` (a fixed number, independent of ``mu``).

Every conversion goes through one internal hub, the true-longitude equinoctial set
``(s, a, ex, ey, q1, q2)``, which is non-singular at e = 0 and i = 0. The Keplerian set is
singular there: ``raan`` is set to 0 when i < ``I_UNDEFINED`` and ``argp`` to 0 when
e < ``E_UNDEFINED`` (the angle then goes into the anomaly), so round trips through
Keplerian stay exact in position and velocity. The hub is singular at i = 180 deg, so
Keplerian conversions of near-equatorial retrograde orbits lose precision. The synchronous
and hybrid sets refuse retrograde orbits (i > 90 deg); every set refuses e >= 1.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from geosync_propagator.core.constants import TWO_PI

from .constants import A_GEO, GM_DEFAULT

SETS = ("cartesian", "keplerian", "synchronous", "hybrid")
COMPONENTS = {
    "cartesian": ("x", "y", "z", "vx", "vy", "vz"),
    "keplerian": ("a", "e", "i", "raan", "argp", "mean_anomaly"),
    "synchronous": ("lambda", "delta_a", "ex", "ey", "ix", "iy"),
    "hybrid": ("lambda", "delta_a", "ex", "ey", "q1", "q2"),
}
# Named state indices (shared by synchronous and hybrid for the first four).
LAMBDA, DELTA_A, EX, EY, INC1, INC2 = range(6)

E_UNDEFINED = 1e-13  # -, below this eccentricity the Keplerian argp is defined as 0
I_UNDEFINED = 1e-13  # rad, below this inclination the Keplerian raan is defined as 0
_SERIES_LIMIT = 1e-4  # rad, below this the i/tan(i/2)-type ratios use their Taylor series

Hub = tuple[float, float, float, float, float, float]  # (s, a, ex, ey, q1, q2)


class ElementError(ValueError):
    """A state outside the domain of an element set.

    Pickles with its type and attributes (a worker process sends it back as it is).

    Attributes
    ----------
    name : str
        The offending quantity (e.g. ``"e"``, ``"i"``).
    value : float
        Its value (SI units, radians).
    reason : str
        Why it is outside the domain.

    """

    def __init__(self, name: str, value: float, reason: str) -> None:
        super().__init__(f"{name} = {value!r}: {reason}")
        self.name = name
        self.value = value
        self.reason = reason

    def __reduce__(self) -> tuple[type, tuple[str, float, str], dict]:
        """Rebuild from the constructor's arguments (``Exception`` would pass the text)."""
        return type(self), (self.name, self.value, self.reason), self.__dict__


class UnboundOrbitError(ElementError):
    """Eccentricity >= 1, non-positive semimajor axis or zero angular momentum."""


class RetrogradeOrbitError(ElementError):
    """Inclination above 90 deg, outside the synchronous and hybrid sets' domain."""


# --- small robust helpers ---------------------------------------------------------------
def wrap_angle(x: float) -> float:
    """Angle ``x`` (rad) reduced to [0, 2 pi)."""
    y = math.fmod(x, TWO_PI)
    return y + TWO_PI if y < 0.0 else y


def tan_half_over(i: float) -> float:
    """tan(i/2) / i, finite at i = 0 (Taylor series below 1e-4 rad)."""
    if i < _SERIES_LIMIT:
        return 0.5 + i * i / 24.0
    return math.tan(0.5 * i) / i


def atan_over(q: float) -> float:
    """atan(q) / q, finite at q = 0 (Taylor series below 1e-4)."""
    if q < _SERIES_LIMIT:
        return 1.0 - q * q / 3.0
    return math.atan(q) / q


def equinoctial_frame(q1: float, q2: float) -> tuple[float, ...]:
    """Return the equinoctial unit vectors f, g, w on GCRF axes (9 floats).

    ``f`` and ``g`` span the orbit plane (``f`` along the direction the true longitude is
    measured from), ``w`` is the orbit normal; the corrected form of Eq. (12) is
    ``r = r (cos s f + sin s g)``.
    """
    q11, q22, q12 = q1 * q1, q2 * q2, q1 * q2
    k = 1.0 / (1.0 + q11 + q22)
    return (
        (1.0 - q11 + q22) * k, 2.0 * q12 * k, -2.0 * q1 * k,
        2.0 * q12 * k, (1.0 + q11 - q22) * k, 2.0 * q2 * k,
        2.0 * q1 * k, -2.0 * q2 * k, (1.0 - q11 - q22) * k,
    )  # fmt: skip


# --- hub <-> Cartesian ------------------------------------------------------------------
def hub_from_cartesian(x: Sequence[float], mu: float) -> Hub:
    """True-longitude equinoctial hub ``(s, a, ex, ey, q1, q2)`` from a GCRF state (m, m/s)."""
    rx, ry, rz, vx, vy, vz = (float(c) for c in x)
    r = math.sqrt(rx * rx + ry * ry + rz * rz)
    v2 = vx * vx + vy * vy + vz * vz
    hx, hy, hz = ry * vz - rz * vy, rz * vx - rx * vz, rx * vy - ry * vx
    h = math.sqrt(hx * hx + hy * hy + hz * hz)
    if not h > 0.0:
        raise UnboundOrbitError("h", h, "zero angular momentum (rectilinear or null state)")
    inv_a = 2.0 / r - v2 / mu
    if not inv_a > 0.0:
        raise UnboundOrbitError("1/a", inv_a, "orbit is not elliptic (energy >= 0)")
    wz1 = 1.0 + hz / h
    if not wz1 > 0.0:
        raise ElementError("i", math.pi, "exactly retrograde equatorial: hub undefined")
    q1, q2 = hx / h / wz1, -hy / h / wz1
    fx, fy, fz, gx, gy, gz = equinoctial_frame(q1, q2)[:6]
    c1, rv = (v2 - mu / r) / mu, (rx * vx + ry * vy + rz * vz) / mu
    ecx, ecy, ecz = c1 * rx - rv * vx, c1 * ry - rv * vy, c1 * rz - rv * vz
    ex = ecx * fx + ecy * fy + ecz * fz
    ey = ecx * gx + ecy * gy + ecz * gz
    s = math.atan2(rx * gx + ry * gy + rz * gz, rx * fx + ry * fy + rz * fz)
    return (s, 1.0 / inv_a, ex, ey, q1, q2)


def cartesian_and_frame_from_hub(
    hub: Sequence[float], mu: float
) -> tuple[tuple[float, ...], tuple[float, ...], float, float]:
    """GCRF state, equinoctial frame, radius r (m) and semilatus rectum p (m) from the hub.

    The position is the corrected Eq. (12), ``r (cos s f + sin s g)`` with r from Eq. (4a);
    the velocity is ``sqrt(mu/p) (-(ey + sin s) f + (ex + cos s) g)``.
    """
    s, a, ex, ey, q1, q2 = hub
    p = a * (1.0 - ex * ex - ey * ey)
    if not (p > 0.0 and a > 0.0):
        raise UnboundOrbitError("e", math.hypot(ex, ey), "orbit is not elliptic")
    cs, sn = math.cos(s), math.sin(s)
    r = p / (1.0 + ex * cs + ey * sn)
    k = math.sqrt(mu / p)
    px, py = r * cs, r * sn
    ux, uy = -k * (ey + sn), k * (ex + cs)
    frame = equinoctial_frame(q1, q2)
    fx, fy, fz, gx, gy, gz = frame[:6]
    state = (
        px * fx + py * gx, px * fy + py * gy, px * fz + py * gz,
        ux * fx + uy * gx, ux * fy + uy * gy, ux * fz + uy * gz,
    )  # fmt: skip
    return state, frame, r, p


def cartesian_from_hub(hub: Sequence[float], mu: float) -> tuple[float, ...]:
    """GCRF state (m, m/s) from the hub (see ``cartesian_and_frame_from_hub``)."""
    return cartesian_and_frame_from_hub(hub, mu)[0]


# --- hub <-> element sets ---------------------------------------------------------------
def _check_eccentricity(ex: float, ey: float) -> None:
    e = math.hypot(ex, ey)
    if not e < 1.0:
        raise UnboundOrbitError("e", e, "eccentricity must be below 1")


def _check_prograde(q1: float, q2: float) -> None:
    q = math.hypot(q1, q2)
    if q > 1.0:
        raise RetrogradeOrbitError(
            "i", 2.0 * math.atan(q), "retrograde orbit: synchronous/hybrid need i <= 90 deg"
        )


def hybrid_from_hub(hub: Sequence[float], g: float) -> tuple[float, ...]:
    """Hybrid elements (Eqs. 1a-d, 7a-c) from the hub and the sidereal angle g (rad)."""
    s, a, ex, ey, q1, q2 = hub
    _check_prograde(q1, q2)
    _check_eccentricity(ex, ey)
    return (wrap_angle(s - g), a / A_GEO - 1.0, ex, ey, q1, q2)


def hub_from_hybrid(y: Sequence[float], g: float) -> Hub:
    """Hub from hybrid elements and the sidereal angle g (rad) (Eqs. 1b, 1g)."""
    lam, da, ex, ey, q1, q2 = (float(c) for c in y)
    _check_prograde(q1, q2)
    _check_eccentricity(ex, ey)
    if not da > -1.0:
        raise UnboundOrbitError("delta_a", da, "semimajor axis must be positive")
    return (lam + g, A_GEO * (1.0 + da), ex, ey, q1, q2)


def synchronous_from_hub(hub: Sequence[float], g: float) -> tuple[float, ...]:
    """Compute synchronous elements (Eqs. 1a-f) from the hub and sidereal angle g (rad)."""
    lam, da, ex, ey, q1, q2 = hybrid_from_hub(hub, g)
    k = 2.0 * atan_over(math.hypot(q1, q2))  # i / tan(i/2)
    return (lam, da, ex, ey, k * q1, -k * q2)


def hub_from_synchronous(y: Sequence[float], g: float) -> Hub:
    """Hub from synchronous elements (Eqs. 1e-f inverted) and the sidereal angle g (rad)."""
    lam, da, ex, ey, ix, iy = (float(c) for c in y)
    i = math.hypot(ix, iy)
    if i > 0.5 * math.pi:
        raise RetrogradeOrbitError("i", i, "retrograde orbit: synchronous needs i <= 90 deg")
    k = tan_half_over(i)
    return hub_from_hybrid((lam, da, ex, ey, k * ix, -k * iy), g)


def solve_kepler(mean_anomaly: float, e: float) -> float:
    """Eccentric anomaly E (rad) from M (rad) and 0 <= e < 1 (Newton, bracketed).

    ``E - e sin E = M`` is solved on M reduced to [-pi, pi]; the bracket [-pi, pi] and the
    starting value ``M + e sin M`` (or pi for e > 0.8) make Newton monotone and convergent.
    """
    m = math.remainder(mean_anomaly, TWO_PI)
    ecc_anomaly = m + e * math.sin(m) if e < 0.8 else math.copysign(math.pi, m)
    for _ in range(60):
        f = ecc_anomaly - e * math.sin(ecc_anomaly) - m
        step = f / (1.0 - e * math.cos(ecc_anomaly))
        ecc_anomaly -= step
        if abs(step) <= 4e-16 * max(1.0, abs(ecc_anomaly)):
            break
    return ecc_anomaly + (mean_anomaly - m)


def true_from_mean(mean_anomaly: float, e: float) -> float:
    """Return the true anomaly (rad) from the mean anomaly (rad), 0 <= e < 1."""
    ea = solve_kepler(mean_anomaly, e)
    return 2.0 * math.atan2(math.sqrt(1.0 + e) * math.sin(0.5 * ea),
                            math.sqrt(1.0 - e) * math.cos(0.5 * ea))  # fmt: skip


def mean_from_true(nu: float, e: float) -> float:
    """Mean anomaly (rad) from true anomaly (rad) for 0 <= e < 1."""
    ea = 2.0 * math.atan2(math.sqrt(1.0 - e) * math.sin(0.5 * nu),
                          math.sqrt(1.0 + e) * math.cos(0.5 * nu))  # fmt: skip
    return ea - e * math.sin(ea)


def keplerian_from_hub(hub: Sequence[float]) -> tuple[float, ...]:
    """Keplerian elements from the hub; raan := 0 for i ~ 0, argp := 0 for e ~ 0."""
    s, a, ex, ey, q1, q2 = hub
    e = math.hypot(ex, ey)
    _check_eccentricity(ex, ey)
    q = math.hypot(q1, q2)
    inc = 2.0 * math.atan(q)
    raan = math.atan2(q1, q2) if inc >= I_UNDEFINED else 0.0
    lon_peri = math.atan2(ey, ex) if e >= E_UNDEFINED else raan
    nu = s - lon_peri
    return (a, e, inc, wrap_angle(raan), wrap_angle(lon_peri - raan),
            wrap_angle(mean_from_true(nu, e)))  # fmt: skip


def hub_from_keplerian(k: Sequence[float]) -> Hub:
    """Hub from Keplerian elements (m, -, rad, rad, rad, rad)."""
    a, e, inc, raan, argp, mean_anomaly = (float(c) for c in k)
    if not (0.0 <= e < 1.0):
        raise UnboundOrbitError("e", e, "Keplerian eccentricity must be in [0, 1)")
    if not a > 0.0:
        raise UnboundOrbitError("a", a, "semimajor axis must be positive")
    if not (0.0 <= inc < math.pi):
        raise ElementError("i", inc, "inclination must be in [0, pi)")
    t = math.tan(0.5 * inc)
    lon_peri = raan + argp
    s = lon_peri + true_from_mean(mean_anomaly, e)
    return (s, a, e * math.cos(lon_peri), e * math.sin(lon_peri),
            t * math.sin(raan), t * math.cos(raan))  # fmt: skip


# --- dispatcher ---------------------------------------------------------------------------
def to_hub(values: Sequence[float], from_set: str, g: float | None, mu: float) -> Hub:
    """Hub from one state of ``from_set`` (see ``convert``)."""
    if from_set == "cartesian":
        return hub_from_cartesian(values, mu)
    if from_set == "keplerian":
        return hub_from_keplerian(values)
    if from_set == "hybrid":
        return hub_from_hybrid(values, _need_g(g))
    return hub_from_synchronous(values, _need_g(g))


def from_hub(hub: Hub, to_set: str, g: float | None, mu: float) -> tuple[float, ...]:
    """One state of ``to_set`` from the hub (see ``convert``)."""
    if to_set == "cartesian":
        return cartesian_from_hub(hub, mu)
    if to_set == "keplerian":
        return keplerian_from_hub(hub)
    if to_set == "hybrid":
        return hybrid_from_hub(hub, _need_g(g))
    return synchronous_from_hub(hub, _need_g(g))


def _need_g(g: float | None) -> float:
    if g is None:
        raise ElementError("g", g, "the sidereal angle (rad) is required for synchronous/hybrid")
    return float(g)


def check_set(name: str) -> str:
    """Return ``name`` if it is one of ``SETS``, else raise ``ValueError``."""
    if name not in SETS:
        raise ValueError(f"unknown element set {name!r}; expected one of {SETS}")
    return name


def convert(
    values: ArrayLike,
    from_set: str,
    to_set: str,
    g: ArrayLike | None = None,
    mu: float = GM_DEFAULT,
) -> NDArray[np.float64]:
    """Convert states between element sets.

    Parameters
    ----------
    values : array_like, shape (6,) or (N, 6)
        States in ``from_set`` (units in the module docstring).
    from_set, to_set : str
        One of ``"cartesian"``, ``"keplerian"``, ``"synchronous"``, ``"hybrid"``.
    g : float or array_like (N,), optional
        Greenwich sidereal angle G(t) (rad, Eq. 1h) at each state's instant; required when
        either set is synchronous or hybrid.
    mu : float
        Gravitational parameter (m^3/s^2) of the central body.

    Returns
    -------
    ndarray, shape like ``values``
        States in ``to_set``.

    Raises
    ------
    UnboundOrbitError, RetrogradeOrbitError, ElementError
        For states outside a set's domain (e >= 1, i > 90 deg for synchronous/hybrid, ...).

    """
    check_set(from_set)
    check_set(to_set)
    arr = np.asarray(values, dtype=np.float64)
    if arr.shape[-1:] != (6,) or arr.ndim > 2:
        raise ValueError(f"values must have shape (6,) or (N, 6), got {arr.shape}")
    rows = arr.reshape(-1, 6)
    gs = np.broadcast_to(np.asarray(np.nan if g is None else g, dtype=np.float64),
                         (rows.shape[0],))  # fmt: skip
    out = np.empty_like(rows)
    for k, row in enumerate(rows):
        gk = None if g is None else float(gs[k])
        out[k] = from_hub(to_hub(row, from_set, gk, mu), to_set, gk, mu)
    return out.reshape(arr.shape)
