"""`geosync pipeline --shards 2` on a four-object GEO scenario: each object fitted once.

The command runs as a user would run it (a child process that starts sim_sensor_node, two
estimator_node shards and propagator_node); its ``estimates.csv`` and the shards' logs show
that the objects were split by ``crc32(object_id) % 2`` and fitted exactly once.
"""

from __future__ import annotations

import csv
import subprocess
import zlib

import pytest
from pipeline_support import DATA_DIR, TWOBODY, pipeline_params

from geosync_propagator.graph import node_command

SCENARIO = DATA_DIR / "geo_cluster_scenario.yaml"
OBJECTS = ["GEO-145W", "GEO-150W", "GEO-155W", "GEO-160W"]


@pytest.mark.slow
def test_two_estimator_shards_fit_every_object_exactly_once(tmp_path, ros_domain):
    assert sorted({zlib.crc32(i.encode()) % 2 for i in OBJECTS}) == [0, 1]
    params = pipeline_params(tmp_path / "params.yaml", estimator=TWOBODY, propagator=TWOBODY)
    out = tmp_path / "out"
    result = subprocess.run([node_command("geosync")[0], "pipeline", "--params", str(params),
                             "--scenario", str(SCENARIO), "--shards", "2", "--out", str(out)],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    with (out / "estimates.csv").open(encoding="utf-8") as handle:
        rows = list(csv.DictReader(handle))
    assert sorted(row["object_id"] for row in rows) == OBJECTS  # each exactly once
    assert all(row["converged"] == "True" for row in rows), rows
    assert all(0.5 < float(row["residual_rms_arcsec"]) < 4.0 for row in rows)
    for k in range(2):
        log = (out / "logs" / f"estimator_shard{k}.log").read_text(encoding="utf-8")
        fitted = {i for i in OBJECTS if f"{i}: window 1" in log}
        assert fitted == {i for i in OBJECTS if zlib.crc32(i.encode()) % 2 == k}, log


def test_the_source_waits_for_every_shard():
    """Each shard reads every observation, so the source waits for all of them (a shard that
    matched late missed a whole volatile stream: seen on a loaded machine)."""
    from geosync_bringup.cli_pipeline import GraphSpec, config_file, graph_commands

    for shards in (1, 2, 3):
        argv = graph_commands(GraphSpec(config_file("pipeline.yaml"), shards=shards))["source"]
        waits = [a for a in argv if a.startswith("wait_for_subscribers:=")]
        expected = [] if shards == 1 else [f"wait_for_subscribers:={shards}"]
        assert waits == expected, argv


def test_every_shard_reads_the_shared_input_topics():
    """A shard lives in its own namespace: each topic it reads or writes with others is
    remapped back to the shared name (without ``tracklets`` a shard heard no tracklet)."""
    from geosync_bringup.cli_pipeline import GraphSpec, config_file, graph_commands

    from geosync_propagator.ros_common import (
        OBSERVATIONS_TOPIC,
        ORBIT_ESTIMATES_TOPIC,
        SENSOR_SITES_TOPIC,
        TRACKLETS_TOPIC,
    )

    commands = graph_commands(GraphSpec(config_file("pipeline.yaml"), shards=2))
    for k in range(2):
        argv = commands[f"estimator_shard{k}"]
        for topic in (OBSERVATIONS_TOPIC, TRACKLETS_TOPIC, SENSOR_SITES_TOPIC,
                      ORBIT_ESTIMATES_TOPIC):
            assert f"{topic}:=/{topic}" in argv, argv
