"""The outcome of a batch fit: :class:`FitResult`, its assembly and the covariance checks.

The covariance is the inverse of the Jacobi-scaled normal matrix, unscaled. A normal matrix
that cannot be inverted makes the fit SINGULAR; a converged fit whose covariance, in either
state space, is not finite, symmetric and positive definite (:func:`covariance_defect`) is
BAD_COVARIANCE, never OK. A consider C_r (``BatchSettings.consider_cr``) is mapped into the
covariance, ``P_c = P + S sigma_c^2 S^T`` with ``S = -P H_x^T W H_c`` (Tapley, Schutz &
Born, *Statistical Orbit Determination*, Sec. 6.3).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from geosync_propagator.core.elements import ElementError
from geosync_propagator.core.timescales import Epoch

from .fit_setup import CONSIDERED_CR, FitSetup, fit_space
from .measurements import ARCSEC
from .optimiser import (
    STATUS_BAD_COVARIANCE,
    STATUS_MAX_ITERATIONS,
    STATUS_NAMES,
    STATUS_OK,
    STATUS_SINGULAR,
    Evaluation,
    Optimiser,
)
from .residuals import FLAG_OK, weighted_rms
from .stm import map_covariance

__all__ = ["ASYMMETRY_FACTOR", "FitResult", "assemble_result", "covariance_defect",
           "judge_covariance"]  # fmt: skip

ASYMMETRY_FACTOR = 8.0  # covariance_defect: allowed asymmetry, in units of n eps kappa(C)


@dataclass
class FitResult:
    """Outcome of :func:`fit_batch` (states at ``epoch``; covariances 6x6, SI units).

    ``residuals`` (N, 2) are observed minus computed at the reported state (rad, first angle
    wrapped), ``flags`` (N,) ``residuals.FLAG_*``; ``biases`` (n_sites, 2) rad. The
    solve-for parameters after the state are ``parameter_names`` / ``parameters`` /
    ``parameter_sigmas`` (units: rad, s, 1), ``parameter_correlation`` (n_extra, 6) their
    correlation with the state (fit space) and ``covariance_full`` the covariance of all.
    With ``consider_cr`` every covariance includes the considered C_r uncertainty.
    ``rms_rad`` is the plain RMS of the used angles, ``weighted_rms`` the RMS of residuals
    over sigmas. ``condition_number`` is that of the Jacobi-scaled normal matrix (the
    unscaled one mixes units). ``history`` lists the weighted RMS of every evaluation.
    """

    status: int
    message: str
    method: str
    epoch: Epoch
    state: NDArray[np.float64]
    cartesian: NDArray[np.float64]
    hybrid: NDArray[np.float64]
    covariance: NDArray[np.float64]
    covariance_cartesian: NDArray[np.float64]
    covariance_hybrid: NDArray[np.float64]
    residuals: NDArray[np.float64]
    flags: NDArray[np.int8]
    biases: NDArray[np.float64]
    iterations: int
    rms_rad: float
    weighted_rms: float
    condition_number: float
    fit_seconds: float
    history: list[float] = field(default_factory=list)
    parameter_names: list[str] = field(default_factory=list)
    parameters: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    parameter_sigmas: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    parameter_correlation: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 6)))
    covariance_full: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 0)))
    time_bias_labels: list[str] = field(default_factory=list)

    def parameter(self, name: str) -> tuple[float, float]:
        """Value and 1-sigma of the solve-for parameter ``name`` (``parameter_names``).

        Raises
        ------
        KeyError
            If ``name`` was not solved for.

        """
        if name not in self.parameter_names:
            raise KeyError(f"{name!r} not solved for; solved: {self.parameter_names}")
        k = self.parameter_names.index(name)
        return float(self.parameters[k]), float(self.parameter_sigmas[k])

    @property
    def time_biases(self) -> dict[str, tuple[float, float]]:
        """Time-tag bias ``t_tag - t_true`` and its 1-sigma per track or site label, s."""
        return {label: self.parameter(f"time_bias[{label}]") for label in self.time_bias_labels}

    @property
    def converged(self) -> bool:
        """True only for ``STATUS_OK``."""
        return self.status == STATUS_OK

    @property
    def status_name(self) -> str:
        """``"OK"``, ``"MAX_ITERATIONS"``, ... ."""
        return STATUS_NAMES[self.status]

    @property
    def rms_arcsec(self) -> float:
        """``rms_rad`` in arcseconds."""
        return self.rms_rad / ARCSEC

    @property
    def observations_used(self) -> int:
        """Number of observations with ``FLAG_OK``."""
        return int(np.sum(self.flags == FLAG_OK))

    @property
    def observations_rejected(self) -> int:
        """Number of edited observations."""
        return int(np.sum(self.flags != FLAG_OK))



def covariance_defect(covariance: ArrayLike) -> str:
    """Why ``covariance`` (6, 6) cannot be a converged fit's; ``""`` when it can.

    Checked in order: finite; positive variances; not numerically singular; symmetric;
    positive definite (Cholesky). Symmetry and definiteness are judged on the correlation
    form ``C = D^-1 P D^-1`` (``D = sqrt(diag P)``), whose entries are O(1) whatever the
    units. A covariance is the float64 inverse of a symmetric matrix (or ``J P J^T`` of
    one): its entries carry a relative error up to about ``n eps kappa(C)`` (normwise
    forward error of a computed inverse, Higham, *Accuracy and Stability of Numerical
    Algorithms*, 2nd ed., Sec. 14.1), so its two triangles may differ by twice that; the
    bound allowed is ``ASYMMETRY_FACTOR n eps kappa(C)`` (a factor 4 over it). A matrix with
    ``kappa(C) >= 1 / (n eps)`` has no significant digit in its smallest direction.
    """
    p = np.asarray(covariance, dtype=np.float64)
    if p.shape != (6, 6):
        return f"covariance has shape {p.shape}, not (6, 6)"
    if not np.all(np.isfinite(p)):
        return "covariance is not finite"
    variances = np.diag(p)
    if not np.all(variances > 0.0):
        return f"covariance has non-positive variances {variances.tolist()}"
    d = np.sqrt(variances)
    c = p / np.outer(d, d)
    n, eps = p.shape[0], float(np.finfo(np.float64).eps)
    kappa = float(np.linalg.cond(0.5 * (c + c.T)))
    if not kappa < 1.0 / (n * eps):
        return f"covariance is numerically singular (correlation condition number {kappa:.3g})"
    asymmetry = float(np.max(np.abs(c - c.T)))
    bound = ASYMMETRY_FACTOR * n * eps * kappa
    if not asymmetry <= bound:
        return f"covariance is not symmetric (correlation asymmetry {asymmetry:.3g} > {bound:.3g})"
    try:
        np.linalg.cholesky(c)
    except np.linalg.LinAlgError:
        return "covariance is not positive definite"
    return ""


def judge_covariance(result: FitResult) -> FitResult:
    """Return ``result``, made BAD_COVARIANCE if it converged with a defective covariance.

    Both spaces are checked (:func:`covariance_defect`); any other status is returned as is.
    """
    if result.status != STATUS_OK:
        return result
    for name, covariance in (("Cartesian", result.covariance_cartesian),
                             ("hybrid", result.covariance_hybrid)):  # fmt: skip
        defect = covariance_defect(covariance)
        if defect:
            return replace(result, status=STATUS_BAD_COVARIANCE,
                           message=f"{result.message}, but the {name} {defect}")  # fmt: skip
    return result



def _scaled_inverse(normal: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
    """Return the Jacobi-scaled normal matrix and the covariance of all parameters (or NaN)."""
    scale = np.sqrt(np.abs(np.diag(normal)))
    with np.errstate(divide="ignore", invalid="ignore"):
        scaled = normal / np.outer(scale, scale)
        try:
            full = np.linalg.inv(scaled) / np.outer(scale, scale)
        except np.linalg.LinAlgError:
            full = np.full(normal.shape, np.nan)
    return scaled, full


def _with_consider(setup: FitSetup, ev: Evaluation, used: NDArray[np.bool_],
                   full: NDArray[np.float64]) -> tuple[NDArray[np.float64], list[str], NDArray]:
    """Covariance, names and values of the parameters after the state, consider C_r added.

    Consider C_r (module docstring): S = -P H^T W H_c, P_c = P + S sigma_c^2 S^T; C_r is
    appended (value force.cr, variance sigma_c^2, cross-covariance S sigma_c^2) so that
    mapping the covariance in time carries it (``batch.predict_fit``).
    """
    layout = setup.layout
    names, values = list(layout.names), ev.params[6:].copy()
    if ev.consider is None:
        return full, names, values
    a = ev.design[used].reshape(-1, layout.size)
    sens = -full @ (a.T @ ev.consider[used].reshape(-1))
    var_c = setup.settings.cr_sigma**2
    full = np.block([[full + var_c * np.outer(sens, sens), var_c * sens[:, None]],
                     [var_c * sens[None, :], np.array([[var_c]])]])  # fmt: skip
    return full, [*names, CONSIDERED_CR], np.append(values, layout.cr_apriori)


def _in_both_spaces(setup: FitSetup, y: NDArray[np.float64], cov: NDArray[np.float64]
                    ) -> tuple[NDArray[np.float64], ...]:  # fmt: skip
    """GCRF state, hybrid elements, and the covariance in Cartesian and hybrid coordinates."""
    space, t0 = setup.space, setup.t0
    hybrid = fit_space("hybrid", setup.force)
    x = space.to_cartesian(t0, y)
    try:
        y_h = hybrid.from_cartesian(t0, x)
    except ElementError:  # a diverged Cartesian iterate may be hyperbolic: no hybrid set
        y_h = np.full(6, np.nan)
    cov_cart = map_covariance(space.cartesian_jacobian(t0, y), cov)
    if space.name == "hybrid":
        cov_hyb = cov
    elif np.all(np.isfinite(y_h)):
        cov_hyb = map_covariance(hybrid.state_jacobian(t0, x), cov_cart)
    else:
        cov_hyb = np.full((6, 6), np.nan)
    return x, y_h, cov_cart, cov_hyb


def assemble_result(setup: FitSetup, opt: Optimiser, started: float) -> FitResult:
    """Build the :class:`FitResult` of a finished optimiser (``started``: perf_counter s)."""
    ev, layout, status, message = opt.current, setup.layout, opt.status, opt.message
    used = opt.flags == FLAG_OK
    scaled, full = _scaled_inverse(opt.normal)
    full, names, values = _with_consider(setup, ev, used, full)
    cov = full[:6, :6]
    if not np.all(np.isfinite(cov)) and status in (STATUS_OK, STATUS_MAX_ITERATIONS):
        status, message = STATUS_SINGULAR, f"normal matrix cannot be inverted ({message})"
    y = ev.params[:6]
    x, y_h, cov_cart, cov_hyb = _in_both_spaces(setup, y, cov)
    raw_used = ev.raw[used]
    rms = float(np.sqrt(np.mean(raw_used**2))) if raw_used.size else math.nan
    biases = (ev.params[layout.angle_bias].reshape(layout.n_sites, 2)
              if setup.settings.solve_biases else np.zeros((layout.n_sites, 2)))  # fmt: skip
    sig = np.sqrt(np.abs(np.diag(full)))
    with np.errstate(divide="ignore", invalid="ignore"):
        correlation = full[6:, :6] / np.outer(sig[6:], sig[:6])
    cond = opt.condition_number
    if math.isnan(cond):
        with np.errstate(divide="ignore", invalid="ignore"):
            cond = float(np.linalg.cond(scaled))
    return judge_covariance(FitResult(
        status=status, message=message, method=setup.space.name, epoch=setup.epoch,
        state=y.copy(), cartesian=x, hybrid=y_h, covariance=cov, covariance_cartesian=cov_cart,
        covariance_hybrid=cov_hyb, residuals=ev.raw, flags=opt.flags, biases=biases,
        iterations=opt.iterations, rms_rad=rms, weighted_rms=weighted_rms(ev.normalised, used),
        condition_number=cond, fit_seconds=time.perf_counter() - started,
        history=opt.history, parameter_names=names, parameters=values,
        parameter_sigmas=sig[6:].copy(), parameter_correlation=correlation,
        covariance_full=full, time_bias_labels=list(layout.time_bias_labels),
    ))
