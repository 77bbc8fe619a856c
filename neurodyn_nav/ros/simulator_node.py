"""
``simulator``: the robot simulator node (``robot_simulator``), the core car model at a fixed rate.

Subscribes ``cmd_vel`` (geometry_msgs/Twist), ``map`` and ``obstacles`` (nav_msgs/OccupancyGrid,
transient-local) and ``initialpose`` (geometry_msgs/PoseWithCovarianceStamped); publishes
``odom`` (nav_msgs/Odometry, ``frame_id`` -> ``base_link``) and ``collision`` (std_msgs/Bool:
true from the moment the robot entered an obstacle cell until it is placed anew).

Odometry in ``map`` (the default) is the truth. In ``odom`` (``frame_id: odom``), as a real base
publishes it, the odom frame starts at ``odom_offset_*`` in ``map`` and the odometry drifts
(:class:`neurodyn_nav.core.pose.OdometryDrift`: ``odom_drift_scale``, ``odom_drift_yaw``);
``localization_rate`` then publishes the true map pose on ``localization_topic``
(``amcl_pose``), stamped with its tick, as a localizer would. ``publish_scan``: a simulated lidar
(:func:`neurodyn_nav.core.sensing.simulate_scan`, ``scan_*`` parameters) reads the world the
simulator holds (map and obstacle layer) and publishes sensor_msgs/LaserScan on ``scan``.
``footprint`` (Nav2's string): the collision test covers the car's rectangle
(:class:`neurodyn_nav.core.footprint.Footprint`), not only its reference point.

``publish_tf``: ``/tf`` (tf2_msgs/TFMessage, :mod:`neurodyn_nav.ros.tf`) with every odometry
message, at its stamp: ``odom_frame -> child_frame_id`` (the odometry pose) and
``map_frame -> odom_frame`` (the true map pose * inverse(odometry pose): the correction a perfect
localizer gives), so the tree is always ``map -> odom -> base_link`` (REP 105). With odometry in
``map`` (``frame_id: map``) the odom frame is the map frame: ``map -> odom`` is the identity.

Twist to the car's inputs (the core's conversion, :mod:`neurodyn_nav.core.robot`):
``u1 = linear.x``; the commanded steering angle is ``phi_c = atan(l angular.z / linear.x)``
(:func:`steering_from_twist`: held while ``|linear.x|`` is below 1 mm/s, where it is undefined),
and the steering moves towards it at up to ``phi_rate_max``
(:func:`steering_rate_towards`: ``u2 = clamp((phi_c - phi) / h, +-phi_rate_max)``). Then
:func:`step` integrates the car exactly over the time the node clock advanced since the last
tick, in substeps ``h`` of at most ``1 / rate``: a coarse ``/clock`` (or a late timer) loses no
motion. A collision is the core's :meth:`World.in_obstacle` on the map and the obstacle layer.
A ``cmd_vel`` older than ``cmd_vel_timeout`` (node clock) stops the robot; ``initialpose`` puts
it there with phi = 0. A clock that jumps back (a simulator reset) is reported; the robot stays
where it is and waits for a new command.

``publish_clock``: the simulator makes the simulated time itself and publishes it on ``/clock``
(rosgraph_msgs/Clock, one message per tick of ``1 / rate`` simulated seconds), ticking on the
wall clock ``real_time_factor`` times faster than real time; the other nodes run with
``use_sim_time: true``. docs/ros.md, "Time".
"""

import math

from diagnostic_msgs.msg import KeyValue
from geometry_msgs.msg import PoseWithCovarianceStamped, Twist
from nav_msgs.msg import OccupancyGrid, Odometry
from neurodyn_nav.core import loop
from neurodyn_nav.core.pose import compose, inverse, OdometryDrift
from neurodyn_nav.core.robot import (
    CarParams,
    CarState,
    steering_from_twist,
    steering_rate_towards,
    step,
)
from neurodyn_nav.core.sensing import ScanParams, simulate_scan
from neurodyn_nav.core.world import MapError, OccupancyMap, occupied_cells, World
from neurodyn_nav.ros import convert, tf
from neurodyn_nav.ros.clock import NodeTime, stamp_ns, steady_clock
from neurodyn_nav.ros.convert import LATCHED, RELIABLE, SENSOR
from neurodyn_nav.ros.lifecycle import ManagedNode
from neurodyn_nav.ros.logs import StreamLog
from neurodyn_nav.ros.params import (BIG, declare_car, declare_dataclass, declare_footprint,
                                     ParameterError, SCAN_DESCRIPTIONS)
from neurodyn_nav.ros.spin import spin_node
import numpy as np
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.time import Time
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import LaserScan
from std_msgs.msg import Bool


#: /clock as rclpy's time source subscribes to it
CLOCK_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)


class SimulatorNode(ManagedNode):
    """Kinematic car driven by cmd_vel; publishes odometry and collisions."""

    def __init__(self, **kwargs) -> None:
        """Create the managed node; ``autostart`` configures and activates it at once."""
        super().__init__('robot_simulator', **kwargs)

    def configure(self) -> None:
        """Read the parameters, place the robot at the start pose, publish and subscribe."""
        params = self.params
        car = declare_car(params)
        rate = params.declare('rate', 100.0, 'integration and odometry rate [Hz]',
                              low=0.1, high=10000.0)
        self._cmd_timeout = params.declare(
            'cmd_vel_timeout', 0.5, 'cmd_vel older than this is stale: the robot stops [s]',
            low=1e-3, high=BIG, read_only=False,
            on_change=lambda v: setattr(self, '_cmd_timeout', v))
        self._map_frame = params.declare('map_frame', 'map', 'frame of map, obstacles, '
                                         'initialpose and the localization pose (REP 105)')
        self._frame = params.declare('frame_id', 'map', 'frame of the odometry pose: map_frame '
                                     '(no drift, the default) or odom_frame (offset and drift '
                                     'below)')
        self._child = params.declare('child_frame_id', 'base_link', 'frame of the robot')
        self._odom_frame = params.declare(
            'odom_frame', 'odom', 'the odom frame (REP 105): frame_id is map_frame or this; '
            'TF goes map_frame -> odom_frame -> child_frame_id (map -> odom the identity when '
            'frame_id is map_frame)')
        publish_tf = params.declare(
            'publish_tf', True, 'publish /tf (tf2_msgs/TFMessage) with every odometry message, '
            'at its stamp: odom_frame -> child_frame_id (the odometry pose) and map_frame -> '
            'odom_frame (true pose * inverse(odometry pose), as a localizer corrects it)')
        offset = tuple(params.declare(f'odom_offset_{axis}', 0.0, f'{what} of the odom frame in '
                                      f'map at the start [{unit}]', low=-BIG, high=BIG)
                       for axis, what, unit in (('x', 'x', 'm'), ('y', 'y', 'm'),
                                                ('yaw', 'yaw', 'rad')))
        drift = (params.declare('odom_drift_scale', 0.0, 'odometry in odom: relative error of '
                                'the distance', low=-0.49, high=0.49),
                 params.declare('odom_drift_yaw', 0.0, 'odometry in odom: heading error per '
                                'metre [rad/m]', low=-1.0, high=1.0))
        self._footprint = declare_footprint(params)
        self._publish_scan = params.declare(
            'publish_scan', True, 'publish a simulated laser scan (sensor_msgs/LaserScan on '
            'scan, in child_frame_id at the reference point) of the world it holds')
        try:
            self._scan = ScanParams(**declare_dataclass(
                params, ScanParams, SCAN_DESCRIPTIONS, prefix='scan_')).validate()
        except ValueError as error:
            raise ParameterError(f'scan: {error}') from None
        self._scan_rng = np.random.default_rng(0)  # the same noise every run
        self._last_scan = -math.inf
        localization_rate = params.declare(
            'localization_rate', 0.0, 'publish the true map-frame pose on localization_topic '
            '(as a localizer would) this often [Hz] (0: never)', low=0.0, high=1000.0)
        self._localization_topic = params.declare(
            'localization_topic', 'amcl_pose', 'topic of the localization pose')
        start = (params.declare('start_x', 0.0, 'x before any initialpose [m]', low=-BIG,
                                high=BIG),
                 params.declare('start_y', 0.0, 'y before any initialpose [m]', low=-BIG,
                                high=BIG),
                 params.declare('start_yaw', 0.0, 'yaw before any initialpose [rad]',
                                low=-2 * math.pi, high=2 * math.pi))
        self._publish_clock = params.declare(
            'publish_clock', False, 'make the simulated time and publish it on /clock (the '
            'other nodes then run with use_sim_time: true)')
        factor = params.declare(
            'real_time_factor', 1.0, 'with publish_clock: simulated seconds per wall second',
            low=0.01, high=100.0)
        self._stop_on_collision = params.declare(
            'stop_on_collision', True, 'after a collision the robot stays put until placed '
            'anew (initialpose)', read_only=False,
            on_change=lambda v: setattr(self, '_stop_on_collision', v))
        try:
            self._car = CarParams(**car)
            self._drift = OdometryDrift(*drift)
        except ValueError as error:
            raise ParameterError(str(error)) from None
        self._offset = offset  # T_map_odom at the start and at each placement
        self._in_map = tf.frame(self._frame) == tf.frame(self._map_frame)
        self._check_frames()
        self._odom_pose = None  # the odometry pose in frame_id (None: placed, not yet moved)
        self._localization_period = 1.0 / localization_rate if localization_rate else None
        self._last_localization = -math.inf
        self._dt = 1.0 / rate  # [s] the longest integration substep
        self._dt_ns = int(round(1e9 / rate))  # [ns] one tick of the simulated clock
        self._sim_ns = 0  # [ns] the simulated time, with publish_clock
        self._time = NodeTime(self, source=(lambda: self._sim_ns * 1e-9)
                              if self._publish_clock else None)
        self._last_step = None  # [s] node time up to which the car is integrated
        self._layer_log = StreamLog(self.get_logger(), self._time.now)
        self._state = CarState(*start, 0.0)
        self._phi_command = 0.0
        self._cmd = None  # (u1, yaw_rate, node time of arrival [s])
        self._world = None  # the core World of the map and the obstacle layer (collisions)
        self._obstacles = None  # (data, geometry) of the last good layer
        self._obstacles_stamp = None
        self._collided = False
        self._inside = False  # the base point is in an obstacle cell (placed or driven there)
        self._last_collision_publish = -math.inf
        self._clock_pub = self.publisher(Clock, '/clock', CLOCK_QOS) \
            if self._publish_clock else None
        self._odom_pub = self.publisher(Odometry, 'odom', RELIABLE)
        # the layer it holds, active or not (the obstacles helper checks it)
        self._held_pub = self.create_publisher(KeyValue, convert.HELD_TOPIC, LATCHED)
        self._tf_pub = None
        if publish_tf and not tf.AVAILABLE:
            self.get_logger().warning('publish_tf: tf2_msgs is not installed, so no /tf (make '
                                      'build builds it from interfaces/)')
        elif publish_tf:
            self._tf_pub = self.publisher(tf.TFMessage, '/tf', tf.TF_QOS)
        self._collision_pub = self.publisher(Bool, 'collision', LATCHED)
        self._scan_pub = self.publisher(LaserScan, 'scan', SENSOR) if self._publish_scan \
            else None
        self._localization_pub = self.publisher(
            PoseWithCovarianceStamped, self._localization_topic, RELIABLE) \
            if self._localization_period else None
        self.create_subscription(Twist, 'cmd_vel', self._on_cmd, RELIABLE)
        self.create_subscription(OccupancyGrid, 'map', self._on_map, LATCHED)
        self.create_subscription(OccupancyGrid, 'obstacles', self._on_obstacles, LATCHED)
        self.create_subscription(PoseWithCovarianceStamped, 'initialpose', self._on_initialpose,
                                 RELIABLE)
        if self._publish_clock:
            self._timer = self.timer(self._dt / factor, self._tick, clock=steady_clock())
        else:
            self._timer = self.timer(self._dt, self._tick)
        clock = f', publishing /clock at {factor:g} x real time' if self._publish_clock else ''
        self.get_logger().info(f'simulator: {rate:g} Hz, robot at ({start[0]:g}, {start[1]:g}, '
                               f'{start[2]:g}){clock}')

    def _check_frames(self) -> None:
        """Raise ParameterError unless map, odom and robot frames make one REP 105 tree."""
        map_frame, odom, child = (tf.frame(f) for f in (self._map_frame, self._odom_frame,
                                                        self._child))
        names = {'map_frame': map_frame, 'odom_frame': odom, 'child_frame_id': child}
        if len(set(names.values())) < 3 or not all(names.values()):
            raise ParameterError(f'map_frame, odom_frame and child_frame_id must be three '
                                 f'different frames (map -> odom -> base_link), got {names}')
        if not self._in_map and tf.frame(self._frame) != odom:
            raise ParameterError(f'frame_id {self._frame!r} is neither map_frame {map_frame!r} '
                                 f'(odometry is the truth) nor odom_frame {odom!r} (odometry '
                                 'drifts): set odom_frame to it')

    def activate(self) -> None:
        """Publish the collision flag; the car is integrated from now on."""
        self._last_step = None
        self._publish_collision()

    def deactivate(self) -> None:
        """Stop the robot: the newest command is dropped."""
        self._cmd = None

    def _stamp(self):
        """Return the node time as a message stamp (the simulated time with publish_clock)."""
        if self._publish_clock:
            return Time(nanoseconds=self._sim_ns).to_msg()
        return self.get_clock().now().to_msg()

    # ------------------------------------------------------------------------------- inputs
    def _on_cmd(self, msg: Twist) -> None:
        v, w = msg.linear.x, msg.angular.z
        if not (math.isfinite(v) and math.isfinite(w)):
            self.get_logger().error(f'ignoring cmd_vel ({v}, {w}): not finite; stopping',
                                    throttle_duration_sec=2.0)
            self._cmd = None
            return
        self._cmd = (float(v), float(w), self._time.now())

    def _on_map(self, msg: OccupancyGrid) -> None:
        try:
            convert.check_frame(msg.header, self._map_frame, 'map')
            data, geometry = convert.grid_from_msg(msg)
            world = World(OccupancyMap(geometry, data))  # unknown is an obstacle, as every judge
            if self._obstacles is not None:
                world.set_layer(*self._obstacles)
        except (MapError, ValueError) as error:
            self.get_logger().error(f'ignoring map: {error}; keeping the last good map')
            return
        self._world = world
        self._check_inside(placed=True)

    def _on_obstacles(self, msg: OccupancyGrid) -> None:
        try:
            convert.check_frame(msg.header, self._map_frame, 'obstacles')
            grid = convert.grid_from_msg(msg)
        except (MapError, ValueError) as error:
            self.get_logger().error(f'ignoring obstacles: {error}; keeping the last good layer')
            return
        stamp = stamp_ns(msg.header.stamp)
        if stamp and self._obstacles_stamp and stamp < self._obstacles_stamp:
            return  # older than the layer in use
        if self._world is not None:
            try:
                self._world.set_layer(*grid)
            except MapError as error:
                self.get_logger().error(f'ignoring obstacles: {error}')
                return
        self._obstacles = grid
        self._obstacles_stamp = stamp or self._obstacles_stamp
        self._layer_log.note(f'obstacles: {int(occupied_cells(grid[0]).sum())} occupied cells '
                             f'(layer {convert.layer_digest(*grid)})')
        self._held_pub.publish(convert.held_msg(self, *grid))
        self._check_inside(placed=True)

    def _on_initialpose(self, msg: PoseWithCovarianceStamped) -> None:
        try:
            convert.check_frame(msg.header, self._map_frame, 'initialpose')
            x, y, yaw = convert.pose_from_msg(msg.pose.pose)
            if yaw is None:
                raise ValueError('orientation is the all-zero quaternion')
        except ValueError as error:
            self.get_logger().error(f'ignoring initialpose: {error}; the robot stays where it '
                                    'is')
            return
        self._state = CarState(x, y, yaw, 0.0)
        self._odom_pose = None  # the odom frame starts again at its offset
        self._phi_command = 0.0
        self._cmd = None
        self._collided = False
        self._inside = False
        self.get_logger().info(f'robot placed at ({x:.2f}, {y:.2f}, {yaw:.3f})')
        self._check_inside(placed=True)
        self._publish_collision()

    # ------------------------------------------------------------------------------- motion
    def _in_obstacle(self, x: float, y: float, yaw: float) -> bool:
        """Return whether the car at (x, y, yaw) touches an obstacle cell or leaves the map."""
        return self._world is not None and loop.collides(self._world, x, y, yaw,
                                                         self._footprint)

    def _check_inside(self, *, placed: bool) -> None:
        inside = self._in_obstacle(self._state.x, self._state.y, self._state.yaw)
        if inside and not self._inside:
            where = f'({self._state.x:.2f}, {self._state.y:.2f})'
            off = self._world.geometry.cell_of(self._state.x, self._state.y) is None
            what = 'off the map' if off else 'inside an obstacle cell'
            if placed:
                self.get_logger().warning(f'the robot at {where} is {what}')
            else:
                self._collided = True
                event = 'left the map' if off else 'entered an obstacle cell'
                self.get_logger().error(f'collision: the robot {event} at {where}')
                self._publish_collision()
        self._inside = inside

    def _publish_collision(self) -> None:
        self._collision_pub.publish(Bool(data=self._collided))
        self._last_collision_publish = self._time.now()

    def _tick(self) -> None:
        if self._publish_clock:
            self._sim_ns += self._dt_ns
            self._clock_pub.publish(Clock(clock=Time(nanoseconds=self._sim_ns).to_msg()))
        now = self._time.now()
        back = self._time.jumped_back()
        if back:
            self.get_logger().warning(f'the clock jumped back {back:.3f} s (a simulator reset?):'
                                      ' the robot stays where it is until a new cmd_vel')
            self._cmd = None
            self._last_collision_publish = -math.inf
        if self._last_step is None or back:
            self._last_step = now
        elapsed, self._last_step = now - self._last_step, now
        u1 = self._advance(now, elapsed)
        s = self._state
        stamp = self._stamp()
        x, y, yaw = self._odometry()
        self._odom_pub.publish(convert.odom_to_msg(
            x, y, yaw, u1, u1 * math.tan(s.phi) / self._car.wheelbase,
            frame_id=self._frame, child_frame_id=self._child, stamp=stamp))
        if self._tf_pub is not None:
            self._publish_tf((x, y, yaw), stamp)
        if self._scan_pub is not None and self._world is not None and \
                not 0.0 <= now - self._last_scan < 1.0 / self._scan.rate - 1e-9:
            self._last_scan = now
            self._publish_laser(stamp)
        if self._localization_period and now - self._last_localization >= \
                self._localization_period - 1e-9:
            self._last_localization = now
            msg = PoseWithCovarianceStamped()
            msg.header.frame_id = self._map_frame
            msg.header.stamp = stamp
            msg.pose.pose = convert.pose_stamped(s.x, s.y, s.yaw, frame_id=self._map_frame,
                                                 stamp=stamp).pose
            self._localization_pub.publish(msg)
        if now - self._last_collision_publish >= 1.0:
            self._publish_collision()

    def _advance(self, now: float, elapsed: float) -> float:
        """
        Integrate the car over the ``elapsed`` [s] up to ``now``; return the applied u1 [m/s].

        It drives while the newest cmd_vel is fresh (up to its arrival + ``cmd_vel_timeout``),
        in substeps of at most ``1 / rate``, and stands for the rest (the steering still moves).
        """
        drive, u1 = 0.0, 0.0
        if self._cmd is not None:
            u1, w, arrived = self._cmd
            self._phi_command = steering_from_twist(u1, w, self._phi_command, self._car)
            drive = min(elapsed, max(0.0, arrived + self._cmd_timeout - (now - elapsed)))
            if arrived + self._cmd_timeout < now:
                # a normal stop (the controller is silent after its stop_hold): not a warning
                self.get_logger().info('cmd_vel is stale: the robot stops',
                                       throttle_duration_sec=2.0)
                self._cmd = None
        if self._collided and self._stop_on_collision:
            drive = 0.0
        u1 = min(max(u1, -self._car.v_max), self._car.v_max) if drive > 0.0 else 0.0
        substeps = max(1, math.ceil(drive / self._dt - 1e-9)) if drive > 0.0 else 0
        for _ in range(substeps):
            h = drive / substeps
            u2 = steering_rate_towards(self._phi_command, self._state.phi, h, self._car)
            before = self._state
            self._state = step(self._state, u1, u2, h, self._car)
            self._integrate_odometry(before, self._state)
            self._check_inside(placed=False)
            if self._collided and self._stop_on_collision:
                break
        rest = elapsed - drive
        if rest > 0.0:
            u2 = steering_rate_towards(self._phi_command, self._state.phi, rest, self._car)
            self._state = step(self._state, 0.0, u2, rest, self._car)
        return u1 if self._cmd is not None else 0.0

    def _publish_tf(self, odom, stamp) -> None:
        """Publish map -> odom (the correction) and odom -> base (the odometry) at ``stamp``."""
        s = self._state
        correction = tf.IDENTITY if self._in_map else compose((s.x, s.y, s.yaw), inverse(odom))
        self._tf_pub.publish(tf.tf_message(
            tf.transform_to_msg(correction, parent=self._map_frame, child=self._odom_frame,
                                stamp=stamp),
            tf.transform_to_msg(odom, parent=self._odom_frame, child=self._child, stamp=stamp)))

    def _publish_laser(self, stamp) -> None:
        """Publish the scan a lidar at the robot's reference point reads of the true world."""
        s, scan = self._state, self._scan
        ranges = simulate_scan(self._world.raw_mask(), self._world.geometry, (s.x, s.y, s.yaw),
                               scan, rng=self._scan_rng)
        msg = LaserScan()
        msg.header.frame_id = self._child
        msg.header.stamp = stamp
        msg.angle_min, msg.angle_max = float(scan.angle_min), float(scan.angle_max)
        msg.angle_increment = float(scan.angle_increment)
        msg.scan_time = float(1.0 / scan.rate)
        msg.range_min, msg.range_max = float(scan.range_min), float(scan.range_max)
        msg.ranges = ranges.astype(np.float32).tolist()
        self._scan_pub.publish(msg)

    def _odometry(self) -> tuple:
        """Return the odometry pose in ``frame_id``: the truth in map, else drifted in odom."""
        s = self._state
        if self._in_map:
            return s.x, s.y, s.yaw
        if self._odom_pose is None:  # placed: the odom frame is at its offset in map
            self._odom_pose = compose(inverse(self._offset), (s.x, s.y, s.yaw))
        return self._odom_pose

    def _integrate_odometry(self, before: CarState, after: CarState) -> None:
        if self._in_map:
            return
        odom = self._odometry()
        self._odom_pose = self._drift.advance(odom, (before.x, before.y, before.yaw),
                                              (after.x, after.y, after.yaw))


def main(args=None) -> int:
    """Run the simulator node until Ctrl-C or SIGTERM."""
    return spin_node(SimulatorNode, 'simulator', args=args, usage=__doc__)


if __name__ == '__main__':
    raise SystemExit(main())
