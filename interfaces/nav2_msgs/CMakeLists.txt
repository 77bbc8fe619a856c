# nav2_msgs NavigateToPose and ComputePathToPose only, from ros-navigation/navigation2 (jazzy),
# for machines without nav2_msgs (interfaces/README.md). The definitions are upstream's, byte
# for byte: the same type hashes.
cmake_minimum_required(VERSION 3.8)
project(nav2_msgs)

include(${CMAKE_CURRENT_SOURCE_DIR}/../pypi_wheels.cmake)
find_message_dependencies(builtin_interfaces std_msgs geometry_msgs nav_msgs action_msgs
  unique_identifier_msgs service_msgs)

rosidl_generate_interfaces(${PROJECT_NAME}
  "action/NavigateToPose.action"
  "action/ComputePathToPose.action"
  DEPENDENCIES builtin_interfaces geometry_msgs nav_msgs std_msgs action_msgs
)
ament_export_dependencies(rosidl_default_runtime)
ament_package()
