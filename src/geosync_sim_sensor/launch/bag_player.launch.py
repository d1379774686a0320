"""Replay a geosync bag in a full ROS 2 install.

``ros2 launch geosync_sim_sensor bag_player.launch.py bag:=/path/to/bag [rate:=10.0]
[publish_clock:=true]`` (launch/launch_ros are not available as pip wheels; in the geosync venv use
``geosync play BAG``.)
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    """Declare bag/rate/publish_clock and start bag_player_node with them."""
    arguments = {"bag": "", "rate": "1.0", "publish_clock": "false"}
    return LaunchDescription([
        *(DeclareLaunchArgument(name, default_value=value) for name, value in arguments.items()),
        Node(package="geosync_sim_sensor", executable="bag_player_node", output="screen",
             parameters=[{name: LaunchConfiguration(name) for name in arguments}]),
    ])
