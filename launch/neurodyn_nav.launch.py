"""
Launch neurodyn_nav for ROS 2 Jazzy: simulator, controller, planner, manager, obstacles, driver.

``ros2 launch neurodyn_nav neurodyn_nav.launch.py [scenario:=FILE.yaml] [rviz:=true]``

Every node reads ``config/neurodyn_nav.yaml``; the scenario driver publishes the map, start,
goal and events of ``scenario`` (default: the house where Door L closes). Pass
``scenario:=''`` to start without a driver and use RViz's "2D Pose Estimate" (``initialpose``)
and "2D Goal Pose" (``goal_pose``) instead, with a map from a map_server. The simulator starts
at the pose given by ``start_x``, ``start_y``, ``start_yaw`` (parameters) until an initial pose
arrives. The three nodes are managed: the lifecycle manager (Nav2's ``autostart``,
``node_names``) configures and activates them in order and watches them (docs/ros.md, "Managed
nodes"). (Here launch_ros is not installable: ``neurodyn-nav demo`` starts the same processes.)
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition, LaunchConfigurationNotEquals
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    """Return the launch description of the six nodes (and RViz, optional)."""
    share = get_package_share_directory('neurodyn_nav')
    params = os.path.join(share, 'config', 'neurodyn_nav.yaml')
    rviz_config = os.path.join(share, 'config', 'neurodyn_nav.rviz')
    default_scenario = os.path.join(share, 'config', 'scenarios', 'house_door_closes.yaml')
    scenario = LaunchConfiguration('scenario')
    managed = {'autostart': False}  # the manager brings them up
    names = ['robot_simulator', 'tracking_controller', 'neural_field_planner']
    return LaunchDescription([
        DeclareLaunchArgument('scenario', default_value=default_scenario,
                              description="scenario file ('' for none)"),
        DeclareLaunchArgument('rviz', default_value='false', description='start RViz'),
        Node(package='neurodyn_nav', executable='simulator', name='robot_simulator',
             parameters=[params, managed, {'start_x': 8.0, 'start_y': 75.0,
                                           'start_yaw': 0.0}], output='screen'),
        Node(package='neurodyn_nav', executable='controller', name='tracking_controller',
             parameters=[params, managed], output='screen'),
        Node(package='neurodyn_nav', executable='planner', name='neural_field_planner',
             parameters=[params, managed], output='screen'),
        # the dynamic layer's long-lived owner: `obstacles add ...` is its client
        Node(package='neurodyn_nav', executable='obstacle_server', name='obstacle_server',
             parameters=[params], output='screen'),
        Node(package='neurodyn_nav', executable='manager', name='lifecycle_manager',
             parameters=[params, {'autostart': True, 'node_names': names}], output='screen'),
        Node(package='neurodyn_nav', executable='scenario', name='scenario_driver',
             parameters=[params, {'scenario_file': scenario}], output='screen',
             condition=LaunchConfigurationNotEquals('scenario', '')),
        Node(package='rviz2', executable='rviz2', name='rviz2',
             arguments=['-d', rviz_config], condition=IfCondition(LaunchConfiguration('rviz'))),
    ])
