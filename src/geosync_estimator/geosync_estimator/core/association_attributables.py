"""Attributables of tracklets: angles and angle rates at their mid times (``core.association``).

A tracklet's angles and angle rates at its mid time ``t_m`` (the mean of its observation
times), by a weighted straight-line fit of each angle, ``y(t) = a + b (t - t_m)``
(weights ``1/sigma^2``; angle_1 unwrapped from the first observation), with the 4x4
covariance of ``(a_1, a_2, b_1, b_2)`` (the angles are independent). Model error: the
curvature of the apparent motion ``c = y''/2`` biases ``a`` by ``c mean((t - t_m)^2)``
and not ``b`` (for symmetric spacing); with ``|y''| <= ANGULAR_ACCELERATION_MAX``
(``core.association``) and 4 points 60 s apart, ``mean((t - t_m)^2) = 4500 s^2``:
``<= 2.4e-5 rad`` (4.9 arcsec). The association statistic is free of it: the residual is
the same linear fit applied to the observed-minus-predicted angles at the observation
times, so the curvature the prediction shares with the truth cancels; what is left is the
curvature of the prediction error, ``(error / range) omega^2 mean(tau^2) / 2``: 7e-11 rad
for a 200 m error.

Times: observation stamps are UTC POSIX ns (``ObservationRecord``); each tracklet's first
observation becomes an ``Epoch``, the offsets inside a tracklet are POSIX differences (a
tracklet across a leap second, 23:59:60, would be 1 s off). Angles in rad, rates in rad/s.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from geosync_propagator.core.constants import NANOSECONDS_PER_SECOND, TWO_PI
from geosync_propagator.core.timescales import Epoch
from geosync_sim_sensor.core.records import TrackletRecord

__all__ = ["Attributable", "Fitted", "fit_tracklets", "wrap"]

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class Attributable:
    """Angles and rates of tracklets at their mid times (module docstring), J tracklets.

    Attributes
    ----------
    epochs : list of J Epoch
        Mid times (UTC epochs).
    values : ndarray (J, 4)
        ``(angle_1, angle_2, rate_1, rate_2)``, rad and rad/s (angle_1 in [0, 2 pi)).
    covariance : ndarray (J, 4, 4)
        Their covariance from the observation sigmas.

    """

    epochs: list[Epoch]
    values: F64
    covariance: F64



def _padded(tracklets: Sequence[TrackletRecord]) -> tuple[F64, F64, F64, F64]:
    """Offsets (s from the first observation), angles, sigmas, weights padded to (J, K)."""
    size = max(len(t.observations) for t in tracklets)
    shape = (len(tracklets), size)
    tau, weight = np.zeros(shape), np.zeros((*shape, 2))
    angles, sigmas = np.zeros((*shape, 2)), np.ones((*shape, 2))
    for j, t in enumerate(tracklets):
        n = len(t.observations)
        first = t.observations[0].stamp_ns
        tau[j, :n] = [(o.stamp_ns - first) / NANOSECONDS_PER_SECOND for o in t.observations]
        values = np.array([o.angles for o in t.observations])
        angles[j, :n], sigmas[j, :n] = values[:, :2], values[:, 2:]
        weight[j, :n] = 1.0 / values[:, 2:] ** 2
    return tau, angles, sigmas, weight


def _line_fit(tau: F64, weight: F64) -> tuple[F64, F64, F64]:
    """Weighted straight-line operators: (J, K, 2) weights of a and b at t_m, and C (J,4,4).

    ``a = sum(wa y)``, ``b = sum(wb y)`` over the K observations, per angle; padded points
    have weight 0. ``t_m`` is the mean of the observation times (``tau`` centred on it).
    """
    s0 = weight.sum(axis=1)
    s1 = (weight * tau[..., None]).sum(axis=1)
    s2 = (weight * tau[..., None] ** 2).sum(axis=1)
    det = s0 * s2 - s1 * s1
    wa = weight * (s2[:, None] - s1[:, None] * tau[..., None]) / det[:, None]
    wb = weight * (s0[:, None] * tau[..., None] - s1[:, None]) / det[:, None]
    cov = np.zeros((tau.shape[0], 4, 4))
    for k in range(2):
        cov[:, k, k] = s2[:, k] / det[:, k]
        cov[:, k + 2, k + 2] = s0[:, k] / det[:, k]
        cov[:, k, k + 2] = cov[:, k + 2, k] = -s1[:, k] / det[:, k]
    return wa, wb, cov


def wrap(x: F64) -> F64:
    """Angles wrapped to [-pi, pi)."""
    return np.remainder(x + math.pi, TWO_PI) - math.pi


@dataclass(frozen=True)
class Fitted:
    """Per tracklet: operators, mid offsets, unwrapped angles and attributables."""

    tau: F64  # (J, K) s from t_m
    angles: F64  # (J, K, 2), angle_1 unwrapped from the first observation
    valid: NDArray[np.bool_]  # (J, K)
    wa: F64
    wb: F64
    attributable: Attributable
    first: list[Epoch]
    mid: F64  # (J,) s, t_m - first observation


def fit_tracklets(tracklets: Sequence[TrackletRecord]) -> Fitted:
    """Fit every tracklet's attributable (module docstring); valid tracklets, >= 1."""
    tau, angles, _sigmas, weight = _padded(tracklets)
    counts = np.array([len(t.observations) for t in tracklets])
    valid = np.arange(tau.shape[1])[None, :] < counts[:, None]
    mid = np.where(valid, tau, 0.0).sum(axis=1) / counts
    tau = np.where(valid, tau - mid[:, None], 0.0)
    angles[..., 0] = angles[:, :1, 0] + wrap(angles[..., 0] - angles[:, :1, 0])
    wa, wb, cov = _line_fit(tau, weight)
    values = np.hstack([(wa * angles).sum(axis=1), (wb * angles).sum(axis=1)])
    values[:, 0] = np.mod(values[:, 0], TWO_PI)
    first = [
        Epoch.from_utc_posix(t.observations[0].stamp_sec, t.observations[0].stamp_nanosec)
        for t in tracklets
    ]
    epochs = [f + m for f, m in zip(first, mid.tolist(), strict=True)]
    return Fitted(tau, angles, valid, wa, wb, Attributable(epochs, values, cov), first, mid)
