"""Run the simulated telescope in a full ROS 2 install.

``ros2 launch geosync_sim_sensor sim_sensor.launch.py [params_file:=my_sensor.yaml]
[rate:=60.0]`` (launch/launch_ros are not available as pip wheels; in the geosync venv run
``sim_sensor_node --ros-args --params-file ...``).
"""

from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    """Declare params_file/rate and start sim_sensor_node with them."""
    default_params = Path(get_package_share_directory("geosync_sim_sensor"), "config",
                          "sim_sensor.yaml")
    return LaunchDescription([
        DeclareLaunchArgument("params_file", default_value=str(default_params)),
        DeclareLaunchArgument("rate", default_value="1.0"),
        Node(package="geosync_sim_sensor", executable="sim_sensor_node", output="screen",
             parameters=[LaunchConfiguration("params_file"),
                         {"rate": LaunchConfiguration("rate")}]),
    ])
