"""
A robot's ROS stack, as real processes: drifting odometry in odom, localization, a laser scan.

Odometry in ``odom`` that drifts, a localization pose, a laser scan that finds obstacles the
planner's map does not show, and the bad inputs of each.

The probe publishes the open 50 x 30 map (to every node) and three boxes on ``obstacles``, which
only the simulator takes: the planner's ``obstacles`` is remapped away, so the planner learns
of the boxes from the scan alone (the scenario hidden_boxes.yaml, over ROS).
"""

import math

from geometry_msgs.msg import PoseWithCovarianceStamped
from neurodyn_nav.core.scenario import load_scenario
from neurodyn_nav.ros import convert
from neurodyn_nav.ros.convert import RELIABLE, SENSOR
import pytest
import rclpy
from ros_nav import boxes_msg, map_msg, overrides, Probe, SCENARIOS, spin_for, start_node, \
    stop_all
from sensor_msgs.msg import LaserScan

SCENARIO = load_scenario(SCENARIOS / 'hidden_boxes.yaml')
ROBOT = {'frame_id': 'odom', 'odom_offset_x': 3.0, 'odom_offset_y': -2.0,
         'odom_offset_yaw': 0.3, 'odom_drift_scale': 0.02, 'odom_drift_yaw': 0.01,
         'localization_rate': 2.0}


@pytest.fixture(scope='module')
def stack():
    """Yield the three nodes on a robot's stack, with odometry in odom, and the probe."""
    rclpy.init()
    probe = Probe('stack_probe')
    spec = overrides(extra={'robot_simulator': dict(ROBOT, start_x=5.0, start_y=15.0)})
    processes = {'simulator': start_node('simulator', spec),
                 'controller': start_node('controller', spec),
                 'planner': start_node('planner', spec, '-r', 'obstacles:=planner_layer')}
    try:
        occupancy_msg = map_msg('open_50x30', probe.node)
        probe.map_pub.publish(occupancy_msg)
        geometry = convert.grid_from_msg(occupancy_msg)[1]
        probe.obstacles_pub.publish(boxes_msg(geometry, SCENARIO.hidden_obstacles, probe.node))
        probe.wait_for_subscribers(probe.goal_pub)
        probe.wait_for_subscribers(probe.initial_pub, 2)
        yield processes, probe
    finally:
        outputs = stop_all(processes)
        for name, (code, output) in outputs.items():
            print(f'--- {name} ({code})\n{output[-4000:]}')
        probe.destroy()
        rclpy.try_shutdown()


def _true_pose(probe):
    """Return the latest localization pose (the simulator's truth in map), or None."""
    return probe.truth[-1] if probe.truth else None


def test_the_robot_finds_unmapped_boxes_with_its_scan_and_drives_round_them(stack):
    """Odometry in odom (drifting), amcl_pose, the scan: reached, no collision."""
    processes, probe = stack
    probe.truth = []
    probe.node.create_subscription(PoseWithCovarianceStamped, 'amcl_pose', lambda m: probe.truth
                                   .append(convert.pose_from_msg(m.pose.pose)), RELIABLE)
    start, goal = SCENARIO.start, SCENARIO.goal
    probe.place(start.x, start.y, start.yaw)
    spin_for(probe.node, 1.0)
    probe.send_goal(goal.x, goal.y, goal.yaw)

    def arrived():
        pose = _true_pose(probe)
        return pose is not None and math.hypot(pose[0] - goal.x, pose[1] - goal.y) < 1.0

    from ros_nav import spin_until
    reached = spin_until(probe.node, lambda: arrived() or probe.collided or
                         probe.state == 'reached', 90.0)
    spin_for(probe.node, 1.0)
    assert reached and not probe.collided, (probe.state, _true_pose(probe))
    assert probe.state == 'reached'
    # the truth went round the boxes: it left the straight line y = 15 by more than 1 m
    assert max(abs(y - 15.0) for _, y, _ in probe.truth) > 1.5
    # the odometry is in odom and drifted: it is not the truth
    x, y, _ = probe.pose()
    truth = _true_pose(probe)
    assert math.hypot(x - truth[0], y - truth[1]) > 1.0


def test_a_bad_scan_and_a_bad_localization_pose_are_refused_with_the_reason(stack):
    """Refuse a scan in an unknown frame, NaN readings, a pose off the map or too old."""
    processes, probe = stack
    scan_pub = probe.node.create_publisher(LaserScan, 'scan', SENSOR)
    pose_pub = probe.node.create_publisher(PoseWithCovarianceStamped, 'amcl_pose', RELIABLE)
    spin_for(probe.node, 0.5)
    scan = LaserScan()
    scan.header.frame_id = 'laser_frame'
    scan.header.stamp = probe.stamp()
    scan.angle_min, scan.angle_max, scan.angle_increment = -1.0, 1.0, 0.5
    scan.range_min, scan.range_max = 0.1, 10.0
    scan.ranges = [float('nan'), 20.0, -1.0, 3.0, float('inf')]
    scan_pub.publish(scan)
    scan.header.frame_id = 'base_link'
    scan_pub.publish(scan)
    scan.angle_increment = 0.0
    scan_pub.publish(scan)
    off = PoseWithCovarianceStamped()
    off.header.frame_id = 'map'
    off.header.stamp = probe.stamp()
    off.pose.pose = convert.pose_stamped(500.0, 15.0, 0.0, frame_id='map',
                                         stamp=off.header.stamp).pose
    pose_pub.publish(off)
    spin_for(probe.node, 2.5)  # the planner's error log for a localization pose: one per 2 s
    old = PoseWithCovarianceStamped()
    old.header.frame_id = 'map'
    old.header.stamp.sec = 1  # long before the odometry it would correct
    old.pose.pose = convert.pose_stamped(10.0, 15.0, 0.0, frame_id='map', stamp=old.header.stamp
                                         ).pose
    pose_pub.publish(old)
    spin_for(probe.node, 3.0)
    assert probe.state == 'reached'  # the planner kept its state
    assert processes['planner'].poll() is None and processes['simulator'].poll() is None
    code_outputs = stop_all({'planner': processes.pop('planner')})
    output = code_outputs['planner'][1]
    assert "scan: in frame 'laser_frame', expected 'base_link'" in output
    assert 'readings skipped' in output and 'nan' in output.lower()
    assert 'ignoring scan: ' in output  # angle_increment 0
    assert 'off the map' in output
    assert 'older than the odometry it corrects' in output
