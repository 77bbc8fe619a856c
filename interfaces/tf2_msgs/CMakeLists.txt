# tf2_msgs/TFMessage only, from ros2/geometry2 (jazzy), for machines without tf2_msgs
# (interfaces/README.md). The definition is upstream's, byte for byte: the same type hash.
cmake_minimum_required(VERSION 3.8)
project(tf2_msgs)

include(${CMAKE_CURRENT_SOURCE_DIR}/../pypi_wheels.cmake)
find_message_dependencies(builtin_interfaces std_msgs geometry_msgs)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TFMessage.msg"
  DEPENDENCIES geometry_msgs
)
ament_export_dependencies(rosidl_default_runtime)
ament_package()
