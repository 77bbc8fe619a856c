"""
Goals with Nav2's semantics, and a collision that stops the loop (issue 13), as processes.

Planner, controller and simulator on the open 50 x 30 map; the robot starts at (5, 15) facing
east towards (45, 15). Each test places it anew. Printed: new goal to new motion, cancel to
stop (the numbers of the issue's note).
"""

import math
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from neurodyn_nav.core import planner as core
from neurodyn_nav.core.world import load_map
from neurodyn_nav.ros.convert import LATCHED, RELIABLE
import pytest
import rclpy
from ros_nav import boxes_msg, map_msg, MAPS, overrides, Probe, spin_for, spin_until, \
    start_stack, stop_all
from std_msgs.msg import Bool, Empty

pytestmark = pytest.mark.flaky(reruns=1, reruns_delay=2)

START = (5.0, 15.0, 0.0)
GOAL = (45.0, 15.0)


@pytest.fixture(scope='module')
def system():
    rclpy.init()
    spec = overrides(extra={'robot_simulator': {'start_x': START[0], 'start_y': START[1]}})
    processes = start_stack(spec)
    probe = Probe('goals_probe')
    probe.cancel_pub = probe.node.create_publisher(Empty, 'cancel_goal', RELIABLE)
    probe.collision_pub = probe.node.create_publisher(Bool, 'collision', LATCHED)
    probe.levels = []  # (t, level, message) from /diagnostics
    probe.node.create_subscription(
        DiagnosticArray, '/diagnostics',
        lambda msg: probe.levels.extend((time.monotonic(), s.level, s.message)
                                        for s in msg.status), RELIABLE)
    geometry = load_map(MAPS / 'open_50x30.yaml').geometry
    probe.map_pub.publish(map_msg('open_50x30', probe.node))
    probe.obstacles_pub.publish(boxes_msg(geometry, [], probe.node))
    for publisher in (probe.goal_pub, probe.initial_pub, probe.cancel_pub):
        probe.wait_for_subscribers(publisher)
    yield probe, geometry
    outputs = stop_all(processes)
    probe.destroy()
    rclpy.try_shutdown()
    for name, (code, output) in outputs.items():
        print(f'--- {name} (exit {code})\n{output[-2500:]}')


def place(probe, pose=START):
    """Place the robot; wait for an odometry message there (it may drive off at once)."""
    sent = time.monotonic()
    probe.place(*pose)
    assert spin_until(probe.node, lambda: first_after(probe.odom, sent, lambda r: math.hypot(
        r[1] - pose[0], r[2] - pose[1]) < 0.05) is not None, 10.0)


def begin(probe, geometry, goal=GOAL):
    """Clear the layer, place the robot at START, send ``goal``; wait until it drives."""
    probe.obstacles_pub.publish(boxes_msg(geometry, [], probe.node))
    place(probe)
    probe.send_goal(*goal)
    assert spin_until(probe.node, lambda: probe.pose()[0] > START[0] + 2.0, 30.0), probe.state


def first_after(records, t0, predicate):
    """Return the time of the first record after ``t0`` for which ``predicate(record)``."""
    return next((r[0] for r in records if r[0] >= t0 and predicate(r)), None)


def still_for(probe, seconds):
    """Spin ``seconds``; return how far [m] the robot moved meanwhile."""
    before = probe.pose()
    spin_for(probe.node, seconds)
    after = probe.pose()
    return math.hypot(after[0] - before[0], after[1] - before[1])


def test_a_new_goal_replaces_the_old_one_at_once(system):
    probe, geometry = system
    begin(probe, geometry)
    assert spin_until(probe.node, lambda: probe.pose()[0] > 12.0, 30.0)
    new = (5.0, 15.0)  # behind the robot: the plans must turn round
    sent = probe.send_goal(*new)
    turned = None

    def toward(record):
        poses = record[1]
        return len(poses) > 1 and math.dist(poses[-1], new) < math.dist(poses[0], new) - 0.5

    assert spin_until(probe.node, lambda: first_after(probe.plans, sent, toward) is not None,
                      10.0), 'no plan towards the new goal'
    turned = first_after(probe.plans, sent, toward) - sent
    reached = spin_until(probe.node, lambda: probe.state == core.REACHED, 60.0)
    farthest = max(p[1] for p in probe.odom if p[0] >= sent)
    print(f'new goal -> first plan towards it: {turned * 1000:.0f} ms; the robot went on '
          f'{farthest - probe.odom[[p[0] >= sent for p in probe.odom].index(True)][1]:.2f} m '
          'east meanwhile (braking, turning)')
    assert turned < 2.0
    assert farthest < GOAL[0] - 20.0, 'the robot went on towards the old goal'
    assert reached and math.dist(probe.pose()[:2], new) <= 1.0, (probe.state, probe.pose())


def test_cancel_stops_the_robot_until_a_new_goal(system):
    probe, geometry = system
    begin(probe, geometry)
    assert spin_until(probe.node, lambda: probe.pose()[0] > 10.0, 30.0)
    sent = time.monotonic()
    probe.cancel_pub.publish(Empty())
    assert probe.wait_for_state(core.CANCELLED, 5.0), probe.state
    assert spin_until(probe.node, lambda: first_after(
        probe.odom, sent, lambda r: abs(r[4]) < 1e-9) is not None, 5.0)
    zero_cmd = first_after(probe.cmd_vel, sent, lambda r: r[1] == 0.0 and r[2] == 0.0) - sent
    stopped = first_after(probe.odom, sent, lambda r: abs(r[4]) < 1e-9) - sent
    print(f'cancel -> first zero cmd_vel {zero_cmd * 1000:.0f} ms, -> robot at rest (odom '
          f'v = 0) {stopped * 1000:.0f} ms')
    assert still_for(probe, 2.0) < 0.05
    assert probe.state == core.CANCELLED
    assert not [p for p in probe.plans if p[0] > sent + 0.5 and len(p[1])]
    # a new goal drives again
    probe.send_goal(*GOAL)
    x = probe.pose()[0]
    assert spin_until(probe.node, lambda: probe.pose()[0] > x + 2.0, 20.0), probe.state


def test_a_reached_goal_is_done(system):
    probe, geometry = system
    begin(probe, geometry, goal=(15.0, 15.0))
    assert probe.wait_for_state(core.REACHED, 40.0), probe.state
    place(probe)  # an initial pose after reached: nothing drives to the old goal again
    assert still_for(probe, 3.0) < 0.05
    assert probe.state == core.REACHED


def test_a_collision_stops_the_loop(system):
    probe, geometry = system
    begin(probe, geometry)
    assert spin_until(probe.node, lambda: probe.pose()[0] > 10.0, 30.0)
    sent = time.monotonic()
    probe.collision_pub.publish(Bool(data=True))  # as the simulator does on entering a cell
    assert probe.wait_for_state(core.COLLIDED, 5.0), probe.state
    values = probe.states[-1][2]
    assert 'obstacle cell' in values.get('reason', ''), values
    assert spin_until(probe.node, lambda: any(
        t >= sent and level == DiagnosticStatus.ERROR and message == core.COLLIDED
        for t, level, message in probe.levels), 5.0), 'no ERROR on /diagnostics'
    spin_for(probe.node, 1.0)
    assert still_for(probe, 2.0) < 0.05
    assert probe.state == core.COLLIDED
    probe.collision_pub.publish(Bool(data=False))
    # a new initial pose releases it: the robot drives to its goal again
    place(probe)
    assert spin_until(probe.node, lambda: probe.pose()[0] > START[0] + 2.0, 20.0), probe.state


def test_a_box_over_the_goal_blocks_it_and_clearing_resumes(system):
    probe, geometry = system
    begin(probe, geometry)
    sent = time.monotonic()
    probe.obstacles_pub.publish(boxes_msg(geometry, [[44.0, 14.0, 45.9, 15.9]], probe.node))
    assert probe.wait_for_state(core.UNREACHABLE, 5.0), probe.state
    assert probe.states[-1][2].get('reason') == core.GOAL_BLOCKED
    assert spin_until(probe.node, lambda: first_after(
        probe.odom, sent, lambda r: abs(r[4]) < 1e-9) is not None, 5.0)
    assert still_for(probe, 1.5) < 0.05
    probe.obstacles_pub.publish(boxes_msg(geometry, [], probe.node))
    x = probe.pose()[0]
    assert spin_until(probe.node, lambda: probe.pose()[0] > x + 2.0, 20.0), probe.state
