"""
Time from the node clock: the nodes on a simulated clock that this test drives, in this process.

The test publishes ``/clock`` itself, coarsely (20 ms of simulated time a message, as a coarse
simulator does) and at any pace, so every number below is in simulated seconds and nothing
depends on the machine's speed.
"""

import math

from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from neurodyn_nav.ros.convert import RELIABLE
from neurodyn_nav.ros.lifecycle import bring_up
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.time import Time
from rosgraph_msgs.msg import Clock

SIM = [Parameter('use_sim_time', value=True)]


class Harness:
    """A context of its own, the nodes under test, and a probe that drives the clock."""

    def __init__(self) -> None:
        """Start a context and the probe (its own clock publisher)."""
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.probe = rclpy.create_node('clock_probe', context=self.context)
        self.clock_pub = self.probe.create_publisher(Clock, '/clock', 10)
        self.cmd_pub = self.probe.create_publisher(Twist, 'cmd_vel', RELIABLE)
        self.odom = []  # (stamp [s], x, y, v)
        self.probe.create_subscription(Odometry, 'odom', self._on_odom, RELIABLE)
        self.executor.add_node(self.probe)
        self.now_ns = 10_000_000_000

    def _on_odom(self, msg) -> None:
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        self.odom.append((stamp, msg.pose.pose.position.x, msg.pose.pose.position.y,
                          msg.twist.twist.linear.x))

    def add(self, node):
        """Bring ``node`` up (autostart) and spin it with the probe."""
        bring_up(node)
        self.executor.add_node(node)
        return node

    def spin(self, times: int = 20) -> None:
        """Let every ready callback run."""
        for _ in range(times):
            self.executor.spin_once(timeout_sec=0.005)

    def wait_matched(self, publisher) -> None:
        """Spin until ``publisher`` has a subscriber (discovery in this process)."""
        for _ in range(400):
            if publisher.get_subscription_count() > 0:
                return
            self.spin(1)
        raise AssertionError(f'no subscriber for {publisher.topic_name}')

    def tick(self, seconds: float) -> None:
        """Advance the simulated clock by ``seconds`` and let the nodes see it."""
        self.now_ns += int(round(seconds * 1e9))
        self.clock_pub.publish(Clock(clock=Time(nanoseconds=self.now_ns).to_msg()))
        self.spin(6)

    def drive(self, seconds: float, *, step: float = 0.02, v: float = 1.0,
              command: bool = True) -> None:
        """Run ``seconds`` of simulated time in ``step``s, a cmd_vel every 0.1 s if ``command``."""
        since = 1.0
        for _ in range(int(round(seconds / step))):
            since += step
            if command and since >= 0.1 - 1e-9:
                self.cmd_pub.publish(Twist(linear=Twist().linear.__class__(x=v)))
                since = 0.0
            self.tick(step)

    def close(self) -> None:
        """Destroy the nodes and the context."""
        for node in list(self.executor.get_nodes()):
            self.executor.remove_node(node)
            node.destroy_node()
        self.executor.shutdown(timeout_sec=0.0)
        rclpy.try_shutdown(context=self.context)


@pytest.fixture
def harness():
    """Yield a harness, closed after the test."""
    h = Harness()
    yield h
    h.close()


def _simulator(h, **params):
    from neurodyn_nav.ros.simulator_node import SimulatorNode
    overrides = SIM + [Parameter(k, value=v) for k, v in params.items()]
    node = h.add(SimulatorNode(context=h.context, parameter_overrides=overrides))
    h.tick(0.0)
    h.wait_matched(h.cmd_pub)
    h.wait_matched(h.clock_pub)
    return node


def test_a_coarse_clock_loses_no_motion(harness):
    """/clock in 20 ms steps, the simulator at 100 Hz: 1 m per simulated second at 1 m/s."""
    h = harness
    _simulator(h)
    h.drive(1.0)  # under way
    first = h.odom[-1]
    h.drive(2.0)
    last = h.odom[-1]
    speed = (last[1] - first[1]) / (last[0] - first[0])
    assert last[0] - first[0] == pytest.approx(2.0, abs=0.021)
    assert speed == pytest.approx(1.0, abs=1e-6)  # all of the elapsed time is integrated
    assert abs(last[2]) < 1e-9 and last[3] == pytest.approx(1.0)


def test_a_stale_cmd_vel_stops_the_robot_after_the_timeout_in_simulated_seconds(harness):
    """The last cmd_vel drives for exactly cmd_vel_timeout (0.5 s) of simulated time."""
    h = harness
    _simulator(h, cmd_vel_timeout=0.5)
    h.drive(1.0)
    h.cmd_pub.publish(Twist(linear=Twist().linear.__class__(x=1.0)))
    h.spin(10)
    before = h.odom[-1]
    h.drive(2.0, command=False)
    after = h.odom[-1]
    assert after[1] - before[1] == pytest.approx(0.5, abs=0.021)  # one clock step of slack
    assert after[3] == 0.0  # the odometry reports the car at rest


def test_a_clock_that_jumps_back_is_reported_and_the_robot_stays(harness):
    """A simulator reset sends the clock back: the robot does not move until a new command."""
    h = harness
    _simulator(h)
    h.drive(1.0)
    h.now_ns -= 5_000_000_000
    h.tick(0.0)
    at = h.odom[-1]
    h.drive(0.4, command=False)
    assert h.odom[-1][1] == pytest.approx(at[1], abs=1e-9)
    h.drive(1.0)
    assert h.odom[-1][1] > at[1] + 0.5  # drives again on the new timeline


def test_the_simulator_makes_and_publishes_the_simulated_time(harness):
    """publish_clock: /clock advances 1 / rate per tick, and odometry is stamped with it."""
    from neurodyn_nav.ros.simulator_node import CLOCK_QOS, SimulatorNode
    h = harness
    clocks = []
    h.probe.create_subscription(Clock, '/clock', lambda m: clocks.append(
        m.clock.sec + m.clock.nanosec * 1e-9), CLOCK_QOS)
    h.add(SimulatorNode(context=h.context, parameter_overrides=[
        Parameter('publish_clock', value=True), Parameter('real_time_factor', value=10.0),
        Parameter('rate', value=100.0)]))
    for _ in range(2000):
        h.spin(1)
        if len(clocks) >= 30 and len(h.odom) >= 30:
            break
    steps = [b - a for a, b in zip(clocks, clocks[1:])]
    # best effort, keep-last 1 (rclpy's /clock QoS): the probe may miss one, never a fraction
    assert len(clocks) >= 30 and all(s > 0.0 and math.isclose(s / 0.01, round(s / 0.01),
                                                              abs_tol=1e-6) for s in steps)
    stamps = [o[0] for o in h.odom]  # the simulated time of their tick, not the wall clock
    assert all(0.0 < t <= clocks[-1] + 0.05 and math.isclose(t / 0.01, round(t / 0.01),
                                                             abs_tol=1e-6) for t in stamps)
    assert stamps == sorted(stamps)


def test_odometry_stale_by_its_stamp_stops_the_controller(harness):
    """Odometry stamped 2 s ago (simulated) is stale for the controller: it sends zero Twists."""
    from neurodyn_nav.ros.controller_node import ControllerNode
    h = harness
    twists = []
    h.probe.create_subscription(Twist, 'cmd_vel', lambda m: twists.append(m.linear.x), 10)
    h.add(ControllerNode(context=h.context, parameter_overrides=SIM))
    odom_pub = h.probe.create_publisher(Odometry, 'odom', RELIABLE)
    h.tick(0.0)
    h.wait_matched(odom_pub)
    for _ in range(20):
        msg = Odometry()
        msg.header.frame_id = 'map'
        msg.header.stamp = Time(nanoseconds=h.now_ns - 2_000_000_000).to_msg()
        msg.pose.pose.orientation.w = 1.0
        odom_pub.publish(msg)
        h.tick(0.05)
    controller = [n for n in h.executor.get_nodes() if n.get_name() == 'tracking_controller'][0]
    assert controller._odom is not None  # taken, and stale by its stamp
    assert h.now_ns * 1e-9 - controller._odom[3] >= 2.0
    assert all(v == 0.0 for v in twists)
