# nav2_msgs NavigateToPose and ComputePathToPose only, from ros-navigation/navigation2 (jazzy),
# for machines without nav2_msgs (interfaces/README.md). The definitions are upstream's, byte
# for byte: the same type hashes.
cmake_minimum_required(VERSION 3.8)
project(nav2_msgs)

set(_deps builtin_interfaces std_msgs geometry_msgs nav_msgs action_msgs unique_identifier_msgs
  service_msgs)
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
foreach(_dep ${_deps})
  find_package(${_dep} REQUIRED)
endforeach()
include(${CMAKE_CURRENT_SOURCE_DIR}/../pypi_wheels.cmake)
keep_existing_include_dirs(${_deps})

rosidl_generate_interfaces(${PROJECT_NAME}
  "action/NavigateToPose.action"
  "action/ComputePathToPose.action"
  DEPENDENCIES builtin_interfaces geometry_msgs nav_msgs std_msgs action_msgs
)
ament_export_dependencies(rosidl_default_runtime)
ament_package()
