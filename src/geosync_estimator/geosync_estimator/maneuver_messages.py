"""Messages of the estimator's maneuver detection and characterisation.

:func:`maneuver_event` builds ``geosync_msgs/ManeuverEvent`` from a detection
(``core.maneuver_tracking.NightTest``) and its burn estimate
(``core.maneuver_estimation.BurnEstimate``); :func:`fill_characterisation` and
:func:`fill_srp` fill the fields ``OrbitEstimate`` gained with issue 12.

Without a burn estimate (the post-burn fit did not converge, or the estimation failed) the
event still says what is known: the burn lies in the gap, so ``burn_epoch`` is its middle,
``burn_epoch_sigma`` the standard deviation of a uniform epoch over it (``gap / sqrt(12)``)
and ``[burn_epoch_min, burn_epoch_max]`` the gap itself; ``dv_ric`` and ``dv_covariance``
are NaN.

A burn located inside its night (``NightTest.location``) is published as the NightTest says:
``last_pre_burn_stamp`` / ``first_post_burn_stamp`` are the observations around the located
break, and the pre-burn estimate is the prior updated with the night's pre-burn part, whose
epoch is the night's estimate epoch ``t_c``: ``pre_burn_epoch`` is then that epoch (after the
burn; the estimate holds no observation after ``last_pre_burn_stamp``), equal to
``post_burn_epoch`` for the detection's own event.
"""

from __future__ import annotations

import math

import numpy as np

from geosync_estimator.core.batch import FitResult
from geosync_estimator.core.characterisation import Characterisation
from geosync_estimator.core.maneuver_estimation import BurnEstimate
from geosync_estimator.core.maneuver_tracking import NightTest
from geosync_msgs.msg import ManeuverEvent, OrbitEstimate
from geosync_propagator.conversions import stamp_from_epoch
from geosync_propagator.core.forces import ForceModel
from geosync_propagator.core.timescales import Epoch

#: Parameter name of a solved C_r (``BatchSettings.solve_cr``) in ``FitResult``.
CR_PARAMETER = "cr"


def maneuver_event(object_id: str, test: NightTest, burn: BurnEstimate | None,
                   post_epoch: Epoch, revision: int = 0) -> ManeuverEvent:
    """Return the event of the burn ``test`` detected (``burn``: its estimate, or None).

    ``post_epoch`` is the epoch of the post-burn estimate (the window's); ``revision`` 0 at
    detection, 1 when re-estimated from the first converged multi-night post-burn window.
    """
    a = test.assessment
    msg = ManeuverEvent(object_id=object_id, revision=revision)
    msg.header.stamp = stamp_from_epoch(test.detected_at)  # the night's last observation
    msg.header.frame_id = "gcrf"
    msg.residual_chi2, msg.residual_dof = float(a.residual_chi2), int(a.residual_dof)
    msg.residual_gate = float(a.residual_gate)
    msg.element_chi2 = [float(v) for v in a.element_chi2]
    msg.element_gate, msg.element_group = float(a.element_gate), a.element_group
    msg.false_alarm_probability = float(a.false_alarm_probability)
    msg.last_pre_burn_stamp = stamp_from_epoch(test.last_pre)
    msg.first_post_burn_stamp = stamp_from_epoch(test.first_post)
    msg.pre_burn_epoch = stamp_from_epoch(test.prior.epoch)
    msg.post_burn_epoch = stamp_from_epoch(post_epoch)
    gap = test.first_post - test.last_pre
    if burn is None:
        epoch, sigma = test.last_pre + 0.5 * gap, gap / math.sqrt(12.0)
        window = (test.last_pre, test.first_post)
        dv, cov = np.full(3, np.nan), np.full((3, 3), np.nan)
    else:
        epoch, sigma, window = burn.epoch, burn.sigma, burn.window
        dv, cov = burn.dv_ric, burn.dv_covariance
    msg.burn_epoch, msg.burn_epoch_sigma = stamp_from_epoch(epoch), float(sigma)
    msg.burn_epoch_min, msg.burn_epoch_max = (stamp_from_epoch(e) for e in window)
    msg.dv_ric = [float(v) for v in dv]
    msg.dv_covariance = np.asarray(cov, float).ravel().tolist()
    return msg


def fill_characterisation(msg: OrbitEstimate, verdict: Characterisation, estimates: int) -> None:
    """Fill ``msg``'s characterisation fields from ``verdict`` over ``estimates`` records."""
    msg.characterisation, msg.characterisation_reason = verdict.verdict, verdict.reason
    msg.characterisation_estimates, msg.maneuvers_detected = estimates, verdict.burns
    msg.drift_rate, msg.drift_rate_sigma = float(verdict.drift_rate), float(verdict.drift_sigma)


def fill_srp(msg: OrbitEstimate, result: FitResult, force: ForceModel, cr: float, area: float,
             mass: float) -> None:
    """Fill ``srp_cr_area_to_mass`` (m^2/kg) and its sigma from the fit ``result``.

    A solved C_r (its value and 1-sigma) times the force model's area / mass; else the
    configured ``cr * area / mass`` (kg, m^2), sigma 0.
    """
    if CR_PARAMETER in result.parameter_names:
        value, sigma = result.parameter(CR_PARAMETER)
        scale = force.area / force.mass
        msg.srp_cr_area_to_mass, msg.srp_cr_area_to_mass_sigma = value * scale, sigma * scale
    else:
        msg.srp_cr_area_to_mass, msg.srp_cr_area_to_mass_sigma = cr * area / mass, 0.0
