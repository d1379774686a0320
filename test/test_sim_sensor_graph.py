"""sim_sensor_node in a child process over real DDS: the observations it publishes are the
core simulator's, with the site latched; observation_monitor_node still prints them."""

from __future__ import annotations

import subprocess

import rclpy
import yaml
from rclpy.executors import SingleThreadedExecutor
from ros_processes import spin_until
from rosgraph_msgs.msg import Clock

from geosync_msgs.msg import AngularObservation, SensorSite
from geosync_propagator.graph import NodeProcess, node_command
from geosync_propagator.ros_common import LATCHED_QOS, OBSERVATION_QOS
from geosync_sim_sensor.conversions import msg_to_observation, msg_to_site
from geosync_sim_sensor.core.scenario import scenario_from_dict
from geosync_sim_sensor.core.simulator import simulate

SCENARIO = {"schedule": {"nights": 1, "cadence_s": 600.0}, "noise": {"seed": 5}}


def test_sensor_publishes_the_simulated_night_and_drives_clock(tmp_path, ros_context):
    expected = simulate(scenario_from_dict(SCENARIO))
    params = tmp_path / "sensor.yaml"
    params.write_text(yaml.safe_dump({"/**": {"ros__parameters": SCENARIO}}))
    node = rclpy.create_node("sensor_test", context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    received, sites, clock = [], [], []
    node.create_subscription(AngularObservation, "observations",
                             lambda m: received.append(msg_to_observation(m)), OBSERVATION_QOS)
    node.create_subscription(SensorSite, "sensor_sites", lambda m: sites.append(msg_to_site(m)),
                             LATCHED_QOS)
    node.create_subscription(Clock, "/clock", lambda m: clock.append(m.clock.sec), 10)
    argv = node_command("sim_sensor_node", {"rate": 0.0, "publish_clock": True,
                                            "wait_for_subscribers": 2, "start_delay": 0.0,
                                            "exit_when_done": True, "linger": 0.2},
                        params_file=params)
    monitor_argv = node_command("observation_monitor_node",
                                {"count": len(expected.observations)})
    try:
        with NodeProcess(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT) as sensor, \
                NodeProcess(monitor_argv, stdout=subprocess.PIPE) as monitor:
            assert spin_until(executor, lambda: len(received) == len(expected.observations),
                              30.0), sensor.process.stdout.read()
            spin_until(executor, lambda: sensor.process.poll() is not None, 10.0)
            assert sensor.process.wait(1.0) == 0
            assert monitor.process.wait(10.0) == 0
            printed = monitor.process.stdout.read().splitlines()
    finally:
        executor.shutdown()
        node.destroy_node()
    assert received == expected.observations  # same scenario + seed, another process
    assert sites == expected.sites
    assert sum(line.startswith("obs ") for line in printed) == len(expected.observations)
    # (The monitor may reach its count before it takes the latched site: not asserted.)
    first, last = expected.observations[0].stamp_sec, expected.observations[-1].stamp_sec
    assert clock and first <= min(clock) and max(clock) <= last


def test_bad_scenario_parameter_exits_with_code_2():
    result = subprocess.run(node_command("sim_sensor_node", {"site.latitude_deg": 95.0}),
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert "latitude_deg" in result.stderr
