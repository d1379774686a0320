"""Is a newly confirmed orbit an object already in the catalogue? (issue 12, initiation).

Track initiation (``core.track_initiation``) links NEW tracklets into groups and confirms
each with a batch fit. A NEW tracklet need not be a new object: a catalogued object whose
prediction missed (an area-to-mass ratio far from the modelled one, a burn the
re-acquisition pass did not take, a co-located cluster left AMBIGUOUS/NEW) gives NEW
tracklets too, and promoting them creates a duplicate. :func:`match_catalogue` compares the
group's fitted state with every catalogued orbit at the fit's epoch:

``d^2 = min_beta (x_f - x_c(beta))^T C^-1 (x_f - x_c(beta))``,
``C = P_f + Phi (P_c + Q_burn) Phi^T``

* ``x_f, P_f``: the confirming fit's GCRF state and covariance at its epoch ``t_f``;
* ``x_c(beta)``, ``Phi = Phi(t_f, t_c)``: the catalogue orbit propagated (full force
  model, ``batch_epochs.propagate_to_epoch``, the catalogue prediction's method and step)
  from its epoch ``t_c`` with its STM and the SRP product ``beta = C_r A / m``;
* unmodelled SRP: the object's true ``beta`` is unknown (the catalogue's and the fit's may
  both be the default), so ``d^2`` is profiled over ``beta`` in ``[BETA_MIN,
  area_to_mass_max]`` (m^2/kg, default ``AREA_TO_MASS_MAX`` = 30: high area-to-mass GEO
  debris reaches ~20-30 m^2/kg): Gauss-Newton from the catalogue's own ``beta`` with
  ``s = d x_c / d beta`` by a ``SRP_STEP`` difference (cannonball SRP is linear in
  ``beta``, the response nearly so: ``PROFILE_ITERATIONS``). The same object then passes
  as a chi-square with 5-6 dof (one parameter fitted); ``area_to_mass_max`` 0: no
  search, the catalogue's own ``beta``;
* a burn since ``t_c``: ``Q_burn = core.reacquisition.burn_covariance`` (one impulse of
  sigma ``sigma_v`` per RIC axis at a time uniform over ``[t_c, t_f]``), the same
  hypothesis as the re-acquisition pass; a burn of ``dv = sigma`` adds at most ~7.3 (its
  module docstring).

The gate is the ``gate_probability`` quantile of chi-square with 6 dof (22.46 at 0.999):
the same object with no burn passes with at least that probability (the profile only
lowers ``d^2``); a burn of one sigma adds a non-centrality of at most ~7.3. Two
different objects need a 6-D state difference of several sigmas of ``C``: 0.5 deg (370 km)
apart in longitude at the same semi-major axis is not a single burn of a few sigma_v (an
in-track burn changes the drift rate, a radial one moves the object by at most
``4 sigma_r / n`` = 16 km for 0.3 m/s) nor an SRP error of < 30 m^2/kg over a few days (the
SRP moves mainly the eccentricity vector: ``1.5 a_srp t / n``, ~240 km a day at 30 m^2/kg,
along one curve ``x_c(beta)`` of the 6-D space, not as a longitude offset at constant
velocity). The nearest catalogued orbit within the gate is the match.

Units: SI (m, m/s, m^2/kg); epochs UTC ``Epoch``; states GCRF.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.stats import chi2

from geosync_propagator.core.batch_epochs import propagate_to_epoch
from geosync_propagator.core.batch_propagation import srp_parameters
from geosync_propagator.core.catalogue_prediction import CatalogueConfig
from geosync_propagator.core.forces import ForceModel
from geosync_propagator.core.prediction import OrbitState
from geosync_propagator.core.timescales import Epoch

from .reacquisition import DEFAULT_SIGMA_V, burn_covariance, sigma_v_ric

__all__ = ["AREA_TO_MASS_MAX", "SRP_STEP", "CatalogueMatch", "match_catalogue"]

F64 = NDArray[np.float64]
AREA_TO_MASS_MAX = 30.0  # m^2/kg, bound on the unmodelled C_r A / m (module docstring)
SRP_STEP = 1.0  # m^2/kg, difference step of d x / d beta (SRP is linear in beta)
BETA_MIN = 1e-3  # m^2/kg, lower end of the C_r A/m search (the force model needs > 0)
# Gauss-Newton steps in beta: the response to beta is linear up to a relative nonlinearity
# ~ |dx| / r ~ 1e-2 (400 km at GEO), the factor each step reduces the remaining error by:
# 400 km -> 4 km -> 40 m -> 0.4 m after 3 steps, below any fit's position sigma.
PROFILE_ITERATIONS = 3
STATE_DOF = 6


@dataclass(frozen=True)
class CatalogueMatch:
    """The catalogued orbit a fit matched: its id, ``d^2`` and the gate (6 dof)."""

    object_id: str
    statistic: float
    gate: float


def _distances(d: F64, total: F64) -> F64:
    """``d_n^T total_n^-1 d_n`` (N,), equilibrated (m against m/s)."""
    scale = np.sqrt(np.einsum("nii->ni", total))
    scaled = total / (scale[:, :, None] * scale[:, None, :])
    u = d / scale
    return np.einsum("ni,ni->n", u, np.linalg.solve(scaled, u[..., None])[..., 0])


def _profile(force: ForceModel, states: F64, offsets: F64, x_f: F64, p_f: F64, p_c: F64,
             cfg: CatalogueConfig, upper: float, beta: F64) -> F64:  # fmt: skip
    """``min over beta in [BETA_MIN, upper]`` of ``d^2`` (module docstring), per orbit.

    Gauss-Newton in ``beta`` from each orbit's own product (``beta``): ``PROFILE_ITERATIONS``
    steps, each propagating ``beta`` and ``beta + SRP_STEP``; ``d^2`` at the last ``beta``.
    An orbit at the fit's own epoch (zero span) has no sensitivity to ``beta`` (``s = 0``):
    its ``beta`` is kept (any value gives the same ``d^2``).
    """
    n = len(states)

    def at(beta: F64) -> tuple[F64, F64, F64]:  # d, its covariance, d x_c / d beta
        both, phi2 = propagate_to_epoch(
            force, np.vstack([states, states]), np.concatenate([offsets, offsets]), 0.0,
            cfg.step, method=cfg.method, mass=1.0, area=1.0,
            cr=np.concatenate([beta, beta + SRP_STEP]))  # fmt: skip
        phi = phi2[:n]
        return (x_f - both[:n], p_f + np.einsum("nij,njk,nlk->nil", phi, p_c, phi),
                (both[n:] - both[:n]) / SRP_STEP)  # fmt: skip

    for _ in range(PROFILE_ITERATIONS):
        d, total, s = at(beta)
        w = np.linalg.solve(total, s[..., None])[..., 0]  # C^-1 s
        ws = np.einsum("ni,ni->n", w, s)  # s^T C^-1 s >= 0; 0 only for s = 0 (zero span)
        step = np.divide(np.einsum("ni,ni->n", w, d), ws, out=np.zeros(n), where=ws > 0.0)
        beta = np.clip(beta + step, BETA_MIN, upper)  # no sensitivity: beta kept
    d, total, _s = at(beta)
    return _distances(d, total)


def match_catalogue(
    epoch: Epoch,
    state: ArrayLike,
    covariance: ArrayLike,
    catalogue: Mapping[str, OrbitState],
    config: CatalogueConfig | None = None,
    *,
    sigma_v: float | ArrayLike = DEFAULT_SIGMA_V,
    area_to_mass_max: float = AREA_TO_MASS_MAX,
    gate_probability: float = 0.999,
) -> CatalogueMatch | None:
    """Return the catalogued orbit that ``state`` is (module docstring), or None.

    Parameters
    ----------
    epoch : Epoch
        UTC epoch of ``state``.
    state : array (6,)
        GCRF position (m) and velocity (m/s) of the confirming fit.
    covariance : array (6, 6)
        Its covariance (m^2, m^2/s, m^2/s^2).
    catalogue : mapping id -> OrbitState
        The orbits to test (an orbit without covariance counts as exact).
    config : CatalogueConfig, optional
        Forces, default SRP product, method and step of the propagation.
    sigma_v : float or (3,) array
        m/s, burn sigma per RIC axis (``reacquisition.sigma_v_ric``); 0: no burn.
    area_to_mass_max : float
        m^2/kg (>= 0), bound on the error of the catalogue's C_r A / m.
    gate_probability : float
        Chi-square (6 dof) quantile of the gate, in (0, 1).

    Raises
    ------
    ValueError
        For a bad state, covariance, bound or probability (and the propagation's errors).

    """
    x_f = np.asarray(state, dtype=np.float64)
    p_f = np.asarray(covariance, dtype=np.float64)
    if x_f.shape != (6,) or p_f.shape != (6, 6) or not (
        np.all(np.isfinite(x_f)) and np.all(np.isfinite(p_f))
    ):
        raise ValueError(f"state (6,) and covariance (6, 6) must be finite: "
                         f"{x_f.shape}, {p_f.shape}")  # fmt: skip
    if not (np.isfinite(area_to_mass_max) and area_to_mass_max >= 0.0):
        raise ValueError(f"area_to_mass_max must be finite and >= 0: {area_to_mass_max!r}")
    if not 0.0 < gate_probability < 1.0:
        raise ValueError(f"gate_probability must be in (0, 1): {gate_probability!r}")
    sigma = sigma_v_ric(sigma_v)
    if not catalogue:
        return None
    cfg = config or CatalogueConfig()
    ids = list(catalogue)
    orbits = [catalogue[i] for i in ids]
    n = len(orbits)
    force = ForceModel.from_spec(epoch, cfg.forces, mass=cfg.mass, area=cfg.area, cr=cfg.cr)
    states = np.array([o.state for o in orbits])
    offsets = np.array([o.epoch - epoch for o in orbits])  # s after force.epoch0 = epoch
    p_c = np.array([np.zeros((6, 6)) if o.covariance is None else o.covariance
                    for o in orbits])  # fmt: skip
    if np.any(sigma > 0.0):
        p_c = p_c + burn_covariance(states, -offsets, sigma)
    beta = srp_parameters(force, cfg.mass, cfg.area, cfg.cr, n)
    if beta is None or area_to_mass_max == 0.0:  # no SRP, or no search: the own product
        srp = {} if beta is None else {"mass": 1.0, "area": 1.0, "cr": np.array(
            [b if o.cr_area_to_mass is None else o.cr_area_to_mass
             for b, o in zip(beta.tolist(), orbits, strict=True)])}  # fmt: skip
        x_c, phi = propagate_to_epoch(force, states, offsets, 0.0, cfg.step, method=cfg.method,
                                      **srp)  # fmt: skip
        d2 = _distances(x_f - x_c, p_f + np.einsum("nij,njk,nlk->nil", phi, p_c, phi))
    else:
        d2 = _profile(force, states, offsets, x_f, p_f, p_c, cfg, area_to_mass_max,
                      np.array([b if o.cr_area_to_mass is None else o.cr_area_to_mass
                                for b, o in zip(beta.tolist(), orbits, strict=True)]))
    gate = float(chi2.ppf(gate_probability, STATE_DOF))
    best = int(np.argmin(d2))
    if not d2[best] <= gate:
        return None
    return CatalogueMatch(ids[best], float(d2[best]), gate)
