"""Impulsive burns in a truth propagation: Δv in RIC, applied at their epochs.

A burn at ``t_b`` (s since the object's epoch) changes the velocity instantaneously by
``M^T dv_ric``, ``M = frames.ric_matrix(r, v)`` of the **pre-burn** state (rows R = r/|r|,
I = C x R, C = r x v / |r x v|, GCRF); the position is continuous. A state at exactly
``t_b`` is the post-burn one. :func:`propagate_with_burns` integrates from burn to burn
(each leg restarted from the post-burn state, so the integrator never steps across the
velocity jump) and lets a planner (:mod:`.stationkeeping`) look at the truth's own
trajectory at its check times and add burns.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from geosync_propagator.core.frames import ric_matrix

__all__ = ["BurnPlanner", "ExecutedBurn", "PendingBurn", "Segment", "apply_burn", "constant",
           "propagate_with_burns"]

#: ``segment(t0, x0, times)``: GCRF states (len(times), 6) at ``times`` (s, increasing,
#: all >= t0) of the coasting trajectory through ``x0`` (m, m/s) at ``t0``.
Segment = Callable[[float, NDArray[np.float64], NDArray[np.float64]], NDArray[np.float64]]


@dataclass(frozen=True)
class PendingBurn:
    """A burn to execute at ``t_s`` (s since the object's epoch).

    ``dv`` gives the Δv (m/s, pre-burn RIC) from the state (GCRF, m, m/s) at ``t_s``;
    ``source`` says who planned it ("scenario", "east-west", "north-south", ...).
    """

    t_s: float
    dv: Callable[[NDArray[np.float64]], NDArray[np.float64]]
    source: str


@dataclass(frozen=True)
class ExecutedBurn:
    """A burn as executed: time (s since the object's epoch), Δv (m/s, RIC), its source."""

    t_s: float
    dv_ric_mps: tuple[float, float, float]
    source: str


class BurnPlanner(Protocol):
    """Adds burns at its check times from the truth's own trajectory."""

    def next_check(self, t_s: float) -> float:
        """Return the first check time strictly after ``t_s`` (s; inf = no more)."""

    def plan(self, t_s: float, state: NDArray[np.float64],
             segment: Segment) -> list[PendingBurn]:
        """Return the burns (at ``t_s`` or later) decided from ``state`` at ``t_s``."""


def apply_burn(state: ArrayLike, dv_ric_mps: ArrayLike) -> NDArray[np.float64]:
    """Return the GCRF state (m, m/s) after the impulsive RIC Δv (m/s) at ``state``."""
    x = np.array(state, dtype=np.float64)
    x[3:] += ric_matrix(x[:3], x[3:]).T @ np.asarray(dv_ric_mps, dtype=np.float64)
    return x


def constant(dv_ric_mps: Sequence[float]) -> Callable[[NDArray[np.float64]], NDArray]:
    """Return the ``PendingBurn.dv`` of a fixed RIC Δv (m/s)."""
    dv = np.array(dv_ric_mps, dtype=np.float64)
    return lambda _state: dv


def propagate_with_burns(segment: Segment, state0: ArrayLike, t_out: ArrayLike,
                         burns: Sequence[PendingBurn] = (),
                         planner: BurnPlanner | None = None,
                         ) -> tuple[NDArray[np.float64], list[ExecutedBurn]]:
    """Propagate through burns; return the states at ``t_out`` and the executed burns.

    Parameters
    ----------
    segment : Segment
        The coasting propagation (e.g. DOP853 with the object's force model).
    state0 : array_like (6,)
        GCRF state (m, m/s) at t = 0.
    t_out : array_like (N,)
        Output times, s, increasing, all >= 0.
    burns : sequence of PendingBurn
        Burns at times > 0 (the scenario's); those after ``t_out[-1]`` are not executed.
    planner : BurnPlanner, optional
        Consulted at each of its check times up to ``t_out[-1]``.

    """
    times = np.asarray(t_out, dtype=np.float64)
    if times.size and (times[0] < 0.0 or np.any(np.diff(times) < 0.0)):
        raise ValueError("t_out must be increasing and >= 0")
    end = float(times[-1]) if times.size else 0.0
    pending = sorted(burns, key=lambda b: b.t_s)
    out = np.empty((times.size, 6))
    executed: list[ExecutedBurn] = []
    t, x, i = 0.0, np.asarray(state0, dtype=np.float64), 0
    check = planner.next_check(t) if planner else math.inf
    while True:
        t_next = min(check, pending[0].t_s if pending else math.inf)
        if t_next > end:  # no more events among the outputs: coast to the end
            out[i:] = segment(t, x, times[i:])
            return out, executed
        j = int(np.searchsorted(times, t_next, side="left"))  # outputs before the event
        states = segment(t, x, np.append(times[i:j], t_next))
        out[i:j], x, t, i = states[:-1], states[-1], t_next, j
        while pending and pending[0].t_s <= t:
            burn = pending.pop(0)
            dv = np.asarray(burn.dv(x), dtype=np.float64)
            x = apply_burn(x, dv)
            executed.append(ExecutedBurn(t, (float(dv[0]), float(dv[1]), float(dv[2])),
                                         burn.source))
        if planner is not None and check <= t:
            pending = sorted([*pending, *planner.plan(t, x, segment)], key=lambda b: b.t_s)
            check = planner.next_check(t)
