"""The graph of `geosync pipeline` with association: which nodes, which remaps.

One association node however many shards; the source's (simulator's or bag player's)
``tracklets`` remapped onto the association node's ``detections``, so the estimators hear
only the relabelled ones; an unlabelled scenario turns association on by itself.
"""

from __future__ import annotations

import argparse

from geosync_bringup.cli_pipeline import GraphSpec, config_file, graph_commands, register
from pipeline_support import TWOBODY_SCENARIO, write_yaml

from geosync_estimator.association_node import DETECTIONS_TOPIC
from geosync_propagator.ros_common import TRACKLETS_TOPIC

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
