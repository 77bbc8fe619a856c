"""
Heading <-> quaternion of a rotation about +z: the one helper of the nodes and the bag tools.

ROS-free (no message types): components as numbers, so that a rosbags message, an rclpy message
and a test's tuple all go through the same rule.
"""

import math
from typing import Optional, Tuple


def quaternion_from_yaw(yaw: float) -> Tuple[float, float, float, float]:
    """Return ``(x, y, z, w)`` of the rotation by ``yaw`` [rad] about +z."""
    return 0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw)


def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> Optional[float]:
    """
    Return the yaw [rad] of quaternion (x, y, z, w), or None for the all-zero quaternion.

    The all-zero quaternion (not a rotation) is this package's "any heading" (goal_pose). A
    quaternion that is not of unit length (``{z: 1, w: 1}`` typed by hand) gives the yaw of its
    normalised rotation, as tf2 does.

    :raises ValueError: if a component is not finite.
    """
    values = (x, y, z, w)
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f'orientation has a non-finite component {values}')
    if not any(values):
        return None
    # scaled by the largest component first: 1e154 or 1e-200 components neither overflow to
    # inf - inf = nan nor underflow to atan2(0, 0) (found by test_robust_convert.py)
    scale = max(abs(v) for v in values)
    x, y, z, w = (v / scale for v in values)
    return math.atan2(2.0 * (w * z + x * y), w * w + x * x - y * y - z * z)
