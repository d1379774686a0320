"""Plots of ``bench_operations.py``: association statistics and a detected burn in elements.

Both are written as PNG files (matplotlib, Agg) under the run's output directory.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib
import numpy as np
from operations_core import POST_BURN_MESSAGE
from operations_score import DAY_S, AssociationScore, BurnRow, utc_s
from scipy.stats import chi2

from geosync_estimator.core.association import DOF
from geosync_propagator.core.constants import GM_EGM96
from geosync_propagator.core.elements import convert
from geosync_propagator.core.frames import greenwich_sidereal_angle
from geosync_propagator.core.timescales import Epoch

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402 (after the backend choice)


def plot_association(score: AssociationScore, gate: float, path: Path) -> Path:
    """Histogram of d^2 (assigned, runner-up, clutter) against the chi-square(4) density."""
    fig, ax = plt.subplots(figsize=(8, 5))
    top = max(3.0 * gate, 1.0)
    bins = np.linspace(0.0, top, 61)
    for values, label in ((score.d2_correct, "assigned (correct)"),
                          (score.d2_runner_up, "runner-up of an assigned tracklet"),
                          (score.d2_clutter, "clutter (best candidate)")):
        if values.size:
            clipped = np.minimum(values, top)
            ax.hist(clipped, bins=bins, density=True, histtype="step", lw=1.5,
                    label=f"{label}: {values.size}, {np.mean(values > top):.0%} beyond the axis")
    x = np.linspace(1e-3, top, 400)
    ax.plot(x, chi2.pdf(x, DOF), "k--", lw=1, label=f"chi-square, {DOF} dof")
    ax.axvline(gate, color="r", lw=1, label=f"gate {gate:.2f} (99.9 %)")
    ax.set_yscale("log")
    ax.set_ylim(bottom=1e-5)
    ax.set_xlabel("d² (last bin: everything beyond)")
    ax.set_ylabel("density")
    ax.set_title("Association statistic over all nights")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _hybrid(rows: list[dict[str, str]]) -> tuple[np.ndarray, np.ndarray]:
    """Times (POSIX s) and hybrid elements (N, 6) of converged ``estimates.csv`` rows."""
    t, y = [], []
    for r in rows:
        epoch = Epoch.from_utc_iso(r["epoch_utc"])
        state = np.array([float(r[k]) for k in ("x", "y", "z", "vx", "vy", "vz")])
        t.append(utc_s(r["epoch_utc"]))
        y.append(convert(state, "cartesian", "hybrid", g=greenwich_sidereal_angle(epoch),
                         mu=GM_EGM96))
    return np.array(t), np.array(y)


def plot_burn(row: BurnRow, estimates: list[dict[str, str]], path: Path) -> Path | None:
    """The object's hybrid-element history around ``row``'s burn (true and estimated epoch).

    Osculating elements of each converged window estimate (GCRF state -> hybrid with the
    GMST of its epoch), without the one-night restarts of the core run.
    """
    mine = [r for r in estimates if r["object_id"] == row.burn.object_id
            and r.get("converged", "True") == "True"
            and r.get("message") != POST_BURN_MESSAGE]  # fmt: skip
    if len(mine) < 2:
        return None
    t, y = _hybrid(sorted(mine, key=lambda r: r["epoch_utc"]))
    days = (t - row.burn.t) / DAY_S
    y = y.copy()
    y[:, 0] = np.degrees(np.unwrap(y[:, 0]))
    names = ("λ (deg)", "Δa/A (1e-6)", "eₓ (1e-4)", "e_y (1e-4)", "q₁ (1e-3)", "q₂ (1e-3)")
    scale = (1.0, 1e6, 1e4, 1e4, 1e3, 1e3)
    fig, axes = plt.subplots(3, 2, figsize=(10, 8), sharex=True)
    for k, ax in enumerate(axes.reshape(-1)):
        ax.plot(days, y[:, k] * scale[k], "o-", ms=3)
        ax.axvline(0.0, color="r", lw=1, label="true burn")
        if row.event is not None:
            lo, hi = (utc_s(row.event[k2]) for k2 in ("burn_epoch_min_utc", "burn_epoch_max_utc"))
            ax.axvspan((lo - row.burn.t) / DAY_S, (hi - row.burn.t) / DAY_S, color="orange",
                       alpha=0.3, label="estimated burn window (99 %)")
        ax.set_ylabel(names[k])
    for ax in axes[-1]:
        ax.set_xlabel("days from the burn")
    axes[0, 0].legend(fontsize=8)
    dv = row.burn.dv
    est = ("" if row.event is None else "; estimated "
           + ", ".join(f"{float(row.event[k]) * 1e3:+.1f}"
                       for k in ("dv_r_mps", "dv_i_mps", "dv_c_mps")) + " mm/s")
    fig.suptitle(f"{row.burn.object_id}: burn {row.burn.source}, Δv RIC "
                 + ", ".join(f"{v * 1e3:+.1f}" for v in dv) + f" mm/s{est}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def best_burn(rows: list[BurnRow]) -> BurnRow | None:
    """The detected required burn with the smallest Δv error relative to its goal."""
    done = [r for r in rows if r.required and r.event is not None and math.isfinite(r.dv_error)]
    return min(done, key=lambda r: r.dv_error / r.dv_goal) if done else None
