"""
Nav2's interfaces as a client sees them: NavigateToPose and ComputePathToPose, and their types.

Planner, controller and simulator as processes on the open 50 x 30 map; the test plays the
part of a BasicNavigator-style script with rclpy's ActionClient: send and get feedback and a
result, cancel, preempt, a refused goal, an unreachable goal, and a ComputePathToPose round
trip. The type hashes of the wire types are upstream Jazzy's (interfaces/README.md). Printed:
the round-trip times.
"""

import json
import math
import time

from action_msgs.msg import GoalStatus
from geometry_msgs.msg import PoseStamped
from nav2_msgs.action import ComputePathToPose, NavigateToPose
from neurodyn_nav.core.world import load_map
from neurodyn_nav.ros import convert
import pytest
import rclpy
from rclpy.action import ActionClient
from ros_nav import boxes_msg, map_msg, MAPS, overrides, Probe, spin_for, spin_until, \
    start_stack, stop_all
from ros_util import install_prefix, start

START = (5.0, 15.0, 0.0)
GOAL = (45.0, 15.0)
#: a closed ring of walls round (40, 5): its inside is free and cannot be reached
RING = [(35.0, 1.0, 45.0, 2.0), (35.0, 9.0, 45.0, 10.0), (35.0, 1.0, 36.0, 10.0),
        (44.0, 1.0, 45.0, 10.0)]
BOX = (28.0, 24.0, 32.0, 28.0)
#: upstream Jazzy's type hashes (ros2/geometry2 and ros-navigation/navigation2 at jazzy); the
#: first two are also in public lists of Jazzy's hashes, the third is computed by rosidl from
#: upstream's file, which interfaces/ holds byte for byte
HASHES = {
    ('tf2_msgs', 'msg', 'TFMessage'):
        'RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087',
    ('nav2_msgs', 'action', 'NavigateToPose'):
        'RIHS01_a56dba8a3234a1215e610180dc703ae25bbf406dded8b54887891c9732857eab',
    ('nav2_msgs', 'action', 'ComputePathToPose'):
        'RIHS01_b11d50c914791956069419b8f4ad441e3c66fcfbd9461f8e87110b77dc6febe9',
}
FEEDBACK_HASH = 'RIHS01_9d1f6fa2eb975ce733b419ac2e97b134d8ff92b6478b6559feed9a50bdfd82b3'


@pytest.fixture(scope='module')
def system():
    rclpy.init()
    spec = overrides(extra={'robot_simulator': {'start_x': START[0], 'start_y': START[1]},
                            'neural_field_planner': {'unreachable_timeout': 1.0,
                                                     'feedback_period': 0.1}})
    processes = start_stack(spec)
    probe = Probe('nav2_probe')
    probe.navigate = ActionClient(probe.node, NavigateToPose, 'navigate_to_pose')
    probe.compute = ActionClient(probe.node, ComputePathToPose, 'compute_path_to_pose')
    geometry = load_map(MAPS / 'open_50x30.yaml').geometry
    probe.map_pub.publish(map_msg('open_50x30', probe.node))
    probe.obstacles_pub.publish(boxes_msg(geometry, [BOX] + RING, probe.node))
    for publisher in (probe.goal_pub, probe.initial_pub):
        probe.wait_for_subscribers(publisher)
    assert probe.navigate.wait_for_server(timeout_sec=30.0)
    assert probe.compute.wait_for_server(timeout_sec=30.0)
    assert probe.wait_for_state('waiting for goal', 30.0), probe.state
    yield probe
    outputs = stop_all(processes)
    probe.destroy()
    rclpy.try_shutdown()
    for name, (code, output) in outputs.items():
        print(f'--- {name} (exit {code})\n{output[-2500:]}')


def goal_pose(probe, x, y, yaw=None) -> PoseStamped:
    return convert.pose_stamped(x, y, yaw, frame_id='map', stamp=probe.stamp())


def place(probe, pose=START) -> None:
    """Place the robot and wait until the odometry is there."""
    sent = time.monotonic()
    probe.place(*pose)
    assert spin_until(probe.node, lambda: probe.odom and probe.odom[-1][0] > sent and math.hypot(
        probe.odom[-1][1] - pose[0], probe.odom[-1][2] - pose[1]) < 0.05, 10.0)


def send(probe, x, y, yaw=None, feedback=None):
    """Send a NavigateToPose goal; return (goal handle, accept time [s])."""
    goal = NavigateToPose.Goal()
    goal.pose = goal_pose(probe, x, y, yaw)
    goal.behavior_tree = 'ignored.xml'
    began = time.monotonic()
    future = probe.navigate.send_goal_async(goal, feedback_callback=feedback)
    assert spin_until(probe.node, future.done, 10.0)
    handle = future.result()
    assert handle.accepted
    return handle, time.monotonic() - began


def result_of(probe, handle, timeout):
    future = handle.get_result_async()
    assert spin_until(probe.node, future.done, timeout), 'no result'
    return future.result()


def test_type_hashes_are_upstream_jazzys(system):
    probe = system
    for (package, kind, name), expected in HASHES.items():
        path = install_prefix().parent / package / 'share' / package / kind / f'{name}.json'
        if not path.exists():  # from apt: beside this package's share
            from ament_index_python.packages import get_package_share_directory
            path = type(path)(get_package_share_directory(package)) / kind / f'{name}.json'
        found = json.loads(path.read_text())['type_hashes'][0]
        assert found['type_name'] == f'{package}/{kind}/{name}'
        assert found['hash_string'] == expected, path
    infos = probe.node.get_publishers_info_by_topic('navigate_to_pose/_action/feedback')
    assert infos and {str(i.topic_type_hash) for i in infos} == {FEEDBACK_HASH}


def test_navigate_feedback_and_success(system):
    probe = system
    place(probe)
    feedback = []
    handle, accept_s = send(probe, *GOAL, feedback=lambda msg: feedback.append(
        (time.monotonic(), msg.feedback)))
    got = result_of(probe, handle, 60.0)
    print(f'NavigateToPose: accepted in {accept_s * 1000:.1f} ms, {len(feedback)} feedback')
    assert got.status == GoalStatus.STATUS_SUCCEEDED, got.result.error_msg
    assert got.result.error_code == 0
    x, y, _ = probe.pose()
    assert math.hypot(x - GOAL[0], y - GOAL[1]) <= 0.75 + 0.1
    assert len(feedback) >= 10
    first, last = feedback[0][1], feedback[-1][1]
    assert first.distance_remaining > 35.0 and last.distance_remaining < 5.0
    times = [f.navigation_time.sec + 1e-9 * f.navigation_time.nanosec for _, f in feedback]
    assert all(b >= a for a, b in zip(times, times[1:])) and times[-1] > 1.0
    assert last.current_pose.header.frame_id == 'map'
    assert any(f.estimated_time_remaining.sec > 0 for _, f in feedback)
    assert all(f.number_of_recoveries == 0 for _, f in feedback)


def test_cancel_stops_the_robot(system):
    probe = system
    place(probe)
    handle, _ = send(probe, *GOAL)
    assert spin_until(probe.node, lambda: probe.pose()[0] > START[0] + 2.0, 30.0)
    began = time.monotonic()
    future = handle.cancel_goal_async()
    assert spin_until(probe.node, future.done, 10.0)
    got = result_of(probe, handle, 10.0)
    print(f'NavigateToPose cancel: result after {(time.monotonic() - began) * 1000:.1f} ms')
    assert got.status == GoalStatus.STATUS_CANCELED
    spin_for(probe.node, 1.0)
    before = probe.pose()
    spin_for(probe.node, 1.5)
    after = probe.pose()
    assert math.hypot(after[0] - before[0], after[1] - before[1]) < 0.05
    assert probe.state == 'cancelled'


def test_a_new_goal_preempts_the_old(system):
    probe = system
    place(probe)
    first, _ = send(probe, *GOAL)
    assert spin_until(probe.node, lambda: probe.pose()[0] > START[0] + 1.0, 30.0)
    second, _ = send(probe, 15.0, 22.0)
    got = result_of(probe, first, 10.0)
    assert got.status == GoalStatus.STATUS_ABORTED
    assert 'preempted' in got.result.error_msg
    got = result_of(probe, second, 60.0)
    assert got.status == GoalStatus.STATUS_SUCCEEDED, got.result.error_msg
    x, y, _ = probe.pose()
    assert math.hypot(x - 15.0, y - 22.0) <= 0.85


def test_a_goal_on_the_topic_preempts_the_action(system):
    probe = system
    place(probe)
    handle, _ = send(probe, *GOAL)
    probe.send_goal(*GOAL)
    got = result_of(probe, handle, 10.0)
    assert got.status == GoalStatus.STATUS_ABORTED
    assert 'goal_pose' in got.result.error_msg


def test_refused_goals_end_with_nav2_codes(system):
    probe = system
    place(probe)
    for (x, y), code in (((30.0, 26.0), ComputePathToPose.Result.GOAL_OCCUPIED),
                         ((60.0, 15.0), ComputePathToPose.Result.GOAL_OUTSIDE_MAP)):
        began = time.monotonic()
        handle, _ = send(probe, x, y)
        got = result_of(probe, handle, 5.0)
        print(f'refused goal ({x}, {y}): result in {(time.monotonic() - began) * 1000:.1f} ms')
        assert got.status == GoalStatus.STATUS_ABORTED
        assert got.result.error_code == code, got.result.error_msg
        assert 'refused' in got.result.error_msg


def test_an_unreachable_goal_ends_no_valid_path(system):
    probe = system
    place(probe)
    handle, _ = send(probe, 40.0, 5.5)
    got = result_of(probe, handle, 30.0)
    assert got.status == GoalStatus.STATUS_ABORTED
    assert got.result.error_code == ComputePathToPose.Result.NO_VALID_PATH, got.result.error_msg
    assert 'unreachable' in got.result.error_msg


def test_a_collision_and_a_covered_goal_end_with_nav2_codes(system):
    probe = system
    from neurodyn_nav.ros.convert import LATCHED
    from std_msgs.msg import Bool
    collision = probe.node.create_publisher(Bool, 'collision', LATCHED)
    place(probe)
    handle, _ = send(probe, *GOAL)
    assert spin_until(probe.node, lambda: probe.pose()[0] > START[0] + 1.0, 30.0)
    collision.publish(Bool(data=True))  # as the simulator reports one
    got = result_of(probe, handle, 10.0)
    assert got.status == GoalStatus.STATUS_ABORTED
    assert got.result.error_code == 106 and 'collision' in got.result.error_msg, \
        got.result.error_msg
    collision.publish(Bool(data=False))
    spin_for(probe.node, 0.5)
    # a layer that comes over the goal while the robot drives: GOAL_OCCUPIED once it has
    # stayed for unreachable_timeout (1 s here)
    geometry = load_map(MAPS / 'open_50x30.yaml').geometry
    place(probe)
    handle, _ = send(probe, *GOAL)
    assert spin_until(probe.node, lambda: probe.pose()[0] > START[0] + 1.0, 30.0)
    cover = (GOAL[0] - 1.0, GOAL[1] - 1.0, GOAL[0] + 1.0, GOAL[1] + 1.0)
    probe.obstacles_pub.publish(boxes_msg(geometry, [BOX, cover] + RING, probe.node))
    got = result_of(probe, handle, 10.0)
    probe.obstacles_pub.publish(boxes_msg(geometry, [BOX] + RING, probe.node))
    assert got.status == GoalStatus.STATUS_ABORTED
    assert got.result.error_code == ComputePathToPose.Result.GOAL_OCCUPIED, \
        got.result.error_msg
    assert 'the obstacles cover the goal' in got.result.error_msg
    probe.node.destroy_publisher(collision)


def compute(probe, goal, start=None):
    request = ComputePathToPose.Goal()
    request.goal = goal_pose(probe, *goal)
    if start is not None:
        request.start = goal_pose(probe, *start)
        request.use_start = True
    began = time.monotonic()
    future = probe.compute.send_goal_async(request)
    assert spin_until(probe.node, future.done, 10.0)
    got = result_of(probe, future.result(), 20.0)
    return got, time.monotonic() - began


def test_compute_path_to_pose(system):
    probe = system
    place(probe)
    before = probe.pose()
    got, seconds = compute(probe, (45.0, 22.0, 0.0), start=(5.0, 8.0, 0.0))
    assert got.status == GoalStatus.STATUS_SUCCEEDED, got.result.error_msg
    path = got.result.path
    planning = got.result.planning_time.sec + 1e-9 * got.result.planning_time.nanosec
    print(f'ComputePathToPose: round trip {seconds * 1000:.1f} ms, planning_time '
          f'{planning * 1000:.1f} ms, {len(path.poses)} poses')
    assert path.header.frame_id == 'map' and len(path.poses) > 30
    p0, p1 = path.poses[0].pose.position, path.poses[-1].pose.position
    assert math.hypot(p0.x - 5.0, p0.y - 8.0) < 0.75
    assert math.hypot(p1.x - 45.0, p1.y - 22.0) < 1e-6
    assert 0.0 < planning < seconds
    length = sum(math.hypot(b.pose.position.x - a.pose.position.x,
                            b.pose.position.y - a.pose.position.y)
                 for a, b in zip(path.poses, path.poses[1:]))
    assert math.hypot(40.0, 14.0) <= length < 1.15 * math.hypot(40.0, 14.0)
    for pose in path.poses:  # never inside the box
        q = pose.pose.position
        assert not (BOX[0] <= q.x <= BOX[2] and BOX[1] <= q.y <= BOX[3])
    # from the robot's pose (use_start false): the robot does not move
    got, _ = compute(probe, (20.0, 20.0))
    assert got.status == GoalStatus.STATUS_SUCCEEDED, got.result.error_msg
    p0 = got.result.path.poses[0].pose.position
    assert math.hypot(p0.x - before[0], p0.y - before[1]) < 0.75
    after = probe.pose()
    assert math.hypot(after[0] - before[0], after[1] - before[1]) < 0.05
    for goal, code in (((30.0, 26.0), ComputePathToPose.Result.GOAL_OCCUPIED),
                       ((40.0, 5.5), ComputePathToPose.Result.NO_VALID_PATH),
                       ((99.0, 5.0), ComputePathToPose.Result.GOAL_OUTSIDE_MAP)):
        got, _ = compute(probe, goal, start=(5.0, 8.0, 0.0))
        assert got.status == GoalStatus.STATUS_ABORTED
        assert got.result.error_code == code, got.result.error_msg


def run_navigate(probe, *args, timeout=60.0):
    """Run the ``navigate`` executable while the probe spins; return (exit code, output)."""
    process = start('navigate', *args)
    assert spin_until(probe.node, lambda: process.poll() is not None, timeout), 'navigate hangs'
    return process.returncode, process.stdout.read()


def test_the_navigate_command(system):
    probe = system
    place(probe)
    code, output = run_navigate(probe, '15', '22')
    assert code == 0 and 'navigate: succeeded' in output, output
    assert 'm to go' in output
    x, y, _ = probe.pose()
    assert math.hypot(x - 15.0, y - 22.0) <= 0.85
    code, output = run_navigate(probe, '30', '26')
    assert code == 3 and 'error_code 206' in output, output
    code, output = run_navigate(probe, '45', '22', '--path', '--start', '5', '8', '0')
    assert code == 0 and 'navigate: path of' in output, output
    process = start('navigate', '45', '15')
    assert spin_until(probe.node, lambda: probe.state == 'planning', 20.0)
    spin_for(probe.node, 1.0)
    process.send_signal(2)  # Ctrl-C cancels the goal: the robot stops
    assert spin_until(probe.node, lambda: process.poll() is not None, 10.0)
    assert process.returncode == 4, process.stdout.read()
    assert spin_until(probe.node, lambda: probe.state == 'cancelled', 5.0), probe.state
