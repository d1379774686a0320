"""``maneuver_estimation.continuity_statistic``: the position-continuity cost of a burn epoch.

The pre- and post-burn states come from an independent two-body integration
(``scipy.integrate.solve_ivp``, DOP853 at rtol 1e-13: position errors below a millimetre over
the hours used) of a circular GEO orbit with an impulsive in-track burn; the statistic
propagates them with the project's RK5 and full STM.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.stats import chi2

from geosync_estimator.core.maneuver_estimation import continuity_statistic
from geosync_estimator.core.window_fit import PriorEstimate
from geosync_propagator.core.constants import A_GEO, GM_DEFAULT
from geosync_propagator.core.forces import ForceModel
from geosync_propagator.core.frames import ric_matrix
from geosync_propagator.core.timescales import Epoch

EPOCH0 = Epoch.from_utc_iso("2016-01-04T00:00:00Z")
T_BURN = 3.0 * 3600.0  # s after EPOCH0
T_PRE, T_POST = T_BURN - 3600.0, T_BURN + 3.0 * 3600.0  # the two estimates' epochs
DV_RIC = np.array([0.0, 0.2, 0.0])  # m/s, in-track
SIGMA_R, SIGMA_V = 30.0, 2e-3  # m, m/s per axis: the estimates' covariance
COV = np.diag([SIGMA_R**2] * 3 + [SIGMA_V**2] * 3)
STEP = 300.0  # s, RK5 (GEO two-body: errors far below a millimetre over hours)


def _two_body(x: np.ndarray, t0: float, t1: float) -> np.ndarray:
    def rate(_t: float, y: np.ndarray) -> np.ndarray:
        r = y[:3]
        return np.concatenate([y[3:], -GM_DEFAULT * r / np.linalg.norm(r) ** 3])

    return solve_ivp(rate, (t0, t1), x, method="DOP853", rtol=1e-13, atol=1e-6).y[:, -1]


@pytest.fixture(scope="module")
def truth() -> tuple[np.ndarray, np.ndarray, ForceModel]:
    """Pre-burn state at T_PRE, post-burn state at T_POST (GCRF), the legs' force model."""
    v = np.sqrt(GM_DEFAULT / A_GEO)
    x0 = np.array([A_GEO, 0.0, 0.0, 0.0, v * np.cos(0.001), v * np.sin(0.001)])
    pre = _two_body(x0, 0.0, T_PRE)
    at_burn = _two_body(pre, T_PRE, T_BURN)
    at_burn[3:] += ric_matrix(at_burn[:3], at_burn[3:]).T @ DV_RIC
    post = _two_body(at_burn, T_BURN, T_POST)
    return pre, post, ForceModel.from_spec(EPOCH0, "twobody")


def _estimates(pre: np.ndarray, post: np.ndarray) -> tuple[PriorEstimate, PriorEstimate]:
    return (PriorEstimate(EPOCH0 + T_PRE, pre, COV), PriorEstimate(EPOCH0 + T_POST, post, COV))


def test_exact_states_give_the_burn_epoch_and_no_mismatch(truth):
    pre, post, force = truth
    epoch, d2 = continuity_statistic(*_estimates(pre, post), force, EPOCH0 + T_BURN - 5000.0,
                                     EPOCH0 + T_BURN + 7000.0, STEP)  # fmt: skip
    # Exact states: the mismatch at the true epoch is the integrators' difference (< 1 mm
    # against a 30 m sigma: d2 < 1e-8 after scaling). Near it d2 = |dv (t - t_b)|^2 / P_rr
    # to first order, with P_rr <= (2 * 4 * 30 m)^2 after the legs' propagation (each
    # position sigma at most quadrupled over 3 h), so d2 < 1e-6 puts t within 1e-3 * 240 m /
    # 0.2 m/s = 1.2 s; Brent's xatol is 1e-3 of the 188 s grid spacing (the
    # burn is not a grid point).
    assert d2 < 1e-6
    assert abs(epoch - (EPOCH0 + T_BURN)) < 2.0


def test_an_interval_after_the_burn_costs_the_orbits_separation(truth):
    pre, post, force = truth
    lo = EPOCH0 + T_BURN + 3600.0
    epoch, d2 = continuity_statistic(*_estimates(pre, post), force, lo, lo + 3600.0, STEP)
    # Clohessy-Wiltshire for an in-track dv after tau = 1 h (n tau = 0.2625 rad): radial
    # 2 dv/n (1 - cos n tau) = 188 m, in-track dv/n (4 sin n tau - 3 n tau) = 686 m, so
    # |dr| = 711 m at the interval's start and more after it: the minimum is at its start.
    # Each leg's position sigma is at most quadrupled by 4 h of propagation, so
    # d2 >= 711^2 / (2 (4 * 30)^2) = 17.6, beyond chi-square(3)'s 0.999 quantile (16.3).
    assert d2 > chi2.ppf(0.999, 3)
    assert abs(epoch - lo) < 3600.0 / 64  # one grid spacing


def test_at_the_true_epoch_the_statistic_is_chi_square_3(truth):
    pre, post, force = truth
    rng = np.random.default_rng(7)
    draws = 150
    values = []
    for _ in range(draws):
        noisy = [x + rng.multivariate_normal(np.zeros(6), COV) for x in (pre, post)]
        values.append(continuity_statistic(*_estimates(*noisy), force, EPOCH0 + T_BURN - 1.0,
                                           EPOCH0 + T_BURN + 1.0, STEP, points=3)[1])
    # Over +-1 s the epoch barely moves d2 (dv * 1 s = 0.2 m against sigmas of 30 m), so
    # each value is chi-square(3) to first order (linearisation: 30 m against 42,000 km);
    # the mean of 150 has sigma sqrt(2 * 3 / 150) = 0.2: 5 sigma is 1.0.
    assert abs(np.mean(values) - 3.0) < 5.0 * np.sqrt(6.0 / draws)


def test_an_empty_interval_is_refused(truth):
    pre, post, force = truth
    at = EPOCH0 + T_BURN
    with pytest.raises(ValueError, match="interval"):
        continuity_statistic(*_estimates(pre, post), force, at, at, STEP)
