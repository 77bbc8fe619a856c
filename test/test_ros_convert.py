"""Message conversions of the nodes (no processes): orientations as users type them."""

import math

from geometry_msgs.msg import Quaternion
from neurodyn_nav.ros.convert import quaternion_to_yaw, yaw_to_quaternion
import pytest


@pytest.mark.parametrize('yaw', [0.0, 0.3, math.pi / 2, -2.5, math.pi])
def test_yaw_round_trip(yaw):
    assert math.isclose(math.remainder(quaternion_to_yaw(yaw_to_quaternion(yaw)) - yaw,
                                       2 * math.pi), 0.0, abs_tol=1e-12)


@pytest.mark.parametrize('scale', [math.sqrt(2.0), 0.01, 100.0])
def test_a_quaternion_not_of_unit_length_gives_its_rotations_yaw(scale):
    # {z: 1, w: 1}, typed by hand for 90 deg, has length sqrt(2)
    q = yaw_to_quaternion(math.pi / 2)
    q = Quaternion(x=q.x * scale, y=q.y * scale, z=q.z * scale, w=q.w * scale)
    assert math.isclose(quaternion_to_yaw(q), math.pi / 2, abs_tol=1e-12)
    assert math.isclose(quaternion_to_yaw(Quaternion(z=1.0, w=1.0)), math.pi / 2, abs_tol=1e-12)


def test_zero_quaternion_means_any_heading_and_nan_is_refused():
    assert quaternion_to_yaw(Quaternion(x=0.0, y=0.0, z=0.0, w=0.0)) is None
    with pytest.raises(ValueError, match='non-finite'):
        quaternion_to_yaw(Quaternion(z=float('nan'), w=1.0))


@pytest.mark.parametrize('q', [(0.0, 0.0, 1.0, 1.0), (0.1, -0.2, 0.7, 0.4), (0, 0, 0, 0),
                               (0.0, 0.0, -1e-200, 3e-200)])
def test_the_bag_tools_read_an_orientation_as_the_nodes_do(q):
    """One helper (core/quaternion.py): bag/compare once gave 2.034 rad for {z: 1, w: 1}."""
    from neurodyn_nav.bag import compare
    from types import SimpleNamespace
    pose = SimpleNamespace(position=SimpleNamespace(x=1.0, y=2.0),
                           orientation=SimpleNamespace(x=q[0], y=q[1], z=q[2], w=q[3]))
    node = quaternion_to_yaw(Quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]),
                                        w=float(q[3])))
    assert compare._pose(pose) == (1.0, 2.0, node)
    if q == (0.0, 0.0, 1.0, 1.0):
        assert math.isclose(node, math.pi / 2)
