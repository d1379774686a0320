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


def test_simulate_tracklets_records_each_track_as_one_tracklet(tmp_path, capsys):
    scenario = tmp_path / "night.yaml"
    scenario.write_text(yaml.safe_dump({"schedule": {
        "nights": 1, "cadence_s": 600.0, "track_s": 3600.0, "track_gap_s": 3600.0}}))
    singles, tracked = tmp_path / "singles", tmp_path / "tracked"
    for out, extra in ((singles, []), (tracked, ["--tracklets"])):
        assert main(["simulate", "--scenario", str(scenario), "--out", str(out),
                     "--seed", "3", *extra]) == 0
    capsys.readouterr()
    alone, grouped = read_bag(singles / "bag"), read_bag(tracked / "bag")
    assert grouped.intact and not grouped.issues, grouped.issues
    assert "/tracklets" not in alone.topics
    assert grouped.topics["/observations"].count == 0
    assert grouped.topics["/tracklets"].count == len(grouped.tracklets) > 1
    # the same observations bit for bit (frozen records compare every field exactly)
    assert grouped.observations == alone.observations and grouped.sites == alone.sites
    assert (tracked / "observations.csv").read_text() == (singles / "observations.csv").read_text()
    assert main(["bag-info", str(tracked / "bag")]) == 0
    assert "/tracklets  geosync_msgs/msg/Tracklet" in capsys.readouterr().out
