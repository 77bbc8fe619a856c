"""
The robot's map-frame pose in a node: odometry (``map`` or ``odom``) plus a localization topic.

The planner and the controller both take their pose through :class:`PoseInput`, a thin wrapper
of the core's :class:`neurodyn_nav.core.pose.PoseEstimator`: ``odom`` (nav_msgs/Odometry) in
``frame_id`` (``map``: passed through, as the simulator publishes it by default) or in
``odom_frame`` (a real base), and ``pose_topic`` (geometry_msgs/PoseWithCovarianceStamped in
``map``, AMCL's ``amcl_pose``), whose ``map -> odom`` correction is applied to every odometry
message until the next one. Times are message stamps on the node clock (:mod:`.clock`).
"""

from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from neurodyn_nav.core.pose import compose, PoseEstimator, PoseParams
from neurodyn_nav.ros import convert
from neurodyn_nav.ros.convert import RELIABLE
from neurodyn_nav.ros.params import BIG, ParameterError, ParameterSet


class PoseInput:
    """Odometry and localization in, the map-frame pose out (or why there is none)."""

    def __init__(self, node, params: ParameterSet, time, *, map_frame: str, check=None,
                 on_pose=None) -> None:
        """
        Declare the parameters and subscribe ``odom`` and ``pose_topic`` on ``node``.

        ``time`` is the node's :class:`~neurodyn_nav.ros.clock.NodeTime`; ``check(x, y)``
        returns why a localization pose cannot be used (off the map), or ''; ``on_pose(pose)``
        is called with each new map-frame pose ``(x, y, yaw, stamp)`` (an odometry message that
        has one).
        """
        self._node = node
        self._time = time
        self._check = check
        self._on_pose = on_pose
        odom_frame = params.declare(
            'odom_frame', 'odom', 'odometry in this frame is corrected by pose_topic (REP 105); '
            'odometry in frame_id is taken as it is')
        self.topic = params.declare(
            'pose_topic', 'amcl_pose', 'map-frame pose of a localizer (geometry_msgs/'
            "PoseWithCovarianceStamped, AMCL's amcl_pose); '' for none")
        history = params.declare('pose_history', 2.0, 'odometry kept to look up the stamp of '
                                 'a localization pose [s]', low=0.01, high=BIG)
        tolerance = params.declare('pose_tolerance', 0.1, 'a localization pose may be this far '
                                   'ahead of the newest odometry (it waits for it) [s]',
                                   low=0.0, high=BIG)
        try:
            self.estimator = PoseEstimator(PoseParams(
                map_frame=map_frame, odom_frame=odom_frame, history=history,
                tolerance=tolerance))
        except ValueError as error:
            raise ParameterError(str(error)) from None
        self.problem = ''  # the reason of the last rejected odometry or localization
        self.velocity = (0.0, 0.0)  # [m/s, rad/s] of the newest odometry
        node.create_subscription(Odometry, 'odom', self._on_odom, RELIABLE)
        if self.topic:
            node.create_subscription(PoseWithCovarianceStamped, self.topic,
                                     self._on_localization, RELIABLE)

    def _on_odom(self, msg: Odometry) -> None:
        try:
            x, y, yaw, v, w = convert.odom_from_msg(msg)
            report = self.estimator.add_odometry(self._time.of(msg.header, 'odometry'), x, y,
                                                 yaw, frame=msg.header.frame_id or
                                                 self.estimator.params.map_frame)
        except ValueError as error:
            self.problem = f'odometry: {error}'
            self._node.get_logger().error(f'ignoring odometry: {error}',
                                          throttle_duration_sec=2.0)
            return
        self.velocity = (v, w)
        if report:
            self._node.get_logger().warning(report, throttle_duration_sec=2.0)
        if self.problem.startswith('odometry'):
            self.problem = ''
        if self._on_pose is not None:
            pose = self.estimator.pose()
            if pose is not None:
                self._on_pose(pose)

    def _on_localization(self, msg: PoseWithCovarianceStamped) -> None:
        try:
            convert.check_frame(msg.header, self.estimator.params.map_frame, self.topic)
            x, y, yaw = convert.pose_from_msg(msg.pose.pose)
            if yaw is None:
                raise ValueError('orientation is the all-zero quaternion')
            why = self._check(x, y) if self._check is not None else ''
            if why:
                raise ValueError(why)
            self.estimator.add_localization(self._time.of(msg.header, self.topic), x, y, yaw)
        except ValueError as error:
            self.problem = f'{self.topic}: {error}'
            self._node.get_logger().error(f'ignoring {self.topic}: {error}',
                                          throttle_duration_sec=2.0)
            return
        if self.problem.startswith(self.topic):
            self.problem = ''

    def pose_at(self, stamp: float):
        """
        Return the map-frame pose ``(x, y, yaw)`` at ``stamp`` [s] (a scan's), or None.

        The odometry history is interpolated at the stamp and corrected; a stamp a little past
        the newest odometry (up to ``pose_tolerance``) takes the newest pose.
        """
        estimator = self.estimator
        newest = estimator.pose()
        if newest is None:
            return None
        odom = estimator.odometry_at(stamp)
        if odom is None:
            if not 0.0 <= stamp - newest[3] <= estimator.params.tolerance:
                return None
            return newest[:3]
        return odom if estimator.passthrough else compose(estimator.correction, odom)

    def ahead(self, stamp: float) -> bool:
        """Return True when ``stamp`` [s] is past the newest odometry, by ``pose_tolerance``."""
        newest = self.estimator.pose()
        return newest is not None and 0.0 < stamp - newest[3] <= self.estimator.params.tolerance

    def pose(self):
        """Return ``(x, y, yaw, stamp [s])`` in the map frame, or None (see :attr:`why_not`)."""
        return self.estimator.pose()

    @property
    def why_not(self) -> str:
        """Return why :meth:`pose` gave None, with the last rejected message's reason."""
        why = self.estimator.why_not
        if self.problem and self.problem not in why:
            why = f'{why} (last rejected: {self.problem})' if why else self.problem
        return why

    def reset(self) -> None:
        """Forget the odometry and the correction (the clock jumped back)."""
        self.estimator.reset()
