"""The graph of `geosync pipeline` with association: which nodes, which remaps.

One association node however many shards; the source's (simulator's or bag player's)
``tracklets`` remapped onto the association node's ``detections``, so the estimators hear
only the relabelled ones; an unlabelled scenario turns association on by itself, an
unlabelled bag replayed without ``--associate`` ends with an error that names the flag.
"""

from __future__ import annotations

import argparse
import subprocess

import pytest
from geosync_bringup.cli_pipeline import (
    EXIT_NO_ESTIMATE,
    GraphSpec,
    config_file,
    graph_commands,
    register,
)
from pipeline_support import TWOBODY, TWOBODY_SCENARIO, pipeline_params, write_yaml

from geosync_estimator.association_node import DETECTIONS_TOPIC
from geosync_propagator.graph import node_command
from geosync_propagator.ros_common import TRACKLETS_TOPIC
from geosync_sim_sensor.core.bag_io import write_bag
from geosync_sim_sensor.core.scenario import scenario_from_dict
from geosync_sim_sensor.core.simulator import simulate

REMAP = f"{TRACKLETS_TOPIC}:={DETECTIONS_TOPIC}"


def _remaps(argv: list[str]) -> list[str]:
    return [argv[k + 1] for k, arg in enumerate(argv) if arg == "-r"]


def test_one_association_node_serves_every_shard(tmp_path):
    params = config_file("pipeline.yaml")
    for source, executable in (({}, "sim_sensor_node"), ({"bag": tmp_path}, "bag_player_node")):
        for shards in (1, 3):
            commands = graph_commands(GraphSpec(params, shards=shards, associate=True,
                                                **source))
            assert sum(argv[0].endswith("association_node") for argv in commands.values()) == 1
            assert commands["source"][0].endswith(executable)
            assert _remaps(commands["source"]) == [REMAP]  # the estimators never hear them
            # its only reader of them is the association node (the rest is started first)
            assert "wait_for_subscribers:=1" in commands["source"]
            assert all(REMAP not in _remaps(argv) for name, argv in commands.items()
                       if name != "source")
        plain = graph_commands(GraphSpec(params, **source))
        assert "association" not in plain and _remaps(plain["source"]) == []


def test_an_unlabelled_scenario_turns_association_on(tmp_path):
    from geosync_bringup.cli_pipeline import _spec

    parser = argparse.ArgumentParser()
    register(parser.add_subparsers())
    labelled = write_yaml(tmp_path / "labelled.yaml", TWOBODY_SCENARIO)
    unlabelled = write_yaml(tmp_path / "unlabelled.yaml",
                            {**TWOBODY_SCENARIO, "detections": {"labelled": False}})
    for scenario, flags, expected in ((labelled, [], False), (unlabelled, [], True),
                                      (labelled, ["--associate"], True)):
        args = parser.parse_args(["pipeline", "--scenario", str(scenario), *flags])
        assert _spec(args).associate is expected, (scenario, flags)


@pytest.mark.slow
def test_an_unlabelled_bag_without_associate_is_named(tmp_path, ros_domain):
    """A bag is not opened to find out whether it is labelled: replayed without
    --associate, its observations reach the estimator unidentified (counted, none lost),
    nothing is fitted (exit 4), and the error names the flag."""
    sim = simulate(scenario_from_dict({**TWOBODY_SCENARIO,
                                       "detections": {"labelled": False}}))
    bag = write_bag(tmp_path / "bag", (), sim.sites, tracklets=sim.tracklets)
    params = pipeline_params(tmp_path / "params.yaml", estimator=TWOBODY, propagator=TWOBODY)
    result = subprocess.run([node_command("geosync")[0], "pipeline", "--params", str(params),
                             "--bag", str(bag)], capture_output=True, text=True, timeout=300)
    assert result.returncode == EXIT_NO_ESTIMATE, result.stdout + result.stderr
    total = len(sim.observations)
    assert f"received by /estimator {total}; none lost" in result.stdout, result.stdout
    assert "unidentified observations: --associate?" in result.stderr, result.stderr
