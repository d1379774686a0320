"""Object characterisation from a hybrid-element history: active (stationkept) or inactive.

:func:`characterise` classifies one object from its sequence of converged estimates
(epoch, hybrid elements ``lambda delta_a ex ey q1 q2``, their 6x6 covariance) and the
burns detected on it (``maneuver_detection``). The rule, in order:

1. **Burns** detected in the history: ``ACTIVE`` (only a controlled satellite burns).
2. **Inclination.** ``i = 2 atan(|(q1, q2)|)``. Left alone, a GEO orbit's inclination
   vector precesses under the Sun and Moon and the inclination grows by 0.75-0.95 deg a
   year from zero (Soop, *Handbook of Geostationary Orbits*, Sec. 4.3); a north-south
   stationkept satellite holds it inside its box, typically +-0.05 deg (ITU boxes: +-0.1
   deg). An object whose smallest inclination in the history exceeds
   ``INCLINATION_KEPT`` = 0.1 deg (twice the usual box; an object uncontrolled for
   six weeks already exceeds it) is not N-S kept.
3. **Longitude drift.** ``lambda_dot`` = the weighted least-squares slope of the (unwrapped)
   mean longitude over the history (one epoch: ``-3/2 n delta_a``, the Keplerian drift of
   the semimajor-axis offset). Inside an east-west box of width ``w`` = 0.1 deg, the free
   drift between burns is a parabola under the longitude acceleration ``|lambda_ddot| <=
   1.7e-3 deg/day^2`` (triaxiality, largest midway between the stable points; Soop Sec.
   4.2), so a kept satellite never drifts faster than ``sqrt(4 w |lambda_ddot|)`` = 0.026
   deg/day. ``DRIFT_KEPT`` = 0.05 deg/day, twice that, separates kept from drifting, and
   the drift must exceed it by 3 sigma.

Verdicts: ``ACTIVE`` (burns, or inclination and drift both within the kept bounds);
``DRIFTING`` (inactive, drift beyond ``DRIFT_KEPT``); ``LIBRATING`` (inactive: not N-S kept,
longitude drift slow, oscillating about a stable point, 75.1 E or 105.3 W, Soop Sec.
4.2; ``stable_point_deg`` says which is nearer). Only N-S-uncontrolled inclination with
bounded drift distinguishes a librating object from an E-W-only kept one: the rule calls
an object without burns but within both bounds active (it may be a dead satellite that
has not yet left its box: a few days of history cannot tell).

Units: rad and deg as named; time SI seconds (``Epoch`` differences).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from geosync_propagator.core.constants import A_GEO, GM_DEFAULT
from geosync_propagator.core.elements import DELTA_A, INC1, INC2, LAMBDA
from geosync_propagator.core.timescales import Epoch

__all__ = [
    "ACTIVE",
    "DRIFTING",
    "DRIFT_KEPT",
    "INCLINATION_KEPT",
    "LIBRATING",
    "STABLE_POINTS_DEG",
    "Characterisation",
    "ElementRecord",
    "characterise",
]

ACTIVE = "ACTIVE"
DRIFTING = "DRIFTING"
LIBRATING = "LIBRATING"
INCLINATION_KEPT = math.radians(0.1)  # rad (module docstring, rule 2)
DRIFT_KEPT = math.radians(0.05) / 86_400.0  # rad/s (module docstring, rule 3)
STABLE_POINTS_DEG = (75.1, -105.3)  # deg east, the stable longitudes (Soop Sec. 4.2)
N_SIGMA = 3.0


@dataclass(frozen=True)
class ElementRecord:
    """One converged estimate: epoch, hybrid elements (rad, -, -, -, -, -), 6x6 covariance."""

    epoch: Epoch
    hybrid: NDArray[np.float64]
    covariance: NDArray[np.float64]


@dataclass(frozen=True)
class Characterisation:
    """The verdict and the quantities it rests on.

    Attributes
    ----------
    verdict : str
        ``ACTIVE``, ``DRIFTING`` or ``LIBRATING``.
    reason : str
        Which rule decided.
    drift_rate, drift_sigma : float
        [rad/s] Mean-longitude drift and its 1-sigma.
    inclination_min, inclination_max : float
        [rad] Over the history.
    burns : int
        Detected burns.
    stable_point_deg : float
        [deg east] The stable longitude nearest the latest longitude.

    """

    verdict: str
    reason: str
    drift_rate: float
    drift_sigma: float
    inclination_min: float
    inclination_max: float
    burns: int
    stable_point_deg: float


def _drift(history: Sequence[ElementRecord], mu: float) -> tuple[float, float]:
    """Mean-longitude drift (rad/s) and its sigma (module docstring, rule 3)."""
    if len(history) == 1:
        rec = history[0]
        n = math.sqrt(mu / A_GEO**3)
        return (-1.5 * n * float(rec.hybrid[DELTA_A]),
                1.5 * n * math.sqrt(rec.covariance[DELTA_A, DELTA_A]))  # fmt: skip
    t = np.array([r.epoch - history[0].epoch for r in history])
    lam = np.unwrap([float(r.hybrid[LAMBDA]) for r in history])
    sigma = np.sqrt([r.covariance[LAMBDA, LAMBDA] for r in history])
    design = np.column_stack([np.ones_like(t), t]) / sigma[:, None]
    cov = np.linalg.inv(design.T @ design)
    slope = (cov @ design.T @ (lam / sigma))[1]
    return float(slope), float(math.sqrt(cov[1, 1]))


def characterise(history: Sequence[ElementRecord], burns: int = 0,
                 mu: float = GM_DEFAULT) -> Characterisation:  # fmt: skip
    """Classify one object (module docstring).

    Parameters
    ----------
    history : sequence of ElementRecord
        Converged estimates, any order of distinct epochs (sorted here); at least one.
    burns : int
        Burns detected on the object over the history (>= 0).
    mu : float
        Gravitational parameter (m^3/s^2), for the one-epoch drift.

    Raises
    ------
    ValueError
        An empty history, repeated epochs, a negative burn count, non-finite elements.

    """
    if not history:
        raise ValueError("characterisation needs at least one estimate")
    if burns < 0:
        raise ValueError(f"burns must be >= 0: {burns!r}")
    records = sorted(history, key=lambda r: r.epoch - history[0].epoch)
    if any(b.epoch - a.epoch <= 0.0 for a, b in zip(records, records[1:], strict=False)):
        raise ValueError("the history's epochs must be distinct")
    if not all(np.all(np.isfinite(r.hybrid)) and np.all(np.isfinite(r.covariance))
               for r in records):  # fmt: skip
        raise ValueError("the history's elements and covariances must be finite")
    incl = np.array([2.0 * math.atan(math.hypot(r.hybrid[INC1], r.hybrid[INC2]))
                     for r in records])  # fmt: skip
    drift, sigma = _drift(records, mu)
    lon = math.degrees(math.remainder(float(records[-1].hybrid[LAMBDA]), 2.0 * math.pi))
    stable = min(STABLE_POINTS_DEG, key=lambda p: abs(math.remainder(lon - p, 360.0)))
    drifting = abs(drift) - N_SIGMA * sigma > DRIFT_KEPT
    if burns > 0:
        verdict, reason = ACTIVE, f"{burns} burn(s) detected"
    elif drifting:
        verdict, reason = DRIFTING, "longitude drift beyond the kept bound"
    elif incl.min() > INCLINATION_KEPT:
        verdict, reason = LIBRATING, "inclination beyond the kept bound, slow drift"
    else:
        verdict, reason = ACTIVE, "inclination and longitude drift within the kept bounds"
    return Characterisation(verdict, reason, drift, sigma, float(incl.min()), float(incl.max()),
                            burns, stable)  # fmt: skip
