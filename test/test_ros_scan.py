"""
The planner node's obstacle layer: a scan waits for the odometry of its stamp (in process).

The callbacks are called with messages directly (no DDS): a scan stamped 50 ms after the newest
odometry marks nothing until odometry at its stamp has come, and is then read at the pose of its
stamp, as tf2's message filter makes a Nav2 costmap wait for its transform.
"""

import math

from nav_msgs.msg import Odometry
from neurodyn_nav.core.world import GridGeometry, OccupancyMap
from neurodyn_nav.ros import convert
from neurodyn_nav.ros.lifecycle import bring_up
from neurodyn_nav.ros.planner_node import PlannerNode
import numpy as np
import rclpy
from rclpy.time import Time
from sensor_msgs.msg import LaserScan


def _odom(x: float, stamp_ns: int) -> Odometry:
    return convert.odom_to_msg(x, 5.5, 0.0, 1.0, 0.0, frame_id='map', child_frame_id='base_link',
                               stamp=Time(nanoseconds=stamp_ns).to_msg())


def _scan(reading: float, stamp_ns: int) -> LaserScan:
    msg = LaserScan()
    msg.header.frame_id = 'base_link'
    msg.header.stamp = Time(nanoseconds=stamp_ns).to_msg()
    msg.angle_min, msg.angle_max, msg.angle_increment = 0.0, 0.0, 0.01
    msg.range_min, msg.range_max = 0.1, 12.0
    msg.ranges = [reading]
    return msg


def test_a_scan_ahead_of_the_odometry_waits_for_the_pose_of_its_stamp():
    rclpy.init()
    try:
        node = PlannerNode()
        bring_up(node)
        node._planner.set_map(OccupancyMap(GridGeometry(30, 12, 1.0, 0.0, 0.0),
                                           np.zeros((12, 30), dtype=np.int8)))
        now = node.get_clock().now().nanoseconds
        node._pose._on_odom(_odom(5.5, now - 50_000_000))
        # the robot is at x = 6.0 at the scan's stamp; a box's face 4.2 m ahead, in cell 10
        node._on_scan(_scan(4.2, now))
        sensed = node._planner.world.sensed_mask
        assert not sensed.any(), 'the scan was read at the pose of another stamp'
        assert len(node._pending_scans) == 1
        node._pose._on_odom(_odom(6.0, now))
        sensed = node._planner.world.sensed_mask
        assert not node._pending_scans
        assert np.argwhere(sensed).tolist() == [[5, 10]]  # 6.0 + 4.2 = 10.2 m: cell 10
        # at the newest pose (5.5) it would have been cell 9
        assert math.floor(5.5 + 4.2) == 9
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
