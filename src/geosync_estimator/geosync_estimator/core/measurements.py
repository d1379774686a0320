"""Angles-only observations (az/el and RA/Dec) and their analytic sensitivities (Eqs. 15-18).

The model is ``geosync_propagator.core.observation`` (the one the simulator uses): an
observation is a pair of angles of one ``ANGLE_TYPE`` -- "AZEL" (azimuth from north toward
east, elevation; site ENU) or "RADEC" (topocentric right ascension, declination in a
``FRAME``, "GCRF" or "EME2000") -- with a reduction (``reductions.REDUCTIONS``; default
"geometric" for AZEL, the paper's, and "astrometric" for RADEC, star-referenced). Partial
derivatives with respect to the satellite's GCRF position at the transmit time ``t - tau``::

    d(az, el)/d(rho_enu)   azimuth = atan2(E, N), elevation = atan2(U, d), d = hypot(E, N):
        daz/d(E, N, U) = ( N/d^2, -E/d^2, 0 )
        del/d(E, N, U) = ( -E U/(rho^2 d), -N U/(rho^2 d), d/rho^2 )
    d(rho_enu)/d(los)      = E M(t)                  (Eq. 17 with Eq. 18's rotation)
    d(los)/d(rho)          = R, the reduction's Jacobian (``reductions.reduction_jacobian``)
    d(rho)/d(r_sat)        = I - v rho_hat^T / (c + rho_hat . v)   (light time,
                             ``observation.light_time_jacobian``)
    RA/Dec: ``observation.radec_wrt_position`` (the same chain in the angles' frame).

Corrections to the printed Eq. (16): entry (1,2) is ``-rho_E / (rho_E^2 + rho_N^2)`` (the
print has an extra factor rho_N), entry (2,1) is ``-rho_E rho_U / (rho^2 d)`` (the print has
rho_N for rho_U); Eq. (14)'s ``tan^-1(rho_E / rho_N)`` must be the two-argument arctangent.
The state-space Jacobian follows by the chain rule with ``d r / d X`` (Eq. 18: identity for
Cartesian, ``jacobians.cartesian_wrt_hybrid`` for hybrid) and Phi.

Angle rates (time-tag bias partials, ``-d(angles)/dt``): RA/Dec by
``observation.radec_rates``; az/el by ``d rho_enu/dt = E M R L (v_sat - w) - (omega E z) x
rho_enu`` (the ENU axes turn with the Earth at ``omega`` about the ITRF z axis; polar
motion, < 2e-6 rad, and the rate of the reduction itself, <= 1.4e-10 rad/s as in
``radec_rates``, are neglected).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from geosync_propagator.core.constants import ARCSEC, HALF_PI, OMEGA_EARTH, TWO_PI
from geosync_propagator.core.frames import gcrf_to_eme2000_matrix
from geosync_propagator.core.observation import (
    ANGLE_TYPES,
    FRAMES,
    AzElPrediction,
    ObservationGeometry,
    Site,
    light_time_jacobian,
    radec_rates,
    radec_wrt_position,
)
from geosync_propagator.core.prediction import DEFAULT_REDUCTIONS
from geosync_propagator.core.prediction import angle_difference as wrap_angle_residual
from geosync_propagator.core.reductions import REDUCTIONS, reduction_jacobian
from geosync_propagator.core.timescales import EopPolicy, Epoch

__all__ = [
    "ARCSEC",
    "MeasurementModel",
    "ModelPrediction",
    "ObservationError",
    "Observations",
    "StatesAt",
    "azel_rates",
    "azel_wrt_enu",
    "azel_wrt_position",
    "wrap_angle_residual",
]

#: The reduction an angle type follows unless told otherwise (module docstring).

#: ``states_at(index, offsets_s)``: GCRF states (K, 6), m and m/s, of the satellite at
#: ``epochs[index[k]] + offsets_s[k]`` (SI seconds) for observation indices ``index`` (K,).
StatesAt = Callable[[NDArray[np.intp], NDArray[np.float64]], NDArray[np.float64]]


class ObservationError(ValueError):
    """Unusable observation input; ``value`` is the offending value (or its index)."""

    def __init__(self, message: str, value: object) -> None:
        super().__init__(f"{message}: {value!r}")
        self.value = value


def _per_observation(name: str, raw: object, n: int, default: str,
                     allowed: Sequence[str] | None) -> tuple[str, ...]:  # fmt: skip
    """Return a label per observation: None -> ``default``, one string -> all, else N."""
    if raw is None:
        values = (default,) * n
    elif isinstance(raw, str):
        values = (raw,) * n
    else:
        values = tuple(str(v) for v in raw)  # type: ignore[attr-defined]
        if len(values) != n:
            raise ObservationError(f"need one {name} per observation", (len(values), n))
    if allowed is not None:
        bad = [k for k, v in enumerate(values) if v not in allowed]
        if bad:
            raise ObservationError(f"{name} must be one of {tuple(allowed)} (index "
                                   f"{bad[0]})", values[bad[0]])  # fmt: skip
    return values


def _distinct(items: Sequence) -> tuple[tuple, NDArray[np.intp]]:
    """Distinct items in first-seen order and each item's index into them."""
    distinct = list(dict.fromkeys(items))
    lookup = {item: k for k, item in enumerate(distinct)}
    return tuple(distinct), np.array([lookup[item] for item in items], dtype=np.intp)


@dataclass(frozen=True)
class Observations:
    """N angles-only observations, az/el and RA/Dec mixed (validated on construction).

    Attributes
    ----------
    epochs : tuple of Epoch
        Reception epochs (time tags).
    angle_1, angle_2 : ndarray (N,)
        rad. AZEL: azimuth (from north toward east, [0, 2 pi)) and elevation; RADEC:
        right ascension ([0, 2 pi)) and declination in the observation's frame.
    sigma_1, sigma_2 : ndarray (N,)
        1-sigma of each angle, rad (> 0); of the angle itself (not times cos el / cos dec).
    sites : tuple of Site
        Distinct observing sites.
    site_index : ndarray (N,) of int
        Index into ``sites`` of each observation.
    angle_types : tuple of str (N,)
        "AZEL" or "RADEC" (``observation.ANGLE_TYPES``).
    frames : tuple of str (N,)
        "GCRF" or "EME2000": the equator and origin of RA/Dec (ignored for AZEL).
    reductions : tuple of str (N,)
        "geometric", "astrometric" or "apparent" (``reductions.REDUCTIONS``).
    tracks : tuple of str
        Distinct track labels (a time-tag bias may be solved per track).
    track_index : ndarray (N,) of int
        Index into ``tracks`` of each observation.

    """

    epochs: tuple[Epoch, ...]
    angle_1: NDArray[np.float64]
    angle_2: NDArray[np.float64]
    sigma_1: NDArray[np.float64]
    sigma_2: NDArray[np.float64]
    sites: tuple[Site, ...]
    site_index: NDArray[np.intp]
    angle_types: tuple[str, ...]
    frames: tuple[str, ...]
    reductions: tuple[str, ...]
    tracks: tuple[str, ...]
    track_index: NDArray[np.intp]

    @classmethod
    def build(
        cls,
        epochs: Sequence[Epoch],
        angle_1: ArrayLike,
        angle_2: ArrayLike,
        sigma_1: ArrayLike,
        sigma_2: ArrayLike,
        sites: Site | Sequence[Site],
        angle_types: str | Sequence[str] | None = None,
        frames: str | Sequence[str] | None = None,
        reductions: str | Sequence[str] | None = None,
        tracks: str | Sequence[str] | None = None,
    ) -> Observations:
        """Validate and pack; a scalar or a single value stands for all N.

        Parameters
        ----------
        epochs : sequence of N Epoch
            Reception epochs.
        angle_1, angle_2 : array_like (N,)
            Azimuth / elevation (AZEL) or right ascension / declination (RADEC), rad.
        sigma_1, sigma_2 : array_like (N,) or float
            1-sigma of each angle, rad.
        sites : Site or sequence of N Site
            Observing site(s).
        angle_types : str or sequence of N str, optional
            "AZEL" (default) or "RADEC".
        frames : str or sequence of N str, optional
            "GCRF" (default) or "EME2000", for RADEC.
        reductions : str or sequence of N str, optional
            Default per type: ``core.prediction.DEFAULT_REDUCTIONS`` (geometric for AZEL,
            astrometric for RADEC).
        tracks : str or sequence of N str, optional
            Track label of each observation; default one track per site (the site's name,
            or its position among the distinct sites when unnamed).

        Raises
        ------
        ObservationError
            For non-finite values (``value`` = first bad index), second angles outside
            [-pi/2, pi/2], non-positive sigmas, unknown types, frames or reductions, or
            length mismatches (``value`` = the lengths).

        """
        epochs = tuple(epochs)
        n = len(epochs)
        if any(not isinstance(e, Epoch) for e in epochs):
            raise ObservationError("epochs must be Epoch instances", epochs)
        arrays = []
        for name, raw in (("angle_1", angle_1), ("angle_2", angle_2), ("sigma_1", sigma_1),
                          ("sigma_2", sigma_2)):  # fmt: skip
            arr = np.asarray(raw, dtype=np.float64)
            if arr.ndim > 1 or (arr.ndim == 1 and arr.size != n):
                raise ObservationError(f"{name} has {arr.size} values for {n} epochs",
                                       (arr.size, n))  # fmt: skip
            arr = np.broadcast_to(arr, (n,)).copy()
            bad = np.flatnonzero(~np.isfinite(arr))
            if bad.size:
                raise ObservationError(f"non-finite {name} at observation index", int(bad[0]))
            arrays.append(arr)
        a1, a2, s1, s2 = arrays
        if np.any(np.abs(a2) > HALF_PI):
            raise ObservationError("elevation / declination outside [-pi/2, pi/2] at index",
                                   int(np.flatnonzero(np.abs(a2) > HALF_PI)[0]))
        if np.any(s1 <= 0.0) or np.any(s2 <= 0.0):
            raise ObservationError("sigmas must be positive", (s1.min(), s2.min()))
        site_list = [sites] * n if isinstance(sites, Site) else list(sites)
        if len(site_list) != n:
            raise ObservationError("need one site per observation", (len(site_list), n))
        distinct_sites, site_index = _distinct(site_list)
        types = _per_observation("angle type", angle_types, n, "AZEL", ANGLE_TYPES)
        frame_list = _per_observation("frame", frames, n, "GCRF", FRAMES)
        if reductions is None:
            reduction_list = tuple(DEFAULT_REDUCTIONS[t] for t in types)
        else:
            reduction_list = _per_observation("reduction", reductions, n, "", REDUCTIONS)
        if tracks is None:
            labels = [s.name or str(k) for k, s in enumerate(distinct_sites)]
            track_labels = tuple(labels[i] for i in site_index)
        else:
            track_labels = _per_observation("track", tracks, n, "", None)
        distinct_tracks, track_index = _distinct(track_labels)
        return cls(epochs, a1 % TWO_PI, a2, s1, s2, distinct_sites, site_index, types,
                   frame_list, reduction_list, distinct_tracks, track_index)  # fmt: skip

    def __len__(self) -> int:
        return len(self.epochs)

    @property
    def site_list(self) -> list[Site]:
        """The site of each observation (N,)."""
        return [self.sites[i] for i in self.site_index]

    def _azel(self, values: NDArray[np.float64]) -> NDArray[np.float64]:
        if any(t != "AZEL" for t in self.angle_types):
            raise ObservationError("not all observations are az/el", self.angle_types)
        return values

    @property
    def azimuth(self) -> NDArray[np.float64]:
        """``angle_1`` of all-AZEL observations, rad (raises ObservationError otherwise)."""
        return self._azel(self.angle_1)

    @property
    def elevation(self) -> NDArray[np.float64]:
        """``angle_2`` of all-AZEL observations, rad."""
        return self._azel(self.angle_2)

    @property
    def sigma_azimuth(self) -> NDArray[np.float64]:
        """``sigma_1`` of all-AZEL observations, rad."""
        return self._azel(self.sigma_1)

    @property
    def sigma_elevation(self) -> NDArray[np.float64]:
        """``sigma_2`` of all-AZEL observations, rad."""
        return self._azel(self.sigma_2)

    def values(self) -> NDArray[np.float64]:
        """Observed (angle_1, angle_2) stacked as (N, 2), rad."""
        return np.stack([self.angle_1, self.angle_2], axis=1)

    def sigmas(self) -> NDArray[np.float64]:
        """(N, 2) 1-sigma, rad."""
        return np.stack([self.sigma_1, self.sigma_2], axis=1)

    def subset(self, index: ArrayLike) -> Observations:
        """Return the observations at ``index`` (integer array), labels and sites kept."""
        k = np.asarray(index, dtype=np.intp)
        sites = self.sites
        return Observations.build(
            [self.epochs[i] for i in k], self.angle_1[k], self.angle_2[k], self.sigma_1[k],
            self.sigma_2[k], [sites[j] for j in self.site_index[k]],
            [self.angle_types[i] for i in k], [self.frames[i] for i in k],
            [self.reductions[i] for i in k],
            [self.tracks[self.track_index[i]] for i in k])  # fmt: skip


def azel_wrt_enu(rho_enu: ArrayLike) -> NDArray[np.float64]:
    """d(azimuth, elevation)/d(rho_E, rho_N, rho_U), (N, 2, 3), rad/m (corrected Eq. 16)."""
    rho = np.atleast_2d(np.asarray(rho_enu, dtype=np.float64))
    e, n, u = rho[:, 0], rho[:, 1], rho[:, 2]
    d2 = e * e + n * n
    d = np.sqrt(d2)
    r2 = d2 + u * u
    out = np.zeros((rho.shape[0], 2, 3))
    out[:, 0, 0] = n / d2
    out[:, 0, 1] = -e / d2
    out[:, 1, 0] = -e * u / (r2 * d)
    out[:, 1, 1] = -n * u / (r2 * d)
    out[:, 1, 2] = d / r2
    return out


def _light_and_reduction(
    prediction: AzElPrediction, reduction_jac: NDArray[np.float64] | None
) -> NDArray[np.float64]:
    """``R L`` (N, 3, 3): d(reduced line of sight)/d(r_sat), GCRF."""
    p = prediction
    if reduction_jac is None:
        if p.reduction != "geometric":
            raise ObservationError("a non-geometric prediction needs its reduction Jacobian",
                                   p.reduction)  # fmt: skip
        reduction_jac = np.broadcast_to(np.eye(3), (p.rho_enu.shape[0], 3, 3))
    # rho_hat is taken along the reduced line of sight: it differs from the light-time
    # vector's by |V| tau / |rho| <= 1.03e-4 rad, which changes the 1e-5 light-time term
    # by 1e-9 relative.
    los = np.einsum("nji,nj->ni", p.gcrf_to_enu, p.rho_enu)
    unit = los / np.linalg.norm(los, axis=1)[:, None]
    return reduction_jac @ light_time_jacobian(unit, p.state_transmit[:, 3:6])


def azel_wrt_position(prediction: AzElPrediction,
                      reduction_jac: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
    """d(az, el)/d(GCRF satellite position at the transmit time), (N, 2, 3), rad/m.

    Parameters
    ----------
    prediction : AzElPrediction
        The model's prediction.
    reduction_jac : ndarray (N, 3, 3), optional
        ``d los / d rho`` of the prediction's reduction (``reductions.reduction_jacobian``);
        None for a "geometric" prediction (identity).

    Notes
    -----
    Includes the light-time dependence and the reduction (module docstring).

    """
    p = prediction
    return azel_wrt_enu(p.rho_enu) @ p.gcrf_to_enu @ _light_and_reduction(p, reduction_jac)


def azel_rates(
    prediction: AzElPrediction,
    site_velocity: NDArray[np.float64],
    up_axis_enu: NDArray[np.float64],
    reduction_jac: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """d(az, el)/dt of the reception epoch (N, 2), rad/s (module docstring).

    Parameters
    ----------
    prediction : AzElPrediction
        The model's prediction.
    site_velocity : ndarray (N, 3)
        GCRF velocity of the site at reception, m/s (``ObservationGeometry``).
    up_axis_enu : ndarray (N, 3)
        The ITRF z axis in each site's ENU axes (third column of ``Site.enu``).
    reduction_jac : ndarray (N, 3, 3), optional
        As :func:`azel_wrt_position`.

    """
    p = prediction
    relative = p.state_transmit[:, 3:6] - site_velocity
    d_los = np.einsum("nij,nj->ni", _light_and_reduction(p, reduction_jac), relative)
    d_enu = np.einsum("nij,nj->ni", p.gcrf_to_enu, d_los) - np.cross(
        OMEGA_EARTH * up_axis_enu, p.rho_enu)
    return np.einsum("nij,nj->ni", azel_wrt_enu(p.rho_enu), d_enu)


@dataclass(frozen=True)
class ModelPrediction:
    """Computed angles of N observations and their sensitivities (observation order).

    Attributes
    ----------
    computed : ndarray (N, 2)
        (angle_1, angle_2), rad, of each observation's type, frame and reduction.
    wrt_position : ndarray (N, 2, 3)
        d(angles)/d(GCRF satellite position at the transmit time), rad/m.
    rates : ndarray (N, 2)
        d(angles)/d(reception time), rad/s.
    light_time : ndarray (N,)
        tau, s.
    state_transmit : ndarray (N, 6)
        GCRF satellite state at ``t - tau``, m and m/s.

    """

    computed: NDArray[np.float64]
    wrt_position: NDArray[np.float64]
    rates: NDArray[np.float64]
    light_time: NDArray[np.float64]
    state_transmit: NDArray[np.float64]


class MeasurementModel:
    """The observation model of a set of :class:`Observations`, all types mixed.

    Observations are grouped by (angle type, frame, reduction); each group has one
    ``ObservationGeometry`` (its state-independent part, computed once) and is predicted
    with the model's az/el or RA/Dec function.

    Parameters
    ----------
    observations : Observations
        What to model.
    eop_policy : {"raise", "zero"}
        EOP behaviour outside the IERS table.

    """

    def __init__(self, observations: Observations, eop_policy: EopPolicy = "raise") -> None:
        self.observations = observations
        keys = list(zip(observations.angle_types, observations.frames,
                        observations.reductions, strict=True))  # fmt: skip
        self.groups: list[tuple[NDArray[np.intp], str, str, str, ObservationGeometry]] = []
        site_list = observations.site_list
        for key in dict.fromkeys(keys):
            index = np.array([k for k, other in enumerate(keys) if other == key], dtype=np.intp)
            geometry = ObservationGeometry([site_list[k] for k in index],
                                           [observations.epochs[k] for k in index],
                                           eop_policy)  # fmt: skip
            self.groups.append((index, *key, geometry))
        self._group = np.empty(len(observations), dtype=np.intp)
        for g, (index, *_rest) in enumerate(self.groups):
            self._group[index] = g
        up = np.array([s.enu[:, 2] for s in observations.sites])
        self._up_axis = up[observations.site_index]

    def predict(self, states_at: StatesAt) -> ModelPrediction:
        """Angles, position partials and angle rates for the trajectory ``states_at``."""
        n = len(self.observations)
        computed, wrt, rates = np.empty((n, 2)), np.empty((n, 2, 3)), np.empty((n, 2))
        tau, state = np.empty(n), np.empty((n, 6))

        for index, angle_type, frame, reduction, geometry in self.groups:

            def provider(_epochs, offsets, index=index):
                return states_at(index, offsets)

            if angle_type == "RADEC":
                p = geometry.predict_radec(provider, reduction, frame)  # type: ignore[arg-type]
                computed[index] = p.values()
                wrt[index] = radec_wrt_position(p)
                rates[index] = radec_rates(p)
            else:
                a = geometry.predict(provider, reduction=reduction)  # type: ignore[arg-type]
                rho = a.state_transmit[:, 0:3] - geometry.site_gcrf
                jac = reduction_jacobian(rho, reduction,  # type: ignore[arg-type]
                                         None if reduction == "geometric" else geometry.motion)
                computed[index] = np.stack([a.azimuth, a.elevation], axis=1)
                wrt[index] = azel_wrt_position(a, jac)
                rates[index] = azel_rates(a, geometry.site_velocity_gcrf,
                                          self._up_axis[index], jac)  # fmt: skip
                p = a
            tau[index] = p.light_time
            state[index] = p.state_transmit
        return ModelPrediction(computed, wrt, rates, tau, state)

    def line_of_sight(self, k: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Observation k's observed unit line of sight and its site, GCRF (3,), (3,) m.

        The direction of the observed angles (the reduction's few-arcsecond displacement
        is ignored: this is a starting guess).
        """
        obs = self.observations
        if not 0 <= k < len(obs):
            raise ObservationError("no observation with index", k)
        index, angle_type, frame, _reduction, geometry = self.groups[self._group[k]]
        j = int(np.flatnonzero(index == k)[0])
        a1, a2 = obs.angle_1[k], obs.angle_2[k]
        if angle_type == "RADEC":
            u_frame = np.array([math.cos(a1) * math.cos(a2), math.sin(a1) * math.cos(a2),
                                math.sin(a2)])  # fmt: skip
            u = (gcrf_to_eme2000_matrix().T @ u_frame) if frame == "EME2000" else u_frame
        else:
            u_enu = np.array([math.sin(a1) * math.cos(a2), math.cos(a1) * math.cos(a2),
                              math.sin(a2)])  # fmt: skip
            u = geometry.gcrf_to_enu[j].T @ u_enu
        return u, geometry.site_gcrf[j]
