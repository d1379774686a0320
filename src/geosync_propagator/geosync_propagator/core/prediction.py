"""Ephemeris prediction from an orbit estimate: states, covariances and site angles.

What the propagator node serves, without ROS: given an estimated GCRF state (and optionally
its covariance) at an epoch, predict the state at other epochs with the full force model and
a chosen state space, map the covariance with the finite-difference state transition matrix
(``ephemeris.transition_matrices``), and predict the observed azimuth/elevation for a site
with the same light-time model the estimator fits (``observation.predict_azel``), with
1-sigma angles mapped from the covariance; optionally also the topocentric right ascension /
declination in a frame (GCRF or EME2000) with a reduction (``observation.predict_radec``),
with their 1-sigmas mapped the same way.

Angle sigmas: ``sigma = sqrt(diag(H P H^T))`` with ``P`` the mapped GCRF covariance at the
point (reception epoch ``t``) and ``H = d(azimuth, elevation) / d x(t)`` (rad per m, rad per
m/s): the partials of ``observation.ObservationGeometry.predict`` itself (light time
included) by central differences; ``FD_ANGLE_STEP`` states the steps and their error. The
azimuth sigma is of the angle itself (not ``azimuth * cos(elevation)``), as
``EphemerisPoint.msg`` says. RA/Dec: the same with ``H = d(RA, Dec) / d x(t)`` of
``ObservationGeometry.predict_radec`` (the same steps: the RA/Dec partials are also of size
1/rho, so ``FD_ANGLE_STEP``'s error bound holds for them), RA's sigma of the angle itself.

Thread safety: one :class:`Predictor` may serve several threads at once (the node's
re-entrant service). ``forces.ForceModel`` memoises environments in a dict that is not safe
for concurrent use, so every thread keeps its own force model (``threading.local``);
serialising the predictions with a lock instead would make a short request wait behind a
long one. The shared read-only data (EGM96 coefficients, DE421 series, the EOP table) are
loaded while the predictor is built, in the constructing thread.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .constants import TWO_PI
from .dynamics import SiderealClock, make_model
from .ephemeris import (
    HermiteTrajectory,
    propagate_covariance,
    propagate_states,
    transition_matrices,
)
from .forces import DEFAULT_AREA, DEFAULT_CR, DEFAULT_FORCES, DEFAULT_MASS, ForceModel
from .frames import greenwich_sidereal_angle
from .observation import (
    AzElPrediction,
    Frame,
    ObservationGeometry,
    RaDecPrediction,
    Site,
    StateProvider,
)
from .reductions import Reduction
from .timescales import Epoch

#: The reduction of an angle pair that names none (a message's ``reduction`` ""): az/el as
#: the paper models them (light time, no aberration); RA/Dec star-referenced (a plate solved
#: against a star catalogue).
DEFAULT_REDUCTIONS: dict[str, Reduction] = {"AZEL": "geometric", "RADEC": "astrometric"}
#: ``header.frame_id`` of RA/Dec in the messages -> its frame (``observation.FRAMES``).
RADEC_FRAME_IDS: dict[str, Frame] = {"gcrf": "GCRF", "eme2000": "EME2000"}

# Central-difference steps of the GCRF state at a point for d(az, el)/dx: 1 km, 10 km/s.
# Error of a partial relative to its size |f'| ~ 1/rho (rho >= 3.58e7 m, GEO seen from the
# ground): round-off eps_f * rho / h plus truncation h^2 |f'''| / 6 ~ h^2 / (3 rho^2), with
# eps_f ~ 1e-13 rad the noise of a predicted angle (the light-time stop at 1 ns leaves
# 3.1 km/s * 1 ns = 3.1e-6 m over rho; atan2 round-off 2 pi eps = 1.4e-15 rad). Position,
# h = 1 km: 3.6e-9 + 2.6e-10. The angles see the velocity only through the light-time shift
# r(t - tau) ~ r - tau v (tau ~ 0.119 s): a displacement tau * h = 1.2 km for h = 10 km/s,
# 3.0e-9 + 3.7e-10. The shifted state x(t + o) ~ x(t) + (dr + o dv, dv) used for the
# perturbed trajectory omits o^2/2 * (gravity gradient, <= 2 mu / r^3 = 1.1e-8 s^-2), 1e-10
# relative for |o| <= 0.14 s. All far below any use of a 1-sigma.
FD_ANGLE_STEP = np.array([1e3, 1e3, 1e3, 1e4, 1e4, 1e4])

# Covariance acceptance, on the unit-free correlation matrix R = D^-1 P D^-1: a covariance
# formed by two products of 6x6 float64 matrices carries <= 6 eps per product in each entry
# of R (Higham, Accuracy and Stability of Numerical Algorithms, eq. 3.5), so
# |R - R^T| <= 2 * 6 eps, and eigvalsh returns eigenvalues within 6 times that (backward
# error n |dR|). Beyond these it is not a covariance.
COVARIANCE_SYMMETRY_TOL = 2 * 6 * float(np.finfo(np.float64).eps)
COVARIANCE_EIGEN_TOL = 6 * COVARIANCE_SYMMETRY_TOL


class CovarianceError(ValueError):
    """Not a 6x6 symmetric positive semi-definite covariance; ``value`` is what failed."""

    def __init__(self, message: str, value: object) -> None:
        super().__init__(f"{message}: {value!r}")
        self.value = value


def checked_covariance(
    values: Sequence[float] | NDArray[np.float64],
) -> NDArray[np.float64] | None:
    """Return 36 row-major values of a GCRF covariance as (6, 6); None if all zero (unknown).

    Units m^2, m^2/s, m^2/s^2 (``OrbitEstimate.covariance_cartesian``).

    Raises
    ------
    CovarianceError
        If it is not 36 finite values, has a non-positive variance, or is not symmetric
        positive semi-definite within round-off (``COVARIANCE_*_TOL``).

    """
    p = np.asarray(values, dtype=np.float64).reshape(-1)
    if p.size != 36 or not np.all(np.isfinite(p)):
        raise CovarianceError("covariance must be 36 finite values", p.size)
    p = p.reshape(6, 6)
    if not np.any(p):
        return None
    variances = np.diag(p)
    if not np.all(variances > 0.0):
        raise CovarianceError("covariance has a non-positive variance", variances.tolist())
    scale = np.sqrt(variances)
    r = p / np.outer(scale, scale)
    asymmetry = float(np.max(np.abs(r - r.T)))
    if asymmetry > COVARIANCE_SYMMETRY_TOL:
        raise CovarianceError("covariance is not symmetric (largest correlation asymmetry)",
                              asymmetry)  # fmt: skip
    smallest = float(np.linalg.eigvalsh(0.5 * (r + r.T))[0])
    if smallest < -COVARIANCE_EIGEN_TOL:
        raise CovarianceError(
            "covariance is not positive semi-definite (smallest correlation eigenvalue)",
            smallest)  # fmt: skip
    return p


def propagation_span(orbit_epoch: Epoch, start: Epoch, stop: Epoch) -> float:
    """s, the time a prediction of ``[start, stop]`` from ``orbit_epoch`` integrates over.

    From the earlier of ``orbit_epoch`` and ``start`` to the later of ``orbit_epoch`` and
    ``stop`` (``start <= stop``): what the cost of a request grows with (points one year
    away cost a year of integration).
    """
    return max(stop - orbit_epoch, 0.0) - min(start - orbit_epoch, 0.0)


def point_count(span_s: float, step_s: float) -> int:
    """Points ``start + k step`` (k = 0, 1, ...) at or before ``stop``, ``span_s = stop - start``.

    A span of exactly k steps gives k + 1 points although the epoch difference errs by up
    to 4 eps days = 8e-11 s (two-part Julian dates): half a nanosecond, half the resolution
    of a stamp, is added before flooring, which settles it either way.
    """
    return int((span_s + 0.5e-9) // step_s) + 1


@dataclass(frozen=True)
class OrbitState:
    """An orbit at an epoch: GCRF state (m, m/s) and optional 6x6 covariance (m^2 ...).

    ``cr_area_to_mass`` (m^2/kg, > 0) is the object's own SRP ``C_r A / m`` (e.g. fitted by
    the estimator); None: the predictor's configured ``cr * area / mass``. Cannonball SRP
    depends on the product alone, so a prediction uses ``cr = cr_area_to_mass * mass /
    area`` with the configured mass and area.
    """

    epoch: Epoch
    state: NDArray[np.float64]
    covariance: NDArray[np.float64] | None = None
    cr_area_to_mass: float | None = None

    def __post_init__(self) -> None:
        value = self.cr_area_to_mass
        if value is not None and not (math.isfinite(value) and value > 0.0):
            raise ValueError(f"cr_area_to_mass must be finite and > 0 m^2/kg: {value!r}")

    def cr_for(self, mass: float, area: float, cr: float) -> float:
        """Return the C_r that gives this orbit's ``C_r A / m`` with ``mass`` (kg), ``area`` (m^2).

        ``cr`` (the configured one) when the orbit carries none.
        """
        return cr if self.cr_area_to_mass is None else self.cr_area_to_mass * mass / area


@dataclass(frozen=True)
class Prediction:
    """What :meth:`Predictor.predict` returns.

    Attributes
    ----------
    epochs : list of N Epoch
        The requested epochs.
    states : ndarray (N, 6)
        GCRF position (m) and velocity (m/s).
    covariances : ndarray (N, 6, 6) or None
        Mapped GCRF covariances (m^2, m^2/s, m^2/s^2), None without an input covariance.
    angles : AzElPrediction or None
        Observed azimuth/elevation/range at the site (light time), None without a site.
    angle_sigmas : ndarray (N, 2) or None
        1-sigma of (azimuth, elevation), rad, None without a site or a covariance.
    radec : RaDecPrediction or None
        Topocentric right ascension / declination at the site, None unless requested.
    radec_sigmas : ndarray (N, 2) or None
        1-sigma of (right ascension, declination), rad, None without RA/Dec or a covariance.

    """

    epochs: list[Epoch]
    states: NDArray[np.float64]
    covariances: NDArray[np.float64] | None
    angles: AzElPrediction | None
    angle_sigmas: NDArray[np.float64] | None = None
    radec: RaDecPrediction | None = None
    radec_sigmas: NDArray[np.float64] | None = None


@dataclass(frozen=True)
class PredictorConfig:
    """Dynamics of the predictions.

    Attributes
    ----------
    forces : str
        Force-model spelling of ``ForceModel.from_spec`` (e.g. ``twobody,gravity4x4,sun``).
    mass, area, cr : float
        Spacecraft mass (kg), SRP area (m^2), reflectivity C_r, for ``srp``.
    model : str
        State space integrated (``dynamics.MODEL_NAMES``), default the paper's hybrid set.
    step : float
        Fixed RK5 step, s. 600 s suits the hybrid set (2-day error vs the DOP853 reference
        5e-6 m, bench/bench_propagation.py); the Cartesian model needs 60-75 s for that.

    """

    forces: str = DEFAULT_FORCES
    mass: float = DEFAULT_MASS
    area: float = DEFAULT_AREA
    cr: float = DEFAULT_CR
    model: str = "hybrid"
    step: float = 600.0


def angle_difference(difference: NDArray[np.float64]) -> NDArray[np.float64]:
    """Angle differences (rad) reduced to (-pi, pi] (azimuths across 0 / 2 pi)."""
    return math.pi - np.mod(math.pi - np.asarray(difference, dtype=np.float64), TWO_PI)


def angle_partials(
    predict_angles: Callable[[StateProvider], NDArray[np.float64]], trajectory_s,
    t: NDArray[np.float64],
) -> NDArray[np.float64]:
    """``d(angle_1, angle_2) / d x(t_k)`` (N, 2, 6), rad per m and per m/s, light time in.

    Parameters
    ----------
    predict_angles : callable
        ``predict_angles(state_provider)`` -> (N, 2) angles at the N reception epochs
        (azimuth/elevation or RA/Dec; the first is taken modulo 2 pi), e.g. a bound
        ``ObservationGeometry`` prediction.
    trajectory_s : callable
        GCRF states (N, 6) at times in s since the orbit epoch (``HermiteTrajectory``).
    t : ndarray (N,)
        s since the orbit epoch of each reception epoch.

    """
    partials = np.empty((t.size, 2, 6))
    for j, h in enumerate(FD_ANGLE_STEP):
        sides = []
        for sign in (1.0, -1.0):
            delta = np.zeros(6)
            delta[j] = sign * h

            def provider(_epochs, offsets, delta=delta):
                shift = np.tile(delta, (offsets.size, 1))
                shift[:, :3] += offsets[:, None] * delta[3:]  # x(t + o) ~ x(t) + (o dv, 0)
                return trajectory_s(t + offsets) + shift

            sides.append(predict_angles(provider))
        plus, minus = sides
        partials[:, 0, j] = angle_difference(plus[:, 0] - minus[:, 0]) / (2.0 * h)
        partials[:, 1, j] = (plus[:, 1] - minus[:, 1]) / (2.0 * h)
    return partials


def _mapped_sigmas(h: NDArray[np.float64], covariances: NDArray[np.float64]
                   ) -> NDArray[np.float64]:
    """``sqrt(diag(H P H^T))`` (N, 2) for partials ``h`` (N, 2, 6) and covariances (N, 6, 6)."""
    variances = np.einsum("nai,nij,naj->na", h, covariances, h)
    return np.sqrt(np.maximum(variances, 0.0))  # >= -eps * scale by round-off


class Predictor:
    """Predicts ephemerides; each thread keeps its latest force model (reference epoch, C_r).

    An orbit's own ``cr_area_to_mass`` replaces the configured SRP product
    (:meth:`OrbitState.cr_for`).
    """

    def __init__(self, config: PredictorConfig) -> None:
        self.config = config
        self._local = threading.local()
        # validate the configuration now (and load the shared read-only data in this thread)
        epoch = Epoch.from_utc_iso("2005-07-02T00:00:00Z")
        _, force = self._setup(epoch)
        force.acceleration(0.0, np.array([4.2164e7, 0.0, 0.0]), np.array([0.0, 3074.7, 0.0]))
        self._local = threading.local()

    def _setup(self, epoch0: Epoch, cr: float | None = None):
        """Return the model and this thread's force model at ``epoch0`` with C_r ``cr``."""
        cfg = self.config
        cr = cfg.cr if cr is None else cr
        key = (*epoch0.tt_jd(), cr)
        memo: dict[tuple[float, float, float], ForceModel] = getattr(self._local, "forces", {})
        force = memo.get(key)
        if force is None:
            force = ForceModel.from_spec(epoch0, cfg.forces, mass=cfg.mass, area=cfg.area,
                                         cr=cr, cache_size=500_000)  # fmt: skip
            self._local.forces = {key: force}  # this thread's latest reference epoch only
        clock = SiderealClock(greenwich_sidereal_angle(epoch0, eop_policy="raise"))
        return make_model(self.config.model, clock, force.mu), force

    def predict(
        self, orbit: OrbitState, epochs: Sequence[Epoch], site: Site | None = None,
        radec: tuple[Reduction, Frame] | None = None,
    ) -> Prediction:
        """Predict ``orbit`` at ``epochs`` (any order, either side of ``orbit.epoch``).

        ``site`` adds the observed az/el; ``radec`` = ``(reduction, frame)`` adds the
        topocentric RA/Dec at ``site`` too (``observation.predict_radec``; needs a site).
        """
        if radec is not None and site is None:
            raise ValueError("RA/Dec predictions need a site")
        epochs = list(epochs)
        cfg = self.config
        model, force = self._setup(orbit.epoch, orbit.cr_for(cfg.mass, cfg.area, cfg.cr))
        step = self.config.step
        t = np.array([e - orbit.epoch for e in epochs])
        covariances = None
        if orbit.covariance is None:
            states = propagate_states(model, force, orbit.state, t, step=step)
        else:
            states, phi = transition_matrices(model, force, orbit.state, t, step=step)
            covariances = propagate_covariance(phi, orbit.covariance)
        angles = sigmas = radec_angles = radec_sigmas = None
        if site is not None:
            # one propagation serves every light-time iteration (tau < 0.2 s at GEO)
            trajectory = HermiteTrajectory(model, force, orbit.state, float(t.min()) - 1.0,
                                           float(t.max()), step=step)  # fmt: skip
            geometry = ObservationGeometry(site, epochs)

            def azel(provider: StateProvider) -> NDArray[np.float64]:
                prediction = geometry.predict(provider)
                return np.stack([prediction.azimuth, prediction.elevation], axis=1)

            angles = geometry.predict(lambda _epochs, offsets: trajectory(t + offsets))
            if covariances is not None:
                sigmas = _mapped_sigmas(angle_partials(azel, trajectory, t), covariances)
            if radec is not None:
                reduction, frame = radec

                def radec_values(provider: StateProvider) -> NDArray[np.float64]:
                    return geometry.predict_radec(provider, reduction, frame).values()

                radec_angles = geometry.predict_radec(
                    lambda _epochs, offsets: trajectory(t + offsets), reduction, frame)
                if covariances is not None:
                    radec_sigmas = _mapped_sigmas(
                        angle_partials(radec_values, trajectory, t), covariances)
        return Prediction(epochs, states, covariances, angles, sigmas, radec_angles,
                          radec_sigmas)
