"""Night-level decision of AMBIGUOUS tracklets: one object's tracklets decided together.

A single tracklet of an object whose catalogue neighbours are within its gate (a co-located
cluster, an estimate restarted with a wide covariance, a duplicate entry of the same object)
is AMBIGUOUS (:mod:`.association_assignment`) when the best assignment beats the next by
less than the ambiguity margin ``m`` (``2 ln 100``). The evidence of one object's several
tracklets of a batch (same site in successive scans, other sites' in overlapping ones) adds
up; this module combines it and decides the groups that it makes decisive.

Rivals
    The rivals of a tracklet are its gated objects (``d^2`` within the single gate).
Groups: tracklets one object could have made
    Assigned and AMBIGUOUS tracklets with the same rivals (two or more) form a group if it
    holds an AMBIGUOUS one. A group is *linked* (taken as the successive detections of ONE
    object, which of the rivals being the question) when it holds at most one tracklet per
    scan (scans: :func:`.association_assignment.scans`) and at least two tracklets: a
    catalogued object in a scan's field yields a tracklet, so two rivals that are both there
    show two tracklets with those rivals in the scans they share. A group with two tracklets
    in one scan is two objects among its rivals, which one tracklet cannot tell apart: its
    tracklets stay AMBIGUOUS. (Two rivals seen in disjoint scans only, each never in the
    other's, would be taken as one: the joint gate below refuses the group when their
    tracks differ by more than the noise, and the assigned members must agree.)
Group statistic, two models bracketing the truth
    For the hypothesis "the group's n tracklets are object X" the residual attributables
    ``r_i = n_i + e_i`` (tracklet noise ``n_i ~ N(0, T_i)``, independent; prediction error
    ``e_i`` with covariance ``P_i``) give, with 4n degrees of freedom:

    * independent: ``D = sum_i r_i^T (T_i + P_i)^-1 r_i``, the sum of the single ``d^2``,
      covariance ``blockdiag(T_i + P_i)``;
    * common: per site, one prediction error linear in time over the group's span,
      ``e_i = H_i e``, ``H_i = [[I, dt_i I], [0, I]]`` (``dt_i`` s from the site's reference
      tracklet ``m``, the one nearest its members' mean time), ``e ~ N(0, P_m)``; by
      Woodbury, ``D = sum_i r_i^T T_i^-1 r_i - b^T P_m (I + M P_m)^-1 b`` with
      ``b = sum_i H_i^T T_i^-1 r_i`` and ``M = sum_i H_i^T T_i^-1 H_i``, and
      ``ln det = sum_i ln det T_i + ln det(I + M P_m)`` (matrix determinant lemma); summed
      over sites (the sites' angles map the state error differently).

    The errors of one object's predictions hours apart are neither independent nor one
    linear offset; both models are required to agree.
Decision
    Group gate: ``D <= chi2.ppf(gate_probability, 4 n)`` in either model (the single gate's
    false-alarm level with 4n dof; scipy.stats.chi2). Cost: ``D + ln det``, i.e. -2 ln of
    the group's Gaussian likelihood up to a constant shared by the rivals (the ``ln det``
    term, left out of the single assignment where it would weigh against the no-match
    option, here only compares rivals: an estimate with a wide covariance explains any
    offset cheaply in ``D`` and pays for it in ``ln det``). The group is decided for X when
    X is gated, has the smallest cost in both models, beats every other rival's by at least
    ``m`` in both (the group at least 100 times likelier under X than under any rival), is
    the object of every member already ASSIGNED, and owns no other tracklet in the group's
    scans (one object per tracklet per scan). Groups are decided in order of their weaker
    margin, the most decisive first. Otherwise the tracklets keep their single decisions
    (AMBIGUOUS): a wrong assignment costs more than an undecided one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.stats import chi2

__all__ = ["GroupInput", "decide_groups"]

F64 = NDArray[np.float64]
DOF = 4  # per tracklet: (angle_1, angle_2, rate_1, rate_2)


@dataclass(frozen=True)
class GroupInput:
    """What the group decision needs of a batch (J tracklets, P candidate pairs).

    Attributes
    ----------
    scan, site : ndarray (J,) int
        Each tracklet's scan and site index.
    mid : ndarray (J,)
        s, each tracklet's mid time after any common reference (UTC differences).
    tracklet_covariance : ndarray (J, 4, 4)
        Attributable covariances ``T`` (rad, rad/s).
    j, obj : ndarray (P,) int
        Pairs: tracklet and object index.
    d2 : ndarray (P,)
        ``d^2`` of each pair.
    residual : ndarray (P, 4)
        Residual attributables ``r`` (angle_1 wrapped).
    prediction_covariance : ndarray (P, 4, 4)
        ``P`` of each pair's predicted attributable.

    """

    scan: NDArray[np.intp]
    site: NDArray[np.intp]
    mid: F64
    tracklet_covariance: F64
    j: NDArray[np.intp]
    obj: NDArray[np.intp]
    d2: F64
    residual: F64
    prediction_covariance: F64


def _independent(data: GroupInput, members: NDArray[np.intp],
                 pairs: NDArray[np.intp]) -> tuple[float, float]:  # fmt: skip
    """Return the independent model's ``D`` and ``ln det`` of its covariance (module doc)."""
    s = data.tracklet_covariance[members] + data.prediction_covariance[pairs]
    return float(data.d2[pairs].sum()), float(np.linalg.slogdet(s)[1].sum())


def _common(data: GroupInput, members: NDArray[np.intp],
            pairs: NDArray[np.intp]) -> tuple[float, float]:  # fmt: skip
    """Return the common-error model's ``D`` and ``ln det`` (module doc), sites summed.

    ``ln det`` by the matrix determinant lemma: ``sum_i ln det T_i + ln det(I + M P_m)``.
    """
    total, logdet = 0.0, 0.0
    for site in np.unique(data.site[members]):
        here = data.site[members] == site
        k, p = members[here], pairs[here]
        t = data.mid[k]
        ref = int(np.argmin(np.abs(t - t.mean())))
        h = np.zeros((k.size, 4, 4))
        h[:, [0, 1, 2, 3], [0, 1, 2, 3]] = 1.0
        h[:, 0, 2] = h[:, 1, 3] = t - t[ref]
        tinv = np.linalg.inv(data.tracklet_covariance[k])
        r = data.residual[p]
        w = np.einsum("nij,nj->ni", tinv, r)
        b = np.einsum("nji,nj->i", h, w)
        m = np.einsum("nji,njk,nkl->il", h, tinv, h)
        p0 = data.prediction_covariance[p[ref]]
        total += float(np.einsum("ni,ni->", r, w)
                       - b @ p0 @ np.linalg.solve(np.eye(4) + m @ p0, b))  # fmt: skip
        logdet += float(np.linalg.slogdet(data.tracklet_covariance[k])[1].sum()
                        + np.linalg.slogdet(np.eye(4) + m @ p0)[1])  # fmt: skip
    return total, logdet


def _groups(data: GroupInput, owner: NDArray[np.intp], ambiguous: NDArray[np.bool_],
            gate: float) -> dict[tuple[int, ...], list[int]]:  # fmt: skip
    """Return the linked groups of assigned or AMBIGUOUS tracklets by rivals (module doc)."""
    inside = np.flatnonzero((data.d2 <= gate) & (owner[data.j] >= 0))
    inside = inside[np.lexsort((data.obj[inside], data.j[inside]))]
    bounds = np.flatnonzero(np.diff(data.j[inside])) + 1
    groups: dict[tuple[int, ...], list[int]] = {}
    for pairs in np.split(inside, bounds) if inside.size else []:
        if pairs.size >= 2:
            groups.setdefault(tuple(data.obj[pairs].tolist()), []).append(int(data.j[pairs[0]]))
    return {key: members for key, members in groups.items()
            if len(members) >= 2 and ambiguous[members].any()
            and np.unique(data.scan[members]).size == len(members)}  # fmt: skip


def decide_groups(
    data: GroupInput,
    owner: NDArray[np.intp],
    ambiguous: NDArray[np.bool_],
    gate_probability: float,
    margin: float,
) -> tuple[NDArray[np.intp], NDArray[np.bool_]]:
    """Decide linked groups of AMBIGUOUS tracklets (module docstring).

    Parameters
    ----------
    data : GroupInput
        The batch's tracklets and candidate pairs.
    owner, ambiguous : ndarray (J,)
        The single assignment's object per tracklet (-1 none) and AMBIGUOUS flags.
    gate_probability : float
        The single gate's quantile; the group gates are chi-square quantiles at it.
    margin : float
        The ambiguity margin (d^2 units).

    Returns
    -------
    owner, ambiguous : ndarray (J,)
        Updated copies: a decided group's tracklets go to its object, no longer AMBIGUOUS.

    """
    owner, ambiguous = owner.copy(), ambiguous.copy()
    gate = float(chi2.ppf(gate_probability, DOF))
    groups = _groups(data, owner, ambiguous, gate)
    linked = np.isin(data.j, [k for members in groups.values() for k in members])
    pair_of = {(int(data.j[p]), int(data.obj[p])): int(p) for p in np.flatnonzero(linked)}
    decisions = []
    for rivals, members in groups.items():
        k = np.array(members)
        group_gate = float(chi2.ppf(gate_probability, DOF * k.size))
        stats = []  # per rival: D and ln det of each model
        for x in rivals:
            pairs = np.array([pair_of[(int(i), x)] for i in k])
            stats.append((*_independent(data, k, pairs), *_common(data, k, pairs)))
        d = np.array(stats)[:, [0, 2]]  # (rivals, 2 models)
        cost = d + np.array(stats)[:, [1, 3]]  # -2 ln likelihood + constant
        order = np.argsort(cost, axis=0)
        best = order[0, 0]
        decided = k[~ambiguous[k]]
        if (order[0, 1] != best or d[best].min() > group_gate
                or (owner[decided] != rivals[best]).any()):
            continue
        weaker = min(cost[order[1, 0], 0] - cost[best, 0], cost[order[1, 1], 1] - cost[best, 1])
        if weaker >= margin:
            decisions.append((weaker, rivals[best], k))
    for _, x, k in sorted(decisions, key=lambda d: -d[0]):
        others = np.setdiff1d(np.flatnonzero(owner == x), k)
        if np.isin(data.scan[k], data.scan[others]).any():
            continue
        owner[k], ambiguous[k] = x, False
    return owner, ambiguous
