"""
TF: the simulator's ``map -> odom -> base_link``, and the nodes' pose from TF (``pose_source``).

Real processes: a simulator with drifting odometry in ``odom`` (3 m and 0.3 rad off, 2 % scale
and 0.01 rad/m drift, the truth on ``amcl_pose`` at 10 Hz) on ``/tf``, and one with odometry in
``map`` (the default) in the namespace ``/b`` with its TF remapped to ``/b/tf``. The test drives
both, checks every transform against the odometry and the truth, and takes the pose through
:class:`neurodyn_nav.ros.pose_input.PoseInput` on nodes of its own. Then a planner and a
controller on ``pose_source: tf`` (their ``odom`` and ``amcl_pose`` remapped away: TF is all
they have) drive the car to a goal. docs/ros.md, "TF".
"""

import math
import time

from geometry_msgs.msg import PoseWithCovarianceStamped, Twist, Vector3
from nav_msgs.msg import Odometry
from neurodyn_nav.core.pose import compose
from neurodyn_nav.core.robot import wrap_angle
from neurodyn_nav.ros import convert, tf
from neurodyn_nav.ros.clock import NodeTime, stamp_seconds
from neurodyn_nav.ros.convert import RELIABLE
from neurodyn_nav.ros.params import ParameterSet
from neurodyn_nav.ros.pose_input import PoseInput
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from ros_nav import map_msg, overrides, Probe, start_node, stop_all
from tf2_msgs.msg import TFMessage  # noqa: F401 (installed here: make build builds it)

OFFSET = (3.0, -2.0, 0.3)
START = (5.0, 15.0, 0.0)
ODOM = {'frame_id': 'odom', 'odom_offset_x': OFFSET[0], 'odom_offset_y': OFFSET[1],
        'odom_offset_yaw': OFFSET[2], 'odom_drift_scale': 0.02, 'odom_drift_yaw': 0.01,
        'localization_rate': 10.0, 'start_x': START[0], 'start_y': START[1],
        'start_yaw': START[2]}
#: what the planner and the controller get: TF only
TF_ONLY = {'pose_source': 'tf'}
AWAY = ('-r', 'odom:=not_the_odom', '-r', 'amcl_pose:=not_amcl_pose')


def _key(stamp):
    return (int(stamp.sec), int(stamp.nanosec))


def _close(a, b, tol):
    return (abs(a[0] - b[0]) <= tol and abs(a[1] - b[1]) <= tol
            and abs(wrap_angle(a[2] - b[2])) <= tol)


class _Recorder:
    """TF, odometry and localization poses of one simulator, keyed by stamp."""

    def __init__(self, node, *, tf_topic, odom_topic, truth_topic=None):
        self.tf = []  # [{(parent, child): (x, y, yaw)}, stamp key] per TFMessage
        self.odom = {}  # stamp key -> (frame, child, (x, y, yaw))
        self.truth = {}  # stamp key -> (x, y, yaw)
        node.create_subscription(tf.TFMessage, tf_topic, self._on_tf, tf.TF_QOS)
        node.create_subscription(Odometry, odom_topic, self._on_odom, RELIABLE)
        if truth_topic:
            node.create_subscription(PoseWithCovarianceStamped, truth_topic, self._on_truth,
                                     RELIABLE)

    def _on_tf(self, msg):
        stamps = {_key(t.header.stamp) for t in msg.transforms}
        transforms = {}
        for t in msg.transforms:
            parent, child, pose = tf.transform_from_msg(t)
            transforms[(parent, child)] = pose
        self.tf.append((transforms, stamps))

    def _on_odom(self, msg):
        x, y, yaw, _, _ = convert.odom_from_msg(msg)
        self.odom[_key(msg.header.stamp)] = (msg.header.frame_id, msg.child_frame_id,
                                             (x, y, yaw))

    def _on_truth(self, msg):
        self.truth[_key(msg.header.stamp)] = convert.pose_from_msg(msg.pose.pose)


class _PoseNode:
    """A node of the test with a PoseInput (the nodes' own), recording its poses by stamp."""

    def __init__(self, name, source, remaps=()):
        args = ['--ros-args'] + [a for r in remaps for a in ('-r', r)] if remaps else None
        self.node = rclpy.create_node(name, cli_args=args, parameter_overrides=[
            Parameter('pose_source', value=source)])
        self.poses = {}  # stamp [s] -> (x, y, yaw)
        self.velocities = []
        self.input = PoseInput(self.node, ParameterSet(self.node), NodeTime(self.node),
                               map_frame='map', on_pose=self._on_pose)

    def _on_pose(self, pose):
        self.poses[round(pose[3], 9)] = pose[:3]
        self.velocities.append(self.input.velocity)


def _spin(executor, seconds, predicate=None):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if predicate is not None and predicate():
            return True
        executor.spin_once(timeout_sec=0.01)
    return predicate is not None and predicate()


def _drive(executor, publishers, v, w, seconds):
    """Publish Twist (v, w) on ``publishers`` at 20 Hz for ``seconds``."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        for publisher in publishers:
            publisher.publish(Twist(linear=Vector3(x=v), angular=Vector3(z=w)))
        _spin(executor, 0.05)


@pytest.fixture(scope='module')
def system():
    """Yield the two simulators, the probe, the recorders, pose nodes and an executor."""
    rclpy.init()
    probe = Probe('tf_probe')
    spec = overrides(extra={'robot_simulator': ODOM})
    plain = overrides()
    processes = {'simulator': start_node('simulator', spec),
                 'map_simulator': start_node('simulator', plain, '-r', '__ns:=/b', '-r',
                                             '/tf:=/b/tf')}
    executor = SingleThreadedExecutor()
    pose_nodes = {'tf': _PoseNode('tf_pose', 'tf'),
                  'b_tf': _PoseNode('b_tf_pose', 'tf', ['/tf:=/b/tf']),
                  'b_odom': _PoseNode('b_odom_pose', 'odom',
                                      ['odom:=/b/odom', 'amcl_pose:=/b/amcl_pose'])}
    recorders = {'odom': _Recorder(probe.node, tf_topic='/tf', odom_topic='odom',
                                   truth_topic='amcl_pose'),
                 'map': _Recorder(probe.node, tf_topic='/b/tf', odom_topic='/b/odom')}
    for node in [probe.node] + [p.node for p in pose_nodes.values()]:
        executor.add_node(node)
    try:
        assert _spin(executor, 20.0, lambda: all(r.tf and r.odom for r in recorders.values())), \
            'no TF from the simulators'
        yield processes, probe, recorders, pose_nodes, executor
    finally:
        outputs = stop_all(processes)
        for name, (code, output) in outputs.items():
            print(f'--- {name} ({code})\n{output[-4000:]}')
        executor.shutdown()
        for pose_node in pose_nodes.values():
            pose_node.node.destroy_node()
        probe.destroy()
        rclpy.try_shutdown()


def test_the_simulator_publishes_map_odom_base_link_that_composes_to_the_truth(system):
    """Odom mode (offset, drift) and map mode: map -> odom * odom -> base_link = the truth."""
    processes, probe, recorders, pose_nodes, executor = system
    cmd_b = probe.node.create_publisher(Twist, '/b/cmd_vel', RELIABLE)
    cmd = probe.node.create_publisher(Twist, 'cmd_vel', RELIABLE)
    _spin(executor, 0.5)
    # before it moves, the odom frame is at its offset in map
    first = recorders['odom'].tf[0][0]
    assert _close(first[('map', 'odom')], OFFSET, 1e-9), first
    for recorder in recorders.values():
        recorder.tf.clear()
    _drive(executor, (cmd, cmd_b), 2.0, 0.4, 2.5)
    _spin(executor, 0.5)

    # odom mode: both transforms in every message, at the odometry's stamp
    odom = recorders['odom']
    matched = composed = 0
    worst = 0.0
    for transforms, stamps in odom.tf:
        assert set(transforms) == {('map', 'odom'), ('odom', 'base_link')} and len(stamps) == 1
        stamp = next(iter(stamps))
        if stamp in odom.odom:
            frame, child, pose = odom.odom[stamp]
            assert (frame, child) == ('odom', 'base_link')
            assert _close(transforms[('odom', 'base_link')], pose, 1e-9)
            matched += 1
        if stamp in odom.truth:
            map_pose = compose(transforms[('map', 'odom')], transforms[('odom', 'base_link')])
            assert _close(map_pose, odom.truth[stamp], 1e-6), (map_pose, odom.truth[stamp])
            composed += 1
        correction = transforms[('map', 'odom')]
        worst = max(worst, math.hypot(correction[0] - OFFSET[0], correction[1] - OFFSET[1]))
    print(f'odom mode: {len(odom.tf)} TF messages, {matched} matched to odometry, {composed} '
          f'composed against the truth; map -> odom moved {worst:.3f} m off the offset')
    assert matched > 100 and composed >= 20, (matched, composed)
    assert worst > 0.02  # the odometry drifted: map -> odom moved off the offset
    truth = odom.truth[max(odom.truth)]
    assert math.hypot(truth[0] - START[0], truth[1] - START[1]) > 3.0  # it drove

    # the pose a node takes from TF is the truth at the localization's stamps
    poses = pose_nodes['tf'].poses
    checked = 0
    for stamp, true_pose in odom.truth.items():
        seconds = round(stamp[0] + stamp[1] * 1e-9, 9)
        if seconds in poses:
            assert _close(poses[seconds], true_pose, 1e-6)
            checked += 1
    v = max(v for v, _ in pose_nodes['tf'].velocities)
    print(f'pose from TF: {checked} poses equal to the truth; velocity up to {v:.4f} m/s')
    assert checked >= 20, checked
    assert 1.95 < v < 2.15, v  # 2 m/s, the odometry's 2 % more (chords of 50 ms)

    # map mode: map -> odom is the identity, odom -> base_link the odometry (the truth)
    plain = recorders['map']
    matched = 0
    for transforms, stamps in plain.tf:
        assert set(transforms) == {('map', 'odom'), ('odom', 'base_link')} and len(stamps) == 1
        assert transforms[('map', 'odom')] == (0.0, 0.0, 0.0)
        stamp = next(iter(stamps))
        if stamp in plain.odom:
            frame, child, pose = plain.odom[stamp]
            assert (frame, child) == ('map', 'base_link')
            assert _close(compose(transforms[('map', 'odom')], transforms[('odom', 'base_link')]),
                          pose, 1e-6)
            matched += 1
    print(f'map mode: {len(plain.tf)} TF messages, {matched} matched to odometry')
    assert matched > 100, matched
    # ... and a node on TF reports the pose a node on the odometry does, stamp by stamp
    from_tf, from_odom = pose_nodes['b_tf'].poses, pose_nodes['b_odom'].poses
    common = set(from_tf) & set(from_odom)
    assert len(common) > 100, len(common)
    assert all(_close(from_tf[s], from_odom[s], 1e-9) for s in common)
    print(f'map mode: {len(common)} poses from TF equal to those from odom')
    assert pose_nodes['b_tf'].input.why_not == '' and pose_nodes['tf'].input.why_not == ''


def test_a_planner_and_a_controller_on_pose_source_tf_reach_the_goal(system):
    """TF is all they have: odom and amcl_pose remapped away; reached, no collision."""
    processes, probe, recorders, pose_nodes, executor = system
    spec = overrides(extra={'neural_field_planner': TF_ONLY, 'tracking_controller': TF_ONLY})
    processes['controller'] = start_node('controller', spec, *AWAY)
    processes['planner'] = start_node('planner', spec, *AWAY)
    probe.map_pub.publish(map_msg('open_50x30', probe.node))
    assert _spin(executor, 20.0, lambda: probe.goal_pub.get_subscription_count() >= 1)
    probe.place(*START)
    _spin(executor, 1.0)
    goal = (40.0, 15.0)
    probe.send_goal(*goal, 0.0)
    truth = recorders['odom'].truth

    def now_true():
        return truth[max(truth)]

    def arrived():
        x, y, _ = now_true()
        return math.hypot(x - goal[0], y - goal[1]) < 1.0

    began = time.monotonic()
    done = _spin(executor, 40.0, lambda: probe.state == 'reached' or probe.collided)
    took = time.monotonic() - began
    _spin(executor, 0.5)
    assert done and probe.state == 'reached' and not probe.collided, (probe.state, now_true())
    assert arrived(), now_true()
    # the odometry the nodes did not see is in odom, metres off the truth
    _, _, odom_pose = recorders['odom'].odom[max(recorders['odom'].odom)]
    x, y, _ = now_true()
    off = math.hypot(odom_pose[0] - x, odom_pose[1] - y)
    print(f'pose_source tf: {probe.state} after {took:.1f} s, the truth at ({x:.2f}, {y:.2f}), '
          f'the odometry {off:.2f} m from it')
    assert off > 1.0
    outputs = stop_all({'planner': processes.pop('planner'),
                        'controller': processes.pop('controller')})
    for name, (code, output) in outputs.items():
        assert 'pose from TF: map -> odom -> base_link' in output, (name, output[-3000:])
        assert 'ignoring TF' not in output, (name, output[-3000:])


def test_tf_in_wrong_frames_is_ignored_and_why_not_says_what_is_missing(system):
    """Another parent of base_link, unrelated frames, a static map -> odom, a NaN transform."""
    _, probe, _, _, executor = system
    remaps = ['/tf:=/c/tf', '/tf_static:=/c/tf_static']
    pose_node = _PoseNode('c_tf_pose', 'tf', remaps)
    executor.add_node(pose_node.node)
    tf_pub = probe.node.create_publisher(tf.TFMessage, '/c/tf', tf.TF_QOS)
    static_pub = probe.node.create_publisher(tf.TFMessage, '/c/tf_static', tf.TF_STATIC_QOS)
    pose_input = pose_node.input
    try:
        assert _spin(executor, 10.0, lambda: tf_pub.get_subscription_count() >= 1)
        assert pose_input.pose() is None
        assert pose_input.why_not == ('no TF odom -> base_link (nor map -> base_link) has come '
                                      'yet on /tf')

        def publish(pub, *transforms):
            stamp = probe.stamp()
            pub.publish(tf.tf_message(*(tf.transform_to_msg(pose, parent=parent, child=child,
                                                            stamp=stamp)
                                        for parent, child, pose in transforms)))
            _spin(executor, 0.3)
            return stamp_seconds(stamp)

        publish(tf_pub, ('world', 'base_link', (1.0, 0.0, 0.0)),
                ('base_link', 'laser', (0.2, 0.0, 0.0)))
        assert pose_input.pose() is None
        why = pose_input.why_not
        assert "base_link's parent is 'world', expected 'odom' or 'map'" in why, why
        assert 'other transforms on TF: base_link -> laser' in why, why
        odom_pose = (2.0, 1.0, 0.25)
        publish(tf_pub, ('odom', 'base_link', odom_pose))
        assert pose_input.pose() is None
        assert pose_input.why_not.startswith('no TF map -> odom yet'), pose_input.why_not
        correction = (1.0, -2.0, 0.5)
        publish(static_pub, ('map', 'odom', correction))
        stamp = publish(tf_pub, ('odom', 'base_link', odom_pose))
        pose = pose_input.pose()
        assert pose is not None, pose_input.why_not
        assert _close(pose[:3], compose(correction, odom_pose), 1e-9)
        assert pose[3] == pytest.approx(stamp, abs=1e-9)
        bad = tf.transform_to_msg((0.0, 0.0, 0.0), parent='map', child='odom',
                                  stamp=probe.stamp())
        bad.transform.translation.x = float('nan')
        tf_pub.publish(tf.tf_message(bad))
        _spin(executor, 0.3)
        assert 'not finite' in pose_input.problem
        assert _close(pose_input.pose()[:3], compose(correction, odom_pose), 1e-9)
    finally:
        executor.remove_node(pose_node.node)
        pose_node.node.destroy_node()


def test_the_simulator_refuses_frames_that_make_no_tree_and_can_leave_tf_out(system):
    """A frame_id that is neither map_frame nor odom_frame fails configure; publish_tf off."""
    from neurodyn_nav.ros.lifecycle import bring_up
    from neurodyn_nav.ros.params import ParameterError
    from neurodyn_nav.ros.simulator_node import SimulatorNode
    args = ['--ros-args', '-r', '__ns:=/d']  # never spun: it publishes nothing anyway
    node = SimulatorNode(cli_args=args, parameter_overrides=[
        Parameter('frame_id', value='wheel_odom')])
    try:
        with pytest.raises(ParameterError, match="frame_id 'wheel_odom' is neither map_frame"):
            bring_up(node)
    finally:
        node.destroy_node()
    node = SimulatorNode(cli_args=args, parameter_overrides=[
        Parameter('publish_tf', value=False)])
    try:
        bring_up(node)
        topics = {publisher.topic_name for publisher in node.publishers}
        assert '/d/odom' in topics and '/tf' not in topics, topics
    finally:
        node.destroy_node()
