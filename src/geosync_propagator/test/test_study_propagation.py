"""``geosync study propagation --quick``: files written and the summary table present."""

from __future__ import annotations

import re

from geosync_propagator.cli import main
from geosync_propagator.studies.propagation import PRECISION_MODELS, verdict

FIGURES = (
    "fig2_out_of_plane.png", "fig3_accuracy.png", "fig3_accuracy_i10.png",
    "fig4_cartesian.png", "fig5_keplerian.png", "fig6_keplerian_e10.png",
    "fig7_synchronous.png", "fig8_hybrid.png",
)  # fmt: skip
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_quick_study_writes_figures_and_summary(tmp_path, capsys):
    out = tmp_path / "study"
    assert main(["study", "propagation", "--quick", "--out", str(out)]) == 0
    for name in FIGURES:
        assert (out / name).read_bytes()[:8] == PNG_MAGIC, name
    summary = (out / "summary.md").read_text()
    assert "| Fig. | case | model | step (s) | max dr (m) |" in summary
    assert "## Findings" in summary
    # one accuracy row per exact model at 60 s, each a finite number in metres
    for model in PRECISION_MODELS:
        row = re.search(rf"^\| 3 \| [^|]+ \| {model} \| 60 \| ([0-9.e+-]+) \|", summary, re.M)
        assert row is not None, model
        # an exact model at 60 s is far below a metre over the quick span (paper: < 1e-6 m)
        assert float(row.group(1)) < 1e-3
    assert str(out / "summary.md") in capsys.readouterr().out


def test_verdict_is_one_decade_either_side():
    assert verdict(5e-7, (1e-7, 1e-6)) == "agrees"
    assert verdict(9e-6, (1e-7, 1e-6)) == "agrees"
    assert verdict(2e-5, (1e-7, 1e-6)) == "larger"
    assert verdict(5e-9, (1e-7, 1e-6)) == "smaller"
    assert verdict(1.0, None) == "n/a"
