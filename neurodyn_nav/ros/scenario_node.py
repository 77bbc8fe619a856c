"""
``scenario``: the scenario driver node (``scenario_driver``).

``ros2 run neurodyn_nav scenario FILE.yaml`` (or the parameter ``scenario_file``) reads a
scenario file (:func:`neurodyn_nav.core.scenario.load_scenario`), publishes its ``map`` and an
empty ``obstacles`` layer (both transient-local), puts the robot at the start (``initialpose``,
repeated until ``odom`` shows it there), sends the goal (``goal_pose``, repeated while
``planner_status`` says the planner waits for one), and fires the scenario's events from the
robot's odometry: boxes added to or removed from the dynamic layer (the whole layer is published
again), a new goal. ``after_steps`` counts the cells the robot has entered since the start. A
scenario's moving boxes, doors and goal (:mod:`neurodyn_nav.core.motion`) are published every
``1 / motion_rate`` on the run's clock: the layer with the events' boxes on ``obstacles``, the
goal on ``goal_pose`` (a stream the planner takes as one goal that walks). The rules (events,
step count, judge, motion) are the headless runner's: :mod:`neurodyn_nav.core.loop`.

It ends when the robot is within ``xy_goal_tolerance`` of the goal (and ``yaw_goal_tolerance`` of
its heading, if it has one: the planner's rule and value, :func:`neurodyn_nav.core.planner.
within_goal`) or the planner reports this goal reached, when the robot collides (it
enters an obstacle cell by its own check or ``collision`` says so) or when it times out
(``timeout``, or the scenario's ``max_steps``). It then prints a one-line JSON summary
(``reached``, ``collided``, ``time_s``, ``path_length``, ``goal_distance``, ...) and exits 0 only
when the robot reached the goal without a collision.
"""

import json
import math
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import OccupancyGrid
from neurodyn_nav.core import loop
from neurodyn_nav.core import planner as states
from neurodyn_nav.core.config import packaged_params
from neurodyn_nav.core.motion import LOOKAHEAD, Motion, RATE
from neurodyn_nav.core.scenario import load_scenario, ScenarioError
from neurodyn_nav.core.world import FREE, load_map, MapError, OCCUPIED, World
from neurodyn_nav.ros import convert, spin
from neurodyn_nav.ros.clock import NodeTime
from neurodyn_nav.ros.convert import LATCHED, RELIABLE
from neurodyn_nav.ros.params import BIG, declare_footprint, ParameterError, ParameterSet
from neurodyn_nav.ros.pose_input import PoseInput
import numpy as np
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.utilities import remove_ros_args
from std_msgs.msg import Bool

_JUMP = 2.0  # [m] an odometry step longer than this is a reset, not travel
ACK_TIMEOUT = 1.0  # [s] every subscriber of obstacles acknowledges a layer within this


#: The driver's phases: placing the robot at the start, running (goal sent), done (judged).
PLACING, RUNNING, DONE = 'placing', 'running', 'done'


class ScenarioDriver(Node):
    """Publish a scenario's world, start and goal; fire its events; judge the run."""

    def __init__(self, **kwargs) -> None:
        """Declare the parameters, load the scenario and publish its map and empty layer."""
        super().__init__('scenario_driver', **kwargs)
        params = ParameterSet(self)
        path = params.declare('scenario_file', '', 'scenario YAML (the first command-line '
                              'argument sets it)')
        self._timeout = params.declare('timeout', 600.0, 'give up after this long [s]',
                                       low=0.1, high=BIG)
        defaults = packaged_params().run_options  # the planner's and the runner's values
        self._tolerance = params.declare('xy_goal_tolerance', defaults.xy_goal_tolerance,
                                         'reached within this distance of the goal [m]',
                                         low=0.0, high=BIG)
        self._yaw_tolerance = params.declare(
            'yaw_goal_tolerance', defaults.yaw_goal_tolerance,
            'and within this of its heading, when it has one [rad]', low=0.0, high=math.pi)
        self._start_tolerance = params.declare(
            'start_tolerance', 0.5, 'the robot counts as placed within this of the start [m]',
            low=0.0, high=BIG)
        self._resend = params.declare('resend_period', 1.0,
                                      'initialpose / goal sent again after this [s]',
                                      low=0.01, high=BIG)
        self._frame = params.declare('frame_id', 'map', 'frame of everything published')
        self._start_delay = params.declare(
            'start_delay', 1.0, 'wait this long before placing the robot, so that every node '
            'and a recorder have discovered the driver [s]', low=0.0, high=BIG)
        self._footprint = declare_footprint(params)  # the referee judges as the simulator
        if not path:
            raise ParameterError('no scenario: pass FILE.yaml or -p scenario_file:=FILE.yaml')
        try:
            self._scenario = load_scenario(path)
            occupancy = load_map(self._scenario.map_path)
        except (ScenarioError, MapError) as error:
            raise ParameterError(str(error)) from None
        self._world = World(occupancy)  # the referee's: static map, events' layer, moving boxes
        self._events = loop.ScenarioEvents(self._scenario, self._world.geometry)
        # moving boxes, doors and goal (core/motion.py), streamed while the run goes on
        self._motion = Motion.of(self._scenario, self._world.geometry)
        motion_rate = params.declare('motion_rate', RATE, 'moving boxes and a moving goal are '
                                     'published this often [Hz]', low=0.1, high=1000.0)
        self._lookahead = params.declare(
            'motion_lookahead', LOOKAHEAD, 'the obstacles layer has each moving box over where '
            'it will be within this time too [s] (0: where it is)', low=0.0, high=BIG)
        shape = (self._world.geometry.ny, self._world.geometry.nx)
        self._moving_true = self._moving_seen = np.zeros(shape, dtype=bool)
        self._map_msg = convert.grid_to_msg(occupancy.data, occupancy.geometry,
                                            frame_id=self._frame, stamp=self._now())
        self._fired = []
        self._goal = self._scenario.goal
        self._odom = None  # (x, y, yaw)
        self._time = NodeTime(self)
        self._odom_time = -math.inf  # [s] node time of the last odometry
        self._placed_time = None  # [s] node time of the last initialpose
        self._counter = None  # loop.CellCounter from the start of the run
        self._steps = 0
        self._length = 0.0
        self._planner_state = None
        self._collision_reported = False
        self._phase = PLACING
        self._last_send = -math.inf
        self._began = None  # [s] node time of the first goal
        self._created = None  # [s] node time of the first tick (a sim clock may start late)
        self.result = None
        self._unacked = 0  # layers not acknowledged by every subscriber of obstacles
        self._map_pub = self.create_publisher(OccupancyGrid, 'map', LATCHED)
        self._obstacles_pub = self.create_publisher(OccupancyGrid, 'obstacles', LATCHED)
        self._goal_pub = self.create_publisher(PoseStamped, 'goal_pose', RELIABLE)
        self._initial_pub = self.create_publisher(PoseWithCovarianceStamped, 'initialpose',
                                                  RELIABLE)
        self._pose = PoseInput(self, params, self._time, map_frame=self._frame,
                               on_pose=self._on_pose)
        self.create_subscription(DiagnosticArray, 'planner_status', self._on_status, RELIABLE)
        self.create_subscription(Bool, 'collision', self._on_collision, LATCHED)
        self._map_pub.publish(self._map_msg)
        self._publish_layer()
        self._timer = self.create_timer(0.1, self._tick)
        if self._motion.active:
            self._motion_timer = self.create_timer(1.0 / motion_rate, self._move)
        s = self._scenario
        self.get_logger().info(f'scenario {s.name}: map {s.map_path.name}, start ({s.start.x:g}, '
                               f'{s.start.y:g}, {s.start.yaw:g}), goal ({s.goal.x:g}, '
                               f'{s.goal.y:g}), {len(s.events)} event(s)')

    def _now(self):
        return self.get_clock().now().to_msg()

    def _publish_layer(self, *, streamed: bool = False) -> None:
        data = np.where(self._events.layer | self._moving_seen, OCCUPIED, FREE).astype(np.int8)
        self._obstacles_pub.publish(convert.grid_to_msg(data, self._world.geometry,
                                                        frame_id=self._frame, stamp=self._now()))
        if streamed:
            return  # the next layer follows within 1 / motion_rate: no wait for the acks
        # every node that subscribes must have the layer (issue 13); a late one gets it from the
        # transient-local history, the driver being up for the whole run
        if not self._obstacles_pub.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT)):
            self._unacked += 1
            self.get_logger().error(
                f'obstacles: the layer (layer {convert.layer_digest(data, self._world.geometry)}) '
                f'was not acknowledged by every subscriber within {ACK_TIMEOUT:g} s: the nodes '
                'may disagree')

    def _send_goal(self) -> None:
        goal = self._goal
        self._goal_pub.publish(convert.pose_stamped(goal.x, goal.y, goal.yaw,
                                                    frame_id=self._frame, stamp=self._now()))
        self._last_send = self._time.now()

    def _send_start(self) -> None:
        start = self._scenario.start
        msg = PoseWithCovarianceStamped()
        msg.header.frame_id = self._frame
        msg.header.stamp = self._now()
        msg.pose.pose = convert.pose_stamped(start.x, start.y, start.yaw, frame_id=self._frame,
                                             stamp=msg.header.stamp).pose
        self._initial_pub.publish(msg)
        self._last_send = self._placed_time = self._time.now()

    # ------------------------------------------------------------------------------- inputs
    def _on_status(self, msg: DiagnosticArray) -> None:
        if not msg.status:
            return
        status = msg.status[0]
        self._planner_state = status.message
        if status.message != states.REACHED or self._phase != RUNNING or self._odom is None:
            return
        # the planner's own test (docs/planner.md, decision 17), for this driver's goal
        values = {item.key: item.value for item in status.values}
        try:
            gx, gy = (float(v) for v in values.get('goal', '').split()[:2])
        except ValueError:
            return
        if math.hypot(gx - self._goal.x, gy - self._goal.y) <= 1e-3:
            x, y, _ = self._odom
            self._finish(reached=True, collided=False, why='the planner reports the goal reached '
                         f'({math.hypot(x - gx, y - gy):.2f} m from it)')

    def _on_collision(self, msg: Bool) -> None:
        if msg.data and self._phase == RUNNING:
            self._collision_reported = True

    def _on_pose(self, pose) -> None:
        """Take a map-frame pose of the robot (odometry, corrected by localization in odom)."""
        x, y, yaw, _ = pose
        previous, self._odom = self._odom, (x, y, yaw)
        self._odom_time = self._time.now()
        if self._phase != RUNNING:
            return
        if previous is not None:
            hop = math.hypot(x - previous[0], y - previous[1])
            if hop > _JUMP:
                self.get_logger().warning(f'odometry jumped {hop:.2f} m: not counted as travel')
            else:
                self._length += hop
        self._steps = self._counter.update(x, y)
        self._fire(x, y)
        self._judge(x, y, yaw, previous=previous)

    # ------------------------------------------------------------------------------- the run
    def _fire(self, x: float, y: float) -> None:
        fired = self._events.fire(x, y, self._steps, static_mask=self._world.static_mask)
        for index, event, note in fired:
            if 'warning' in note:
                self.get_logger().warning(f'event {index}: {note["warning"]}')
            if event.goal is not None:
                self._goal = event.goal
                self._send_goal()
            self._fired.append({'event': index, 'at': note['at'], 'steps': self._steps,
                                'time_s': round(self._time.now() - self._began, 3)})
            self.get_logger().info(
                f'event {index} fired at ({x:.2f}, {y:.2f}) after {self._steps} steps: '
                f'{len(event.add_obstacles)} box(es) added, {len(event.remove_obstacles)} '
                f'removed' + (', new goal' if event.goal is not None else ''))
        if any(event.add_obstacles or event.remove_obstacles for _, event, _ in fired):
            self._world.set_dynamic(self._events.layer | self._moving_true)
            self._publish_layer()

    def _move(self) -> None:
        """Move the boxes, doors and goal to the run's time and publish them (core/motion.py)."""
        if self._phase != RUNNING:
            return
        t = self._time.now() - self._began
        if self._motion.boxes:
            self._moving_true = self._motion.layer(t)
            self._moving_seen = self._motion.layer(t, lookahead=self._lookahead)
            self._world.set_dynamic(self._events.layer | self._moving_true)
            self._publish_layer(streamed=True)
        goal = self._motion.goal(t)
        if goal is not None:
            self._goal = type(self._goal)(*goal)
            self._send_goal()

    def _judge(self, x: float, y: float, yaw: float, *, previous=None) -> None:
        goal = self._goal
        verdict = loop.judge(self._world, x, y, yaw, (goal.x, goal.y, goal.yaw),
                             tolerance=self._tolerance, yaw_tolerance=self._yaw_tolerance,
                             footprint=self._footprint)
        if verdict == loop.COLLIDED or self._collision_reported:
            # a moving box or door that came onto the car is told apart, as in the runner: the
            # pose before this one is inside it too (docs/scenarios.md, "Moving things")
            struck = bool(self._moving_true.any()) and previous is not None and \
                loop.collides(self._world, *previous, self._footprint)
            self._finish(reached=False, collided=True, struck=struck, why=(
                'a moving obstacle came onto the robot' if struck else 'collision') +
                f' at ({x:.2f}, {y:.2f})')
        elif verdict == loop.REACHED:
            self._finish(reached=True, collided=False, why='goal reached')

    def _tick(self) -> None:
        now = self._time.now()
        if self._created is None:
            self._created = now
        back = self._time.jumped_back()
        if back and self._phase != DONE:
            self.get_logger().warning(f'the clock jumped back {back:.3f} s (a simulator reset?): '
                                      "the run's times restart from now")
            self._created = now
            self._began = now if self._began is not None else None
            self._last_send = -math.inf
            self._odom_time = -math.inf
            self._placed_time = None if self._placed_time is None else now
        if self._phase == PLACING:
            if now - self._created < self._start_delay:
                return
            start = self._scenario.start
            odom = self._odom
            placed = self._placed_time is not None and self._odom_time > self._placed_time + 0.05
            if placed and states.within_goal(*odom, (start.x, start.y, start.yaw),
                                             self._start_tolerance, 0.1):
                self._phase = RUNNING
                self._began = now
                self._counter = loop.CellCounter(self._world.geometry, odom[0], odom[1])
                self._send_goal()
                self._move()
                self.get_logger().info('robot at the start: goal sent, run started')
            elif now - self._last_send >= self._resend:
                self._send_start()
            if now - self._created > self._timeout:
                self._finish(reached=False, collided=False, why='the robot never reached the '
                             'start (no simulator or odometry?)', timed_out=True)
            return
        if self._phase != RUNNING:
            return
        if self._planner_state in states.NO_GOAL_STATES and now - self._last_send >= self._resend:
            self._send_goal()
        if loop.timed_out(self._steps, self._scenario.max_steps, now - self._began,
                          self._timeout):
            self._finish(reached=False, collided=False, why='timed out', timed_out=True)

    def _finish(self, *, reached: bool, collided: bool, why: str, timed_out: bool = False,
                struck: bool = False):
        if self._phase == DONE:
            return
        self._phase = DONE
        odom = self._odom
        self.result = {
            'scenario': self._scenario.name, 'reached': reached, 'collided': collided,
            'timed_out': timed_out,
            'time_s': round(self._time.now() - (self._began or self._created or 0.0), 3),
            'path_length': round(self._length, 3), 'steps': self._steps,
            'events_fired': self._fired,
            'final_pose': None if odom is None else [round(v, 3) for v in odom],
            'goal_distance': None if odom is None else round(
                math.hypot(odom[0] - self._goal.x, odom[1] - self._goal.y), 3),
            'goal': [self._goal.x, self._goal.y, self._goal.yaw],
            'layers_unacknowledged': self._unacked,
        }
        if self._motion.active:
            self.result['struck'] = struck
        (self.get_logger().info if reached else self.get_logger().error)(f'run ended: {why}')

    @property
    def exit_code(self) -> int:
        """Return 0 when the robot reached the goal without a collision, else 1."""
        ok = self.result is not None and self.result['reached'] and not self.result['collided']
        return 0 if ok else 1


_USAGE = 'usage: scenario [FILE.yaml] [--wait-for NODE ...] [--ros-args ...]'
_ONE_SHOT = ('initialpose', 'goal_pose')  # the driver's volatile topics: a late match misses them
_WAIT_FOR_TIMEOUT = 30.0  # [s] longest wait for the --wait-for nodes
_WAIT_POLL = 0.05  # [s] between two looks at the graph


def _parse_main(positional):
    """Return (scenario file or None, node names to wait for) from the non-ROS arguments."""
    files, nodes = [], []
    target = files
    for arg in positional:
        if arg in ('-h', '--help'):
            return None
        if arg == '--wait-for':
            target = nodes
        elif arg.startswith('-'):
            return None
        else:
            target.append(arg)
    if len(files) > 1 or (target is nodes and not nodes):
        return None
    return (files[0] if files else None), nodes


def _wait_for_subscribers(node, names) -> None:
    """
    Wait, without spinning (so that the robot is not placed yet), until nodes ``names`` match.

    Each of them must subscribe to the driver's one-shot topics (``initialpose``, ``goal_pose``)
    and the driver's publishers must have matched every subscription the graph shows, so that a
    recorder started before the driver has the initial pose and the goal in its bag.
    """
    topics = {node.resolve_topic_name(topic) for topic in _ONE_SHOT}
    publishers = [publisher for publisher in node.publishers if publisher.topic_name in topics]

    def matched() -> bool:
        for publisher in publishers:
            subscribers = node.get_subscriptions_info_by_topic(publisher.topic_name)
            if not set(names) <= {info.node_name for info in subscribers} or \
                    publisher.get_subscription_count() < len(subscribers):
                return False
        return True

    polls = 0  # the node does not spin yet (its clock may be a simulated one): poll counts
    while not matched() and not spin.stop_requested:
        polls += 1
        if polls * _WAIT_POLL > _WAIT_FOR_TIMEOUT:
            node.get_logger().warning(
                f'{", ".join(names)} did not subscribe to {", ".join(sorted(topics))} within '
                f'{_WAIT_FOR_TIMEOUT:g} s: placing the robot anyway')
            return
        time.sleep(_WAIT_POLL)
    if not spin.stop_requested:
        node.get_logger().info(f'{", ".join(names)} subscribed: placing the robot')


def main(args=None) -> int:
    """Drive one scenario; print its JSON summary; exit 0 only on a collision-free arrival."""
    argv = sys.argv if args is None else args
    if spin.help_requested(argv):
        print(_USAGE + '\n\n' + __doc__.strip(), flush=True)
        return 0
    parsed = _parse_main(remove_ros_args(argv)[1:])
    if parsed is None:
        print(_USAGE, file=sys.stderr)
        return 2
    path, wait_for = parsed
    overrides = [Parameter('scenario_file', value=path)] if path else []

    def run(node) -> int:
        if wait_for:
            _wait_for_subscribers(node, wait_for)
        if not spin.spin_until_stopped(node, until=lambda: node.result is not None):
            return 130  # stopped by Ctrl-C or SIGTERM before the scenario's end
        print(json.dumps(node.result), flush=True)
        return node.exit_code

    return spin.run_main('scenario', lambda: ScenarioDriver(parameter_overrides=overrides), run,
                         args=argv, stopped_code=130)


if __name__ == '__main__':
    raise SystemExit(main())
