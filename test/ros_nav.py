"""
Helpers of the ROS node tests: the nodes as processes, and a probe node in the test process.

The nodes run from the colcon install tree (:mod:`ros_util`) with config/neurodyn_nav.yaml and
the speed-up overrides of :func:`neurodyn_nav.ros.params.speed_overrides` (``SPEED`` times the
paper's 1 m/s, same geometry per metre), so that a run of the house takes about 45 s.
"""

import json
import re
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped, Twist
from nav_msgs.msg import OccupancyGrid, Odometry, Path
from neurodyn_nav.bag.compare import path_deviation  # noqa: F401 (one implementation)
from neurodyn_nav.core.world import load_map
from neurodyn_nav.ros import convert, params
from neurodyn_nav.ros.convert import LATCHED, RELIABLE
import numpy as np
import rclpy
from ros_util import share_dir, start, stop
from std_msgs.msg import Bool

SPEED = 4.0  # the nodes run this many times faster than the paper's 1 m/s robot
PARAMS = share_dir() / 'config' / 'neurodyn_nav.yaml'
SCENARIOS = share_dir() / 'config' / 'scenarios'
MAPS = share_dir() / 'config' / 'maps'


def overrides(scenario=None, extra=None) -> dict:
    """Return the per-node overrides of a test run (speed, scenario, ``extra``)."""
    base = params.read_params_file(PARAMS)
    parts = [params.speed_overrides(SPEED, base)]
    if scenario is not None:
        parts.append(params.scenario_overrides(scenario))
    if extra:
        parts.append(extra)
    return params.merge(*parts)


def start_node(name: str, spec: dict, *more, **kwargs):
    """Start node executable ``name`` with the parameter file and the overrides ``spec``."""
    return start(name, *more, *params.node_arguments(params.NODES[name], PARAMS, spec),
                 **kwargs)


def start_stack(spec: dict, names=('simulator', 'controller', 'planner')) -> dict:
    """Start the nodes ``names``; return ``{name: process}``."""
    return {name: start_node(name, spec) for name in names}


def stop_all(processes: dict) -> dict:
    """Stop the processes (SIGINT) in reverse start order; return ``{name: (code, output)}``."""
    return {name: stop(processes[name]) for name in reversed(list(processes))}


def summary_of(output: str):
    """Return the scenario driver's JSON summary from its output, or None."""
    for line in output.splitlines():
        if line.startswith('{'):
            try:
                return json.loads(line)
            except ValueError:
                pass
    return None


def _yaw(orientation) -> float:
    """Return the yaw of an orientation as the nodes read it; NaN for a bad one (a test's)."""
    try:
        yaw = convert.quaternion_to_yaw(orientation)
    except ValueError:
        return float('nan')
    return 0.0 if yaw is None else yaw


def spin_until(node, predicate, timeout: float) -> bool:
    """Spin ``node`` until ``predicate()`` or ``timeout`` [s]; return whether it held."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        rclpy.spin_once(node, timeout_sec=0.01)
    return True


def spin_for(node, seconds: float) -> None:
    """Spin ``node`` for ``seconds``."""
    spin_until(node, lambda: False, seconds)


def map_msg(name: str, node) -> OccupancyGrid:
    """Return config/maps/``name``.yaml as an OccupancyGrid."""
    occupancy = load_map(MAPS / f'{name}.yaml')
    return convert.grid_to_msg(occupancy.data, occupancy.geometry, frame_id='map',
                               stamp=node.get_clock().now().to_msg())


def boxes_msg(geometry, boxes, node) -> OccupancyGrid:
    """Return an obstacles layer on ``geometry`` with ``boxes`` [x0, y0, x1, y1] occupied."""
    from neurodyn_nav.ros.obstacles import ObstacleLayer
    layer = ObstacleLayer(geometry)
    for box in boxes:
        layer.add(box)
    return layer.to_msg(frame_id='map', stamp=node.get_clock().now().to_msg())


def path_length(points) -> float:
    """Return the length [m] of a polyline (N, 2)."""
    points = np.asarray(points, dtype=float)
    return float(np.hypot(*np.diff(points, axis=0).T).sum()) if len(points) > 1 else 0.0


class Probe:
    """A node of the test: publishes the inputs, records the outputs with receive times."""

    def __init__(self, name: str = 'probe') -> None:
        """Create the node, its publishers and its recording subscriptions."""
        self.node = rclpy.create_node(name)
        node = self.node
        self.map_pub = node.create_publisher(OccupancyGrid, 'map', LATCHED)
        self.obstacles_pub = node.create_publisher(OccupancyGrid, 'obstacles', LATCHED)
        self.goal_pub = node.create_publisher(PoseStamped, 'goal_pose', RELIABLE)
        self.initial_pub = node.create_publisher(PoseWithCovarianceStamped, 'initialpose',
                                                 RELIABLE)
        self.odom_pub = node.create_publisher(Odometry, 'odom', RELIABLE)
        self.odom = []  # (t, x, y, yaw, v)
        self.commands = []  # (t, x, y, yaw)
        self.plans = []  # (t, poses (N, 3))
        self.states = []  # (t, state, {key: value})
        self.cmd_vel = []  # (t, v, w)
        self.collisions = []  # (t, bool)
        node.create_subscription(Odometry, 'odom', self._on_odom, RELIABLE)
        node.create_subscription(PoseStamped, 'command_pose', self._on_command, RELIABLE)
        node.create_subscription(Path, 'plan', self._on_plan, RELIABLE)
        node.create_subscription(DiagnosticArray, 'planner_status', self._on_status, RELIABLE)
        node.create_subscription(Twist, 'cmd_vel', self._on_cmd, RELIABLE)
        node.create_subscription(Bool, 'collision', self._on_collision, LATCHED)

    def _on_odom(self, msg) -> None:
        p = msg.pose.pose
        yaw = _yaw(p.orientation)
        self.odom.append((time.monotonic(), p.position.x, p.position.y, yaw,
                          msg.twist.twist.linear.x))

    def _on_command(self, msg) -> None:
        p = msg.pose
        self.commands.append((time.monotonic(), p.position.x, p.position.y,
                              _yaw(p.orientation)))

    def _on_plan(self, msg) -> None:
        poses = np.array([[s.pose.position.x, s.pose.position.y] for s in msg.poses])
        self.plans.append((time.monotonic(), poses.reshape(-1, 2)))

    def _on_status(self, msg) -> None:
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            self.states.append((time.monotonic(), status.message, values))

    def _on_cmd(self, msg) -> None:
        self.cmd_vel.append((time.monotonic(), msg.linear.x, msg.angular.z))

    def _on_collision(self, msg) -> None:
        self.collisions.append((time.monotonic(), bool(msg.data)))

    # ---------------------------------------------------------------------------- helpers
    @property
    def state(self):
        """Return the planner's latest state, or None."""
        return self.states[-1][1] if self.states else None

    @property
    def collided(self) -> bool:
        """Return True when the simulator ever reported a collision."""
        return any(flag for _, flag in self.collisions)

    def pose(self):
        """Return the robot's latest (x, y, yaw), or None."""
        return self.odom[-1][1:4] if self.odom else None

    def stamp(self):
        """Return the present time as a message stamp."""
        return self.node.get_clock().now().to_msg()

    def send_goal(self, x, y, yaw=None) -> float:
        """Publish a goal; return the monotonic time of publication."""
        self.goal_pub.publish(convert.pose_stamped(x, y, yaw, frame_id='map',
                                                   stamp=self.stamp()))
        return time.monotonic()

    def place(self, x, y, yaw) -> None:
        """Publish an initial pose."""
        msg = PoseWithCovarianceStamped()
        msg.header.frame_id = 'map'
        msg.header.stamp = self.stamp()
        msg.pose.pose = convert.pose_stamped(x, y, yaw, frame_id='map', stamp=self.stamp()).pose
        self.initial_pub.publish(msg)

    def wait_for_subscribers(self, publisher, count: int = 1, timeout: float = 20.0) -> None:
        """Spin until ``publisher`` has ``count`` subscribers (or fail)."""
        assert spin_until(self.node, lambda: publisher.get_subscription_count() >= count,
                          timeout), f'no subscriber on {publisher.topic_name}'

    def wait_for_state(self, states, timeout: float) -> bool:
        """Spin until the planner's latest state is one of ``states``."""
        states = (states,) if isinstance(states, str) else tuple(states)
        return spin_until(self.node, lambda: self.state in states, timeout)

    def destroy(self) -> None:
        """Destroy the node."""
        self.node.destroy_node()


def count(pattern: str, text: str) -> int:
    """Return how many lines of ``text`` match ``pattern`` (a regular expression)."""
    return len(re.findall(pattern, text, flags=re.MULTILINE))
