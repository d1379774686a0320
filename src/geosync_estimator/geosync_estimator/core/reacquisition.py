"""Re-acquisition of catalogued objects after a burn (issue 12).

After a burn the object's next tracklets fail the ordinary gate of
:func:`.association.associate` (an in-track 5 cm/s burn drifts the object ``3 dv t`` =
6.5 km, 37 arcsec, in 12 h, against ~1 arcsec of prediction sigma) and are left NEW, so the
estimator never sees the object again. :func:`reacquire` gives the tracklets a batch left
NEW a second chance against the catalogued objects left over (below), each with its
covariance widened by a maneuver hypothesis, and assigns them with the ordinary d^2 gate
and ``linear_sum_assignment`` (``associate`` itself, on the left-overs only, so each scan
still gets one object per tracklet).

Maneuver hypothesis
    One impulsive burn ``dv ~ N(0, diag(sigma_r^2, sigma_i^2, sigma_c^2))`` in the RIC axes
    of the time of the burn (m/s; equal sigmas are isotropic, the same in GCRF), at a time
    ``t_b`` uniform over ``[t_0, t_h]``: the estimate's epoch to the last observation of the
    tracklets (a burn at the epoch alone would not do: a cross-track burn at ``t_b`` moves
    the object by ``dv / n sin(n (t - t_b))``, and a cross-track burn at the epoch can match
    that position or its rate but not both; at a quarter of a day off it misses by
    ``dv / n``, 41 km for 3 m/s). The burn's effect at ``t`` is
    ``Phi(t, t_b)[:, v] dv = Phi(t, t_0) Phi(t_0, t_b)[:, v] dv``, so adding to the
    estimate's covariance at its epoch the second moment of the epoch-equivalent
    perturbation,

        ``Q_0 = E_tb[Phi(t_0, t_b)[:, v] Sigma Phi(t_0, t_b)[:, v]^T]``,

    makes the catalogue prediction (``P(t) = Phi (P_0 + Q_0) Phi^T``, the full-force STM,
    then the attributable partials) carry the hypothesis: the covariance of the burn's
    perturbation when ``dv`` and ``t_b`` are independent. ``Phi(t_0, t_b)`` is the
    Clohessy-Wiltshire (Hill) STM of the circular orbit of the estimate's mean motion
    ``n = sqrt(mu / a^3)`` (relative error ``O(e)`` and ``O(J2 (R/a)^2) = 2e-5`` per orbit at
    GEO: a shape error of the widened gate, not of the prediction), averaged by the midpoint
    rule over ``ceil(|t_h - t_0| / BURN_NODE_SPACING)`` burn times (``MIN_BURN_NODES`` to
    ``MAX_BURN_NODES``):
    the averaged products are harmonics of frequency <= ``2 n``, relative error
    ``(2 n h)^2 / 24`` = 0.3 % for h = 1800 s. Rotating (RIC, Hill) to GCRF:
    ``dr = M^T rho``, ``dv = M^T (rho' + w x rho)``, ``w = (0, 0, |r x v| / r^2)`` in RIC.

Which objects, which tracklets
    Only the tracklets the first pass left NEW, and for each only the objects that the first
    pass ASSIGNED no tracklet of its scan (``association_assignment.scans``: one site,
    overlapping in time): a co-located neighbour of a burner, assigned in that scan, cannot
    take the burner's tracklet, but an object seen earlier in the batch (before its burn)
    can. Until ``associate`` takes excluded pairs (requested), one ``associate`` call per
    distinct excluded set (about one per site in a live batch, which is about a scan),
    each propagating the catalogue again.

What the widened gate covers
    The burn adds a non-central term ``lambda`` to the 4-dof d^2. A linear map does not
    increase a Mahalanobis distance, so ``lambda`` is at most the burn's epoch-equivalent
    perturbation's distance under ``Q_0`` (6 dof), which ``burn_perturbation`` and
    ``burn_covariance`` give: for ``dv = sigma`` along one axis, at the worst burn time, at
    most 5.1 (radial), 7.3 (in-track) and 4.1 (cross-track; 2.0-2.4 for spans over half a
    day) for spans of 0.5 h to 5 days (``bench/bench_reacquisition.py --coverage``);
    ``lambda`` scales as ``(dv / sigma)^2``. With ``DEFAULT_SIGMA_V`` = (0.3, 0.3, 3.0) m/s:
    the simulator's east-west burns (in-track 4 mm/s - 0.23 m/s) have ``lambda <= 4.3``
    and its north-south burns (cross-track <= 3 m/s) ``lambda <= 4.1``, so a post-burn
    tracklet fails the 99.9 % gate with probability <= 4.2 % (``scipy.stats.ncx2``), an
    in-track 5 cm/s burn's with <= 0.15 %; burns of several m/s in-plane are not covered.

False associations
    The widened gate spans ~0.3 deg in-track and ~0.2 deg cross-track a day after the
    estimate (``sqrt(18.47)`` times 3 sigma_i t / sqrt 3 and sigma_c / (n sqrt 2) over the
    38,000 km range), but its rates stay within ~1e-8 rad/s: stars (the simulator's
    clutter, ~7e-5 rad/s past a GEO-rate telescope) never pass it. What can pass is another
    GEO-like object that is not in the catalogue (or not yet initiated) near a left-over
    object: it is then given to that object, and the estimator's maneuver detection sees a
    "burn".

Times: UTC ``Epoch`` differences in s; states GCRF (m, m/s), covariances m^2, m^2/s, m^2/s^2.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from geosync_propagator.core.constants import GM_EGM96, NANOSECONDS_PER_SECOND
from geosync_propagator.core.frames import ric_matrix
from geosync_propagator.core.observation import Site
from geosync_propagator.core.prediction import OrbitState
from geosync_propagator.core.timescales import Epoch
from geosync_sim_sensor.core.records import TrackletRecord

from .association import (
    ASSIGNED,
    NEW,
    Association,
    AssociationConfig,
    AssociationError,
    associate,
)
from .association_assignment import scans

__all__ = [
    "BURN_NODE_SPACING",
    "DEFAULT_SIGMA_V",
    "MAX_BURN_NODES",
    "MIN_BURN_NODES",
    "burn_covariance",
    "burn_perturbation",
    "reacquire",
    "sigma_v_ric",
]

F64 = NDArray[np.float64]
# m/s per RIC axis: E-W stationkeeping 4 mm/s - 0.23 m/s in-track, N-S ~3 m/s cross-track
# (module docstring: what the gate then covers).
DEFAULT_SIGMA_V = (0.3, 0.3, 3.0)
BURN_NODE_SPACING = 1800.0  # s, burn times averaged over: 0.3 % quadrature error (docstring)
MIN_BURN_NODES = 8
# At most 10 days at BURN_NODE_SPACING; a longer span is averaged more coarsely: for 30 days
# 5400 s, (2 n h)^2 / 24 = 2.6 % of the hypothesis' second moment.
MAX_BURN_NODES = 480
NODE_CHUNK = 64  # burn times per vectorised step


def sigma_v_ric(sigma_v: float | ArrayLike) -> F64:
    """Return the (3,) RIC burn sigmas (m/s) of one value (isotropic) or three.

    Raises
    ------
    AssociationError
        Unless 1 or 3 finite values >= 0.

    """
    sigma = np.atleast_1d(np.asarray(sigma_v, dtype=np.float64))
    if sigma.shape not in ((1,), (3,)) or not np.all(np.isfinite(sigma) & (sigma >= 0.0)):
        raise AssociationError("maneuver sigma_v must be 1 or 3 finite values >= 0 m/s",
                               sigma_v)  # fmt: skip
    return np.broadcast_to(sigma, (3,)).copy()


def _cw_velocity_columns(n: F64, tau: F64) -> F64:
    """Clohessy-Wiltshire STM columns of the initial velocity, (..., 6, 3), Hill frame.

    ``n`` (rad/s) and ``tau`` (s, propagation time, may be negative) broadcast together;
    rows (x, y, z, x', y', z'): radial, in-track, cross-track and their rates.
    """
    s, c = np.sin(n * tau), np.cos(n * tau)
    phi = np.zeros((*np.broadcast(n, tau).shape, 6, 3))
    phi[..., 0, 0], phi[..., 0, 1] = s / n, 2.0 * (1.0 - c) / n
    phi[..., 1, 0], phi[..., 1, 1] = -2.0 * (1.0 - c) / n, (4.0 * s - 3.0 * n * tau) / n
    phi[..., 2, 2] = s / n
    phi[..., 3, 0], phi[..., 3, 1] = c, 2.0 * s
    phi[..., 4, 0], phi[..., 4, 1] = -2.0 * s, 4.0 * c - 3.0
    phi[..., 5, 2] = c
    return phi


def burn_perturbation(states: ArrayLike, delays: ArrayLike, mu: float = GM_EGM96) -> F64:
    """Return the epoch-equivalent GCRF perturbation of a unit burn (module docstring).

    Column ``a`` of ``[k]`` is the state change at ``t_0`` (m, m/s) that the linearised
    two-body motion carries into a 1 m/s change along RIC axis ``a`` at ``t_0 + delays[k]``:
    ``T Phi_CW(-delay)[:, v]``, ``T`` the Hill -> GCRF map at ``t_0``.

    Parameters
    ----------
    states : array (N, 6)
        GCRF position (m) and velocity (m/s) at ``t_0``.
    delays : array (N, K)
        s, burn times after ``t_0``.
    mu : float
        m^3/s^2.

    Returns
    -------
    ndarray (N, K, 6, 3)
        m/(m/s) = s, and (m/s)/(m/s).

    """
    states = np.atleast_2d(np.asarray(states, dtype=np.float64))
    delays = np.asarray(delays, dtype=np.float64).reshape(len(states), -1)
    r, v = states[:, :3], states[:, 3:]
    rn = np.linalg.norm(r, axis=1)
    a = 1.0 / (2.0 / rn - np.einsum("ij,ij->i", v, v) / mu)
    hill = _cw_velocity_columns(np.sqrt(mu / a**3)[:, None], -delays)  # (N, K, 6, 3)
    rot_t = np.transpose([ric_matrix(ri, vi) for ri, vi in zip(r, v, strict=True)], (0, 2, 1))
    omega = np.linalg.norm(np.cross(r, v), axis=1) / rn**2
    spin = np.zeros((len(states), 3, 3))
    spin[:, 0, 1], spin[:, 1, 0] = -omega, omega  # w x rho, w = (0, 0, omega) in RIC
    to_gcrf = np.zeros((len(states), 6, 6))
    to_gcrf[:, :3, :3] = to_gcrf[:, 3:, 3:] = rot_t
    to_gcrf[:, 3:, :3] = rot_t @ spin
    return np.einsum("nij,nkja->nkia", to_gcrf, hill)


def burn_covariance(states: ArrayLike, spans: ArrayLike, sigma_v: ArrayLike,
                    mu: float = GM_EGM96) -> F64:  # fmt: skip
    """Return the maneuver hypothesis' GCRF covariance at each state's epoch (docstring).

    Parameters
    ----------
    states : array (N, 6)
        GCRF position (m) and velocity (m/s) at each estimate's epoch ``t_0``.
    spans : array (N,)
        s, ``t_h - t_0``: burns uniform over ``[t_0, t_h]`` (negative: before ``t_0``).
    sigma_v : array (3,)
        m/s, burn sigma per RIC axis of the burn's time.
    mu : float
        m^3/s^2.

    Returns
    -------
    ndarray (N, 6, 6)
        ``Q_0``: m^2, m^2/s, m^2/s^2.

    """
    spans = np.atleast_1d(np.asarray(spans, dtype=np.float64))
    count = min(MAX_BURN_NODES, max(MIN_BURN_NODES, math.ceil(
        float(np.max(np.abs(spans))) / BURN_NODE_SPACING)))  # fmt: skip
    q = np.zeros((len(spans), 6, 6))
    for first in range(0, count, NODE_CHUNK):  # bounded memory: N x NODE_CHUNK x 6 x 3
        nodes = np.arange(first, min(first + NODE_CHUNK, count))
        delays = spans[:, None] * (nodes + 0.5) / count  # (N, chunk) midpoint rule
        weighted = burn_perturbation(states, delays, mu) * np.asarray(sigma_v, dtype=np.float64)
        q += np.einsum("nkia,nkja->nij", weighted, weighted)
    q /= count
    return 0.5 * (q + np.transpose(q, (0, 2, 1)))


def reacquire(
    tracklets: Sequence[TrackletRecord],
    first: Sequence[Association],
    sites: Mapping[str, Site],
    catalogue: Mapping[str, OrbitState],
    sigma_v: float | ArrayLike = DEFAULT_SIGMA_V,
    config: AssociationConfig | None = None,
    srp: Mapping[str, tuple[float, float, float]] | None = None,
) -> dict[int, Association]:
    """Re-acquire the NEW tracklets of a batch under the maneuver hypothesis (docstring).

    Parameters
    ----------
    tracklets : sequence of TrackletRecord
        The batch, as given to ``associate``.
    first : sequence of Association
        ``associate``'s decisions on them (same order).
    sites, catalogue, config, srp
        As for ``associate``.
    sigma_v : float or (3,) array
        m/s, burn sigma, isotropic or per RIC axis (``sigma_v_ric``); 0 disables the pass.

    Returns
    -------
    dict index -> Association
        The second pass's decision on each first-pass NEW tracklet (index into
        ``tracklets``) that met left-over objects: ASSIGNED = re-acquired (``statistic`` its
        widened d^2), NEW or AMBIGUOUS = left NEW (``statistic`` the smallest widened d^2,
        NaN if no object passed the pre-gate); ``candidates`` counts left-over objects.
        Empty if ``sigma_v`` is 0 or nothing was left NEW.

    Raises
    ------
    AssociationError
        For decisions not matching the tracklets, bad ``sigma_v``, or ``associate``'s errors.

    """
    sigma = sigma_v_ric(sigma_v)
    if len(first) != len(tracklets) or any(
        a.tracklet_id != t.tracklet_id for a, t in zip(first, tracklets, strict=False)
    ):
        raise AssociationError("decisions do not match the tracklets",
                               [a.tracklet_id for a in first])  # fmt: skip
    rows = [k for k, a in enumerate(first) if a.decision == NEW]
    if not np.any(sigma > 0.0) or not rows:
        return {}
    scan = scans(tracklets)
    present: dict[int, set[str]] = {}  # scan -> objects ASSIGNED in it by the first pass
    for k, a in enumerate(first):
        if a.decision == ASSIGNED:
            present.setdefault(int(scan[k]), set()).add(a.object_id)
    groups: dict[frozenset[str], list[int]] = {}
    for k in rows:
        groups.setdefault(frozenset(present.get(int(scan[k]), ())), []).append(k)
    last_ns = max(tracklets[k].observations[-1].stamp_ns for k in rows)
    horizon = Epoch.from_utc_posix(last_ns // NANOSECONDS_PER_SECOND,
                                   last_ns % NANOSECONDS_PER_SECOND)  # fmt: skip
    ids = list(catalogue)
    orbits = [catalogue[i] for i in ids]
    q = burn_covariance(np.array([o.state for o in orbits]),
                        np.array([horizon - o.epoch for o in orbits]), sigma)  # fmt: skip
    widened = {i: replace(o, covariance=q[k] if o.covariance is None else o.covariance + q[k])
               for k, (i, o) in enumerate(zip(ids, orbits, strict=True))}  # fmt: skip
    result = {}
    for taken, members in groups.items():
        candidates = {i: o for i, o in widened.items() if i not in taken}
        if not candidates:
            continue
        second = associate([tracklets[k] for k in members], sites, candidates, config, srp)
        result.update(zip(members, second, strict=True))
    return result
