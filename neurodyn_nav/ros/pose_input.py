"""
The robot's map-frame pose in a node: odometry plus a localization topic, or TF.

The planner, the controller and the scenario driver take their pose through :class:`PoseInput`,
a thin wrapper of the core's :class:`neurodyn_nav.core.pose.PoseEstimator`. ``pose_source``:

- ``odom`` (the default): ``odom`` (nav_msgs/Odometry) in ``frame_id`` (``map``: passed through,
  as the simulator publishes it by default) or in ``odom_frame`` (a real base), and
  ``pose_topic`` (geometry_msgs/PoseWithCovarianceStamped in ``map``, AMCL's ``amcl_pose``),
  whose ``map -> odom`` correction is applied to every odometry message until the next one;
- ``tf``: ``map -> base_frame`` from TF, as Nav2 takes it: ``odom_frame -> base_frame`` on
  ``/tf`` is the odometry (in ``odom_frame``) and ``map -> odom_frame`` (``/tf`` or
  ``/tf_static``) the correction (:meth:`PoseEstimator.add_correction`), each at its stamp; a
  direct ``map -> base_frame`` passes through. Neither ``odom`` nor ``pose_topic`` is
  subscribed; the velocity is the chord of the odometry transforms over
  :data:`VELOCITY_BASELINE`.

Times are message stamps on the node clock (:mod:`.clock`).
"""

from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from neurodyn_nav.core.pose import compose, inverse, PoseEstimator, PoseParams
from neurodyn_nav.ros import convert, tf
from neurodyn_nav.ros.convert import RELIABLE
from neurodyn_nav.ros.params import BIG, ParameterError, ParameterSet

#: The values of ``pose_source``.
POSE_SOURCES = ('odom', 'tf')
#: At most this many transforms of other frames are named in :attr:`PoseInput.why_not`.
_SEEN = 6
#: [s] with pose_source tf the velocity is the chord of at least this much odometry (message
#: stamps jitter by a millisecond or so, which one 10 ms interval would make a 10 % error)
VELOCITY_BASELINE = 0.05


class PoseInput:
    """Odometry and localization in, the map-frame pose out (or why there is none)."""

    def __init__(self, node, params: ParameterSet, time, *, map_frame: str, check=None,
                 on_pose=None) -> None:
        """
        Declare the parameters and subscribe ``odom`` and ``pose_topic`` on ``node``.

        ``time`` is the node's :class:`~neurodyn_nav.ros.clock.NodeTime`; ``check(x, y)``
        returns why a localization pose (or the pose a TF correction gives the newest odometry)
        cannot be used (off the map), or ''; ``on_pose(pose)``
        is called with each new map-frame pose ``(x, y, yaw, stamp)`` (an odometry message that
        has one).
        """
        self._node = node
        self._time = time
        self._check = check
        self._on_pose = on_pose
        self.source = params.declare(
            'pose_source', 'odom', "where the robot's map pose comes from: odom (the odom topic, "
            'corrected by pose_topic when it is in odom_frame) or tf (map -> odom_frame -> '
            'base_frame on /tf and /tf_static, as Nav2 takes it)', choices=POSE_SOURCES)
        if self.source not in POSE_SOURCES:
            raise ParameterError(f'pose_source must be one of {", ".join(POSE_SOURCES)}, got '
                                 f'{self.source!r}')
        odom_frame = params.declare(
            'odom_frame', 'odom', 'odometry in this frame is corrected by pose_topic (REP 105); '
            'odometry in frame_id is taken as it is; with pose_source tf, the parent of '
            'base_frame whose map -> odom_frame is the correction')
        self.base_frame = tf.frame(params.declare(
            'base_frame', 'base_link', "the robot's frame (REP 105): with pose_source tf the "
            "child of odom_frame; the planner's laser scan is in it (the sensor at the "
            'reference point)'))
        self.topic = params.declare(
            'pose_topic', 'amcl_pose', 'map-frame pose of a localizer (geometry_msgs/'
            "PoseWithCovarianceStamped, AMCL's amcl_pose); '' for none; not subscribed with "
            'pose_source tf (the map -> odom on TF is the correction)')
        history = params.declare('pose_history', 2.0, 'odometry kept to look up the stamp of '
                                 'a localization pose [s]', low=0.01, high=BIG)
        tolerance = params.declare('pose_tolerance', 0.1, 'a localization pose (or TF map -> '
                                   'odom) may be this far ahead of the newest odometry (it '
                                   'waits for it) [s]', low=0.0, high=BIG)
        try:
            self.estimator = PoseEstimator(PoseParams(
                map_frame=map_frame, odom_frame=odom_frame, history=history,
                tolerance=tolerance))
        except ValueError as error:
            raise ParameterError(str(error)) from None
        self.problem = ''  # the reason of the last rejected odometry or localization
        self.velocity = (0.0, 0.0)  # [m/s, rad/s] of the newest odometry
        self._last_odometry = None  # pose_source tf: the velocity's (stamp, pose, parent)
        if self.source == 'tf':
            self._subscribe_tf()
            return
        node.create_subscription(Odometry, 'odom', self._on_odom, RELIABLE)
        if self.topic:
            node.create_subscription(PoseWithCovarianceStamped, self.topic,
                                     self._on_localization, RELIABLE)

    # ------------------------------------------------------------------------- pose_source tf
    def _subscribe_tf(self) -> None:
        if not tf.AVAILABLE:
            raise ParameterError('pose_source tf: tf2_msgs is not installed (make build builds '
                                 'it from interfaces/)')
        estimator = self.estimator
        self._map = tf.frame(estimator.params.map_frame)
        self._odom = tf.frame(estimator.params.odom_frame)
        if len({self._map, self._odom, self.base_frame}) < 3:
            raise ParameterError(f'pose_source tf: map frame {self._map!r}, odom_frame '
                                 f'{self._odom!r} and base_frame {self.base_frame!r} must be '
                                 'three different frames')
        estimator.missing_odometry = (
            f'no TF {self._odom} -> {self.base_frame} (nor {self._map} -> {self.base_frame}) '
            'has come yet on /tf')
        estimator.missing_correction = (
            f'no TF {self._map} -> {self._odom} yet (a localizer publishes it, on /tf or '
            f'/tf_static), while {self._odom} -> {self.base_frame} comes')
        self._static = None  # the map -> odom of /tf_static (a constant correction), or None
        self._seen = {}  # (parent, child) of other transforms, in order (why_not names them)
        self._problem_child = None  # the frame whose transform the problem is about
        self._node.create_subscription(tf.TFMessage, '/tf', self._on_tf, tf.TF_QOS)
        self._node.create_subscription(tf.TFMessage, '/tf_static', self._on_tf_static,
                                       tf.TF_STATIC_QOS)
        self._node.get_logger().info(
            f'pose from TF: {self._map} -> {self._odom} -> {self.base_frame} (or {self._map} -> '
            f'{self.base_frame}) on /tf and /tf_static')

    def _on_tf_static(self, msg) -> None:
        self._on_tf(msg, static=True)

    def _on_tf(self, msg, static: bool = False) -> None:
        """Take the robot's transforms of a TFMessage: its odometry first, then corrections."""
        odometry, corrections = [], []
        for transform in msg.transforms:
            try:
                parent, child, pose = tf.transform_from_msg(transform)
            except ValueError as error:
                self._refuse(f'TF {transform.header.frame_id} -> {transform.child_frame_id}: '
                             f'{error}', tf.frame(transform.child_frame_id))
                continue
            if child == self.base_frame and parent in (self._odom, self._map):
                if static:  # the robot's pose cannot be static
                    self._refuse(f'TF {parent} -> {child} on /tf_static: the robot moves, '
                                 'publish it on /tf', child)
                else:
                    odometry.append((transform, parent, pose))
            elif child == self._odom and parent == self._map:
                corrections.append((transform, pose))
            elif child in (self.base_frame, self._odom):
                expected = (f'{self._odom!r} or {self._map!r} (REP 105; no longer chains: '
                            "base_frame is odom_frame's child, e.g. base_footprint)"
                            if child == self.base_frame else f'{self._map!r} (REP 105)')
                self._refuse(f"TF {parent} -> {child}: {child}'s parent is {parent!r}, expected "
                             f'{expected}', child)
            elif (parent, child) not in self._seen and len(self._seen) < _SEEN:
                self._seen[(parent, child)] = True  # another frame of the tree: not ours
        moved = False
        for transform, parent, pose in odometry:
            moved = self._add_odometry(transform, parent, pose) or moved
        for transform, pose in corrections:
            self._add_correction(transform, pose, static)
        if moved and self._static is not None and self.estimator.correction is None \
                and not self.estimator.passthrough:
            self._add_correction(None, self._static, True)  # again, after a reset
        if moved and self._on_pose is not None:
            pose = self.estimator.pose()
            if pose is not None:
                self._on_pose(pose)

    def _add_odometry(self, transform, parent, pose) -> bool:
        what = f'TF {parent} -> {self.base_frame}'
        try:
            stamp = self._time.of(transform.header, what)
            report = self.estimator.add_odometry(stamp, *pose, frame=parent)
        except ValueError as error:
            self._refuse(f'{what}: {error}', self.base_frame)
            return False
        if report:
            self._node.get_logger().warning(report, throttle_duration_sec=2.0)
        last = self._last_odometry
        if last is None or last[2] != parent or stamp < last[0]:
            self._last_odometry = (stamp, pose, parent)
        elif stamp - last[0] >= VELOCITY_BASELINE:
            # the chord since the reference sample, in the robot's frame: enough here
            dx, _, dyaw = compose(inverse(last[1]), pose)
            self.velocity = (dx / (stamp - last[0]), dyaw / (stamp - last[0]))
            self._last_odometry = (stamp, pose, parent)
        if self._problem_child == self.base_frame:
            self.problem, self._problem_child = '', None
        return True

    def _add_correction(self, transform, pose, static) -> None:
        what = f'TF {self._map} -> {self._odom}'
        estimator = self.estimator
        try:
            if static:  # constant, valid at any time: taken at the newest odometry's stamp
                self._static = pose
                stamp = estimator.newest_stamp
                stamp = self._time.now() if stamp is None else stamp
                if estimator.correction_stamp is not None:
                    stamp = max(stamp, estimator.correction_stamp)
            else:
                stamp = self._time.of(transform.header, what)
            newest = estimator.newest_stamp
            if self._check is not None and newest is not None and not estimator.passthrough:
                x, y, _ = compose(pose, estimator.odometry_at(newest))
                why = self._check(x, y)  # as a localization pose: the robot off the map
                if why:
                    raise ValueError(why)
            estimator.add_correction(stamp, *pose)
        except ValueError as error:
            self._refuse(f'{what}: {error}', self._odom)
            return
        if self._problem_child == self._odom:
            self.problem, self._problem_child = '', None

    def _refuse(self, problem: str, child: str) -> None:
        """Keep ``problem`` (about the transform to ``child``) for why_not, and log it."""
        self.problem, self._problem_child = problem, child
        self._node.get_logger().warning(f'ignoring {problem}', throttle_duration_sec=2.0)

    # ----------------------------------------------------------------------- pose_source odom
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
        if why and self.source == 'tf' and self._seen:
            seen = ', '.join(f'{p} -> {c}' for p, c in self._seen)
            why = f'{why} (other transforms on TF: {seen})'
        return why

    def reset(self) -> None:
        """Forget the odometry and the correction (the clock jumped back); a static one holds."""
        self.estimator.reset()
        self._last_odometry = None
