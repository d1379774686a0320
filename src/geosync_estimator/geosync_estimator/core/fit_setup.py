"""One batch-fit problem prepared for evaluation: settings, parameter layout, measurements.

The measurement side of the batch estimator (Orekit's estimated measurements and
propagator builder): :class:`FitSetup` holds a problem's validated inputs, its state space
(``fit_space``), the layout of the solve-for parameters after the state (:class:`Layout`)
and its a priori information, and turns a trajectory's predictions into an
``optimiser.Evaluation``::

    H_k = d(angles)/d(r_transmit) . d(r)/d(y)(t_k - tau_k) . Phi(t_k - tau_k, t0)

plus the columns of the solve-fors (``batch`` module docstring: angle biases, time-tag
biases, C_r by a forward difference with ``CR_STEP``). Residuals are observed minus computed
with the first angle wrapped to (-pi, pi], normalised by the sigmas.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from geosync_propagator.core.dynamics import SiderealClock
from geosync_propagator.core.elements import ElementError
from geosync_propagator.core.frames import greenwich_sidereal_angle
from geosync_propagator.core.timescales import Epoch

from .measurements import MeasurementModel, ModelPrediction, Observations
from .optimiser import STATUS_INSUFFICIENT_DATA, Evaluation
from .residuals import residuals
from .state_space import StateSpace, make_space
from .stm import STM_KINDS, SrpScaledForce, Trajectory, propagate_trajectory

__all__ = [
    "CONSIDERED_CR",
    "CR_STEP",
    "MIN_OBSERVATIONS",
    "BatchSettings",
    "EstimationError",
    "FitSetup",
    "InsufficientDataError",
    "Layout",
    "check_observations",
    "fit_space",
    "with_cr",
]

MIN_OBSERVATIONS = 4  # 8 angles for 6 (+ biases) parameters, with margin
CR_STEP = 1e-3  # dC_r of the forward-difference C_r partial (module docstring)
CONSIDERED_CR = "cr (considered)"  # FitResult.parameter_names entry of a consider C_r
TIME_BIAS_MODES = (None, "track", "site")
MIN_SPAN_S = 60.0  # s, observations closer together than this are "one instant"


class EstimationError(ValueError):
    """Bad estimator input; ``value`` is the offending value, ``status`` a status code.

    ``reason`` is the message without the value. Pickles with its type and attributes (a
    worker process sends it back as it is).
    """

    status = STATUS_INSUFFICIENT_DATA

    def __init__(self, message: str, value: object) -> None:
        super().__init__(f"{message}: {value!r}")
        self.reason = message
        self.value = value

    def __reduce__(self) -> tuple[type, tuple[str, object], dict]:
        """Rebuild from the constructor's arguments (``Exception`` would pass the text)."""
        return type(self), (self.reason, self.value), self.__dict__


class InsufficientDataError(EstimationError):
    """Too few observations, or all at (nearly) one instant: the orbit is not observable."""


@dataclass(frozen=True)
class BatchSettings:
    """Options of :func:`fit_batch` (units in brackets).

    Attributes
    ----------
    stm : {"two-body", "full"}
        A matrix of the variational equation (``stm`` module).
    step : float or None
        Fixed RK5 step [s]. None (default): the state space's ``default_step``, 600 s for
        the hybrid set (its elements change slowly; 600 s stays within 4e-6 m of the
        reference over two days and the fit within 1 mm of the 60 s fit, tested) and
        60 s for Cartesian (the paper's step; Cartesian needs it).
    max_iterations : int
        Iteration limit (each iteration is one propagation).
    step_tol : float
        Convergence: last correction below this many formal sigmas.
    rms_rtol : float
        Convergence: relative change of the weighted RMS below this ...
    rms_floor : float
        ... or weighted RMS below this (noise-free data).
    divergence_factor : float
        DIVERGED when the weighted RMS exceeds this factor times the best one so far.
    levenberg_marquardt : bool
        Damp the normal matrix; reject steps that raise the cost.
    lm_initial, lm_max : float
        Initial and largest damping factor (relative to the normal matrix diagonal).
    k_sigma : float or None
        k-sigma editing threshold (None: no editing).
    edit_from_iteration : int
        First iteration at which residuals are edited.
    max_rejected_fraction : float
        Cap on the edited fraction.
    solve_biases : bool
        Estimate a constant (angle_1, angle_2) bias per site [rad].
    time_bias : {None, "track", "site"}
        Estimate a time-tag bias [s] per track (``Observations.tracks``) or per site.
    solve_cr : bool
        Estimate the SRP coefficient C_r (a priori: the force model's ``cr``).
    consider_cr : bool
        Treat C_r as a consider parameter (needs ``cr_sigma``; exclusive with
        ``solve_cr``).
    cr_sigma : float or None
        A priori 1-sigma of C_r [dimensionless]; None: no a priori information when
        solved.
    condition_limit : float
        SINGULAR when the scaled normal matrix's 2-norm condition number exceeds this.

    """

    stm: str = "two-body"
    step: float | None = None
    max_iterations: int = 25
    step_tol: float = 1e-3
    rms_rtol: float = 1e-4
    rms_floor: float = 1e-5
    divergence_factor: float = 1e3
    levenberg_marquardt: bool = False
    lm_initial: float = 1e-3
    lm_max: float = 1e8
    k_sigma: float | None = 3.0
    edit_from_iteration: int = 2
    max_rejected_fraction: float = 0.2
    solve_biases: bool = False
    time_bias: str | None = None
    solve_cr: bool = False
    consider_cr: bool = False
    cr_sigma: float | None = None
    condition_limit: float = 1e14

    def __post_init__(self) -> None:
        if self.stm not in STM_KINDS:
            raise EstimationError(f"stm must be one of {STM_KINDS}", self.stm)
        if self.step is not None and not self.step > 0.0:
            raise EstimationError("step must be positive", self.step)
        if self.max_iterations < 1:
            raise EstimationError("max_iterations must be >= 1", self.max_iterations)
        if not 0.0 <= self.max_rejected_fraction < 1.0:
            raise EstimationError("max_rejected_fraction must be in [0, 1)",
                                  self.max_rejected_fraction)
        if self.time_bias not in TIME_BIAS_MODES:
            raise EstimationError(f"time_bias must be one of {TIME_BIAS_MODES}",
                                  self.time_bias)  # fmt: skip
        if self.solve_cr and self.consider_cr:
            raise EstimationError("C_r is either solved or considered, not both", True)
        if self.cr_sigma is not None and not self.cr_sigma > 0.0:
            raise EstimationError("cr_sigma must be positive", self.cr_sigma)
        if self.consider_cr and self.cr_sigma is None:
            raise EstimationError("consider_cr needs cr_sigma", self.cr_sigma)



def _changed_cr(force, cr: float | None) -> float | None:
    """Return ``cr`` (dimensionless) if it changes ``force``'s dynamics, else None.

    It does when ``force`` has SRP and ``cr`` is another C_r than ``force.cr``; without SRP
    a force model's C_r changes nothing.
    """
    if cr is None or not getattr(force, "srp", False) or float(cr) == float(force.cr):
        return None
    return float(cr)


def with_cr(force, cr: float | None):
    """Return ``force`` with the SRP coefficient ``cr`` (None: ``force`` itself).

    ``stm.SrpScaledForce`` sharing ``force``'s memoised environment (``force`` itself when
    ``cr`` changes nothing: no SRP, or ``force.cr``): a force model of that C_r, to round-off.
    """
    own = _changed_cr(force, cr)
    return force if own is None else SrpScaledForce(force, own)


def fit_space(space_name: str, force) -> StateSpace:
    """Return the state space ``fit_batch`` solves in with ``force`` (clock: G at epoch0)."""
    clock = SiderealClock(greenwich_sidereal_angle(force.epoch0, eop_policy=force.eop_policy))
    return make_space(space_name, clock, force.mu)



@dataclass(frozen=True)
class Layout:
    """Where the solve-for parameters sit after the six state elements."""

    angle_bias: slice  # 2 per site: (angle_1, angle_2) biases, rad
    time_bias: slice  # one per track or site, s
    time_bias_index: NDArray[np.intp]  # (N,) which time bias each observation has
    time_bias_labels: tuple[str, ...]
    cr: int  # index of C_r (== size when not solved)
    size: int
    apriori: NDArray[np.float64]  # (size - 6,) a priori values (0; C_r: the model's C_r)
    names: tuple[str, ...]  # of the parameters after the state
    n_sites: int
    cr_apriori: float  # the model's C_r: ``cr``, else force.cr (NaN without SRP)

    @classmethod
    def of(cls, observations: Observations, settings: BatchSettings, force,
           cr: float | None = None) -> Layout:
        """Lay out the parameters of ``settings`` (C_r needs SRP in ``force``).

        ``cr``: the problem's own C_r (dimensionless; None: ``force.cr``), the a priori of a
        solved C_r and the value of a considered one.
        """
        sites = [s.name or str(k) for k, s in enumerate(observations.sites)]
        n_ab = 2 * len(sites) if settings.solve_biases else 0
        if settings.time_bias == "track":
            index, labels = observations.track_index, observations.tracks
        elif settings.time_bias == "site":
            index, labels = observations.site_index, tuple(sites)
        else:
            index, labels = np.zeros(len(observations), dtype=np.intp), ()
        start = 6 + n_ab
        cr_index = start + len(labels)
        srp = getattr(force, "srp", False)
        if (settings.solve_cr or settings.consider_cr) and not srp:
            raise EstimationError("C_r needs a force model with SRP", "srp=False")
        size = cr_index + (1 if settings.solve_cr else 0)
        apriori = np.zeros(size - 6)
        names = [f"{axis}_bias[{site}]" for site in (sites if n_ab else ())
                 for axis in ("angle_1", "angle_2")]  # fmt: skip
        names += [f"time_bias[{label}]" for label in labels]
        model_cr = (float(force.cr) if cr is None else float(cr)) if srp else math.nan
        if settings.solve_cr:
            apriori[cr_index - 6] = model_cr
            names.append("cr")
        return cls(slice(6, start), slice(start, cr_index), np.asarray(index, dtype=np.intp),
                   tuple(labels), cr_index, size, apriori, tuple(names), len(sites),
                   model_cr)  # fmt: skip


def check_observations(obs: Observations) -> None:
    """Refuse too few observations, or all at (nearly) one instant (InsufficientDataError)."""
    if len(obs) < MIN_OBSERVATIONS:
        raise InsufficientDataError(f"need at least {MIN_OBSERVATIONS} observations", len(obs))
    t = np.array([e - obs.epochs[0] for e in obs.epochs])
    span = float(t.max() - t.min())
    if span < MIN_SPAN_S:
        raise InsufficientDataError(
            f"observations span {span:.3g} s (< {MIN_SPAN_S} s): all from one instant", span
        )


@dataclass(frozen=True)
class FitSetup:
    """A fit problem's validated inputs and fixed parts (see :meth:`of`).

    Times ``t0`` (the estimate's epoch) and ``t_obs`` (N,) are SI seconds after
    ``force.epoch0``; ``params0`` the starting parameters (state in ``space``, then the
    solve-fors' a priori values), ``apriori`` / ``information`` the a priori parameters and
    their information matrix (zeros: none); ``observed`` / ``sigma`` (N, 2) rad.
    ``own_cr`` is the problem's own C_r (dimensionless) when it differs from ``force.cr``
    and ``force`` has SRP: the trajectories then use ``stm.SrpScaledForce(force, own_cr)``,
    the fit is ``batch.fit_batch``'s with a force model of that C_r; None: ``force``'s.
    """

    observations: Observations
    settings: BatchSettings
    force: object
    epoch: Epoch
    space: StateSpace
    layout: Layout
    step: float
    t0: float
    t_obs: NDArray[np.float64]
    x_start: NDArray[np.float64]
    params0: NDArray[np.float64]
    apriori: NDArray[np.float64]
    information: NDArray[np.float64]
    observed: NDArray[np.float64]
    sigma: NDArray[np.float64]
    own_cr: float | None = None

    @classmethod
    def of(
        cls,
        observations: Observations,
        space_name: str,
        force,
        epoch: Epoch,
        initial_cartesian: ArrayLike,
        settings: BatchSettings | None = None,
        apriori_covariance: ArrayLike | None = None,
        apriori_cartesian: ArrayLike | None = None,
        cr: float | None = None,
    ) -> FitSetup:
        """Validate and prepare the inputs of ``batch.fit_batch`` (same meaning, same errors).

        ``cr`` is the problem's own SRP coefficient (dimensionless; None: ``force.cr``): the
        fit is ``fit_batch``'s with ``force`` of that C_r (its propagation, and the a priori
        and start of a solved C_r, the value of a considered one). Without SRP in ``force``
        it changes nothing, as the C_r of such a force model does not.

        Raises
        ------
        InsufficientDataError
            Fewer than ``MIN_OBSERVATIONS`` observations or all at one instant.
        EstimationError
            Non-finite or non-elliptic starting or a priori state, bad a priori covariance,
            C_r without SRP, a ``cr`` not finite and positive.

        """
        settings = settings or BatchSettings()
        check_observations(observations)
        x_start = np.asarray(initial_cartesian, dtype=np.float64)
        if x_start.shape != (6,) or not np.all(np.isfinite(x_start)):
            raise EstimationError("initial state must be 6 finite numbers", x_start)
        space = fit_space(space_name, force)
        step = settings.step if settings.step is not None else space.default_step
        t0 = epoch - force.epoch0
        t_obs = np.array([e - force.epoch0 for e in observations.epochs])
        try:
            y_start = space.from_cartesian(t0, x_start)
        except ElementError as err:
            raise EstimationError("initial state outside the state space", x_start) from err
        if cr is not None and not (math.isfinite(cr) and cr > 0.0):
            raise EstimationError("C_r must be finite and positive", cr)
        own_cr = _changed_cr(force, cr)
        layout = Layout.of(observations, settings, force, own_cr)
        information = np.zeros((layout.size, layout.size))
        apriori = np.concatenate([y_start, layout.apriori])
        if apriori_covariance is not None:
            information[:6, :6] = _information(apriori_covariance)
            if apriori_cartesian is not None:
                x_ap = np.asarray(apriori_cartesian, dtype=np.float64)
                try:
                    apriori[:6] = space.from_cartesian(t0, x_ap)
                except ElementError as err:
                    raise EstimationError("a priori state outside the state space",
                                          x_ap) from err  # fmt: skip
        if settings.solve_cr and settings.cr_sigma is not None:
            information[layout.cr, layout.cr] = settings.cr_sigma**-2
        return cls(observations, settings, force, epoch, space, layout, step, t0, t_obs,
                   x_start, np.concatenate([y_start, layout.apriori]), apriori, information,
                   observations.values(), observations.sigmas(), own_cr)  # fmt: skip

    @property
    def span(self) -> tuple[float, float]:
        """``(t_lo, t_hi)``: the span a trajectory must cover (light time included), s."""
        return float(self.t_obs.min()) - 1.0, float(self.t_obs.max())

    def cr(self, params: NDArray[np.float64]) -> float | None:
        """Return the C_r ``params`` are propagated with; None: the force model's.

        The solved C_r of ``params``; not solved, the problem's own (:attr:`own_cr`).
        """
        return float(params[self.layout.cr]) if self.settings.solve_cr else self.own_cr

    def trajectory(self, params: NDArray[np.float64], cr: float | None, stm: str) -> Trajectory:
        """Propagate the state of ``params`` over :attr:`span` (C_r ``cr``; None: force's)."""
        force = self.force if cr is None else SrpScaledForce(self.force, cr)
        return propagate_trajectory(self.space, force, self.force.epoch0, params[:6],
                                    self.t0, *self.span, stm=stm, step=self.step)  # fmt: skip

    def evaluate(self, model: MeasurementModel, params: NDArray[np.float64]) -> Evaluation:
        """Propagate ``params`` and evaluate them with ``model`` (of these observations).

        Raises
        ------
        ElementError, ValueError
            If ``params`` leave the state space or the prediction fails.

        """
        cr = self.cr(params)
        traj = self.trajectory(params, cr, self.settings.stm)
        # The model's epochs are the observations': offsets from t_obs, computed once.
        pred = model.predict(lambda index, offsets: traj.state_at(self.t_obs[index] + offsets))
        t_tr = self.t_obs - pred.light_time
        d_r = None
        if self.settings.solve_cr or self.settings.consider_cr:
            cr_now = float(self.force.cr) if cr is None else cr
            shifted = self.trajectory(params, cr_now + CR_STEP, "two-body")
            d_r = (shifted.state_at(t_tr)[:, :3] - traj.state_at(t_tr)[:, :3]) / CR_STEP
        return self.evaluation(params, pred, traj.position_sensitivity_at(t_tr), d_r)

    def evaluation(self, params: NDArray[np.float64], pred: ModelPrediction,
                   sensitivity: NDArray[np.float64], d_r: NDArray[np.float64] | None = None
                   ) -> Evaluation:  # fmt: skip
        """Build the :class:`Evaluation` of ``params`` from a trajectory's predictions.

        Parameters
        ----------
        params : ndarray (n,)
            The evaluated parameters.
        pred : ModelPrediction
            The predictions of this problem's observations along their trajectory.
        sensitivity : ndarray (N, 3, 6)
            d(GCRF position at each transmit time)/d(state at t0).
        d_r : ndarray (N, 3), optional
            d(GCRF position at each transmit time)/d(C_r), m (needed with C_r solved or
            considered).

        """
        settings, layout = self.settings, self.layout
        n = len(self.observations)
        rows = np.arange(n)
        computed = pred.computed.copy()
        design = np.zeros((n, 2, layout.size))
        design[:, :, :6] = pred.wrt_position @ sensitivity
        if settings.solve_biases:
            column = layout.angle_bias.start + 2 * self.observations.site_index
            computed = computed + params[column[:, None] + np.arange(2)]
            for axis in (0, 1):
                design[rows, axis, column + axis] = 1.0
        if settings.time_bias is not None:
            column = layout.time_bias.start + layout.time_bias_index
            computed = computed - pred.rates * params[column][:, None]
            design[rows, :, column] = -pred.rates
        consider = None
        if d_r is not None:
            partial = np.einsum("nij,nj->ni", pred.wrt_position, d_r)
            if settings.solve_cr:
                design[:, :, layout.cr] = partial
            else:
                consider = partial / self.sigma
        raw = residuals(self.observed, computed)
        return Evaluation(params, raw / self.sigma, design / self.sigma[:, :, None], raw,
                          consider)  # fmt: skip


def _information(apriori_covariance: ArrayLike) -> NDArray[np.float64]:
    """Invert a finite positive definite (6, 6) a priori covariance, by Cholesky."""
    p_ap = np.asarray(apriori_covariance, dtype=np.float64)
    if p_ap.shape != (6, 6) or not np.all(np.isfinite(p_ap)):
        raise EstimationError("a priori covariance must be a finite 6x6", p_ap.shape)
    try:
        root_inv = np.linalg.inv(np.linalg.cholesky(p_ap))
    except np.linalg.LinAlgError as err:
        raise EstimationError("a priori covariance is not positive definite", p_ap) from err
    return root_inv.T @ root_inv
