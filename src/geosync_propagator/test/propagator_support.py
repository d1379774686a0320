"""Shared test support for geosync_propagator: reference orbits and test-only perturbations.

The perturbations satisfy ``dynamics.Perturbation`` so the dynamics are tested independently
of ``forces.ForceModel``. Importable from the tests through this directory's conftest.py.
"""

from __future__ import annotations

import math

import numpy as np

from geosync_propagator.core.constants import A_GEO, GM_DEFAULT, R_EGM96
from geosync_propagator.core.elements import convert

# The paper, Table 1: TDRS 8 osculating elements, 2 July 2005 0:0:0 UTC.
TABLE1_KEPLERIAN = np.array([
    42_163.9203e3, 0.00027562, math.radians(2.6491),
    math.radians(263.9230), math.radians(189.3889), math.radians(12.5343),
])  # fmt: skip
# GMST 2006 at 2005-07-02T00:00:00Z from frames.greenwich_sidereal_angle (pyerfa 2.0.1.5).
G0_TABLE1 = 4.889204528218721  # rad


def table1_cartesian() -> np.ndarray:
    """Table 1 state in GCRF (m, m/s)."""
    return convert(TABLE1_KEPLERIAN, "keplerian", "cartesian")


def keplerian_state(a, e, i_deg, raan_deg, argp_deg, m_deg) -> np.ndarray:
    """GCRF state from Keplerian elements (m, -, deg ...)."""
    k = [a, e] + [math.radians(d) for d in (i_deg, raan_deg, argp_deg, m_deg)]
    return convert(k, "keplerian", "cartesian")

N_GEO = math.sqrt(GM_DEFAULT / A_GEO**3)  # rad/s, GEO mean motion


def geo_states(n: int) -> np.ndarray:
    """N GEO states (m, m/s, GCRF) spread in longitude, e ~ 1e-3, i ~ 0.6 deg."""
    a = A_GEO
    lon = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False) + 0.3
    vc = math.sqrt(GM_DEFAULT / a)
    states = np.zeros((n, 6))
    states[:, 0], states[:, 1] = a * np.cos(lon), a * np.sin(lon)
    states[:, 3], states[:, 4] = -vc * np.sin(lon), 0.999 * vc * np.cos(lon)
    states[:, 5] = 0.01 * vc
    return states


def tableau_roundoff_factor(tableau, step: float) -> float:
    """Round-off factor C of one step (position error <= C u h |v|, velocity C u h |a|).

    Only summation orders differ between the paths (tensordot vs matmul): a sum of i terms
    errs by <= (i - 1) u of the sum of their magnitudes (Higham eq. 3.5). The step sum
    gives (s - 1) sum|b| u h |k|. A stage sum errs by (i - 1) sum_j |a_ij| u h |k| in the
    stage state, which reaches y through sum|b| h times a rate: a stage velocity error
    through the position rate, a stage position error through G (|G| <= 2 n^2); both are
    the step sum's form times h n (n the GEO mean motion, ``N_GEO``), counted twice.
    """
    s = tableau.stages
    b = float(np.sum(np.abs(tableau.b)))
    worst = max((i - 1) * float(np.sum(np.abs(row))) for i, row in enumerate(tableau.a, 2))
    return (s - 1) * b + 2 * b * worst * step * N_GEO


# J2 = -sqrt(5) * C20 with the normalised EGM96 C20 = -4.84165371736e-4 (EGM96_deg20.gfc)
J2_EGM96 = 1.0826266835531513e-3


class ZeroPerturbation:
    """No perturbation: pure two-body motion."""

    def __init__(self, mu: float = GM_DEFAULT) -> None:
        self.mu = mu

    def perturbation(self, t, r, v):
        return np.zeros(3)


class J2Perturbation:
    """Closed-form J2 acceleration with the pole along the GCRF z axis (test model)."""

    def __init__(self, mu: float = GM_DEFAULT, j2: float = J2_EGM96, radius: float = R_EGM96):
        self.mu = mu
        self.k = -1.5 * j2 * mu * radius**2

    def perturbation(self, t, r, v):
        x, y, z = r
        r2 = x * x + y * y + z * z
        zz = 5.0 * z * z / r2
        c = self.k / (r2 * r2 * np.sqrt(r2))
        return np.array([c * x * (1.0 - zz), c * y * (1.0 - zz), c * z * (3.0 - zz)])


class ConstantRIC:
    """Constant acceleration (m/s^2) along radial, in-track (h x r) and cross-track axes."""

    def __init__(self, a_r: float, a_t: float, a_h: float, mu: float = GM_DEFAULT) -> None:
        self.mu = mu
        self.ric = np.array([a_r, a_t, a_h])

    def perturbation(self, t, r, v):
        rhat = r / np.linalg.norm(r)
        h = np.cross(r, v)
        hhat = h / np.linalg.norm(h)
        return self.ric @ np.array([rhat, np.cross(hhat, rhat), hhat])
