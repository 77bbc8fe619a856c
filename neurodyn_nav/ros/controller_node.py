"""
``controller``: the tracking controller node (``tracking_controller``), a thin core wrapper.

Follows the newest ``plan`` (nav_msgs/Path) with :class:`neurodyn_nav.core.tracking.
TrackingController` (non-time-based: a replaced plan needs no re-timing) from ``odom``
(nav_msgs/Odometry) and publishes ``cmd_vel`` (geometry_msgs/Twist), ``steering_rate``
(geometry_msgs/Vector3Stamped: x the applied steering rate u2, y the generated u2 of eqn (8),
z the steering angle phi) and ``tracking_error`` (geometry_msgs/Vector3Stamped: x the lateral
error e1 [m], y the heading error [rad], z the action reference s [m]).

The car is steered by its steering rate u2, a Twist carries a yaw rate: the node keeps the
steering angle phi as its state (:func:`neurodyn_nav.core.robot.steer`, within +-phi_max) and
publishes ``linear.x = u1``, ``angular.z = u1 tan(phi) / l``
(:func:`~neurodyn_nav.core.robot.twist_from_steering`); the robot (or the simulator) recovers
``phi = atan(l angular.z / linear.x)`` (:func:`~neurodyn_nav.core.robot.steering_from_twist`).
A zero Twist goes out when the plan is empty or stale, when odometry is stale, when the end of
the plan is reached, and when the node shuts down.
"""

import math
import time

from geometry_msgs.msg import Twist, TwistStamped, Vector3Stamped
from nav_msgs.msg import Path
from neurodyn_nav.core import robot
from neurodyn_nav.core.robot import CarParams, CarState
from neurodyn_nav.core.tracking import (
    BETA1_READINGS,
    GAIN_READINGS,
    KINDS,
    TrackingController,
    TrackingParams,
)
from neurodyn_nav.ros import convert
from neurodyn_nav.ros.clock import NodeTime
from neurodyn_nav.ros.convert import RELIABLE
from neurodyn_nav.ros.lifecycle import ManagedNode
from neurodyn_nav.ros.params import BIG, declare_car, ParameterError, ParameterSet
from neurodyn_nav.ros.pose_input import PoseInput
from neurodyn_nav.ros.spin import spin_node
import numpy as np
from rclpy.duration import Duration


def declare_tracking(params: ParameterSet) -> dict:
    """Declare the controller's gains and options (``TrackingParams``); return them as a dict."""
    gain = {'low': -1e6, 'high': 1e6}
    rate = {'low': 1e-6, 'high': 1e6}
    metres = {'low': 0.0, 'high': BIG}
    return {
        'kind': params.declare('kind', 'neural', 'neural (eqns 8, 14-19) or conventional '
                               '(eqns 8-13)', choices=KINDS),
        'a1': params.declare('a1', -5.0, 'gain on e1 [1/m^3]', **gain),
        'a2': params.declare('a2', -9.0, 'gain on e2 [1/m^2]', **gain),
        'a3': params.declare('a3', -5.0, 'gain on e3 [1/m]', **gain),
        'A1': params.declare('A1', 10.0, 'decay rate of the additive state v1 [1/s]', **rate),
        'k1': params.declare('k1', 0.5, 'output gain of v1 (literal, input_scaled readings) '
                             '[1/s]', **rate),
        'A2': params.declare('A2', 10.0, 'decay rate of the additive state v2 [1/s]', **rate),
        'k2': params.declare('k2', 0.5, 'output gain of v2 (literal, input_scaled readings) '
                             '[1/s]', **rate),
        'v_d': params.declare('v_d', 1.0, 'desired linear velocity [m/s]', low=1e-3, high=100.0),
        'gain_reading': params.declare(
            'gain_reading', 'unit_dc', 'reading of k_i, A_i (docs/tracking.md section 3)',
            choices=GAIN_READINGS),
        'beta1_reading': params.declare(
            'beta1_reading', 'derived', 'reading of eqns (12), (16) (docs/tracking.md)',
            choices=BETA1_READINGS),
        'end_lateral_tolerance': params.declare(
            'end_lateral_tolerance', 0.5, 'largest |e1| at which the end of the plan counts as '
            'reached [m] (not a goal tolerance)', low=1e-3, high=BIG),
        'end_margin': params.declare('end_margin', 0.05, 'done within this of the end [m]',
                                     **metres),
        'cusp_margin': params.declare('cusp_margin', 0.05, 'next run within this of a cusp [m]',
                                      **metres),
        'allow_reverse': params.declare('allow_reverse', True,
                                        'segments whose poses face against the motion are '
                                        'driven in reverse'),
        'search_ahead': params.declare('search_ahead', 3.0, 'projection window ahead [m]',
                                       low=1e-3, high=BIG),
        'search_behind': params.declare('search_behind', 1.0, 'projection window behind [m]',
                                        **metres),
        'cos_min': params.declare('cos_min', 0.1, 'floor on cos(e_theta) in beta2',
                                  low=1e-3, high=0.999),
        'heading_guard': params.declare('heading_guard', True,
                                        'guard eqn (8) beyond 90 deg of heading error'),
        'steer_taper': params.declare('steer_taper', 10.0, 'steering-rate taper near the '
                                      'steering limit [1/s] (0: hard stop)', low=0.0, high=1e6),
        'replan_blend': params.declare('replan_blend', 1.0, 'a lateral-error step caused by a '
                                       'replaced plan fades in over this [m] (0: off)', **metres),
    }


class ControllerNode(ManagedNode):
    """Tracking controller: plan and odometry in, Twist out."""

    def __init__(self, **kwargs) -> None:
        """Create the managed node; ``autostart`` configures and activates it at once."""
        super().__init__('tracking_controller', **kwargs)
        self._cmd_pub = None

    def configure(self) -> None:
        """Read the parameters, build the core controller, publishers and subscriptions."""
        params = self.params
        tracking = declare_tracking(params)
        car = declare_car(params)
        rate = params.declare('rate', 50.0, 'control rate [Hz]', low=0.1, high=10000.0)
        self._frame = params.declare('frame_id', 'map', 'frame of the plan and the odometry')
        self._odom_timeout = params.declare(
            'odom_timeout', 0.5, 'odometry older than this is stale: stop [s]', low=1e-3,
            high=BIG, read_only=False, on_change=lambda v: setattr(self, '_odom_timeout', v))
        self._plan_timeout = params.declare(
            'plan_timeout', 1.0, 'a plan older than this is stale: stop [s]', low=1e-3,
            high=BIG, read_only=False, on_change=lambda v: setattr(self, '_plan_timeout', v))
        self._stop_hold = params.declare(
            'stop_hold', 1.0, 'after a stop the zero Twist goes out every period for this long, '
            'then the controller is silent until it drives again, so that a twist mux or teleop '
            'can take over [s]', low=0.0, high=BIG, read_only=False,
            on_change=lambda v: setattr(self, '_stop_hold', v))
        self._stamped = params.declare(
            'publish_stamped', False, 'cmd_vel as geometry_msgs/TwistStamped (the default of '
            "Jazzy's ros2_controllers; the simulator takes Twist only) instead of Twist")
        try:
            self._car = CarParams(**car)
            self._controller = TrackingController(TrackingParams(**tracking), self._car)
        except ValueError as error:
            raise ParameterError(str(error)) from None
        self._dt = 1.0 / rate  # [s] the command is held over one period
        self._phi = 0.0  # [rad] steering state
        self._time = NodeTime(self)
        self._odom = None  # the newest map-frame pose (x, y, yaw, its time [s])
        self._plan = None  # (N, 3) poses, or None
        self._plan_time = -math.inf  # [s] node time of the newest plan
        self._stopped = True
        self._stopped_at = self._time.now()  # [s] node time of the last stop
        self._cmd_pub = self.publisher(TwistStamped if self._stamped else Twist, 'cmd_vel',
                                       RELIABLE)
        self._steer_pub = self.publisher(Vector3Stamped, 'steering_rate', RELIABLE)
        self._error_pub = self.publisher(Vector3Stamped, 'tracking_error', RELIABLE)
        self._pose = PoseInput(self, params, self._time, map_frame=self._frame)
        self.create_subscription(Path, 'plan', self._on_plan, RELIABLE)
        self._timer = self.timer(self._dt, self._tick)
        self.get_logger().info(
            f'controller: {tracking["kind"]}, v_d={tracking["v_d"]:g} m/s, {rate:g} Hz, '
            f'l={self._car.wheelbase:g} m, phi_max={self._car.phi_max:.4f} rad')

    def _on_plan(self, msg: Path) -> None:
        try:
            convert.check_frame(msg.header, self._frame, 'plan')
            poses = convert.path_from_msg(msg)
        except ValueError as error:
            self.get_logger().error(f'ignoring plan: {error}', throttle_duration_sec=2.0)
            return
        self._plan_time = self._time.now()  # its arrival: a plan is live while it keeps coming
        if self._plan is not None and np.array_equal(poses, self._plan):
            return  # the same plan again: keep the projection where it is
        self._plan = poses
        self._controller.set_path(poses)

    def _tick(self) -> None:
        now = self._time.now()
        back = self._time.jumped_back()
        if back:
            self.get_logger().warning(f'the clock jumped back {back:.3f} s (a simulator reset?): '
                                      'stopping until new odometry and a new plan')
            self._odom, self._plan, self._plan_time = None, None, -math.inf
            self._pose.reset()
            self._stopped_at = now
        self._odom = self._pose.pose()
        if self._odom is None or now - self._odom[3] > self._odom_timeout:
            if self._odom is not None:
                self.get_logger().warning('odometry is stale: stopping',
                                          throttle_duration_sec=2.0)
            elif self._pose.why_not:
                self.get_logger().info(f'no pose ({self._pose.why_not}): standing still',
                                       throttle_duration_sec=10.0)
            self.stop()
            return
        if self._plan is None or len(self._plan) == 0 or now - self._plan_time > \
                self._plan_timeout:
            self.stop()
            return
        x, y, yaw, _ = self._odom
        command = self._controller.command(CarState(x, y, yaw, self._phi), self._dt)
        if command.done:
            self.stop()
            return
        self._stopped = False
        self._phi = robot.steer(self._phi, command.u2, self._dt, self._car)
        v, w = robot.twist_from_steering(command.u1, self._phi, self._car)
        self._publish_cmd(v, w)
        stamp = self.get_clock().now().to_msg()
        steer = Vector3Stamped()
        steer.header.stamp = stamp
        steer.header.frame_id = 'base_link'
        steer.vector.x, steer.vector.y, steer.vector.z = (
            float(command.u2), float(command.u2_raw), float(self._phi))
        self._steer_pub.publish(steer)
        error = Vector3Stamped()
        error.header.stamp = stamp
        error.header.frame_id = self._frame
        error.vector.x, error.vector.y, error.vector.z = (
            float(command.lateral_error), float(command.heading_error), float(command.s))
        self._error_pub.publish(error)

    def stop(self) -> None:
        """
        Publish a zero Twist and reset the steering state and the additive states.

        The zero Twist goes out on every call for ``stop_hold`` seconds after the stop (a lost
        one is repeated next period), then no more until the controller drives again: the
        simulator (or a robot base) stops on the stale cmd_vel anyway.
        """
        if not self._stopped:
            self._stopped = True
            self._stopped_at = self._time.now()
            self._phi = 0.0
            self._controller.reset()
        if self._time.now() - self._stopped_at <= self._stop_hold:
            self._publish_cmd(0.0, 0.0)

    def _publish_cmd(self, v: float, w: float) -> None:
        """Publish cmd_vel: linear.x = v [m/s], angular.z = w [rad/s] (stamped if asked)."""
        twist = Twist()
        twist.linear.x, twist.angular.z = float(v), float(w)
        if self._stamped:
            msg = TwistStamped(twist=twist)
            msg.header.stamp = self.get_clock().now().to_msg()
            msg.header.frame_id = 'base_link'
            self._cmd_pub.publish(msg)
        else:
            self._cmd_pub.publish(twist)

    def deactivate(self) -> None:
        """Stop the robot: a zero Twist, the steering and the additive states reset."""
        self._publish_cmd(0.0, 0.0)
        self._stopped = False
        self.stop()

    def shutdown(self) -> None:
        """Publish the final zero Twist (for 0.2 s, every 20 ms) and wait for the acks."""
        if not self.context.ok() or self._cmd_pub is None or not self.active:
            return
        for _ in range(10):
            self._publish_cmd(0.0, 0.0)
            time.sleep(0.02)
        self._cmd_pub.wait_for_all_acked(Duration(seconds=1.0))


def main(args=None) -> int:
    """Run the controller node until Ctrl-C or SIGTERM; a zero Twist is its last command."""
    return spin_node(ControllerNode, 'controller', args=args, usage=__doc__)


if __name__ == '__main__':
    raise SystemExit(main())
