"""
Bad messages on every subscribed topic, and parameters set at run time (issue 12, part 1).

One stack of planner, controller and simulator (the stack of test_ros_bad_messages.py, started
once for the module) takes, topic by topic, messages that cannot be used: grids with a bad
resolution, a rotated origin, another frame, too many cells or no cells; odometry with a zero
quaternion, an infinite position, a NaN twist or another frame; goals in another frame, at
infinity, with a zero or a non-unit quaternion; initial poses without an orientation or in
another frame; a NaN cmd_vel; empty, one-pose, NaN and foreign-frame plans; a map that changes
size while the robot drives; an obstacle layer in another geometry. Each case checks the
message the node logs (the row of docs/robustness.md), and at the end every node is still
running and no log holds a traceback. The robot keeps driving on its last good state.
"""

import math
import time

from geometry_msgs.msg import PoseWithCovarianceStamped, Quaternion, Twist
from nav_msgs.msg import OccupancyGrid, Path
from neurodyn_nav.core.world import load_map
from neurodyn_nav.ros import convert
from neurodyn_nav.ros.convert import RELIABLE
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
import rclpy
from ros_nav import boxes_msg, map_msg, MAPS, Probe, spin_for, spin_until, start_node
from test_ros_bad_messages import _loop_closes, GOAL, moving, restart_run, Stack, waits_for

pytestmark = pytest.mark.flaky(reruns=1, reruns_delay=2)


@pytest.fixture(scope='module')
def system(tmp_path_factory):
    rclpy.init()
    probe = Probe('robust_probe')
    geometry = load_map(MAPS / 'open_50x30.yaml').geometry
    probe.map_pub.publish(map_msg('open_50x30', probe.node))
    probe.obstacles_pub.publish(boxes_msg(geometry, [], probe.node))
    probe.plan_pub = probe.node.create_publisher(Path, 'plan', RELIABLE)
    probe.cmd_pub = probe.node.create_publisher(Twist, 'cmd_vel', RELIABLE)
    for attempt in range(3):  # as test_ros_bad_messages: a stack whose loop does not close
        stack = Stack(tmp_path_factory.mktemp('robust'))
        probe.wait_for_subscribers(probe.goal_pub)
        probe.wait_for_subscribers(probe.initial_pub)
        if _loop_closes(probe, geometry):
            break
        stack.stop_all()
    else:
        pytest.fail('three stacks in a row did not close the loop (DDS links missing)')
    yield stack, probe, geometry
    for name, process in stack.processes.items():
        assert process.poll() is None, f'{name} died'
        assert 'Traceback' not in stack.log(name), stack.log(name)[-2000:]
    stack.stop_all()
    probe.destroy()
    rclpy.try_shutdown()


def _grid(width=50, height=30, resolution=1.0, frame='map', origin=(0.0, 0.0), q=None,
          value=0):
    msg = OccupancyGrid()
    msg.header.frame_id = frame
    msg.info.width, msg.info.height, msg.info.resolution = width, height, resolution
    msg.info.origin.position.x, msg.info.origin.position.y = origin
    msg.info.origin.orientation = q or Quaternion(w=1.0)
    msg.data = [value] * (width * height)
    return msg


def _logged(stack, names, text, since, timeout=8.0):
    for name in names:
        assert waits_for(stack, name, text, timeout=timeout, since=since[name]), \
            f'{name} did not log {text!r}: {stack.log(name)[since[name]:][-1500:]}'


def _marks(stack):
    return {name: len(stack.log(name)) for name in stack.processes}


GRIDS = {
    'map-resolution-nan': (lambda: _grid(resolution=math.nan), ('planner', 'simulator'),
                           'resolution must be a finite number > 0, got nan'),
    'map-resolution-zero': (lambda: _grid(resolution=0.0), ('planner', 'simulator'),
                            'resolution must be a finite number > 0, got 0.0'),
    'map-rotated-origin': (lambda: _grid(q=convert.yaw_to_quaternion(0.3)),
                           ('planner', 'simulator'), 'grid origin is rotated'),
    'map-origin-nan': (lambda: _grid(origin=(math.nan, 0.0)), ('planner', 'simulator'),
                       'origin must be finite'),
    'map-other-frame': (lambda: _grid(frame='odom'), ('planner', 'simulator'),
                        "map is in frame 'odom', expected 'map'"),
    'map-no-cells': (lambda: _grid(width=0, height=0), ('planner', 'simulator'),
                     'grid size must be at least 1 x 1, got 0 x 0'),
    'map-too-large': (lambda: _grid(width=2000, height=1600), ('planner',),
                      'map of 2000 x 1600 cells x 24 headings = 76,800,000 neurons is more than '
                      'the planner takes'),
}


@pytest.mark.parametrize('case', sorted(GRIDS))
def test_bad_maps_are_ignored_and_the_robot_drives_on(system, case):
    stack, probe, geometry = system
    make, names, reason = GRIDS[case]
    restart_run(probe, geometry)
    since = _marks(stack)
    probe.map_pub.publish(make())
    _logged(stack, names, f'ignoring map: {reason}', since,
            timeout=20.0 if case == 'map-too-large' else 8.0)
    assert moving(probe), 'the robot should go on with the last good map'
    probe.map_pub.publish(map_msg('open_50x30', probe.node))


OBSTACLES = {
    'obstacles-resolution-nan': (lambda: _grid(resolution=math.nan),
                                 'resolution must be a finite number > 0, got nan'),
    'obstacles-other-frame': (lambda: _grid(frame='base_link'),
                              "obstacles is in frame 'base_link', expected 'map'"),
    'obstacles-no-cells': (lambda: _grid(width=0, height=0),
                           'grid size must be at least 1 x 1, got 0 x 0'),
}


@pytest.mark.parametrize('case', sorted(OBSTACLES))
def test_bad_obstacle_layers_are_ignored(system, case):
    stack, probe, geometry = system
    make, reason = OBSTACLES[case]
    restart_run(probe, geometry)
    since = _marks(stack)
    probe.obstacles_pub.publish(make())
    _logged(stack, ('planner', 'simulator'), f'ignoring obstacles: {reason}', since)
    assert moving(probe)
    probe.obstacles_pub.publish(boxes_msg(geometry, [], probe.node))


def test_an_obstacle_layer_in_another_geometry_is_resampled(system):
    stack, probe, geometry = system
    restart_run(probe, geometry)
    since = _marks(stack)
    # 0.5 m cells from (20.25, 0.25): a wall x 20.25..21.25 from y 0.25 to 10.25 (20 x 2 cells)
    layer = _grid(width=2, height=20, resolution=0.5, origin=(20.25, 0.25), value=100)
    probe.obstacles_pub.publish(layer)
    _logged(stack, ('planner',), 'obstacles: 40 occupied cells', since)
    assert moving(probe)
    assert not probe.collided
    probe.obstacles_pub.publish(boxes_msg(geometry, [], probe.node))


def test_a_map_that_changes_size_mid_run_is_taken(system):
    stack, probe, geometry = system
    restart_run(probe, geometry)
    since = _marks(stack)
    probe.map_pub.publish(_grid(width=60, height=40))
    _logged(stack, ('planner',), 'map: 60 x 40 cells of 1 m at (0, 0)', since)
    # a new geometry is a new field: the goal (on the new map too) is kept, the robot drives on
    assert spin_until(probe.node, lambda: probe.state == 'planning' and probe.states[-1][2].get(
        'goal', '').startswith('45.000 15.000'), 10.0), probe.states[-1:]
    assert moving(probe, 1.0)
    since = _marks(stack)
    probe.map_pub.publish(_grid(width=30, height=20))  # smaller: the goal (45, 15) is off it
    _logged(stack, ('planner',), 'the goal was dropped: off the new map or inside an obstacle',
            since)
    assert probe.wait_for_state('waiting for goal', 10.0), probe.state
    probe.map_pub.publish(map_msg('open_50x30', probe.node))
    restart_run(probe, geometry)


def _odom(probe, x=5.0, y=15.0, yaw=0.0, v=0.0, frame='map', q=None, w=0.0):
    msg = convert.odom_to_msg(x, y, yaw, v, w, frame_id=frame, child_frame_id='base_link',
                              stamp=probe.stamp())
    if q is not None:
        msg.pose.pose.orientation = q
    return msg


ODOMETRY = {
    'odom-zero-quaternion': (lambda p: _odom(p, q=Quaternion(x=0.0, y=0.0, z=0.0, w=0.0)),
                             'ignoring odometry: odometry orientation is the all-zero '
                             'quaternion'),
    'odom-infinite-position': (lambda p: _odom(p, x=math.inf),
                               'ignoring odometry: position (inf, 15.0, 0.0) is not finite'),
    'odom-nan-twist': (lambda p: _odom(p, v=math.nan),
                       'ignoring odometry: odometry twist (nan, 0.0) is not finite'),
    'odom-nan-orientation': (lambda p: _odom(p, q=Quaternion(z=math.nan, w=1.0)),
                             'ignoring odometry: orientation has a non-finite component'),
    'odom-other-frame': (lambda p: _odom(p, frame='base_link'),
                         "ignoring odometry: odometry is in frame 'base_link': expected 'odom' "
                         "(corrected by localization) or 'map' (passed through)"),
    'odom-second-publisher': (lambda p: _odom(p, frame='odom'),
                              "ignoring odometry: odometry is in frame 'odom', while the "
                              "odometry in use is in 'map' (two publishers of odometry?)"),
}


@pytest.mark.parametrize('case', sorted(ODOMETRY))
def test_bad_odometry_is_ignored_by_planner_and_controller(system, case):
    stack, probe, geometry = system
    make, reason = ODOMETRY[case]
    restart_run(probe, geometry)
    time.sleep(2.1)  # the odometry log is throttled to one line per 2 s
    since = _marks(stack)
    for _ in range(3):
        probe.odom_pub.publish(make(probe))
        spin_for(probe.node, 0.1)
    _logged(stack, ('planner', 'controller'), reason, since)
    assert moving(probe)


GOALS = {
    'goal-other-frame': ({'frame': 'base_link'}, 'ignoring goal: goal is in frame '
                         "'base_link', expected 'map'"),
    'goal-infinite': ({'x': math.inf}, 'ignoring goal: position (inf, 15.0, 0.0) is not '
                      'finite'),
    'goal-nan-orientation': ({'q': Quaternion(z=math.nan, w=1.0)}, 'ignoring goal: '
                             'orientation has a non-finite component'),
}


def _goal(probe, x=45.0, y=15.0, frame='map', q=None):
    msg = convert.pose_stamped(x, y, 0.0, frame_id=frame, stamp=probe.stamp())
    if q is not None:
        msg.pose.orientation = q
    return msg


@pytest.mark.parametrize('case', sorted(GOALS))
def test_bad_goals_are_refused_and_the_last_good_goal_stays(system, case):
    stack, probe, geometry = system
    options, reason = GOALS[case]
    restart_run(probe, geometry)
    since = _marks(stack)
    probe.goal_pub.publish(_goal(probe, **options))
    _logged(stack, ('planner',), reason, since)
    assert moving(probe)
    assert probe.states[-1][2]['goal'].startswith('45.000 15.000')


def test_a_goal_with_a_zero_or_a_non_unit_quaternion_is_taken(system):
    stack, probe, geometry = system
    restart_run(probe, geometry)
    # the planner's status says which goal it holds (its log of goals is quiet while they come
    # faster than 3 in 2 s, and this one came right after restart_run's: the rerun it needed)
    for q, x, held in ((Quaternion(x=0.0, y=0.0, z=0.0, w=0.0), 40.0, '40.000 15.000 any'),
                       (Quaternion(z=1.0, w=1.0), 42.0, '42.000 15.000 1.5708')):  # 90 deg
        probe.goal_pub.publish(_goal(probe, x=x, q=q))
        assert spin_until(probe.node, lambda: probe.states and
                          probe.states[-1][2].get('goal') == held, 5.0), probe.states[-1:]
    probe.send_goal(*GOAL)


INITIAL = {
    'initialpose-zero-quaternion': (Quaternion(x=0.0, y=0.0, z=0.0, w=0.0), 'map',
                                    'ignoring initialpose: orientation is the all-zero '
                                    'quaternion; the robot stays where it is'),
    'initialpose-other-frame': (Quaternion(w=1.0), 'odom', 'ignoring initialpose: initialpose '
                                "is in frame 'odom', expected 'map'"),
}


@pytest.mark.parametrize('case', sorted(INITIAL))
def test_bad_initial_poses_are_ignored(system, case):
    stack, probe, geometry = system
    q, frame, reason = INITIAL[case]
    restart_run(probe, geometry)
    since = _marks(stack)
    msg = PoseWithCovarianceStamped()
    msg.header.frame_id = frame
    msg.pose.pose.position.x, msg.pose.pose.position.y = 20.0, 20.0
    msg.pose.pose.orientation = q
    probe.initial_pub.publish(msg)
    _logged(stack, ('simulator',), reason, since)
    assert moving(probe)
    assert math.hypot(probe.pose()[0] - 20.0, probe.pose()[1] - 20.0) > 1.0


def test_a_nan_cmd_vel_stops_the_simulator_until_a_good_one_comes(system):
    stack, probe, geometry = system
    restart_run(probe, geometry)
    time.sleep(2.1)  # throttled log
    since = _marks(stack)
    bad = Twist()
    bad.linear.x = math.nan
    probe.cmd_pub.publish(bad)
    _logged(stack, ('simulator',), 'ignoring cmd_vel (nan, 0.0): not finite; stopping', since)
    assert moving(probe), "the controller's next cmd_vel drives the robot again"


PLANS = {
    'plan-nan-pose': ([(10.0, 15.0, 0.0), (math.nan, 15.0, 0.0)], 'map',
                      'ignoring plan: position (nan, 15.0, 0.0) is not finite'),
    'plan-zero-quaternion': ([(10.0, 15.0, None)], 'map',
                             'ignoring plan: plan pose 0 has no orientation'),
    'plan-other-frame': ([(10.0, 15.0, 0.0)], 'odom',
                         "ignoring plan: plan is in frame 'odom', expected 'map'"),
}


def _plan(probe, poses, frame):
    msg = Path()
    msg.header.frame_id = frame
    msg.header.stamp = probe.stamp()
    msg.poses = [convert.pose_stamped(x, y, yaw, frame_id=frame, stamp=probe.stamp())
                 for x, y, yaw in poses]
    return msg


@pytest.mark.parametrize('case', sorted(PLANS))
def test_bad_plans_are_ignored_by_the_controller(system, case):
    stack, probe, geometry = system
    poses, frame, reason = PLANS[case]
    restart_run(probe, geometry)
    time.sleep(2.1)  # throttled log
    since = _marks(stack)
    for _ in range(3):
        probe.plan_pub.publish(_plan(probe, poses, frame))
        spin_for(probe.node, 0.1)
    _logged(stack, ('controller',), reason, since)
    assert moving(probe)


def test_empty_and_one_pose_plans_are_taken_without_harm(system):
    """The planner's own plans follow at 20 Hz: the controller takes each, and drives on."""
    stack, probe, geometry = system
    restart_run(probe, geometry)
    for poses in ([], [probe.pose()]):
        for _ in range(5):
            probe.plan_pub.publish(_plan(probe, poses, 'map'))
            spin_for(probe.node, 0.05)
        assert moving(probe)
    assert stack.processes['controller'].poll() is None


def _set(probe, target, name, value):
    if isinstance(value, str):
        msg = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)
    elif isinstance(value, int):
        msg = ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=value)
    else:
        msg = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
    client = probe.node.create_client(SetParameters, f'/{target}/set_parameters')
    assert client.wait_for_service(timeout_sec=20.0)
    future = client.call_async(SetParameters.Request(parameters=[Parameter(name=name,
                                                                           value=msg)]))
    assert spin_until(probe.node, future.done, 20.0)
    probe.node.destroy_client(client)
    return future.result().results[0]


PARAMETERS = {
    'param-wrong-type-planner': ('neural_field_planner', 'horizon', 'long',
                                 'Wrong parameter type'),
    'param-wrong-type-controller': ('tracking_controller', 'plan_timeout', 'soon',
                                    'Wrong parameter type'),
    'param-out-of-range-controller': ('tracking_controller', 'odom_timeout', -1.0,
                                      'Parameter odom_timeout out of range'),
    'param-read-only-simulator': ('robot_simulator', 'rate', 10.0, 'read-only'),
    'param-unknown-name': ('neural_field_planner', 'speed', 3.0, ''),
}


@pytest.mark.parametrize('case', sorted(PARAMETERS))
def test_bad_parameters_set_at_run_time_are_refused(system, case):
    stack, probe, geometry = system
    target, name, value, reason = PARAMETERS[case]
    result = _set(probe, target, name, value)
    assert not result.successful
    assert reason in result.reason, result.reason
    restart_run(probe, geometry)


def test_a_parameter_of_the_wrong_type_stops_a_node_at_start_with_exit_code_2(system):
    process = start_node('planner', {'neural_field_planner': {'A': 'fast'}})
    code = process.wait(timeout=30.0)
    output = process.stdout.read()
    assert code == 2, output
    assert 'Traceback' not in output
    assert 'A' in output and 'error' in output, output
