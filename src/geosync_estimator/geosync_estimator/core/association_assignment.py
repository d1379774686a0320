"""Assignment of a night's tracklets to catalogue objects (``core.association``).

Scans
    Tracklets of one site whose time spans overlap (chained) form a scan; in a scan an
    object owns at most one tracklet.
Assignment
    The gated pairs form a bipartite graph (tracklets, (scan, object)); each connected
    component is solved by
    ``scipy.optimize.linear_sum_assignment`` with cost ``d^2``, gated-out pairs infeasible
    and a "no match" column per tracklet at the gate cost (so a tracklet is assigned only
    when that beats leaving it new). No ``ln det S`` term: among the candidates of one
    tracklet it would favour the better-known object at equal ``d^2``, but with the
    no-match option at a fixed cost it would also turn a gated tracklet of a poorly known
    object into "new"; the gate and the one-to-one constraint decide, and near ties are
    flagged instead (below). Ambiguity: for each assigned pair of a component with more than
    one tracklet or object, the component is solved again with that pair forbidden; if
    the tracklet then goes to another object and the total cost grows by less than
    ``ambiguity_margin`` (default ``2 ln 100``: the chosen hypothesis less than 100 times
    as likely), the decision is AMBIGUOUS (two co-located objects the data cannot tell
    apart: the tracklet is not given to either).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from geosync_sim_sensor.core.records import TrackletRecord

__all__ = ["assign", "scans"]

F64 = NDArray[np.float64]


def scans(tracklets: Sequence[TrackletRecord]) -> NDArray[np.intp]:
    """Scan index per tracklet: one site, time spans overlapping (chained)."""
    scan = np.empty(len(tracklets), dtype=np.intp)
    spans = sorted(
        range(len(tracklets)), key=lambda j: (tracklets[j].site_id, tracklets[j].stamp_ns)
    )
    current, site, end = -1, None, 0
    for j in spans:
        t = tracklets[j]
        if t.site_id != site or t.stamp_ns > end:
            current, site, end = current + 1, t.site_id, t.observations[-1].stamp_ns
        end = max(end, t.observations[-1].stamp_ns)
        scan[j] = current
    return scan


def _solve(cost: F64, gate: float) -> tuple[NDArray[np.intp], float]:
    """Assign rows to columns or to their own no-match column; return (column | -1, total)."""
    n, m = cost.shape
    full = np.full((n, m + n), np.inf)
    full[:, :m] = np.where(cost <= gate, cost, np.inf)
    full[np.arange(n), m + np.arange(n)] = gate
    rows, cols = linear_sum_assignment(full)
    assigned = np.where(cols < m, cols, -1)
    return assigned[np.argsort(rows)], float(full[rows, cols].sum())


def assign(
    scan: NDArray[np.intp],
    j: NDArray[np.intp],
    obj: NDArray[np.intp],
    d2: F64,
    gate: float,
    margin: float,
) -> tuple[NDArray[np.intp], NDArray[np.bool_]]:
    """Return the assigned object per tracklet (-1 none) and ambiguity flags (module docstring).

    ``scan`` (J,) is each tracklet's scan (:func:`scans`); ``j``, ``obj``, ``d2`` the
    candidate pairs (tracklet index, object index, d^2); ``gate`` the gate on d^2 and
    ``margin`` the ambiguity margin (d^2 units).
    """
    n_tracklets = scan.size
    inside = d2 <= gate
    j, obj, d2 = j[inside], obj[inside], d2[inside]
    owner = np.full(n_tracklets, -1, dtype=np.intp)
    ambiguous = np.zeros(n_tracklets, dtype=bool)
    if j.size == 0:
        return owner, ambiguous
    keys, key_of = np.unique(np.stack([scan[j], obj]), axis=1, return_inverse=True)
    key_of = key_of.ravel()
    graph = coo_matrix(
        (np.ones(j.size), (j, n_tracklets + key_of)), shape=(n_tracklets + keys.shape[1],) * 2
    )
    _, label = connected_components(graph, directed=False)
    component = label[j]
    alone = np.bincount(component)[component] == 1  # one pair: one tracklet, one object
    owner[j[alone]] = obj[alone]
    shared = np.flatnonzero(~alone)
    order = shared[np.argsort(component[shared], kind="stable")]
    bounds = np.flatnonzero(np.diff(component[order])) + 1
    for members in np.split(order, bounds) if order.size else []:
        rows, row_of = np.unique(j[members], return_inverse=True)
        cols, col_of = np.unique(key_of[members], return_inverse=True)
        cost = np.full((rows.size, cols.size), np.inf)
        cost[row_of, col_of] = d2[members]
        chosen, total = _solve(cost, gate)
        for r, c in enumerate(chosen):
            if c < 0:
                continue
            owner[rows[r]] = keys[1, cols[c]]
            trial = cost.copy()
            trial[r, c] = np.inf
            alternative, other = _solve(trial, gate)
            ambiguous[rows[r]] = (alternative[r] >= 0
                                  and other - total < margin)  # fmt: skip
    return owner, ambiguous
