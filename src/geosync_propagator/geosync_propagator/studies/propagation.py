"""The paper's Sec. III propagation studies: Fig. 2, accuracy (Fig. 3), precision (Figs. 4-8).

Reproduces, for the paper's Table 1 case (TDRS 8, 2 July 2005), with geosync's core:

* Fig. 2 -- exact synchronous elements under a constant out-of-plane acceleration of
  1e-5 m/s^2 (two-body + that acceleration only), one day, each element detrended by its
  mean and scaled by a power of ten.
* Fig. 3 -- accuracy: every model of ``dynamics.MODEL_NAMES`` with the fixed-step RK5 at
  60 s against the adaptive DOP853 Cartesian reference; plus the paper's "inclination
  reduced by 10x" check of the small-inclination model.
* Figs. 4, 5, 7, 8 -- precision: Cartesian, Keplerian, synchronous and hybrid models at 1,
  6 and 600 s steps differenced from the same model at 60 s; Fig. 6 -- Keplerian with the
  eccentricity reduced by 10x.

Conventions: ``t`` is SI seconds (TT) after the case epoch; states are GCRF ``(N, 6)``
(m, m/s); an error series is ``|r - r_ref|`` (m) and ``|v - v_ref|`` (m/s) per output time.
The Table 1 elements are taken as osculating Keplerian elements on the GCRF axes (the paper
does not name its frame; the studies are self-consistency tests, so the frame does not
change their conclusions).

Several state spaces are integrated *in one* fixed-step run (``propagate_together``): the
stacked RK5 applies the same tableau to each model's block, so each block follows its own
equations exactly, while the state-independent environment (GCRF->ITRF rotation, Sun, Moon)
that ``forces.ForceModel`` memoises per stage time (filled for all stage times at once by
``ForceModel.prepare``) is computed once per stage instead of once per model.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from geosync_propagator.core.constants import A_GEO, GM_DEFAULT
from geosync_propagator.core.dynamics import MODEL_NAMES, SiderealClock, make_model
from geosync_propagator.core.elements import convert
from geosync_propagator.core.forces import ForceModel
from geosync_propagator.core.frames import greenwich_sidereal_angle
from geosync_propagator.core.integrators import (
    ATOL_REFERENCE_M,
    RTOL_REFERENCE,
    integrate,
    propagate,
)
from geosync_propagator.core.srp import shadow_fraction
from geosync_propagator.core.timescales import Epoch

Array = NDArray[np.float64]

SECONDS_PER_DAY = 86_400.0  # s
BASE_STEP_S = 60.0  # s, the step the precision study differences against (the paper's)
OUT_OF_PLANE_ACCEL = 1e-5  # m/s^2, the paper's Fig. 2
PRECISION_MODELS = ("cartesian", "keplerian", "synchronous", "hybrid")
FULL_FORCE_SPEC = "gravity4x4,sun,moon,srp"


@dataclass(frozen=True)
class StudyCase:
    """Initial conditions and spacecraft of one study case.

    Parameters
    ----------
    name : str
        Label used in tables and plots.
    epoch_utc : str
        Epoch, UTC ISO-8601.
    keplerian : tuple of 6 float
        Osculating a (m), e, i, raan, argp, mean anomaly (rad), GCRF axes.
    mass_kg, area_m2, cr : float
        Mass (kg), SRP cross-section (m^2) and reflectivity C_r.
    force_spec : str
        ``ForceModel.from_spec`` spelling of the perturbations.

    """

    name: str
    epoch_utc: str
    keplerian: tuple[float, float, float, float, float, float]
    mass_kg: float
    area_m2: float
    cr: float
    force_spec: str = FULL_FORCE_SPEC

    def scaled(self, *, e_factor: float = 1.0, i_factor: float = 1.0) -> StudyCase:
        """Return the case with e and/or i multiplied by a factor (the paper's 10x variants)."""
        a, e, i, raan, argp, m = self.keplerian
        parts = [self.name]
        if not math.isclose(e_factor, 1.0):
            parts.append(f"e x {e_factor:g}")
        if not math.isclose(i_factor, 1.0):
            parts.append(f"i x {i_factor:g}")
        return replace(self, name=", ".join(parts),
                       keplerian=(a, e * e_factor, i * i_factor, raan, argp, m))  # fmt: skip

    def epoch(self) -> Epoch:
        """Return the case epoch."""
        return Epoch.from_utc_iso(self.epoch_utc)

    def force(self, spec: str | None = None, **kwargs: object) -> ForceModel:
        """Force model of the case (``spec`` overrides ``force_spec``; kwargs to ForceModel)."""
        return ForceModel.from_spec(self.epoch(), spec or self.force_spec, mass=self.mass_kg,
                                    area=self.area_m2, cr=self.cr, **kwargs)  # fmt: skip

    def clock(self) -> SiderealClock:
        """Sidereal clock G(t) = GMST(epoch) + omega_E t (Eq. 1h)."""
        return SiderealClock(greenwich_sidereal_angle(self.epoch()))

    def state0(self, mu: float) -> Array:
        """Return the initial GCRF state (6,), m and m/s, for the central-term ``mu`` (m^3/s^2)."""
        return convert(np.array(self.keplerian), "keplerian", "cartesian", mu=mu)


# The paper, Table 1: TDRS 8 osculating elements and spacecraft, 2 July 2005 0:0:0 UTC.
TABLE1 = StudyCase(
    name="Table 1 (TDRS 8)",
    epoch_utc="2005-07-02T00:00:00",
    keplerian=(42_163.9203e3, 0.00027562, math.radians(2.6491), math.radians(263.9230),
               math.radians(189.3889), math.radians(12.5343)),  # fmt: skip
    mass_kg=1733.4973,
    area_m2=65.65,
    cr=1.38251,
)


def time_grid(span_s: float, spacing_s: float) -> Array:
    """Output times 0, spacing, ..., span (s); ``span`` must be a multiple of ``spacing``."""
    n = round(span_s / spacing_s)
    if n < 1 or abs(n * spacing_s - span_s) > 1e-9 * span_s:
        raise ValueError(f"span {span_s!r} s is not a positive multiple of {spacing_s!r} s")
    return np.arange(n + 1) * spacing_s


def reference(force: ForceModel, state0: Array, times: Array, clock: SiderealClock,
              model: str = "cartesian") -> Array:  # fmt: skip
    """Adaptive DOP853 propagation (``integrators.propagate`` defaults: rtol 3e-14, atol 1e-9 m).

    Returns GCRF states (N, 6) on ``times``; ``model`` selects the state space integrated.
    """
    return propagate(make_model(model, clock, force.mu), force, state0, times,
                     integrator="dop853")  # fmt: skip


def propagate_together(
    models: Sequence[str], force: ForceModel, states0: Sequence[Array], times: Array,
    step: float, clock: SiderealClock,
) -> list[Array]:  # fmt: skip
    """Fixed-step RK5 of several state spaces in one integration with shared stage times.

    Parameters
    ----------
    models : sequence of str
        Model names (``dynamics.MODEL_NAMES``), one per initial state.
    force : ForceModel
        Perturbations shared by all (its per-``t`` memo serves every model at a stage).
    states0 : sequence of ndarray (6,)
        Initial GCRF states (m, m/s) at t = 0, one per model.
    times : ndarray (N,)
        Output times (s), whole multiples of ``step``.
    step : float
        RK5 step (s).
    clock : SiderealClock
        Sidereal angle for the synchronous and hybrid sets.

    Returns
    -------
    list of ndarray (N, 6)
        GCRF states of each model on ``times``.

    """
    built = [make_model(name, clock, force.mu) for name in models]
    pairs = zip(built, states0, strict=True)
    y0 = np.concatenate([m.from_cartesian(0.0, np.asarray(x)) for m, x in pairs])
    blocks = [slice(6 * k, 6 * k + 6) for k in range(len(built))]

    def rates(t: float, y: Array) -> Array:
        return np.concatenate([m.rates(t, y[b], force)
                               for m, b in zip(built, blocks, strict=True)])

    ys = integrate(rates, y0, times, step=step, prepare=force.prepare)
    return [np.array([m.to_cartesian(t, y[b]) for t, y in zip(times.tolist(), ys, strict=True)])
            for m, b in zip(built, blocks, strict=True)]  # fmt: skip


@dataclass
class ErrorSeries:
    """Position/velocity difference of one run from another, on output times ``t`` (s)."""

    figure: str
    case: str
    model: str
    step: float
    t: Array
    dr: Array  # m
    dv: Array  # m/s

    @classmethod
    def between(cls, figure: str, case: str, model: str, step: float, t: Array,
                states: Array, ref: Array) -> ErrorSeries:  # fmt: skip
        """Series of |r - r_ref| and |v - v_ref| between two (N, 6) GCRF state arrays."""
        d = states - ref
        return cls(figure, case, model, step, t, np.linalg.norm(d[:, 0:3], axis=1),
                   np.linalg.norm(d[:, 3:6], axis=1))  # fmt: skip

    @property
    def max_dr(self) -> float:
        """Maximum position difference, m."""
        return float(np.max(self.dr))

    @property
    def max_dv(self) -> float:
        """Maximum velocity difference, m/s."""
        return float(np.max(self.dv))


# The orders of magnitude stated in the paper's Sec. III text, keyed by (figure, model, step):
# ((position low, high) m, (velocity low, high) m/s). Fig. 6 and the linearised model are
# described only qualitatively / in the figure, so they have no entry.
_EXACT = ((1e-7, 1e-6), (1e-11, 1e-10))
PAPER_ORDERS: dict[tuple[str, str, float], tuple[tuple[float, float], tuple[float, float]]] = {
    **{("3", m, 60.0): _EXACT for m in PRECISION_MODELS},
    ("3", "synchronous-small-inclination", 60.0): ((1e-4, 1.0), (1e-9, 1e-5)),
    ("3 (i/10)", "synchronous-small-inclination", 60.0): _EXACT,  # "same order as exact"
    ("4", "cartesian", 1.0): ((1e-7, 1e-5), (1e-11, 1e-10)),
    ("4", "cartesian", 6.0): ((1e-8, 1e-6), (1e-12, 1e-11)),
    ("4", "cartesian", 600.0): ((1e-2, 1e-2), (1e-6, 1e-6)),
    **{("5", "keplerian", s): ((1e-7, 1e-5), (1e-11, 1e-9)) for s in (1.0, 6.0, 600.0)},
    **{("7", "synchronous", s): _EXACT for s in (1.0, 6.0, 600.0)},
    **{("8", "hybrid", s): _EXACT for s in (1.0, 6.0, 600.0)},
}
PRECISION_FIGURES = {"cartesian": "4", "keplerian": "5", "synchronous": "7", "hybrid": "8"}


def verdict(value: float, stated: tuple[float, float] | None) -> str:
    """'agrees' if ``value`` is within one decade of the stated range, else 'smaller'/'larger'."""
    if stated is None:
        return "n/a"
    lo, hi = stated
    if value < lo / 10.0:
        return "smaller"
    if value > hi * 10.0:
        return "larger"
    return "agrees"


@dataclass(frozen=True)
class StudyPlan:
    """Spans and steps of one run of the study (``FULL`` reproduces the paper)."""

    span_s: float
    precision_steps: tuple[float, ...]
    fig2_span_s: float = SECONDS_PER_DAY


FULL = StudyPlan(span_s=SECONDS_PER_DAY, precision_steps=(1.0, 6.0, 600.0))
QUICK = StudyPlan(span_s=2 * 3600.0, precision_steps=(6.0, 600.0))


@dataclass
class StudyResult:
    """Everything the study measured (the summary and the plots are made from it)."""

    plan: StudyPlan
    fig2_t: Array = field(default_factory=lambda: np.zeros(0))
    fig2_elements: Array = field(default_factory=lambda: np.zeros((0, 6)))
    accuracy: list[ErrorSeries] = field(default_factory=list)
    reference_floor: ErrorSeries | None = None
    precision: list[ErrorSeries] = field(default_factory=list)
    shadow_minutes: float = 0.0
    timings: dict[str, float] = field(default_factory=dict)


def run_fig2(case: StudyCase, span_s: float) -> tuple[Array, Array]:
    """Exact synchronous elements (N, 6) under a constant 1e-5 m/s^2 out-of-plane push.

    Two-body motion plus ``OUT_OF_PLANE_ACCEL`` along the orbit normal, RK5 at 60 s,
    integrated in element space (no Cartesian round trip); returns (times, elements).
    """
    force = case.force("twobody", ric_acceleration=(0.0, 0.0, OUT_OF_PLANE_ACCEL))
    model = make_model("synchronous", case.clock(), force.mu)
    times = time_grid(span_s, BASE_STEP_S)
    y0 = model.from_cartesian(0.0, case.state0(force.mu))
    ys = integrate(lambda t, y: model.rates(t, y, force), y0, times, step=BASE_STEP_S)
    return times, ys


def run_study(plan: StudyPlan, case: StudyCase = TABLE1) -> StudyResult:
    """Run Fig. 2, the accuracy study and the precision study for ``case``."""
    result = StudyResult(plan)
    clock = case.clock()

    tic = time.perf_counter()
    result.fig2_t, result.fig2_elements = run_fig2(case, plan.fig2_span_s)
    result.timings["fig2"] = time.perf_counter() - tic

    # --- accuracy (Fig. 3): all models at 60 s vs the DOP853 Cartesian reference ---------
    tic = time.perf_counter()
    force = case.force()
    x0 = case.state0(force.mu)
    grid = time_grid(plan.span_s, BASE_STEP_S)
    ref = reference(force, x0, grid, clock)
    ref_hybrid = reference(force, x0, grid, clock, model="hybrid")
    result.reference_floor = ErrorSeries.between("3", case.name, "DOP853 hybrid", 0.0, grid,
                                                 ref_hybrid, ref)  # fmt: skip
    runs = propagate_together(MODEL_NAMES, force, [x0] * len(MODEL_NAMES), grid, BASE_STEP_S,
                              clock)  # fmt: skip
    for name, states in zip(MODEL_NAMES, runs, strict=True):
        result.accuracy.append(ErrorSeries.between("3", case.name, name, BASE_STEP_S, grid,
                                                   states, ref))  # fmt: skip
    low_i = case.scaled(i_factor=0.1)
    x0_low_i = low_i.state0(force.mu)
    ref_low_i = reference(force, x0_low_i, grid, clock)
    low_i_models = ("synchronous", "synchronous-small-inclination", "hybrid")
    runs = propagate_together(low_i_models, force, [x0_low_i] * 3, grid, BASE_STEP_S, clock)
    for name, states in zip(low_i_models, runs, strict=True):
        result.accuracy.append(ErrorSeries.between("3 (i/10)", low_i.name, name, BASE_STEP_S,
                                                   grid, states, ref_low_i))  # fmt: skip
    result.shadow_minutes = _shadow_minutes(force, ref, grid)
    result.timings["accuracy"] = time.perf_counter() - tic

    # --- precision (Figs. 4-8): each model vs itself at 60 s; Fig. 6 = Keplerian, e/10 ---
    tic = time.perf_counter()
    low_e = case.scaled(e_factor=0.1)
    models = (*PRECISION_MODELS, "keplerian")
    starts = [x0] * len(PRECISION_MODELS) + [low_e.state0(force.mu)]
    figures = [PRECISION_FIGURES[m] for m in PRECISION_MODELS] + ["6"]
    cases = [case.name] * len(PRECISION_MODELS) + [low_e.name]
    base = propagate_together(models, force, starts, grid, BASE_STEP_S, clock)
    coarse = time_grid(plan.span_s, 600.0)
    for step in plan.precision_steps:
        out = grid if step <= BASE_STEP_S else coarse  # steps <= 60 s divide 60 s
        pick = np.searchsorted(grid, out)
        runs = propagate_together(models, force, starts, out, step, clock)
        for fig, name, cname, states, b in zip(figures, models, cases, runs, base, strict=True):
            result.precision.append(ErrorSeries.between(fig, cname, name, step, out, states,
                                                        b[pick]))  # fmt: skip
        result.timings[f"precision {step:g} s"] = time.perf_counter() - tic
        tic = time.perf_counter()
    return result


def _shadow_minutes(force: ForceModel, states: Array, times: Array) -> float:
    """Minutes of the span with the satellite in penumbra or umbra (on the ``times`` grid)."""
    spacing = float(times[1] - times[0]) if times.size > 1 else 0.0
    dark = 0
    for t, x in zip(times.tolist(), states, strict=True):
        r_sun = force.environment(t).r_sun
        if r_sun is not None and shadow_fraction(x[0:3], r_sun, force.shadow) < 1.0:
            dark += 1
    return dark * spacing / 60.0


# --- plots ---------------------------------------------------------------------------------
def _figure(nrows: int = 1):
    from matplotlib.figure import Figure  # Agg canvas, no pyplot global state

    fig = Figure(figsize=(8.0, 3.2 * nrows), layout="constrained")
    return fig, fig.subplots(nrows, 1, squeeze=False)[:, 0]


def _positive(y: Array) -> Array:
    """Zeros (e.g. at t = 0) as NaN so a log axis skips them."""
    return np.where(y > 0.0, y, np.nan)


def plot_fig2(t: Array, elements: Array, path: Path) -> list[str]:
    """Detrended, scaled synchronous elements (the paper's Fig. 2); returns legend lines."""
    names = ("lambda (rad)", "delta_a (-)", "e_x (-)", "e_y (-)", "i_x (rad)", "i_y (rad)")
    fig, (ax,) = _figure()
    lines = []
    for k, name in enumerate(names):
        mean = float(np.mean(elements[:, k]))
        dev = elements[:, k] - mean
        amp = float(np.max(np.abs(dev)))
        power = -math.floor(math.log10(amp)) if amp > 0.0 else 0
        label = f"{name}: mean {mean:.6e}, (x - mean) x 1e{power}"
        ax.plot(t / 3600.0, dev * 10.0**power, label=label)
        lines.append(f"{label}; max |x - mean| = {amp:.3e}")
    e = math.hypot(float(np.mean(elements[:, 2])), float(np.mean(elements[:, 3])))
    e_dev = max(float(np.ptp(elements[:, k])) for k in (2, 3)) / 2.0
    i_dev = max(float(np.ptp(elements[:, k])) for k in (4, 5)) / 2.0
    lines.append(
        f"delta_a varies by {float(np.ptp(elements[:, 1])):.1e} (no out-of-plane term in "
        f"Eq. 3b: the paper's 'no variation'); e_x, e_y oscillate by {e_dev:.1e}, "
        f"{e_dev / e:.1e} of e = {e:.3e} (paper: at least 5 orders below the mean); i_x, i_y "
        f"by {i_dev:.1e} rad, ~(r/h) a_h / n = "
        f"{OUT_OF_PLANE_ACCEL * A_GEO**2 / GM_DEFAULT:.1e} rad; lambda's "
        f"{float(np.ptp(elements[:, 0])) / 2.0:.1e} rad daily swing is the 2 e sin M "
        "eccentricity term, not the push.")
    ax.set_xlabel("time since epoch (h)")
    ax.set_ylabel("detrended, scaled element")
    ax.set_title("Fig. 2: exact synchronous elements, constant 1e-5 m/s^2 out-of-plane")
    ax.legend(fontsize=6)
    fig.savefig(path, dpi=110)
    return lines


def plot_errors(series: Sequence[ErrorSeries], title: str, path: Path,
                floor: ErrorSeries | None = None) -> None:  # fmt: skip
    """Position and velocity difference vs time on log axes, one line per series."""
    fig, (ax_r, ax_v) = _figure(2)
    for s in series:
        label = f"{s.model} {s.step:g} s" if s.step > 0.0 else s.model
        ax_r.semilogy(s.t / 3600.0, _positive(s.dr), label=label)
        ax_v.semilogy(s.t / 3600.0, _positive(s.dv), label=label)
    if floor is not None:
        ax_r.semilogy(floor.t / 3600.0, _positive(floor.dr), "k--", label="reference floor")
        ax_v.semilogy(floor.t / 3600.0, _positive(floor.dv), "k--", label="reference floor")
    ax_r.set_ylabel("|dr| (m)")
    ax_v.set_ylabel("|dv| (m/s)")
    ax_v.set_xlabel("time since epoch (h)")
    ax_r.set_title(title)
    ax_r.legend(fontsize=6)
    fig.savefig(path, dpi=110)


def write_plots(result: StudyResult, out: Path) -> tuple[list[Path], list[str]]:
    """All the study's PNG files in ``out``; returns their paths and the Fig. 2 legend."""
    paths = []
    p = out / "fig2_out_of_plane.png"
    fig2_lines = plot_fig2(result.fig2_t, result.fig2_elements, p)
    paths.append(p)
    for fig, stem, title in (
        ("3", "fig3_accuracy", "Fig. 3: 60 s RK5 vs DOP853 Cartesian reference"),
        ("3 (i/10)", "fig3_accuracy_i10", "Fig. 3 variant: inclination / 10"),
    ):
        p = out / f"{stem}.png"
        plot_errors([s for s in result.accuracy if s.figure == fig], title, p,
                    result.reference_floor)  # fmt: skip
        paths.append(p)
    for fig, stem in (("4", "cartesian"), ("5", "keplerian"), ("6", "keplerian_e10"),
                      ("7", "synchronous"), ("8", "hybrid")):  # fmt: skip
        p = out / f"fig{fig}_{stem}.png"
        chosen = [s for s in result.precision if s.figure == fig]
        plot_errors(chosen, f"Fig. {fig}: {chosen[0].case}, {chosen[0].model} vs its 60 s run", p)
        paths.append(p)
    return paths, fig2_lines


# --- summary -------------------------------------------------------------------------------
def _fmt_range(r: tuple[float, float] | None) -> str:
    if r is None:
        return "not stated"
    lo, hi = r
    return f"{lo:.0e}" if math.isclose(lo, hi) else f"{lo:.0e} .. {hi:.0e}"


def summary_rows(result: StudyResult) -> list[str]:
    """Markdown table rows: one per error series, next to the paper's orders of magnitude."""
    head = ["| Fig. | case | model | step (s) | max dr (m) | paper dr (m) | max dv (m/s) "
            "| paper dv (m/s) | position | velocity |",
            "|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    rows = []
    for s in [*result.accuracy, *result.precision]:
        stated = PAPER_ORDERS.get((s.figure, s.model, s.step))
        pr, pv = stated if stated else (None, None)
        rows.append(f"| {s.figure} | {s.case} | {s.model} | {s.step:g} | {s.max_dr:.2e} | "
                    f"{_fmt_range(pr)} | {s.max_dv:.2e} | {_fmt_range(pv)} | "
                    f"{verdict(s.max_dr, pr)} | {verdict(s.max_dv, pv)} |")  # fmt: skip
    return head + rows


def _find(series: Sequence[ErrorSeries], figure: str, model: str, step: float):
    for s in series:
        if s.figure == figure and s.model == model and math.isclose(s.step, step):
            return s
    return None


def findings(result: StudyResult) -> list[str]:
    """Plain statements of where the measurements agree with the paper and where not."""
    acc, pre = result.accuracy, result.precision
    out = []
    exact = [_find(acc, "3", m, 60.0) for m in PRECISION_MODELS]
    lo, hi = min(s.max_dr for s in exact), max(s.max_dr for s in exact)
    vlo, vhi = min(s.max_dv for s in exact), max(s.max_dv for s in exact)
    floor = result.reference_floor
    out.append(
        f"Accuracy (Fig. 3): the Cartesian, Keplerian, exact synchronous and hybrid models at "
        f"60 s stay within {lo:.1e} .. {hi:.1e} m and {vlo:.1e} .. {vhi:.1e} m/s of the "
        f"reference (paper: 1e-7 .. 1e-6 m, 1e-11 .. 1e-10 m/s). The reference itself is "
        f"good to about {floor.max_dr:.1e} m / {floor.max_dv:.1e} m/s (DOP853 integrated in "
        f"hybrid elements vs in Cartesian), so differences below that are not resolved.")
    small = _find(acc, "3", "synchronous-small-inclination", 60.0)
    small_i10 = _find(acc, "3 (i/10)", "synchronous-small-inclination", 60.0)
    sync_i10 = _find(acc, "3 (i/10)", "synchronous", 60.0)
    lin = _find(acc, "3", "synchronous-linearized", 60.0)
    out.append(
        f"Small-inclination model: {small.max_dr:.1e} m / {small.max_dv:.1e} m/s at i = 2.65 "
        f"deg (paper: up to ~1 m / 1e-5 m/s, {verdict(small.max_dr, (1e-4, 1.0))}); with i/10 "
        f"{small_i10.max_dr:.1e} m, i.e. {small.max_dr / small_i10.max_dr:.0f}x smaller, vs "
        f"{sync_i10.max_dr:.1e} m for the exact synchronous model at i/10. The paper says the "
        f"i/10 error is 'on the same order as the exact synchronous elements': "
        + ("we agree." if small_i10.max_dr < 10.0 * max(sync_i10.max_dr, 1e-6) else
           "we do not -- the neglected terms are O(i^2) in the rates and accumulate over the "
           "span, so with i/10 they shrink but stay far above the integration error."))
    out.append(
        f"Linearised synchronous model (Eqs. 6a-f): {lin.max_dr:.1e} m / {lin.max_dv:.1e} m/s "
        f"after {result.plan.span_s / 3600.0:g} h -- the first-order loss the paper mentions "
        f"(its text gives no number).")
    cart = {s.step: s for s in pre if s.figure == "4"}
    if 600.0 in cart:
        c6 = cart[600.0]
        out.append(
            f"Cartesian precision (Fig. 4): 600 s differs from 60 s by {c6.max_dr:.1e} m / "
            f"{c6.max_dv:.1e} m/s (paper ~1e-2 m / 1e-6 m/s: {verdict(c6.max_dr, (1e-2, 1e-2))})."
            " RK5's global error scales as h^5; the constant depends on the tableau -- ours is "
            "the Dormand-Prince 5th-order solution, the paper does not name its RK5, so a "
            "factor of a few either way is expected.")
    if 1.0 in cart and 6.0 in cart:
        c1, c6 = cart[1.0], cart[6.0]
        out.append(
            f"Cartesian 1 s vs 6 s: {c1.max_dr:.1e} m vs {c6.max_dr:.1e} m. "
            + ("As in the paper, 1 s is worse than 6 s: 86,400 steps each rounding a ~4.2e7 m "
               "coordinate (ulp 7.5e-9 m) accumulate float64 round-off that outgrows the "
               "truncation error." if c1.max_dr > c6.max_dr else
               "Unlike the paper, 1 s is not worse than 6 s: our float64 round-off after "
               "86,400 steps (ulp of a GEO coordinate 7.5e-9 m) stays below the 6 s "
               "truncation error."))
    ecc = {s.step: s for s in pre if s.figure == "6"}
    kep = {s.step: s for s in pre if s.figure == "5"}
    if 600.0 in ecc and 600.0 in kep:
        ratio = ecc[600.0].max_dr / kep[600.0].max_dr
        out.append(
            f"Keplerian at e/10 (Fig. 6): 600 s differs from 60 s by {ecc[600.0].max_dr:.1e} m "
            f"vs {kep[600.0].max_dr:.1e} m at the nominal e ({ratio:.1f}x). The paper reports "
            "offsets and discontinuities at 600 s from the 1/e singularity of the Gauss "
            "equations; "
            + ("we see the same growth." if ratio > 3.0 else
               "we see no comparable growth: with e = 2.8e-5 the 1/e terms are still smooth "
               "over a 600 s step in float64."))
    for fig, name in (("7", "synchronous"), ("8", "hybrid")):
        steps = {s.step: s for s in pre if s.figure == fig}
        worst = max(steps.values(), key=lambda s: s.max_dr)
        out.append(
            f"{name.capitalize()} precision (Fig. {fig}): worst step {worst.step:g} s, "
            f"{worst.max_dr:.1e} m / {worst.max_dv:.1e} m/s (paper 1e-7 .. 1e-6 m: "
            f"{verdict(worst.max_dr, (1e-7, 1e-6))}); "
            + ", ".join(f"{s:g} s: {v.max_dr:.1e} m" for s, v in sorted(steps.items())) + ".")
    out.append(
        f"Earth shadow: {result.shadow_minutes:.0f} min of penumbra/umbra in the span (2 July "
        "is outside the GEO eclipse seasons), so the SRP shadow switch the paper describes "
        "never acts and cannot cause step-size effects here.")
    return out


def write_summary(result: StudyResult, out: Path, figures: Sequence[Path],
                  fig2_lines: Sequence[str]) -> Path:  # fmt: skip
    """Write ``out/summary.md``: set-up, the error table, findings and why they differ."""
    plan = result.plan
    lines = [
        "# Propagation study (paper Sec. III) -- geosync reproduction",
        "",
        f"Case: {TABLE1.name}, epoch {TABLE1.epoch_utc} UTC, force model `{FULL_FORCE_SPEC}`; "
        f"span {plan.span_s / 3600.0:g} h (Fig. 2: {plan.fig2_span_s / 3600.0:g} h); precision "
        f"steps {', '.join(f'{s:g}' for s in plan.precision_steps)} s vs {BASE_STEP_S:g} s.",
        f"Reference: scipy DOP853, rtol {RTOL_REFERENCE:g}, atol {ATOL_REFERENCE_M:g} m "
        "(Cartesian). Fixed step: Dormand-Prince 5th-order weights (`integrators.rk5`).",
        "",
        "## Max errors per model and step",
        "",
        "'agrees' = within one decade of the order of magnitude stated in the paper's text.",
        "",
        *summary_rows(result),
        "",
        "## Findings",
        "",
        *[f"- {s}" for s in findings(result)],
        "",
        "## Why numbers differ from the paper",
        "",
        "- *Reference tolerance.* The paper's reference is a variable-step RK5 with a tolerance "
        "of 1e-12 m and m/s; that is below the float64 spacing of a GEO coordinate (7.5e-9 m), "
        "so it cannot be met literally. Ours is DOP853 at rtol 3e-14 (scipy's floor is "
        "100 eps); its own error, measured by integrating the reference in a second state "
        "space, is the floor in Fig. 3.",
        "- *RK5 tableau.* 'A fifth-order Runge-Kutta' is not a unique method; the error "
        "constant of the Dormand-Prince weights differs from e.g. Fehlberg's or Cash-Karp's, "
        "which moves the 600 s numbers by a factor of a few.",
        "- *Round-off at 1 s.* 86,400 additions to a 4.2e7 m coordinate in float64 "
        "random-walk at ~sqrt(N) ulp; whether this beats the truncation error decides "
        "whether the 1 s run is worse than the 6 s one.",
        "- *Force model.* 4x4 EGM96 + DE421 Sun/Moon + cannonball SRP with a conical shadow; "
        "the paper names 'Earth oblateness' without a degree and a binary shadow. Both runs of "
        "every comparison share the force model, so this changes magnitudes only slightly.",
        "- *Frames and mu.* Table 1 read as GCRF osculating elements; one GM (EGM96) for the "
        "central term and all conversions (the paper's mu differs by 3.8e-9, common to all "
        "runs).",
        "",
        "## Fig. 2 (constant out-of-plane acceleration)",
        "",
        *[f"- {s}" for s in fig2_lines],
        "",
        "## Files",
        "",
        *[f"- `{p.name}`" for p in figures],
        "",
        "Wall time (s): " + ", ".join(f"{k} {v:.1f}" for k, v in result.timings.items()),
        "",
    ]
    path = out / "summary.md"
    path.write_text("\n".join(lines))
    return path


def write_study(out: Path, quick: bool = False) -> list[Path]:
    """Run the study (``QUICK`` or ``FULL`` plan) and write plots and ``summary.md`` to ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    result = run_study(QUICK if quick else FULL)
    figures, fig2_lines = write_plots(result, out)
    return [*figures, write_summary(result, out, figures, fig2_lines)]
