"""``geosync study estimation --quick`` end to end (about 70 s on one core: slow)."""

from __future__ import annotations

import argparse

import pytest

from geosync_estimator import cli_study


@pytest.mark.slow
def test_study_estimation_quick(tmp_path):
    parser = argparse.ArgumentParser()
    cli_study.add_study(parser.add_subparsers(dest="study"))
    args = parser.parse_args(["estimation", "--out", str(tmp_path), "--quick"])
    assert args.func(args) == 0
    summary = (tmp_path / "summary.md").read_text()
    for needle in ("2x2 grid", "Monte Carlo", "Table 2", "Tables 10-11"):
        assert needle in summary
    for name in ("fig11_residuals", "fig12_ric_position", "fig13_ric_velocity", "mc_nees"):
        assert (tmp_path / f"{name}.png").stat().st_size > 1000
