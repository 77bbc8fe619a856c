"""The car's footprint in the nodes, in this process: collisions of the rectangle, bad strings."""

from nav_msgs.msg import OccupancyGrid
from neurodyn_nav.core.world import GridGeometry
from neurodyn_nav.ros import convert
from neurodyn_nav.ros.convert import LATCHED
from neurodyn_nav.ros.lifecycle import bring_up
from neurodyn_nav.ros.params import ParameterError
import numpy as np
import pytest
from rclpy.parameter import Parameter
from std_msgs.msg import Bool
from test_ros_clock import Harness, SIM

#: 1.6 x 0.8 m, the rear axle 0.3 m ahead of the rear bumper: the front is 1.3 m ahead of it
CAR = '[[-0.3, -0.4], [1.3, -0.4], [1.3, 0.4], [-0.3, 0.4]]'


@pytest.fixture
def harness():
    """Yield a harness, closed after the test."""
    h = Harness()
    yield h
    h.close()


def _wall(h):
    """Publish a 20 x 10 map of 0.5 m cells with a wall at x >= 10 m."""
    geometry = GridGeometry(nx=40, ny=20, resolution=0.5, origin_x=0.0, origin_y=0.0)
    data = np.zeros((20, 40), dtype=np.int8)
    data[:, 20:] = 100
    pub = h.probe.create_publisher(OccupancyGrid, 'map', LATCHED)
    pub.publish(convert.grid_to_msg(data, geometry, frame_id='map', stamp=h.probe.get_clock()
                                    .now().to_msg()))
    return pub


@pytest.mark.parametrize('footprint, front', [('', 0.0), (CAR, 1.3)])
def test_the_collision_is_the_rectangle_touching_the_wall(harness, footprint, front):
    """Driving at a wall: the car collides when its front reaches it, not its rear axle."""
    from neurodyn_nav.ros.simulator_node import SimulatorNode
    h = harness
    flags = []
    h.probe.create_subscription(Bool, 'collision', lambda m: flags.append(m.data), LATCHED)
    map_pub = _wall(h)
    h.add(SimulatorNode(context=h.context, parameter_overrides=SIM + [
        Parameter('start_x', value=5.0), Parameter('start_y', value=5.0),
        Parameter('footprint', value=footprint)]))
    h.tick(0.0)
    h.wait_matched(map_pub)
    h.wait_matched(h.cmd_pub)
    for _ in range(400):
        h.drive(0.1)
        if flags and flags[-1]:
            break
    x = h.odom[-1][1]
    assert flags[-1], 'no collision'
    assert 10.0 - front - 0.05 <= x <= 10.0 - front + 0.03  # it stops where it touched


def test_a_footprint_that_is_no_rectangle_stops_the_node_with_the_reason(harness):
    """A rotated or malformed footprint: configure fails with the reason (exit code 2)."""
    from neurodyn_nav.ros.planner_node import PlannerNode
    from neurodyn_nav.ros.simulator_node import SimulatorNode
    for cls, text in ((SimulatorNode, '[[0, 0], [1, 1], [0, 2]]'), (PlannerNode, '[[0, 0], [1')):
        node = cls(context=harness.context, parameter_overrides=[
            Parameter('footprint', value=text)])
        with pytest.raises(ParameterError, match='footprint'):
            bring_up(node)
        node.destroy_node()
