"""Topocentric azimuth / elevation and right ascension / declination of a satellite.

One model serves the propagator's ephemeris service, the simulator and the estimator (the
estimator differentiates exactly this model, ``geosync_estimator.core.measurements``).

Model (the paper's Eqs. 12-14, with the light-time correction its Sec. IV.A mentions)::

    c tau = | r_sat(t - tau) - r_site(t) |                  (GCRS, solved by iteration)
    rho = r_sat(t - tau) - r_site(t),  los = R(rho)         (R: the reduction, below)
    rho_enu = E M(t) los                                    (M: GCRF -> ITRF at reception)
    azimuth = atan2(rho_E, rho_N) in [0, 2 pi),  elevation = atan2(rho_U, hypot(rho_E, rho_N))
    x = B los (B = I for GCRF, the IAU 2006 frame bias for EME2000)
    right ascension = atan2(x_2, x_1) in [0, 2 pi),  declination = atan2(x_3, hypot(x_1, x_2))

``t`` is the reception epoch, ``r_site(t) = M(t)^T r_site_itrf`` the site in GCRF at
reception, ``E`` the ITRF -> ENU rotation of the site's geodetic normal (``frames.enu_matrix``).
Azimuth runs from north toward east (Orekit/skyfield convention). The iteration
``tau_{k+1} = |r_sat(t - tau_k) - r_site(t)| / c`` contracts by ``|v_sat| / c`` (~1e-5 at
GEO) per step; it stops when the update is below ``light_time_tol`` (default 1 ns, i.e.
about 3 um of GEO motion), which takes three state evaluations from ``tau_0 = 0``.

Reductions ``R`` (derived in ``reductions``): "geometric" (the paper's, ``los = rho``; the
default of az/el), "astrometric" (star-referenced, ``rho - V_earth tau``; the default of
RA/Dec, what a plate solved against a star catalogue reports) and "apparent" (the
observer's total aberration applied once to the astrometric direction; what a mount's
az/el sees). ``aberration=True`` means "apparent".

Partial derivatives with respect to the satellite's GCRF position at the transmit epoch
``t - tau`` (:func:`radec_wrt_position`; the velocity there enters only through light
time, so the velocity partials vanish)::

    d ra/dx  = ( -x_2/d^2, x_1/d^2, 0 )
    d dec/dx = ( -x_1 x_3/(|x|^2 d), -x_2 x_3/(|x|^2 d), d/|x|^2 )
    dx/d los = B,   d los/d rho = reductions.reduction_jacobian
    d rho/d r_sat = L = I - v rho_hat^T / (c + rho_hat . v)      (light_time_jacobian)

with ``d = hypot(x_1, x_2)``. The same chain with ``d rho/dt = L (v_sat - v_site)`` gives the
angle rates a time-tag bias needs (:func:`radec_rates`).

Arrays: N observations, vectors ``(N, 3)``, states ``(N, 6)``, matrices ``(N, 3, 3)``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Literal, Protocol, get_args

import numpy as np
from numpy.typing import NDArray

from geosync_propagator.core.constants import TWO_PI

from .constants import SPEED_OF_LIGHT
from .frames import earth_rotation, enu_matrix, gcrf_to_eme2000_matrix, geodetic_to_itrf
from .reductions import (
    ObserverMotion,
    Reduction,
    check_reduction,
    reduce_line_of_sight,
    reduction_jacobian,
)
from .timescales import EopPolicy, Epoch, EpochArray

__all__ = [
    "ANGLE_TYPES",
    "FRAMES",
    "AngleType",
    "AzElPrediction",
    "Frame",
    "ObservationGeometry",
    "ObservationValueError",
    "RaDecPrediction",
    "Site",
    "StateProvider",
    "light_time_jacobian",
    "predict_azel",
    "predict_radec",
    "radec_rates",
    "radec_wrt_los",
    "radec_wrt_position",
]

Frame = Literal["GCRF", "EME2000"]
FRAMES: tuple[str, ...] = get_args(Frame)
#: What a pair of optical angles is: topocentric azimuth/elevation (site ENU, azimuth from
#: north toward east) or topocentric right ascension/declination (in a ``Frame``).
AngleType = Literal["AZEL", "RADEC"]
ANGLE_TYPES: tuple[str, ...] = get_args(AngleType)

LIGHT_TIME_TOL = 1e-9  # s, light-time iteration stops below this update (brief: < 1 us)
LIGHT_TIME_MAX_ITER = 10  # contraction ~1e-5 per step: 3 steps suffice at GEO


class ObservationValueError(ValueError):
    """Invalid site or observation input; ``value`` is the offending value."""

    def __init__(self, message: str, value: object) -> None:
        super().__init__(f"{message}: {value!r}")
        self.value = value


class StateProvider(Protocol):
    """GCRF states at shifted epochs: what :func:`predict_azel` needs of a trajectory."""

    def __call__(
        self, epochs: Sequence[Epoch], offsets_s: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """States (N, 6), GCRF m and m/s, at ``epochs[k] + offsets_s[k]`` (SI seconds)."""
        ...


@dataclass(frozen=True)
class Site:
    """A ground site on the WGS84 ellipsoid.

    Parameters
    ----------
    lat : float
        Geodetic latitude, rad, in [-pi/2, pi/2].
    lon : float
        Longitude, rad, east positive.
    h : float
        Ellipsoidal height, m.
    name : str
        Identifier (e.g. a ``SensorSite.site_id``).

    """

    lat: float
    lon: float
    h: float
    name: str = ""

    def __post_init__(self) -> None:
        values = (self.lat, self.lon, self.h)
        if not all(math.isfinite(v) for v in values):
            raise ObservationValueError("site coordinates must be finite", values)
        if abs(self.lat) > 0.5 * math.pi:
            raise ObservationValueError("latitude must be in [-pi/2, pi/2] rad", self.lat)
        if not -1.0e4 < self.h < 1.0e5:
            raise ObservationValueError("height must be in (-10 km, 100 km)", self.h)

    @classmethod
    def from_degrees(cls, lat_deg: float, lon_deg: float, h_m: float, name: str = "") -> Site:
        """Site from latitude and longitude in degrees (east positive) and height in m."""
        return cls(math.radians(lat_deg), math.radians(lon_deg), float(h_m), name)

    @property
    def itrf(self) -> NDArray[np.float64]:
        """ITRF position (3,), m (``frames.geodetic_to_itrf``)."""
        return geodetic_to_itrf(self.lat, self.lon, self.h)

    @property
    def enu(self) -> NDArray[np.float64]:
        """ITRF -> ENU rotation (3, 3) (``frames.enu_matrix``)."""
        return enu_matrix(self.lat, self.lon)


@dataclass(frozen=True)
class AzElPrediction:
    """Predicted observables and the geometry their partial derivatives need.

    Attributes
    ----------
    azimuth : ndarray (N,)
        rad in [0, 2 pi), from north toward east.
    elevation : ndarray (N,)
        rad in [-pi/2, pi/2].
    range : ndarray (N,)
        Geometric site-satellite distance ``c tau``, m.
    light_time : ndarray (N,)
        tau, s.
    rho_enu : ndarray (N, 3)
        Reduced line of sight used for the angles, ENU, m.
    gcrf_to_enu : ndarray (N, 3, 3)
        ``E M(t)``: GCRF -> site ENU at reception.
    state_transmit : ndarray (N, 6)
        GCRF satellite state at the transmit time ``t - tau``.
    iterations : int
        Light-time iterations performed (state evaluations).
    reduction : str
        The reduction applied (``reductions.REDUCTIONS``).

    """

    azimuth: NDArray[np.float64]
    elevation: NDArray[np.float64]
    range: NDArray[np.float64]
    light_time: NDArray[np.float64]
    rho_enu: NDArray[np.float64]
    gcrf_to_enu: NDArray[np.float64]
    state_transmit: NDArray[np.float64]
    iterations: int
    reduction: str = "geometric"


@dataclass(frozen=True)
class RaDecPrediction:
    """Predicted topocentric right ascension / declination and the geometry of the partials.

    Attributes
    ----------
    right_ascension : ndarray (N,)
        rad in [0, 2 pi), in ``frame``.
    declination : ndarray (N,)
        rad in [-pi/2, pi/2].
    range : ndarray (N,)
        Geometric site-satellite distance ``c tau``, m.
    light_time : ndarray (N,)
        tau, s (solved in the GCRS).
    rho : ndarray (N, 3)
        GCRS light-time vector ``r_sat(t - tau) - r_site(t)``, GCRF, m.
    line_of_sight : ndarray (N, 3)
        Reduced line of sight in ``frame``, m (``x`` of the module docstring).
    reduction_jacobian : ndarray (N, 3, 3)
        ``d los / d rho`` (GCRF).
    frame_matrix : ndarray (3, 3)
        GCRF -> ``frame`` rotation ``B``.
    state_transmit : ndarray (N, 6)
        GCRF satellite state at the transmit time ``t - tau``, m and m/s.
    site_velocity : ndarray (N, 3)
        GCRF velocity of the site at reception, m/s.
    reduction : str
        "geometric", "astrometric" or "apparent".
    frame : str
        "GCRF" or "EME2000".
    iterations : int
        Light-time iterations performed (state evaluations).

    """

    right_ascension: NDArray[np.float64]
    declination: NDArray[np.float64]
    range: NDArray[np.float64]
    light_time: NDArray[np.float64]
    rho: NDArray[np.float64]
    line_of_sight: NDArray[np.float64]
    reduction_jacobian: NDArray[np.float64]
    frame_matrix: NDArray[np.float64]
    state_transmit: NDArray[np.float64]
    site_velocity: NDArray[np.float64]
    reduction: str
    frame: str
    iterations: int

    def values(self) -> NDArray[np.float64]:
        """(right ascension, declination) stacked as (N, 2), rad."""
        return np.stack([self.right_ascension, self.declination], axis=1)


def _as_sites(site: Site | Sequence[Site], n: int) -> list[Site]:
    if isinstance(site, Site):
        return [site] * n
    sites = list(site)
    if len(sites) != n:
        raise ObservationValueError("need one site per epoch", (len(sites), n))
    return sites


class ObservationGeometry:
    """Epoch-dependent, state-independent part of the model for N observations.

    Built once (one vectorised GCRF -> ITRF rotation, time-scale and EOP pass over the
    DISTINCT epochs, through ``EpochArray``; observations sharing an epoch, e.g. many
    objects of one survey frame, share its rotation) and reused for every prediction over
    the same observations (every light-time step, every batch iteration).

    Parameters
    ----------
    site : Site or sequence of N Site
        Observing site(s).
    epochs : sequence of N Epoch
        Reception epochs.
    eop_policy : {"raise", "zero"}
        EOP behaviour outside the IERS table (``Epoch.eop``).

    """

    def __init__(
        self, site: Site | Sequence[Site], epochs: Sequence[Epoch], eop_policy: EopPolicy = "raise"
    ) -> None:
        self.epochs = list(epochs)
        n = len(self.epochs)
        if n == 0:
            raise ObservationValueError("no observation epochs", n)
        self.sites = _as_sites(site, n)
        # One vectorised pass (time scales, EOP, ERFA) over the distinct epochs: element by
        # element the arithmetic of the per-Epoch path, so the same bits (tested), each
        # epoch's factors then indexed per observation.
        self.epoch_array = EpochArray.of(self.epochs)
        tt = np.stack((self.epoch_array.tt1, self.epoch_array.tt2), axis=1)
        unique, where = np.unique(tt, axis=0, return_inverse=True)
        where = where.reshape(-1)
        rot = earth_rotation(EpochArray(unique[:, 0].copy(), unique[:, 1].copy()),
                             eop_policy=eop_policy)  # fmt: skip
        matrix, pom = rot.matrix[where], rot.pom[where]  # (N, 3, 3) GCRF -> ITRF, TIRS -> ITRF
        lookup = {s: k for k, s in enumerate(dict.fromkeys(self.sites))}
        index = np.array([lookup[s] for s in self.sites]) if len(lookup) > 1 else 0
        r_itrf = np.broadcast_to(np.array([s.itrf for s in lookup])[index], (n, 3))
        enu = np.broadcast_to(np.array([s.enu for s in lookup])[index], (n, 3, 3))
        self.gcrf_to_enu = enu @ matrix
        self.site_gcrf = np.einsum("nji,nj->ni", matrix, r_itrf)
        # Rotation velocity of the site, omega x r about the CIP axis (the TIRS z axis;
        # reductions and angle rates).
        r_tirs = np.einsum("nji,nj->ni", pom, r_itrf)
        omega = np.asarray(rot.omega)[where][:, None]
        v_tirs = omega * np.stack((-r_tirs[:, 1], r_tirs[:, 0], np.zeros(n)), axis=1)
        self.site_velocity_gcrf = np.einsum("nji,nj->ni", rot.c2tirs[where], v_tirs)

    def __len__(self) -> int:
        return len(self.epochs)

    def repeated(self, count: int) -> ObservationGeometry:
        """Return the geometry with each point ``count`` times: point ``k * count + i`` is k.

        For ``count`` satellites seen at the same epochs (a catalogue prediction): the
        arrays are repeated, nothing is recomputed; the observer's motion is computed here
        once for the original epochs (``epoch_array`` keeps the original epochs only).
        """
        if count < 1:
            raise ObservationValueError("count must be >= 1", count)
        out = object.__new__(ObservationGeometry)
        out.epochs = [e for e in self.epochs for _ in range(count)]
        out.sites = [s for s in self.sites for _ in range(count)]
        out.epoch_array = self.epoch_array
        out.gcrf_to_enu = np.repeat(self.gcrf_to_enu, count, axis=0)
        out.site_gcrf = np.repeat(self.site_gcrf, count, axis=0)
        out.site_velocity_gcrf = np.repeat(self.site_velocity_gcrf, count, axis=0)
        motion = self.motion
        out.__dict__["motion"] = ObserverMotion(
            np.repeat(motion.earth_velocity, count, axis=0),
            np.repeat(motion.site_velocity, count, axis=0),
            np.repeat(motion.sun_distance, count))
        return out

    @cached_property
    def motion(self) -> ObserverMotion:
        """The observer's barycentric and rotation velocities (``reductions``)."""
        return ObserverMotion.at(self.epoch_array, self.site_velocity_gcrf)

    def _light_time(
        self, state_provider: StateProvider, light_time_tol: float, max_iter: int
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], int]:
        """Transmit states (N, 6), rho (N, 3), tau (N,) and the iteration count."""
        n = len(self.epochs)
        tau = np.zeros(n)
        iteration = 0
        while True:
            iteration += 1
            state = np.asarray(state_provider(self.epochs, -tau), dtype=np.float64)
            if state.shape != (n, 6) or not np.all(np.isfinite(state)):
                raise ObservationValueError("state provider returned bad states", state.shape)
            rho = state[:, 0:3] - self.site_gcrf
            new_tau = np.linalg.norm(rho, axis=1) / SPEED_OF_LIGHT
            step = float(np.max(np.abs(new_tau - tau)))
            tau = new_tau
            if step < light_time_tol:
                # tau is consistent with the last state to |step| < tol; the state is not
                # re-evaluated (1 ns of GEO motion is 3 um).
                return state, rho, tau, iteration
            if iteration >= max_iter:
                raise ObservationValueError("light-time iteration did not converge (s)", step)

    def _motion_for(self, reduction: Reduction) -> ObserverMotion | None:
        return None if reduction == "geometric" else self.motion

    def predict(
        self,
        state_provider: StateProvider,
        aberration: bool = False,
        light_time_tol: float = LIGHT_TIME_TOL,
        max_iter: int = LIGHT_TIME_MAX_ITER,
        *,
        reduction: Reduction | None = None,
    ) -> AzElPrediction:
        """Azimuth, elevation and range for the satellite given by ``state_provider``.

        Parameters
        ----------
        state_provider : StateProvider
            GCRF states at shifted epochs.
        aberration : bool
            Shorthand for ``reduction="apparent"`` (what a mount's az/el sees).
        light_time_tol : float
            Stop the light-time iteration below this update, s.
        max_iter : int
            Maximum light-time iterations.
        reduction : {"geometric", "astrometric", "apparent"}, optional
            Default "geometric" (the paper's), or "apparent" if ``aberration``.

        Raises
        ------
        ObservationValueError
            If the provider returns non-finite states, the light time does not converge,
            or ``aberration=True`` is combined with another reduction.

        """
        chosen = _resolve_reduction(aberration, reduction)
        state, rho, tau, iteration = self._light_time(state_provider, light_time_tol, max_iter)
        los = reduce_line_of_sight(rho, tau, chosen, self._motion_for(chosen))
        rho_enu = np.einsum("nij,nj->ni", self.gcrf_to_enu, los)
        east, north, up = rho_enu.T
        azimuth = np.mod(np.arctan2(east, north), TWO_PI)
        elevation = np.arctan2(up, np.hypot(east, north))
        return AzElPrediction(azimuth, elevation, tau * SPEED_OF_LIGHT, tau, rho_enu,
                              self.gcrf_to_enu, state, iteration, chosen)  # fmt: skip

    def predict_radec(
        self,
        state_provider: StateProvider,
        reduction: Reduction = "astrometric",
        frame: Frame = "GCRF",
        light_time_tol: float = LIGHT_TIME_TOL,
        max_iter: int = LIGHT_TIME_MAX_ITER,
    ) -> RaDecPrediction:
        """Topocentric right ascension / declination (module docstring).

        Parameters
        ----------
        state_provider : StateProvider
            GCRF states at shifted epochs.
        reduction : {"geometric", "astrometric", "apparent"}
            Default "astrometric" (star-referenced angles).
        frame : {"GCRF", "EME2000"}
            Equator and origin of the angles (EME2000: IAU 2006 frame bias).
        light_time_tol, max_iter
            As :meth:`predict`.

        Raises
        ------
        ObservationValueError
            Bad provider states, non-converging light time, or an unknown frame.
        reductions.ReductionError
            Unknown reduction.

        """
        check_reduction(reduction)
        matrix = _frame_matrix(frame)
        state, rho, tau, iteration = self._light_time(state_provider, light_time_tol, max_iter)
        motion = self._motion_for(reduction)
        los = reduce_line_of_sight(rho, tau, reduction, motion) @ matrix.T
        ra = np.mod(np.arctan2(los[:, 1], los[:, 0]), TWO_PI)
        dec = np.arctan2(los[:, 2], np.hypot(los[:, 0], los[:, 1]))
        return RaDecPrediction(ra, dec, tau * SPEED_OF_LIGHT, tau, rho, los,
                               reduction_jacobian(rho, reduction, motion), matrix, state,
                               self.site_velocity_gcrf, reduction, frame, iteration)  # fmt: skip


def _resolve_reduction(aberration: bool, reduction: Reduction | None) -> Reduction:
    if reduction is None:
        return "apparent" if aberration else "geometric"
    if aberration and reduction != "apparent":
        raise ObservationValueError("aberration=True means reduction='apparent'", reduction)
    return check_reduction(reduction)


def _frame_matrix(frame: str) -> NDArray[np.float64]:
    """GCRF -> ``frame`` rotation (3, 3)."""
    if frame not in FRAMES:
        raise ObservationValueError(f"frame must be one of {FRAMES}", frame)
    return np.eye(3) if frame == "GCRF" else gcrf_to_eme2000_matrix()


def light_time_jacobian(
    unit: NDArray[np.float64], velocity: NDArray[np.float64]
) -> NDArray[np.float64]:
    """``d rho / d r_sat = I - v rho_hat^T / (c + rho_hat . v)`` (N, 3, 3), dimensionless.

    A change ``dr`` of the trajectory at fixed transmit time gives ``d rho = dr - v d tau``
    with ``c d tau = rho_hat . d rho`` (Sherman-Morrison); ``unit`` (N, 3) is ``rho_hat``,
    ``velocity`` (N, 3) the GCRF satellite velocity at transmit, m/s.
    """
    denom = SPEED_OF_LIGHT + np.sum(unit * velocity, axis=1)
    return np.eye(3)[None] - velocity[:, :, None] * unit[:, None, :] / denom[:, None, None]


def radec_wrt_los(line_of_sight: NDArray[np.float64]) -> NDArray[np.float64]:
    """d(ra, dec)/d(x_1, x_2, x_3) (N, 2, 3), rad/m, for lines of sight x (N, 3)."""
    x = np.atleast_2d(np.asarray(line_of_sight, dtype=np.float64))
    d2 = x[:, 0] ** 2 + x[:, 1] ** 2
    d = np.sqrt(d2)
    r2 = d2 + x[:, 2] ** 2
    out = np.zeros((x.shape[0], 2, 3))
    out[:, 0, 0] = -x[:, 1] / d2
    out[:, 0, 1] = x[:, 0] / d2
    out[:, 1, 0] = -x[:, 0] * x[:, 2] / (r2 * d)
    out[:, 1, 1] = -x[:, 1] * x[:, 2] / (r2 * d)
    out[:, 1, 2] = d / r2
    return out


def _radec_wrt_rho(prediction: RaDecPrediction) -> NDArray[np.float64]:
    """d(ra, dec)/d rho (N, 2, 3), rad/m, light time not included."""
    p = prediction
    return radec_wrt_los(p.line_of_sight) @ p.frame_matrix @ p.reduction_jacobian


def radec_wrt_position(prediction: RaDecPrediction) -> NDArray[np.float64]:
    """d(ra, dec)/d(GCRF satellite position at the transmit time), (N, 2, 3), rad/m.

    Includes the light-time dependence and the reduction (module docstring).
    """
    p = prediction
    unit = p.rho / np.linalg.norm(p.rho, axis=1)[:, None]
    return _radec_wrt_rho(p) @ light_time_jacobian(unit, p.state_transmit[:, 3:6])


def radec_rates(prediction: RaDecPrediction) -> NDArray[np.float64]:
    """d(ra, dec)/dt of the reception epoch (N, 2), rad/s.

    ``d rho/dt = L (v_sat - v_site)`` with L the light-time Jacobian (module docstring);
    the change of the observer's velocity during the light time and of the aberration
    (``|dV/dt| tau / rho + (|dV/dt| + omega^2 |s|) / c <= 1.4e-10 rad/s``) is neglected.
    """
    p = prediction
    relative = p.state_transmit[:, 3:6] - p.site_velocity
    return np.einsum("nij,nj->ni", radec_wrt_position(p), relative)


def predict_azel(
    site: Site | Sequence[Site],
    epoch_of_reception: Epoch | Sequence[Epoch],
    state_provider: StateProvider,
    aberration: bool = False,
    eop_policy: EopPolicy = "raise",
    light_time_tol: float = LIGHT_TIME_TOL,
    *,
    reduction: Reduction | None = None,
) -> AzElPrediction:
    """Observed azimuth / elevation / range with light time (module docstring).

    Parameters
    ----------
    site : Site or sequence of Site
        Observing site (one, or one per epoch).
    epoch_of_reception : Epoch or sequence of N Epoch
        When the light was received.
    state_provider : StateProvider
        ``state_provider(epochs, offsets_s)`` -> GCRF states (N, 6) at
        ``epochs[k] + offsets_s[k]``.
    aberration : bool
        Shorthand for the "apparent" reduction (default off: "geometric", the paper's).
    eop_policy : {"raise", "zero"}
        EOP behaviour outside the IERS table.
    light_time_tol : float
        Stop the light-time iteration when tau changes by less than this, s.
    reduction : {"geometric", "astrometric", "apparent"}, optional
        As :meth:`ObservationGeometry.predict`.

    Returns
    -------
    AzElPrediction
        Arrays of shape (N,) (N = 1 for a single epoch).

    """
    epochs = [epoch_of_reception] if isinstance(epoch_of_reception, Epoch) else list(
        epoch_of_reception
    )
    geometry = ObservationGeometry(site, epochs, eop_policy)
    return geometry.predict(state_provider, aberration, light_time_tol, reduction=reduction)


def predict_radec(
    site: Site | Sequence[Site],
    epoch_of_reception: Epoch | Sequence[Epoch],
    state_provider: StateProvider,
    reduction: Reduction = "astrometric",
    frame: Frame = "GCRF",
    eop_policy: EopPolicy = "raise",
    light_time_tol: float = LIGHT_TIME_TOL,
) -> RaDecPrediction:
    """Topocentric right ascension / declination with light time (module docstring).

    Parameters as :func:`predict_azel`, plus ``reduction`` (default "astrometric", the
    star-referenced angles of an optical sensor) and ``frame`` ("GCRF" or "EME2000").
    """
    epochs = [epoch_of_reception] if isinstance(epoch_of_reception, Epoch) else list(
        epoch_of_reception
    )
    geometry = ObservationGeometry(site, epochs, eop_policy)
    return geometry.predict_radec(state_provider, reduction, frame, light_time_tol)
