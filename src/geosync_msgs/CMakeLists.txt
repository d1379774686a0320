cmake_minimum_required(VERSION 3.21)
project(geosync_msgs)

# Under the pip-wheel ROS 2 install, the wheels' exported Python-generator targets carry the
# wheel builder's include paths; this include repairs them at the end of configuration and is
# a no-op under a normal ROS 2 install (see cmake/wheel_include_fix.cmake).
include(${CMAKE_CURRENT_SOURCE_DIR}/cmake/wheel_include_fix.cmake)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/AngularObservation.msg"
  "msg/Tracklet.msg"
  "msg/SensorSite.msg"
  "msg/HybridElements.msg"
  "msg/CartesianState.msg"
  "msg/OrbitEstimate.msg"
  "msg/EphemerisPoint.msg"
  "msg/Association.msg"
  "msg/ManeuverEvent.msg"
  "srv/PredictEphemeris.srv"
  "srv/PredictCatalogue.srv"
  DEPENDENCIES builtin_interfaces geometry_msgs std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
