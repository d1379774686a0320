"""estimator_node over real DDS: a high area-to-mass object's solved C_r is carried across
its gaps, so its burn-free nights are not taken for maneuvers.

One GEO object (TDRS 8's orbit; truth two-body + SRP with C_r A/m = 2 m^2/kg, the high
area-to-mass debris of the operations benchmark, 0.55-4 m^2/kg; no burn; 2 arcsec noise,
300 s cadence, AMOS) is simulated for four nights and sent to an in-process
``EstimatorNode`` with ``solve_cr`` and ``cr_sigma`` 50 (bench/bench_operations.py's
estimator) and the configured C_r A/m of TDRS 8 (0.052 m^2/kg). Windows of two nights:
(1, 2), (2, 3), (3, 4); nights 3 and 4 are tested against the previous estimate.

Why the test fails without the solved C_r carried (the estimate's ``PriorEstimate.cr``):
bridged over the day from its estimate to the next night with the configured C_r, the prior
misses the SRP acceleration (C_r A/m - 0.052) P_sun = 1.95 x 4.56e-6 = 8.9e-6 m/s^2: up to
0.5 a t^2 = 33 km after a day (~190 arcsec at GEO range) against 2 arcsec noise, so night 3
is a detection (measured with the node before the fix: residual chi2 1.75e5 against a gate
of 304). With it carried, the two nights are burn-free tests at a false-alarm probability
of 1e-4 each: a spurious detection fails the test with probability <= 2e-4 (union bound;
seeds fixed, so a pass is reproducible), and each of the three windows fails its residual
chi-square test at 1e-4 (<= 3e-4).

After the fits the node is stopped and started again on its ``state_dir``: the restored
prior keeps the C_r (``StateStore`` table ``priors``).
"""

from __future__ import annotations

import pytest
from rclpy.parameter import Parameter
from scipy.stats import norm
from test_estimator_maneuvers import _fit_all, _node_and_peer

from geosync_estimator.estimator_node import EstimatorNode
from geosync_propagator.core.forces import DEFAULT_AREA, DEFAULT_CR, DEFAULT_MASS
from geosync_sim_sensor.core.scenario import scenario_from_dict
from geosync_sim_sensor.core.simulator import simulate

#: kg, m^2, C_r of the simulated object: C_r A/m = 2 m^2/kg
MASS, AREA, CR = 10.0, 20.0, 1.0
TRUE_CRAM = CR * AREA / MASS
#: the estimator's configured C_r A/m (its mass, area and C_r: TDRS 8's), m^2/kg
CONFIGURED_CRAM = DEFAULT_CR * DEFAULT_AREA / DEFAULT_MASS
#: a priori 1-sigma of the solved C_r (bench_operations' ESTIMATOR), dimensionless
CR_SIGMA = 50.0
FORCES = "twobody,srp"
PARAMETERS = {"forces": FORCES, "solve_cr": True, "cr_sigma": CR_SIGMA,
              "diagnostics_period": 0.2}  # fmt: skip
NIGHTS = 4
FITS = NIGHTS - 1  # windows (1, 2), (2, 3), (3, 4)
#: Each published C_r A/m is Gaussian about the truth with its published sigma (linear
#: least squares with the true 2 arcsec noise; SRP is linear in C_r), so the test accepts
#: z sigma with z the two-sided quantile that the union of the FITS estimates exceeds with
#: probability 1e-3 (3.59).
Z = float(norm.isf(1e-3 / (2 * FITS)))


def scenario() -> dict:
    """The high area-to-mass object, burn-free, over NIGHTS nights from 2005-07-02."""
    return {
        "objects": [{"id": "HAM", "forces": FORCES, "mass_kg": MASS, "area_m2": AREA,
                     "cr": CR}],
        "noise": {"seed": 11},
        "schedule": {"nights": NIGHTS, "cadence_s": 300.0, "truth_step_s": 300.0},
    }  # fmt: skip


def pull_bound(sigma: float) -> float:
    """m^2/kg, the most the C_r a priori pulls a solved C_r A/m of ``sigma`` off the truth.

    The a priori (1-sigma ``s_ap`` = CR_SIGMA A/m, centred on the configured C_r in the first
    window, on the previous estimate's, nearer the truth, in later ones) moves the linear
    least-squares estimate by (sigma / s_ap)^2 (centre - truth) at most.
    """
    s_ap = CR_SIGMA * DEFAULT_AREA / DEFAULT_MASS
    return (sigma / s_ap) ** 2 * abs(CONFIGURED_CRAM - TRUE_CRAM)


@pytest.mark.slow
def test_a_high_area_to_mass_object_keeps_its_solved_cr_and_no_burn_is_seen(ros_context,
                                                                            tmp_path):
    sim = simulate(scenario_from_dict(scenario()))
    node, peer = _node_and_peer(ros_context, sim, {**PARAMETERS, "state_dir": str(tmp_path)})
    try:
        values = _fit_all(node, peer, sim, fits=FITS)
        kept = node._previous["HAM"]
    finally:
        node.destroy_node()
    try:
        restarted = EstimatorNode(context=ros_context, parameter_overrides=[
            Parameter(k, value=v) for k, v in {**PARAMETERS, "state_dir": str(tmp_path)}.items()])
        restored = restarted._previous["HAM"]
        restarted.destroy_node()
    finally:
        peer.node.destroy_node()
    estimates = peer.estimates
    messages = [e.message for e in estimates]
    assert not peer.events, [(e.header.stamp, e.residual_chi2) for e in peer.events]
    assert values["maneuvers_detected"] == "0" and values["maneuver_nights_clear"] == "2", values
    assert values["maneuver_not_assessed.no_prior"] == "1", values  # the first window
    assert values["maneuver_assessment_failures"] == "0", values
    assert values["fits_converged"] == str(FITS), messages
    assert values["fits_inconsistent"] == "0", messages
    for e in estimates:
        sigma = e.srp_cr_area_to_mass_sigma
        # C_r is observable in two nights: the test below tells the truth from the configured
        # value (which the estimates before the fix were bridged with)
        assert 0.0 < Z * sigma + pull_bound(sigma) < 0.1 * (TRUE_CRAM - CONFIGURED_CRAM), sigma
        error = e.srp_cr_area_to_mass - TRUE_CRAM
        assert abs(error) <= Z * sigma + pull_bound(sigma), (e.srp_cr_area_to_mass, sigma)
    # the node's estimate carries the C_r it solved, and a restart keeps it exactly
    assert kept.cr is not None and kept.cr_sigma > 0.0
    assert (restored.cr, restored.cr_sigma) == (kept.cr, kept.cr_sigma)
    assert restored.epoch == kept.epoch

