"""`geosync pipeline --bag` of a bag of tracklets: every observation counted, none lost, and
the same estimates as the same nights replayed as single observations.

The command runs as a user would run it (a child process starting bag_player_node,
estimator_node and propagator_node); the two replays run side by side, each in a ROS domain
of its own (conftest's ``ros_domain`` and ``second_ros_domain``), so each supervisor hears
its own player only. The two bags hold the same observations bit for bit
(test_bag_tracklets), one as one ``AngularObservation`` message each on ``/observations``,
the other as one ``Tracklet`` per track on ``/tracklets``; the playback report counts
observations (not messages), so "none lost" compares like with like in both.
"""

from __future__ import annotations

import csv
import os
import subprocess
from pathlib import Path

import pytest
import yaml
from pipeline_support import DATA_DIR, TWOBODY, pipeline_params

from geosync_propagator.graph import node_command
from geosync_sim_sensor.core.bag_io import read_bag, write_bag
from geosync_sim_sensor.core.scenario import scenario_from_dict
from geosync_sim_sensor.core.simulator import simulate

#: The suite's four-object scenario (AMOS, two nights), observed in 1-hour tracks every 900 s.
SCENARIO = yaml.safe_load((DATA_DIR / "geo_cluster_scenario.yaml").read_text(encoding="utf-8"))
SCENARIO["schedule"].update(track_s=3600.0, track_gap_s=1800.0)


def _start(params: Path, bag: Path, out: Path, domain_id: int) -> subprocess.Popen:
    """Start ``geosync pipeline --bag`` in its own ROS domain (so two run side by side)."""
    return subprocess.Popen([node_command("geosync")[0], "pipeline", "--params", str(params),
                             "--bag", str(bag), "--rate", "0", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env={**os.environ, "ROS_DOMAIN_ID": str(domain_id)})


def _finish(run: subprocess.Popen, out: Path) -> tuple[str, list[dict[str, str]]]:
    printed, _ = run.communicate(timeout=300)
    assert run.returncode == 0, printed
    with (out / "estimates.csv").open(encoding="utf-8") as handle:
        return printed, sorted(csv.DictReader(handle), key=lambda row: row["object_id"])


@pytest.mark.slow
def test_a_tracklet_bag_loses_nothing_and_fits_as_the_singles(tmp_path, ros_domain,
                                                                 second_ros_domain):
    sim = simulate(scenario_from_dict(SCENARIO))
    singles = write_bag(tmp_path / "singles", sim.observations, sim.sites)
    tracked = write_bag(tmp_path / "tracked", (), sim.sites, tracklets=sim.tracklets)
    total = len(sim.observations)
    assert len(read_bag(tracked).messages) < total / 2  # the tracklet bag is not singles
    params = pipeline_params(tmp_path / "params.yaml", estimator=TWOBODY, propagator=TWOBODY)
    runs: list[subprocess.Popen] = []
    try:
        runs.append(_start(params, tracked, tmp_path / "out_tracked", ros_domain))
        # the singles' run: a second graph, in a second domain
        runs.append(_start(params, singles, tmp_path / "out_singles", second_ros_domain))
        printed, tracked_rows = _finish(runs[0], tmp_path / "out_tracked")
        printed_singles, single_rows = _finish(runs[1], tmp_path / "out_singles")
    finally:
        for run in runs:
            if run.poll() is None:
                run.kill()
    assert f"observations: {total} to publish, {total} published, received by /estimator " \
           f"{total}; none lost" in printed, printed
    assert f"received by /estimator {total}; none lost" in printed_singles, printed_singles
    assert [row["object_id"] for row in tracked_rows] == sorted(o.id for o in
                                                                sim.scenario.objects)
    assert all(row["converged"] == "True" for row in tracked_rows), tracked_rows
    # Exactly equal: each object's observations reach its fit in the same (time) order from
    # either bag (one site, tracks of one object do not overlap), and the fit is a
    # deterministic function of that sequence, so not even round-off may differ.
    assert tracked_rows == single_rows
