"""The geosync pipeline in a full ROS 2 install: source, [association,] estimator, propagator.

``ros2 launch geosync_bringup pipeline.launch.py [params_file:=my_pipeline.yaml]
[bag:=/path/to/bag] [scenario_file:=my_scenario.yaml] [associate:=true]``

Every node reads ``params_file`` (default: this package's ``config/pipeline.yaml``, one
section per node). With ``bag`` set, ``bag_player_node`` replays it; otherwise
``sim_sensor_node`` simulates ``scenario_file`` (empty = its scenario parameters). With
``associate:=true`` (needed for unlabelled tracklets: a survey sensor's, or a scenario with
``detections: {labelled: false}``) the source's ``tracklets`` are remapped onto
``detections`` and ``association_node`` identifies them, forwarding the assigned ones on
``tracklets`` to the estimator. The nodes run until stopped; at the end of a replay close the
last night with ``ros2 service call /close_nights std_srvs/srv/Trigger``. (launch/launch_ros
are not available as pip wheels; in the geosync venv use ``geosync pipeline``, which also
closes the nights, collects the estimates, maneuvers and associations, publishes a
``--catalogue`` and checks that nothing was lost.)
"""

from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    """Declare params_file/bag/scenario_file/associate and start the graph."""
    default_params = Path(get_package_share_directory("geosync_bringup"), "config",
                          "pipeline.yaml")
    params = LaunchConfiguration("params_file")
    bag = LaunchConfiguration("bag")
    associate = LaunchConfiguration("associate")
    sources = []
    # The source's tracklets go to the association node when associating: one Node per
    # (source, associate) combination, as remappings cannot be conditional.
    for executable, parameters, bag_test in (
            ("bag_player_node", {"bag": bag}, "!="),
            ("sim_sensor_node", {"scenario_file": LaunchConfiguration("scenario_file")}, "==")):
        for associating, remaps in (("true", [("tracklets", "detections")]), ("false", [])):
            condition = PythonExpression(["'", bag, f"' {bag_test} '' and '", associate,
                                          f"'.lower() == '{associating}'"])
            sources.append(Node(package="geosync_sim_sensor", executable=executable,
                                output="screen", parameters=[params, parameters],
                                remappings=remaps, condition=IfCondition(condition)))
    return LaunchDescription([
        DeclareLaunchArgument("params_file", default_value=str(default_params),
                              description="parameters YAML with one section per node"),
        DeclareLaunchArgument("bag", default_value="",
                              description="rosbag2 to replay instead of simulating"),
        DeclareLaunchArgument("scenario_file", default_value="",
                              description="scenario YAML for sim_sensor_node"),
        DeclareLaunchArgument("associate", default_value="false",
                              description="identify unlabelled tracklets with "
                                          "association_node before the estimator"),
        Node(package="geosync_propagator", executable="propagator_node", output="screen",
             parameters=[params]),
        Node(package="geosync_estimator", executable="estimator_node", output="screen",
             parameters=[params]),
        Node(package="geosync_estimator", executable="association_node", output="screen",
             parameters=[params], condition=IfCondition(associate)),
        *sources,
    ])
