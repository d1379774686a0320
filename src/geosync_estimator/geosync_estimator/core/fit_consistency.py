"""Is a converged fit consistent with one orbit? The residual chi-square test of a batch fit.

A least-squares fit can converge to an orbit that fits neither side of an unmodelled event
(a burn inside its window, a cross-tagged tracklet, a wrong force model): the iterations
stop, the covariance is small, and only the residuals show it. Under the fit's hypothesis
(one orbit, the stated measurement sigmas, Gaussian noise) the weighted residual sum of
squares of the used observations is chi-square with 2 N - p degrees of freedom (N used
observations of two angles, p = 6 state elements + solve-for parameters). It is computed
from ``FitResult.weighted_rms`` (the RMS of the used residuals over their sigmas, over both
angles): chi2 = weighted_rms^2 * 2 N.

The k-sigma editing of the fit removes the largest residuals first, so the retained chi2 is
smaller than the untruncated one: the test is conservative (it flags less often than its
false-alarm probability), never more often. An a priori adds its own pseudo-observations:
leaving them out of both chi2 and dof keeps the statistic's distribution.
"""

from __future__ import annotations

from dataclasses import dataclass

from scipy.stats import chi2 as chi2_distribution

from .fit_result import FitResult

#: The fitted state's degrees of freedom.
STATE_PARAMETERS = 6


@dataclass(frozen=True)
class Consistency:
    """The residual test of one fit: ``chi2`` with ``dof``, its ``gate`` (dimensionless)."""

    chi2: float
    dof: int
    gate: float

    @property
    def consistent(self) -> bool:
        """True when chi2 is within the gate (or nothing is testable: dof < 1)."""
        return self.dof < 1 or self.chi2 <= self.gate

    def describe(self) -> str:
        """One line for an estimate's message or a log."""
        return (f"residual chi2 {self.chi2:.1f} > gate {self.gate:.1f} ({self.dof} dof): the "
                f"observations are not one orbit with their sigmas (a maneuver inside the "
                f"window, a wrong tracklet or a wrong force model?)")


def residual_chi2(result: FitResult) -> tuple[float, int]:
    """Return chi2 and dof of ``result``'s used observations (module docstring).

    dof < 1: nothing to test.
    """
    used = result.observations_used
    dof = 2 * used - STATE_PARAMETERS - len(result.parameter_names)
    return (float(result.weighted_rms**2 * 2 * used) if used else 0.0), dof


def residual_consistency(result: FitResult, false_alarm_probability: float) -> Consistency:
    """Return the residual chi-square test of ``result`` at ``false_alarm_probability``.

    Raises
    ------
    ValueError
        If ``false_alarm_probability`` is not in (0, 1).

    """
    if not 0.0 < false_alarm_probability < 1.0:
        raise ValueError(f"false_alarm_probability must be in (0, 1): "
                         f"{false_alarm_probability!r}")  # fmt: skip
    value, dof = residual_chi2(result)
    gate = float(chi2_distribution.isf(false_alarm_probability, dof)) if dof >= 1 else 0.0
    return Consistency(value, dof, gate)
