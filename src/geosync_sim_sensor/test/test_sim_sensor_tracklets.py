"""sim_sensor_node in unlabelled mode, in a child process over real DDS: it publishes the
simulated night as Tracklets without object ids (clutter included), and no observations."""

from __future__ import annotations

import subprocess

import pytest
import rclpy
import yaml
from rclpy.executors import SingleThreadedExecutor
from ros_processes import spin_until

from geosync_msgs.msg import AngularObservation, Tracklet
from geosync_propagator.graph import NodeProcess, node_command
from geosync_propagator.ros_common import OBSERVATION_QOS, TRACKLET_QOS
from geosync_sim_sensor.conversions import msg_to_observation
from geosync_sim_sensor.core.detections import CLUTTER
from geosync_sim_sensor.core.scenario import scenario_from_dict
from geosync_sim_sensor.core.simulator import simulate

SCENARIO = {"schedule": {"nights": 1, "cadence_s": 300.0, "track_s": 1200.0,
                         "track_gap_s": 2400.0, "truth_step_s": 3600.0},
            "noise": {"seed": 5}, "detections": {"labelled": False, "false_per_hour": 2.0}}


@pytest.mark.slow
def test_unlabelled_sensor_publishes_tracklets_without_ids(tmp_path, ros_context):
    expected = simulate(scenario_from_dict(SCENARIO))
    assert CLUTTER in expected.detection_truth.values()  # the night has clutter to send
    scenario_file = tmp_path / "scenario.yaml"
    scenario_file.write_text(yaml.safe_dump(SCENARIO))
    node = rclpy.create_node("tracklet_test", context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    received, singles = [], []
    node.create_subscription(Tracklet, "tracklets", received.append, TRACKLET_QOS)
    node.create_subscription(AngularObservation, "observations", singles.append,
                             OBSERVATION_QOS)
    argv = node_command("sim_sensor_node", {"scenario_file": str(scenario_file), "rate": 0.0,
                                            "wait_for_subscribers": 1, "start_delay": 0.0,
                                            "exit_when_done": True, "linger": 0.5})
    try:
        with NodeProcess(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT) as sensor:
            assert spin_until(executor, lambda: len(received) == len(expected.tracklets),
                              60.0), sensor.process.stdout.read()
            spin_until(executor, lambda: sensor.process.poll() is not None, 20.0)
            assert sensor.process.wait(1.0) == 0
    finally:
        executor.shutdown()
        node.destroy_node()
    got = [(m.tracklet_id, m.object_id, m.site_id,
            tuple(msg_to_observation(o) for o in m.observations)) for m in received]
    assert got == [(t.tracklet_id, "", t.site_id, t.observations) for t in expected.tracklets]
    assert all(o.object_id == "" for _, _, _, obs in got for o in obs)
    assert singles == []  # unlabelled: tracklets only
