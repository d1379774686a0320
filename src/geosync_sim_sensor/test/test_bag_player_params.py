"""bag_player_node parameters, in-process: the config file, and refusals at start-up."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml
from rclpy.parameter import Parameter

from geosync_sim_sensor.bag_player_node import BagPlayerNode
from geosync_sim_sensor.core.bag_io import write_bag
from geosync_sim_sensor.core.records import ObservationRecord, SiteRecord

CONFIG = Path(__file__).resolve().parents[1] / "config" / "bag_player.yaml"
SITE = SiteRecord("AMOS", math.radians(20.7083), math.radians(-156.2567), 3058.0)


@pytest.fixture
def bag(tmp_path):
    obs = [ObservationRecord(1_120_262_400 + i, 0, "TDRS-8", "AMOS", 3.5, 0.9, 1e-5, 1e-5)
           for i in range(5)]
    return write_bag(tmp_path / "ok", obs, [SITE])


def make_node(context, **values):
    overrides = [Parameter(name, value=value) for name, value in values.items()]
    return BagPlayerNode(context=context, parameter_overrides=overrides)


def test_config_file_lists_every_parameter_with_its_default(ros_context, bag):
    node = make_node(ros_context, bag=str(bag), start_delay=3600.0)
    try:
        documented = yaml.safe_load(CONFIG.read_text())["/**"]["ros__parameters"]
        declared = {name: node.get_parameter(name).value
                    for name in node._parameters
                    if name not in ("use_sim_time", "start_type_description_service")}
        documented["bag"], documented["start_delay"] = str(bag), 3600.0
        assert declared == documented
    finally:
        node.destroy_node()


@pytest.mark.parametrize(("values", "match"), [
    ({"bag": ""}, "'bag' .* is required"),
    ({"rate": -0.5}, "rate"),
    ({"clock_frequency": 0.0}, "clock_frequency"),
    ({"wait_for_subscribers": -1}, "wait_for_subscribers"),
    ({"bag": "/nonexistent/bag"}, "does not exist"),
])
def test_bad_values_are_refused(ros_context, bag, values, match):
    with pytest.raises(ValueError, match=match):
        make_node(ros_context, **({"bag": str(bag)} | values))


def test_damaged_bag_is_refused_unless_allowed(ros_context, bag):
    mcap = next(bag.glob("*.mcap"))
    mcap.write_bytes(mcap.read_bytes()[:-300])
    with pytest.raises(ValueError, match="is damaged .* allow_damaged"):
        make_node(ros_context, bag=str(bag))
    node = make_node(ros_context, bag=str(bag), allow_damaged=True, start_delay=3600.0)
    node.destroy_node()
