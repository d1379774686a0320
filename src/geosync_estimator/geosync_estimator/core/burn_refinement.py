"""Refining a burn's estimate with the post-burn windows after its first multi-night one.

A burn is first estimated from the detecting night's post-burn fit (``ManeuverEvent``
revision 0) and again from the first converged multi-night post-burn estimate (revision 1:
the post-burn test's pass, or an awaiting track's first fit). That estimate still rests on
one or two nights after the burn: an angles-only arc of a night leaves the range, hence the
radial position, uncertain by kilometres, and the burn epoch (where the two orbits cross)
and a radial or off-axis dv trade against each other (``maneuver_estimation``, *Limits*).
Each later post-burn window adds a night to the post-burn estimate, so the burn is refined:

* after the revision that opened it (:func:`refining`), the burn stays open for
  ``windows`` more converged post-burn windows of its object (``refine_left``);
* each re-estimates the burn (``maneuver_estimation.estimate_burn``, the same pre-burn
  estimate and gap) from the window's estimate (:func:`refined`); the new estimate is
  published as the next revision only if its dv covariance is tighter (a smaller trace,
  ``dv_trace``) than the latest one published: for a consistent estimate more post-burn
  data can only shrink it, so a wider one comes from a post-burn fit that went wrong and is
  not published;
* the burn closes after the last of those windows; a new detection of its object replaces
  it.

Measured before building it (session 8, offline, on the 21-night core run's
``estimates.csv``): re-estimating each detected burn >= 5 cm/s from the next post-burn
estimates with this rule put 31 of 38 burns within the dv goal, against 26 of 38 at
revision 1; publishing every later estimate without the rule put one 82 mm/s burn at 8
times its goal (its dv sigma 6.8 mm/s against 0.3 mm/s one window before). Built, on the
same run through the core loop (``bench/bench_operations.py --mode core``): 26 of 41 burns
within the goal at revision 1, 32 of 41 refined (median ratio to the goal 0.35 -> 0.16).

Time: epochs are :class:`Epoch`; dv RIC m/s.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .maneuver_estimation import BurnEstimate
from .maneuver_tracking import NightTest

__all__ = ["REFINE_WINDOWS", "refined", "refining"]

#: Converged post-burn windows a burn is refined with after its first multi-night estimate
#: (offline, session 8: the second and third post-burn windows gave most of the gain).
REFINE_WINDOWS = 3


def _trace(burn: BurnEstimate | None) -> float:
    return float("inf") if burn is None else float(np.trace(burn.dv_covariance))


def refining(test: NightTest, burn: BurnEstimate | None, revision: int,
             windows: int = REFINE_WINDOWS) -> NightTest | None:
    """Return the open burn after its revision ``revision`` (estimate ``burn``) was published.

    The burn ``test`` stays open for ``windows`` (>= 0) more converged post-burn windows;
    None when ``windows`` is 0 (closed). ``burn`` None: published without a dv.
    """
    if windows < 0:
        raise ValueError(f"windows must be >= 0: {windows!r}")
    if windows == 0:
        return None
    return replace(test, awaiting=False, revision=revision, refine_left=windows,
                   dv_trace=_trace(burn))


def refined(test: NightTest, burn: BurnEstimate | None) -> tuple[bool, NightTest | None]:
    """Return whether ``burn`` is published (as ``test.revision + 1``) and the open burn after.

    ``test``: a burn being refined (``refine_left`` > 0); ``burn``: its estimate from the
    next converged post-burn window (None: it could not be estimated). Published when its dv
    covariance's trace is below ``test.dv_trace``. The open burn after it has one window
    less (None: closed).
    """
    if test.refine_left < 1:
        raise ValueError(f"the burn is not being refined: refine_left {test.refine_left!r}")
    publish = _trace(burn) < test.dv_trace
    left = test.refine_left - 1
    if left == 0:
        return publish, None
    return publish, replace(test, revision=test.revision + publish, refine_left=left,
                            dv_trace=_trace(burn) if publish else test.dv_trace)
