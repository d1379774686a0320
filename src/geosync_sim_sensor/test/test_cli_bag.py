"""``geosync bag-info`` and ``geosync play`` argument handling (in-process, no ROS graph)."""

from __future__ import annotations

import math

from geosync_propagator.cli import main
from geosync_sim_sensor.core.bag_io import write_bag
from geosync_sim_sensor.core.records import ObservationRecord, SiteRecord

SITE = SiteRecord("AMOS", math.radians(20.7083), math.radians(-156.2567), 3058.0)


def small_bag(path):
    obs = [ObservationRecord(1_120_262_400 + i, 0, "TDRS-8", "AMOS", 3.5, 0.9, 1e-5, 1e-5)
           for i in range(5)]
    return write_bag(path, obs, [SITE])


def test_bag_info_reports_topics_span_and_integrity(tmp_path, capsys):
    bag = small_bag(tmp_path / "ok")
    assert main(["bag-info", str(bag)]) == 0
    out = capsys.readouterr().out
    assert "/observations  geosync_msgs/msg/AngularObservation  5 msgs" in out
    assert "reliable/transient_local" in out
    assert "2005-07-02T00:00:00.000000+00:00 UTC" in out
    assert "integrity:  OK" in out


def test_bag_info_of_a_damaged_bag_exits_1(tmp_path, capsys):
    bag = small_bag(tmp_path / "cut")
    mcap = next(bag.glob("*.mcap"))
    mcap.write_bytes(mcap.read_bytes()[:-200])
    assert main(["bag-info", str(bag)]) == 1
    out = capsys.readouterr().out
    assert "DAMAGED" in out and str(mcap) in out


def test_play_reports_a_missing_bag(tmp_path, capsys):
    assert main(["play", str(tmp_path / "none")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["play", str(small_bag(tmp_path / "ok")), "--rate", "-2"]) == 2
