"""``geosync simulate`` (in-process)."""

from __future__ import annotations

import yaml

from geosync_propagator.cli import main
from geosync_sim_sensor.core.bag_io import read_bag


def test_simulate_writes_truth_observations_and_bag(tmp_path, capsys):
    scenario = tmp_path / "night.yaml"
    scenario.write_text(yaml.safe_dump({"schedule": {"nights": 1, "cadence_s": 900.0}}))
    out = tmp_path / "out"
    assert main(["simulate", "--scenario", str(scenario), "--out", str(out),
                 "--storage", "sqlite3", "--seed", "3"]) == 0
    printed = capsys.readouterr().out
    assert "TDRS-8 from AMOS" in printed and "observations" in printed
    assert (out / "truth.csv").is_file() and (out / "observations.csv").is_file()
    contents = read_bag(out / "bag")
    assert contents.storage == "sqlite3" and contents.intact
    assert len(contents.observations) == len((out / "observations.csv").read_text()
                                             .splitlines()) - 1
    assert yaml.safe_load((out / "scenario.yaml").read_text())["noise"]["seed"] == 3


def test_simulate_reports_a_bad_scenario(tmp_path, capsys):
    scenario = tmp_path / "bad.yaml"
    scenario.write_text("sites:\n  - latitude_deg: 100\n")
    assert main(["simulate", "--scenario", str(scenario), "--out", str(tmp_path / "o")]) == 2
    assert "sites[0].latitude_deg" in capsys.readouterr().err
