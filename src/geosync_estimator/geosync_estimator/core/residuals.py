"""Residuals, weighted RMS and k-sigma editing of angles-only observations."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .measurements import wrap_angle_residual

__all__ = ["FLAG_OK", "FLAG_OUTLIER", "edit_outliers", "residuals", "weighted_rms"]

FLAG_OK = 0  # observation used
FLAG_OUTLIER = 1  # rejected by k-sigma editing (kept, with its residual, in the output)


def residuals(observed: NDArray[np.float64], computed: NDArray[np.float64]) -> NDArray:
    """Observed minus computed (N, 2) rad; the azimuth column wrapped to (-pi, pi]."""
    out = observed - computed
    out[:, 0] = wrap_angle_residual(out[:, 0])
    return out


def weighted_rms(normalised: NDArray[np.float64], used: NDArray[np.bool_]) -> float:
    """sqrt(mean of (r / sigma)^2) over the used observations' angles (dimensionless)."""
    sel = normalised[used]
    return float(np.sqrt(np.mean(sel * sel))) if sel.size else float("nan")


def edit_outliers(
    normalised: NDArray[np.float64], k_sigma: float, rms_previous: float, max_fraction: float
) -> NDArray[np.int8]:
    """k-sigma editing: flag observations whose worst angle exceeds the threshold.

    The threshold is ``k_sigma * max(rms_previous, 1)`` in units of the given sigmas: the
    floor 1 trusts the stated sigmas when the fit is better than they claim (zero-noise
    data), the previous weighted RMS widens it when the fit is worse (early iterations).
    At most ``floor(max_fraction * N)`` observations are flagged, the largest first.

    Parameters
    ----------
    normalised : ndarray (N, 2)
        Residuals divided by their sigmas.
    k_sigma : float
        Threshold multiplier (e.g. 3).
    rms_previous : float
        Weighted RMS of the previous iteration's accepted observations.
    max_fraction : float
        Cap on the rejected fraction, in [0, 1).

    Returns
    -------
    ndarray (N,) of int8
        ``FLAG_OK`` or ``FLAG_OUTLIER``.

    """
    worst = np.max(np.abs(normalised), axis=1)
    threshold = k_sigma * max(rms_previous, 1.0)
    flags = np.zeros(worst.size, dtype=np.int8)
    candidates = np.flatnonzero(worst > threshold)
    cap = int(np.floor(max_fraction * worst.size))
    if candidates.size > cap:
        candidates = candidates[np.argsort(worst[candidates])[::-1][:cap]]
    flags[candidates] = FLAG_OUTLIER
    return flags
