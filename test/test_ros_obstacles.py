"""
Obstacles and goals sent while the robot moves (planner, controller, simulator as processes).

On the open 50 x 30 map the robot drives east from (5, 15) to (45, 15). A wall published on
``obstacles`` in front of it makes it go round (and the test prints the reaction latency:
publication to the first plan that avoids the wall); removing the wall again lets it take the
short way through where the wall was. A goal sent on ``goal_pose`` mid-run is followed. The same
three nodes serve every test of this module; each test places the robot anew.
"""

import math
import time

from neurodyn_nav.core.world import load_map
import numpy as np
import pytest
import rclpy
from ros_nav import boxes_msg, map_msg, MAPS, overrides, Probe, spin_until, start_stack, stop_all

# Real processes in real time on a 2-core machine: a test that misses a deadline once is run
# again once (pytest-rerunfailures); a second miss fails.
pytestmark = pytest.mark.flaky(reruns=1, reruns_delay=2)

START = (5.0, 15.0, 0.0)
GOAL = (45.0, 15.0)
WALL = [20.0, 6.0, 21.9, 23.9]  # cells 20..21 x 6..23 [m]
INFLATED = (19.0, 5.0, 23.0, 25.0)  # the wall grown by the robot radius (1 m) [m]


@pytest.fixture(scope='module')
def system():
    rclpy.init()
    spec = overrides(extra={'robot_simulator': {'start_x': START[0], 'start_y': START[1]}})
    processes = start_stack(spec)
    probe = Probe('obstacles_probe')
    geometry = load_map(MAPS / 'open_50x30.yaml').geometry
    probe.map_pub.publish(map_msg('open_50x30', probe.node))
    probe.obstacles_pub.publish(boxes_msg(geometry, [], probe.node))
    probe.wait_for_subscribers(probe.goal_pub)
    probe.wait_for_subscribers(probe.initial_pub)
    yield probe, geometry, processes
    outputs = stop_all(processes)
    probe.destroy()
    rclpy.try_shutdown()
    for name, (code, output) in outputs.items():
        print(f'--- {name} (exit {code})\n{output[-2000:]}')


def begin(probe, geometry, boxes=(), goal=GOAL):
    """Clear or set the layer, place the robot at START, send ``goal``; wait for motion."""
    probe.obstacles_pub.publish(boxes_msg(geometry, boxes, probe.node))
    probe.place(*START)
    assert spin_until(probe.node, lambda: probe.pose() is not None and math.hypot(
        probe.pose()[0] - START[0], probe.pose()[1] - START[1]) < 0.05, 10.0)
    probe.odom.clear()
    probe.collisions.clear()
    assert spin_until(probe.node, lambda: len(probe.odom) > 0, 5.0)
    probe.send_goal(*goal)
    assert spin_until(probe.node, lambda: probe.pose()[0] > START[0] + 1.0, 30.0), probe.state


def inside(points, box) -> np.ndarray:
    x0, y0, x1, y1 = box
    points = np.asarray(points).reshape(-1, 2)
    return (points[:, 0] >= x0) & (points[:, 0] <= x1) & (points[:, 1] >= y0) & \
        (points[:, 1] <= y1)


def wait_reached(probe, goal, timeout=40.0) -> bool:
    return spin_until(probe.node, lambda: probe.state == 'reached' and math.hypot(
        probe.pose()[0] - goal[0], probe.pose()[1] - goal[1]) <= 1.0, timeout)


def crossing_y(points, x: float):
    """Return the y at which the trajectory first crosses ``x`` [m], or None."""
    for (xa, ya), (xb, yb) in zip(points, points[1:]):
        if xa < x <= xb:
            return ya + (yb - ya) * (x - xa) / (xb - xa)
    return None


def test_wall_in_front_of_the_moving_robot_is_gone_round(system):
    probe, geometry, _ = system
    begin(probe, geometry)
    assert spin_until(probe.node, lambda: probe.pose()[0] >= 8.5, 10.0)
    before = probe.plans[-1][1]
    assert inside(before, INFLATED).any(), 'the plan before the wall should run through it'
    published = time.monotonic()
    probe.obstacles_pub.publish(boxes_msg(geometry, [WALL], probe.node))
    assert spin_until(probe.node, lambda: probe.plans[-1][0] > published and len(
        probe.plans[-1][1]) > 1 and not inside(probe.plans[-1][1], INFLATED).any(), 5.0)
    latency = probe.plans[-1][0] - published
    print(f'reaction latency, moving robot (wall publication to the first plan that avoids '
          f'it): {1000 * latency:.1f} ms')
    assert wait_reached(probe, GOAL), probe.state
    track = [(x, y) for _, x, y, _, _ in probe.odom]
    assert not inside(track, WALL).any()
    assert not probe.collided
    y = crossing_y(track, 20.5)
    assert y is not None and (y < INFLATED[1] or y > INFLATED[3]), f'passed the wall at y={y}'
    assert latency < 1.0


def test_removing_the_wall_restores_the_short_way(system):
    probe, geometry, _ = system
    begin(probe, geometry, boxes=[WALL])
    # the planner goes round the wall from the start
    assert spin_until(probe.node, lambda: abs(probe.pose()[1] - START[1]) >= 1.0, 10.0)
    removed = time.monotonic()
    x_removed = probe.pose()[0]
    probe.obstacles_pub.publish(boxes_msg(geometry, [], probe.node))
    assert spin_until(probe.node, lambda: probe.plans[-1][0] > removed and inside(
        probe.plans[-1][1], INFLATED).any(), 5.0), 'no plan through the former wall'
    print(f'removal: first plan through the former wall after '
          f'{1000 * (probe.plans[-1][0] - removed):.1f} ms (robot at x = {x_removed:.2f})')
    assert wait_reached(probe, GOAL), probe.state
    track = [(x, y) for _, x, y, _, _ in probe.odom]
    y = crossing_y(track, 20.5)
    assert y is not None and INFLATED[1] + 1.0 < y < INFLATED[3] - 1.0, \
        f'crossed x = 20.5 at y = {y}: not the short way'
    assert not probe.collided


def test_goal_sent_mid_run_is_followed(system):
    probe, geometry, _ = system
    begin(probe, geometry)
    assert spin_until(probe.node, lambda: probe.pose()[0] >= 12.0, 10.0)
    new_goal = (30.0, 4.0)
    sent = probe.send_goal(*new_goal)
    assert spin_until(probe.node, lambda: probe.states[-1][0] > sent and probe.states[-1][2].get(
        'goal', '').startswith('30.000 4.000'), 5.0)
    assert wait_reached(probe, new_goal), probe.state
    assert not probe.collided
    x, y, _ = probe.pose()
    assert math.hypot(x - new_goal[0], y - new_goal[1]) <= 1.0
    assert x < GOAL[0] - 10.0
