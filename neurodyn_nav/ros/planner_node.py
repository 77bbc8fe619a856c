"""
``planner``: the neural field planner node (``neural_field_planner``), a thin core wrapper.

Subscribes ``map`` and ``obstacles`` (nav_msgs/OccupancyGrid, transient-local), ``goal_pose``
(geometry_msgs/PoseStamped), ``odom`` (nav_msgs/Odometry, in ``map`` or in ``odom_frame``
corrected by ``pose_topic``: :mod:`neurodyn_nav.ros.pose_input`) and ``scan``
(sensor_msgs/LaserScan: Nav2's obstacle layer, :class:`neurodyn_nav.core.sensing.ScanLayer`,
ORed into the world); publishes ``command_pose``
(geometry_msgs/PoseStamped, eqn 7's next command location), ``plan`` (nav_msgs/Path, the rollout
ahead; empty when the robot must not move), ``activity`` (nav_msgs/OccupancyGrid, the landscape)
and ``planner_status`` (diagnostic_msgs/DiagnosticArray: the status message is the planner
state, e.g. ``planning``). Every ``1 / update_rate`` seconds it places the present location on
the latest odometry, runs ``updates_per_cycle`` network updates and reads out the plan: all of
it :class:`neurodyn_nav.core.planner.Planner`. A bad message is logged with its reason and
ignored; the planner keeps its last good state.
"""

import collections
import math
import time

from diagnostic_msgs.msg import DiagnosticArray, KeyValue
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import OccupancyGrid, Path
from neurodyn_nav.core import loop
from neurodyn_nav.core import planner as core
from neurodyn_nav.core.config import packaged_params
from neurodyn_nav.core.field import FieldParams, GoalError
from neurodyn_nav.core.motion import GoalStream
from neurodyn_nav.core.navigation import NavigationParams
from neurodyn_nav.core.sensing import ObstacleLayerParams, ScanLayer
from neurodyn_nav.core.world import MapError, occupied_cells
from neurodyn_nav.ros import convert, navigator
from neurodyn_nav.ros.clock import age_reason, NodeTime, stamp_ns
from neurodyn_nav.ros.convert import LATCHED, RELIABLE, SENSOR
from neurodyn_nav.ros.lifecycle import ManagedNode
from neurodyn_nav.ros.logs import StreamLog
from neurodyn_nav.ros.params import (BIG, declare_dataclass, declare_field, declare_footprint,
                                     GOAL_STREAM_DESCRIPTIONS, LAYER_DESCRIPTIONS,
                                     NAVIGATION_DESCRIPTIONS, ParameterError)
from neurodyn_nav.ros.pose_input import PoseInput
from neurodyn_nav.ros.spin import spin_node
from sensor_msgs.msg import LaserScan
from std_msgs.msg import Bool, Empty


#: [s] the longest slice of updates that spreads the activity while it has not reached the
#: robot: the executor takes the messages between two slices (decision 20)
SLICE = 0.01
#: [s] period of the timer that starts the slices (they follow each other once the updates have
#: taken less than ``spread_budget`` of the time since the spreading began)
SLICE_POLL = 0.001
#: scans that may wait for the odometry of their stamps (tf2's message filter queue)
PENDING_SCANS = 10


class PlannerNode(ManagedNode):
    """The neural field planner: messages in, :class:`Planner` cycles, plan and status out."""

    def __init__(self, **kwargs) -> None:
        """Create the managed node; ``autostart`` configures and activates it at once."""
        super().__init__('neural_field_planner', **kwargs)

    def configure(self) -> None:
        """Read the parameters, build the core planner, publish and subscribe."""
        params = self.params
        model = declare_field(params)
        defaults = packaged_params().run_options  # the one source the runner uses too
        robot_radius = params.declare(
            'robot_radius', defaults.robot_radius, 'obstacle inflation (robot radius and the '
            "clearance for the car's tracking error, docs/closed_loop.md) [m]", low=0.0,
            high=BIG)
        planning_resolution = params.declare(
            'planning_resolution', defaults.planning_resolution, "the field's cell: a finer map "
            "is reduced conservatively (0: the map's own, the paper; docs/planner.md, decision "
            '22) [m]', low=0.0, high=BIG)
        unknown = params.declare('unknown_is_obstacle', True,
                                 'unknown map cells (-1) count as obstacles')
        self._frame = params.declare('frame_id', 'map', 'frame of map, goals, odometry, plans')
        hardware_id = params.declare(
            'hardware_id', '', "the robot's name in /diagnostics (empty: the namespace, else "
            "'robot')")
        rate = params.declare('update_rate', 20.0, 'planner cycles per second [Hz]',
                              low=0.1, high=1000.0)
        self._updates = params.declare(
            'updates_per_cycle', 1, 'network updates per cycle', low=1, high=10000,
            read_only=False, on_change=lambda v: setattr(self, '_updates', v))
        self._spread_fraction = params.declare(
            'spread_budget', 0.95, 'while the activity has not reached the robot (after a goal, '
            'a map or a cut front), updates fill this fraction of the time (0: '
            'updates_per_cycle only, the paper; docs/planner.md, decision 20)', low=0.0,
            high=1.0, read_only=False,
            on_change=lambda v: setattr(self, '_spread_fraction', v))
        horizon = params.declare(
            'horizon', defaults.horizon, 'rollout length published on plan [lattice steps]',
            low=1, high=10000,
            read_only=False, on_change=lambda v: setattr(self._planner, 'horizon', v))
        self._goal_heading = params.declare(
            'goal_heading', True, "the goal's orientation is the target heading (false: any "
            'heading; an all-zero quaternion always means any heading)', read_only=False,
            on_change=lambda v: setattr(self, '_goal_heading', v))
        xy_goal_tolerance = params.declare(
            'xy_goal_tolerance', defaults.xy_goal_tolerance, 'the robot within this distance '
            'of the goal has reached it [m] (0: only the target neuron counts)', low=0.0,
            high=BIG, read_only=False,
            on_change=lambda v: setattr(self._planner, 'xy_goal_tolerance', v))
        yaw_goal_tolerance = params.declare(
            'yaw_goal_tolerance', defaults.yaw_goal_tolerance, 'and within this of its heading, '
            'if it has one [rad]', low=0.0, high=math.pi, read_only=False,
            on_change=lambda v: setattr(self._planner, 'yaw_goal_tolerance', v))
        self._odom_timeout = params.declare(
            'odom_timeout', 0.5, 'odometry older than this is stale: empty plan [s]',
            low=0.001, high=BIG, read_only=False,
            on_change=lambda v: setattr(self, '_odom_timeout', v))
        self._activity_every = params.declare(
            'publish_activity_every', 10, 'publish activity every N cycles (0: never)',
            low=0, high=1000000, read_only=False,
            on_change=lambda v: setattr(self, '_activity_every', v))
        self._status_period = params.declare(
            'status_period', 1.0, 'planner_status at least this often, and on every change [s]',
            low=0.01, high=BIG, read_only=False,
            on_change=lambda v: setattr(self, '_status_period', v))
        progress = loop.ProgressParams(
            params.declare('required_movement_radius', defaults.required_movement_radius,
                           'progress check: the robot must move this far ... [m]', low=1e-3,
                           high=BIG),
            params.declare('movement_time_allowance', defaults.movement_time_allowance,
                           '... within this long, or it backs up 1 m and the plan restarts '
                           'where it stands (docs/closed_loop.md) [s]', low=1e-3, high=BIG))
        footprint = declare_footprint(params)
        if footprint is not None:
            # the field plans the reference point: an obstacle is inflated by the radius the
            # rectangle sweeps about it, at any heading (docs/ros.md, "Footprint")
            robot_radius = footprint.circumscribed_radius
            self.get_logger().info(f'footprint {footprint.length:g} x {footprint.width:g} m: '
                                   f'obstacles inflated by {robot_radius:.3f} m (its '
                                   'circumscribed radius about the rear axle)')
        try:
            self._progress = loop.ProgressChecker(progress)
            field_params = FieldParams(**model).validate()
            self._planner = core.Planner(
                field_params, robot_radius=robot_radius, unknown_is_obstacle=unknown,
                horizon=horizon, xy_goal_tolerance=xy_goal_tolerance,
                yaw_goal_tolerance=yaw_goal_tolerance, planning_resolution=planning_resolution)
        except ValueError as error:
            raise ParameterError(str(error)) from None
        self._time = NodeTime(self)
        self._hardware_id = hardware_id or self.get_namespace().strip('/') or 'robot'
        self._goal_log = StreamLog(self.get_logger(), self._time.now)
        self._layer_log = StreamLog(self.get_logger(), self._time.now)
        self._odom = None  # the newest map-frame pose (x, y, yaw, its time [s])
        self._backup = None  # loop.BackUp while recovering
        self._recoveries = 0
        self._pending_goal = None  # a goal received before the first map
        self._obstacles_stamp = None
        self._last_state = None
        self._last_status_time = -math.inf
        self._last_command = None
        self._cycles = 0
        self._problem = ''  # the reason of the last rejected message, reported in the status
        self._command_pub = self.publisher(PoseStamped, 'command_pose', RELIABLE)
        self._plan_pub = self.publisher(Path, 'plan', RELIABLE)
        self._activity_pub = self.publisher(OccupancyGrid, 'activity', LATCHED)
        self._status_pub = self.publisher(DiagnosticArray, 'planner_status', RELIABLE)
        self._diagnostics_pub = self.publisher(DiagnosticArray, '/diagnostics', RELIABLE)
        # the layer it holds, active or not (the obstacles helper checks it)
        self._held_pub = self.create_publisher(KeyValue, convert.HELD_TOPIC, LATCHED)
        self._collided = None  # the last collision flag of the simulator (edge: a new collision)
        self.create_subscription(OccupancyGrid, 'map', self._on_map, LATCHED)
        self.create_subscription(OccupancyGrid, 'obstacles', self._on_obstacles, LATCHED)
        self.create_subscription(PoseStamped, 'goal_pose', self._on_goal, RELIABLE)
        try:
            self._goal_stream = GoalStream(**declare_dataclass(
                params, GoalStream, GOAL_STREAM_DESCRIPTIONS, prefix='goal_stream_'))
        except ValueError as error:
            raise ParameterError(f'goal_stream: {error}') from None
        self._pose = PoseInput(self, params, self._time, map_frame=self._frame,
                               check=self._off_map, on_pose=self._on_pose)
        #: (scan, stamp [s]) that wait for the odometry of their stamp, oldest first
        self._pending_scans = collections.deque(maxlen=PENDING_SCANS)
        scan_topic = params.declare(
            'scan_topic', 'scan', 'sensor_msgs/LaserScan whose hits mark obstacles and whose '
            "rays clear them (Nav2's obstacle layer; '' for none)")
        self._base_frame = self._pose.base_frame  # the scan's frame too (the lidar at the
        # reference point: no transform is looked up)
        try:
            self._layer_params = ObstacleLayerParams(**declare_dataclass(
                params, ObstacleLayerParams, LAYER_DESCRIPTIONS)).validate()
        except ValueError as error:
            raise ParameterError(f'obstacle layer: {error}') from None
        self._scan_layer = None  # core ScanLayer over the map's geometry
        if scan_topic:
            self.create_subscription(LaserScan, scan_topic, self._on_scan, SENSOR)
        self.create_subscription(Empty, 'cancel_goal', self._on_cancel, RELIABLE)
        self.create_subscription(Bool, 'collision', self._on_collision, LATCHED)
        self.create_subscription(PoseWithCovarianceStamped, 'initialpose', self._on_initialpose,
                                 RELIABLE)
        self._navigator = None
        try:
            navigation_params = NavigationParams(**declare_dataclass(
                params, NavigationParams, NAVIGATION_DESCRIPTIONS)).validate()
        except ValueError as error:
            raise ParameterError(f'navigation: {error}') from None
        if navigator.available():
            self._navigator = navigator.Navigator(self, navigation_params, frame=self._frame)
        else:
            self.get_logger().warning('nav2_msgs is not installed: no navigate_to_pose or '
                                      'compute_path_to_pose actions (goal_pose and cancel_goal '
                                      'work; interfaces/README.md)')
        self._timer = self.timer(1.0 / rate, self._cycle)
        # runs only while the activity spreads (decision 20), and the node is active
        self._spread_timer = self.create_timer(SLICE_POLL, self._spread, autostart=False)
        self._spread_began = self._spread_busy = 0.0
        self.get_logger().info(
            f'planner: {field_params.n_theta} headings, A={field_params.A:g}, '
            f'mu={field_params.mu:g}, r0={field_params.r0:g}, E={field_params.E:g}; '
            f'{rate:g} cycles/s x {self._updates} updates; waiting for a map on '
            f'{self.resolve_topic_name("map")}')

    # ------------------------------------------------------------------------------- inputs
    def _reject(self, what: str, reason: str) -> None:
        self._problem = f'{what}: {reason}'
        self.get_logger().error(f'ignoring {what}: {reason}; keeping the last good state')

    def _on_map(self, msg: OccupancyGrid) -> None:
        try:
            convert.check_frame(msg.header, self._frame, 'map')
            occupancy = convert.map_from_msg(msg)
            dropped = self._planner.set_map(occupancy)
        except (MapError, ValueError) as error:
            self._reject('map', str(error))
            return
        g = occupancy.geometry
        self.get_logger().info(f'map: {g.nx} x {g.ny} cells of {g.resolution:g} m at '
                               f'({g.origin_x:g}, {g.origin_y:g})')
        if dropped:
            self._problem = 'the goal was dropped: off the new map or inside an obstacle'
            self.get_logger().warning(self._problem)
        if self._pending_goal is not None:
            goal, self._pending_goal = self._pending_goal, None
            self._on_goal(goal)  # it cycles
        else:
            self._cycle()  # the change takes effect now, not at the next tick (decision 21)

    def _on_obstacles(self, msg: OccupancyGrid) -> None:
        try:
            convert.check_frame(msg.header, self._frame, 'obstacles')
            data, geometry = convert.grid_from_msg(msg)
        except (MapError, ValueError) as error:
            self._reject('obstacles', str(error))
            return
        stamp = stamp_ns(msg.header.stamp)
        if stamp and self._obstacles_stamp and stamp < self._obstacles_stamp:
            self.get_logger().info('obstacles older than the layer in use (header.stamp): '
                                   'ignored')
            return
        try:
            blocked = self._planner.set_obstacles(data, geometry)
        except (MapError, ValueError) as error:
            self._reject('obstacles', str(error))
            return
        self._obstacles_stamp = stamp or self._obstacles_stamp
        self._layer_log.note(f'obstacles: {int(occupied_cells(data).sum())} occupied cells '
                             f'(layer {convert.layer_digest(data, geometry)})')
        self._held_pub.publish(convert.held_msg(self, data, geometry))
        if blocked:
            self.get_logger().error(f'{core.GOAL_BLOCKED}: the robot stops until the layer '
                                    'clears or a new goal comes')
        # the change takes effect now, not at the next tick (decision 21); the landscape stays
        # around the robot, so no spreading slices follow (decision 20)
        self._cycle()

    def _on_goal(self, msg: PoseStamped) -> None:
        if self._navigator is not None:
            self._navigator.end('replaced by a goal on goal_pose')
        self.apply_goal(msg, stream=True)

    def apply_goal(self, msg: PoseStamped, *, stream: bool = False):
        """
        Take a goal (``goal_pose``, or a NavigateToPose goal); return None or why it is refused.

        ``stream``: a goal that comes soon after the last and near it moves it (GoalStream);
        an action's goal is always a new goal.
        """
        walks = False
        try:
            convert.check_frame(msg.header, self._frame, 'goal')
            x, y, yaw = convert.pose_from_msg(msg.pose)
            yaw = yaw if self._goal_heading else None
            if self._planner.field is None:
                self._pending_goal = msg
                self.get_logger().info('goal received before the map: kept until a map comes')
                return None
            walks = self._goal_stream.moves(x, y, self._time.now()) and stream and \
                self._planner.goal is not None
            if walks:
                self._planner.move_goal(x, y, yaw)  # a streamed goal: the target walks
            else:
                self._planner.set_goal(x, y, yaw)
        except GoalError as error:
            if walks:  # a walking target over an obstacle cell: it stays where it was
                self._reject('goal', str(error))
                return error
            # a goal off the map or in an obstacle is refused: the old goal is given up and the
            # status says so until the next goal (Nav2; a malformed message below is ignored)
            self._problem = f'goal: {error}'
            self.get_logger().error(f'goal refused: {error}; the robot stops until a new goal')
            self._planner.refuse_goal(f'goal refused: {error}')
            self._goal_stream.forget()
            self._cycle()
            return error
        except ValueError as error:
            self._reject('goal', str(error))
            return error
        self._problem = ''
        heading = 'any heading' if yaw is None else f'heading {yaw:.3f} rad'
        self._goal_log.note(f'goal: ({x:.2f}, {y:.2f}), {heading}')
        self._cycle()  # the change takes effect now, not at the next tick (decision 21)
        return None

    def _on_cancel(self, msg: Empty) -> None:
        if self._navigator is not None:
            self._navigator.end('cancelled on cancel_goal')
        self.stop_goal()

    def stop_goal(self, reason: str = 'the goal was cancelled') -> None:
        """Drop the goal (``cancel_goal``, a NavigateToPose cancel or abort): the robot stops."""
        if self._planner.goal is None and self._pending_goal is None:
            self.get_logger().info('cancel: there is no goal to cancel')
            return
        self._pending_goal = None
        self._planner.cancel_goal(reason)
        self._goal_stream.forget()
        self.get_logger().info(f'{reason}: the robot stops until a new goal')
        self._cycle()

    # the Navigator's view of the node (ros/navigator.py)
    @property
    def planner(self):
        """Return the core planner."""
        return self._planner

    @property
    def recoveries(self) -> int:
        """Return how many back-ups the node has run since it started."""
        return self._recoveries

    def clock_now(self) -> float:
        """Return the node clock [s]."""
        return self._time.now()

    def robot_pose(self):
        """Return the newest map-frame pose (x, y, yaw), or None (not the last cycle's)."""
        pose = self._pose.pose()
        return None if pose is None else pose[:3]

    def speed(self) -> float:
        """Return the newest odometry speed [m/s]."""
        return self._pose.velocity[0]

    def _on_scan(self, msg: LaserScan) -> None:
        """Mark and clear the cells of a laser scan (the sensed layer of the planner's world)."""
        world = self._planner.world
        if world is None:
            return
        log = self.get_logger()
        frame = msg.header.frame_id.lstrip('/')
        if frame and frame != self._base_frame.lstrip('/'):
            self._problem = (f"scan: in frame '{frame}', expected '{self._base_frame}' (the "
                             'sensor at the reference point: no transform is looked up)')
            log.error(f'ignoring {self._problem}', throttle_duration_sec=5.0)
            return
        stamp = self._time.of(msg.header, 'scan')
        if self._pose.ahead(stamp):
            # as tf2's message filter in Nav2: the scan waits for the pose of its stamp (the
            # newest pose, a tick behind, is 4 cm off at 4 m/s)
            self._pending_scans.append((msg, stamp))
            return
        self._apply_scan(msg, stamp)

    def _on_pose(self, pose) -> None:
        """Apply the scans that waited for odometry at their stamps, once it has come."""
        while self._pending_scans and pose[3] >= self._pending_scans[0][1]:
            self._apply_scan(*self._pending_scans.popleft())

    def _apply_scan(self, msg: LaserScan, stamp: float) -> None:
        world = self._planner.world
        log = self.get_logger()
        if world is None:
            return
        pose = self._pose.pose_at(stamp)
        if pose is None:
            log.debug('scan: no robot pose at its stamp yet')
            return
        if self._scan_layer is None or self._scan_layer.geometry != world.geometry:
            self._scan_layer = ScanLayer(world.geometry, self._layer_params)
        try:
            summary = self._scan_layer.update(
                msg.ranges, msg.angle_min, msg.angle_increment, msg.range_min, msg.range_max,
                pose, angle_max=msg.angle_max, known=world.known_mask)
        except ValueError as error:
            self._problem = f'scan: {error}'
            log.error(f'ignoring scan: {error}; keeping the sensed layer',
                      throttle_duration_sec=5.0)
            return
        if summary.skipped:
            faults = ', '.join(f'{n} {why}' for why, n in summary.faults.items())
            log.warning(f'scan: {summary.skipped} of {len(msg.ranges)} readings skipped '
                        f'({faults})', throttle_duration_sec=10.0)
        if summary.changed:
            blocked = self._planner.set_sensed(self._scan_layer.mask)
            if blocked:
                log.error(f'{core.GOAL_BLOCKED} (the scan): the robot stops until it clears or '
                          'a new goal comes', throttle_duration_sec=5.0)
            self._cycle()  # the change takes effect now (decision 21)

    def _off_map(self, x: float, y: float) -> str:
        """Return why a localization pose at (x, y) [m] cannot be used, or ''."""
        world = self._planner.world
        if world is not None and world.geometry.cell_of(x, y) is None:
            return f'the pose ({x:.2f}, {y:.2f}) is off the map'
        return ''

    def _on_collision(self, msg: Bool) -> None:
        flag, before = bool(msg.data), self._collided
        self._collided = flag
        halted = (core.COLLIDED, core.REACHED, core.CANCELLED, core.REFUSED)
        if not flag or before or self._planner.halt is not None and \
                self._planner.halt[0] in halted:
            return
        where = '' if self._odom is None else \
            f' at ({self._odom[0]:.2f}, {self._odom[1]:.2f})'
        self._planner.collided(f'collision: the robot entered an obstacle cell{where}')
        self._cycle()

    def _on_initialpose(self, msg: PoseWithCovarianceStamped) -> None:
        try:
            convert.check_frame(msg.header, self._frame, 'initialpose')
            convert.pose_from_msg(msg.pose.pose)
        except ValueError:
            return  # the simulator reports it
        self._planner.placed()
        self._backup = None
        self._progress.reset()

    # ------------------------------------------------------------------------------- cycle
    def _spread(self) -> None:
        """
        Spread the activity in slices while it has not reached the robot (decision 20).

        A tick of the slice timer (every ``SLICE_POLL``) runs updates for at most ``SLICE``
        seconds (at least one), unless the updates have taken more than ``spread_budget`` of
        the time since the spreading began: between two slices the executor takes the
        messages (rclpy serves ready timers first, so a message may wait two slices). The first
        command is published as soon as the activity is at the robot; then the timer stops, as
        it does when ``spread_budget`` is set to 0 meanwhile.
        """
        now = time.perf_counter()  # a compute budget: wall time, whatever the node clock
        if self._spread_fraction <= 0.0 or not self._planner.spreading():
            self._spread_timer.cancel()  # set to 0 meanwhile, or done by the steady cycle
            return
        if self._spread_busy > self._spread_fraction * (now - self._spread_began):
            return
        still = self._planner.spread(SLICE)
        self._spread_busy += time.perf_counter() - now
        if not still:
            self._spread_timer.cancel()
            self._cycle(spread=False)  # publish at once

    def on_cleanup(self, state):
        """Cleanup: the action servers go with the rest of what configure made."""
        if getattr(self, '_navigator', None) is not None:
            self._navigator.destroy()
            self._navigator = None
        return super().on_cleanup(state)

    def deactivate(self) -> None:
        """Stop the robot: an empty plan, and no spreading until active again."""
        self._spread_timer.cancel()
        self._plan_pub.publish(convert.path_to_msg((), frame_id=self._frame,
                                                   stamp=self.get_clock().now().to_msg()))

    def activate(self) -> None:
        """Run a cycle at once: the inputs taken while inactive take effect."""
        self._last_state = None
        self._cycle()

    def _cycle(self, spread=True) -> None:
        """One planner cycle: odometry in, the core's cycle, plan and command out."""
        if not self.active:
            return  # the inputs are kept; the cycles begin with activate
        self._cycles += 1
        now = self._time.now()
        back = self._time.jumped_back()
        if back:
            self.get_logger().warning(f'the clock jumped back {back:.3f} s (a simulator reset?): '
                                      'waiting for new odometry; the progress check restarts')
            self._odom, self._backup = None, None
            self._pose.reset()
            self._progress.reset()
            self._last_status_time = -math.inf
        pose = self._pose.pose()  # None: no map-frame pose now (why_not says why)
        self._odom = pose or self._odom
        age = None if self._odom is None else now - self._odom[3]
        fresh = pose is not None and age <= self._odom_timeout
        pose_problem = None
        if fresh and self._planner.field is not None:
            try:
                self._planner.track_pose(*self._odom[:3])
            except ValueError as error:
                fresh = False
                pose_problem = f'the robot pose is unusable: {error}'
                self.get_logger().error(pose_problem, throttle_duration_sec=2.0)
        status = self._planner.cycle(self._updates)
        if not fresh and status.state in (core.PLANNING, core.REACHED, core.UNREACHABLE,
                                          core.WAITING_FOR_ACTIVITY):
            if pose_problem is None:
                pose_problem = self._pose.why_not if pose is None else age_reason(
                    'odometry', age, self._odom_timeout, 'odom_timeout')
            status = core.PlanStatus(core.WAITING_FOR_POSE, ms_per_update=status.ms_per_update,
                                     iterations=status.iterations, reason=pose_problem)
        stamp = self.get_clock().now().to_msg()
        moving = status.state == core.PLANNING
        plan = self._recovery(status, fresh, now) if moving else None
        if not moving:
            self._backup = None
            self._progress.reset()  # waiting is not a lack of progress
        self._plan_pub.publish(convert.path_to_msg(
            plan if plan is not None else (status.plan if moving else ()),
            frame_id=self._frame, stamp=stamp))
        if moving:
            self._command_pub.publish(convert.pose_stamped(*status.command, frame_id=self._frame,
                                                           stamp=stamp))
        self._publish_status(status, stamp)
        if self._navigator is not None:
            self._navigator.on_cycle(status, self._odom if fresh else None, now)
        if spread and self._spread_fraction > 0.0 and self._spread_timer.is_canceled() \
                and self._planner.spreading():
            self._spread_began, self._spread_busy = time.perf_counter(), 0.0
            self._spread_timer.reset()
        if self._activity_every and self._cycles % self._activity_every == 0 \
                and self._planner.field is not None:
            self._activity_pub.publish(convert.activity_to_msg(
                self._planner.field.log_activity(), self._planner.field.geometry,
                frame_id=self._frame, stamp=stamp))

    def _recovery(self, status, fresh, now):
        """
        Run the core's progress check; return the back-up plan while recovering, else None.

        The headless runner's rule (core/runner.py, docs/closed_loop.md decisions 4 and 8): no
        0.5 m of progress in 10 s while planning, or the planner hunting, the robot backs up
        1 m (a straight plan), then the present location restarts where it stands.
        """
        if not fresh:
            return None
        x, y, yaw, _ = self._odom
        if self._backup is not None:
            if not self._backup.done(x, y):
                return self._backup.path()
            self._backup = None
            self._planner.recover(x, y, yaw)
            self._progress.reset()
            return None
        why = self._progress.recovery_reason(x, y, now, self._planner)
        if not why:
            return None
        self._recoveries += 1
        self._progress.reset()
        self._backup = loop.BackUp(self._planner.world, (x, y, yaw))
        self.get_logger().warning(
            f'{why}: backing up '
            f'{"backwards" if self._backup.direction < 0 else "forwards"}, then replanning '
            f'from where the robot stands (recovery {self._recoveries})')
        return self._backup.path()

    def _publish_status(self, status, stamp) -> None:
        now = self._time.now()
        changed = status.state != self._last_state
        if changed:
            self._log_state(status)
        if not changed and now - self._last_status_time < self._status_period:
            return
        self._last_state = status.state
        self._last_status_time = now
        values = []
        goal = self._planner.goal
        if goal is not None:
            values.append(('goal', f'{goal[0]:.3f} {goal[1]:.3f} '
                           + ('any' if goal[2] is None else f'{goal[2]:.4f}')))
        if status.present is not None:
            values.append(('present', '{:.3f} {:.3f} {:.4f}'.format(*status.present)))
        if self._problem:
            values.append(('last_rejected', self._problem))
        msg = convert.status_to_msg(status, name=self.get_fully_qualified_name(),
                                    hardware_id=self._hardware_id, stamp=stamp, values=values)
        self._status_pub.publish(msg)
        self._diagnostics_pub.publish(msg)

    def _log_state(self, status) -> None:
        log = self.get_logger()
        if status.state == core.UNREACHABLE and status.reason:
            log.error(f'goal unreachable: {status.reason}; the robot stops (empty plan)')
        elif status.state == core.UNREACHABLE:
            log.error('goal unreachable: the activity of the goal has stopped spreading without '
                      'reaching the robot; the robot stops (empty plan)')
        elif status.state == core.REACHED:
            log.info('goal reached: done; the robot stays until a new goal')
        elif status.state == core.COLLIDED:
            log.error(f'{status.reason}; the robot stops (empty plan)')
        elif status.state == core.CANCELLED:
            log.info('state: cancelled: the robot stops until a new goal')
        else:
            log.info(f'state: {status.state}')


def main(args=None) -> int:
    """Run the planner node until Ctrl-C or SIGTERM."""
    return spin_node(PlannerNode, 'planner', args=args, usage=__doc__)


if __name__ == '__main__':
    raise SystemExit(main())
