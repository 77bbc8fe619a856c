"""
The closed loop as real processes: scenario driver, planner, controller, simulator, recorder.

Study 4.1 with the V-shaped obstacles published mid-run and the house where Door L closes as the
robot approaches it: the robot reaches the goal without a collision. The house run is recorded,
and replaying only its inputs (map, obstacles, goal_pose, initialpose) into fresh planner,
controller and simulator nodes reproduces it: the same goal is reached without a collision and
the path stays within ``REPRODUCE_TOLERANCE`` of the recorded one (issue 5, section 3).
"""

import math
import re
import time

from neurodyn_nav.bag import common
from neurodyn_nav.core.scenario import load_scenario
import pytest
import rclpy
from ros_nav import (
    overrides,
    path_deviation,
    path_length,
    Probe,
    SCENARIOS,
    spin_until,
    start_stack,
    stop_all,
    summary_of,
)
from ros_util import start, stop

# Real processes in real time on a 2-core machine: a test that misses a deadline once is run
# again once (pytest-rerunfailures); a second miss fails.
pytestmark = pytest.mark.flaky(reruns=1, reruns_delay=2)

#: [m] largest distance of the reproduced path from the recorded one (measured: 0.2 to 0.5 m,
#: once 1.4 m; the difference comes from where, between two planner cycles, the robot is when
#: the activity reaches it and when Door L closes: the processes' timing is not replayed).
REPRODUCE_TOLERANCE = 1.5
INPUTS = ('map', 'obstacles', 'goal_pose', 'initialpose')


def run_scenario(name: str, *, timeout: float, bag=None):
    """Run scenario ``name`` with all nodes; return (summary, driver output, node outputs)."""
    path = SCENARIOS / f'{name}.yaml'
    spec = overrides(load_scenario(path))
    processes = {}
    if bag is not None:
        processes['record'] = start('record', '-o', bag)
    processes.update(start_stack(spec))
    driver = start('scenario', path, *(['--ros-args', '-p', f'timeout:={timeout:.1f}']))
    try:
        driver_code, driver_output = driver.wait(timeout=timeout + 30.0), driver.stdout.read()
    finally:
        if driver.poll() is None:
            driver_code, driver_output = stop(driver)
        outputs = stop_all(processes)
    print(driver_output)
    return summary_of(driver_output), driver_code, outputs


def recorded_odom(bag) -> list:
    """Return the (x, y) of every odometry message in ``bag``."""
    reader = common.open_bag(bag)
    try:
        store = common.typestore()
        odom = [c for c in reader.connections if c.topic == '/odom']
        points = []
        for connection, _, data in common.read_messages(reader, odom):
            msg = store.deserialize_cdr(data, connection.msgtype)
            points.append((msg.pose.pose.position.x, msg.pose.pose.position.y))
        return points
    finally:
        reader.close()


@pytest.fixture(scope='module')
def ros():
    rclpy.init()
    yield
    rclpy.try_shutdown()


@pytest.fixture(scope='module')
def house_run(tmp_path_factory):
    """Run (and record) the house where Door L closes, once for the tests of this module."""
    bag = tmp_path_factory.mktemp('house') / 'house_door_closes'
    began = time.monotonic()
    summary, code, outputs = run_scenario('house_door_closes', timeout=150.0, bag=bag)
    print(f'house run with recording: {time.monotonic() - began:.1f} s wall time')
    return {'summary': summary, 'code': code, 'outputs': outputs, 'bag': bag}


def test_study41_v_obstacles_published_mid_run():
    began = time.monotonic()
    summary, code, outputs = run_scenario('study41_v', timeout=90.0)
    print(f'study41_v: {time.monotonic() - began:.1f} s wall time')
    assert summary is not None, outputs
    assert summary['reached'] and not summary['collided'], summary
    assert code == 0
    assert len(summary['events_fired']) == 1, 'the V was never placed'
    x, y = summary['events_fired'][0]['at']
    trigger = load_scenario(SCENARIOS / 'study41_v.yaml').events[0].when
    assert math.hypot(x - trigger.near[0], y - trigger.near[1]) <= trigger.within + 0.05
    assert re.search(r'obstacles: [1-9][0-9]* occupied cells', outputs['planner'][1])


def test_house_door_closes(house_run):
    summary = house_run['summary']
    assert summary is not None, house_run['outputs']
    assert summary['reached'] and not summary['collided'], summary
    assert house_run['code'] == 0
    assert len(summary['events_fired']) == 1, 'Door L never closed'
    assert summary['layers_unacknowledged'] == 0  # every node had every layer (issue 13)
    # Door L closed in front of the robot: it went round through the lower rooms
    assert summary['path_length'] > 150.0
    assert house_run['outputs']['record'][0] == 0, 'the recorder did not close the bag'


def test_reproduce_house_run_from_its_bag_inputs(house_run, ros):
    """Replay only the inputs into fresh nodes: same goal, no collision, nearly the same path."""
    bag = house_run['bag']
    recorded = recorded_odom(bag)
    assert len(recorded) > 100
    scenario = load_scenario(SCENARIOS / 'house_door_closes.yaml')
    spec = overrides(scenario)
    probe = Probe('reproduce_probe')
    processes = start_stack(spec)
    assert spin_until(probe.node, lambda: len(probe.odom) > 0, 30.0), 'no odometry'
    replay = start('replay', bag, '--topics', *INPUTS, '--wait-for', 'goal_pose', 'initialpose',
                   '--delay', '1.0', '--hold', 'inf')
    began = time.monotonic()
    try:
        reached = spin_until(probe.node, lambda: probe.state == 'reached', 150.0)
        spin_until(probe.node, lambda: False, 0.5)
    finally:
        replay_code, replay_output = stop(replay)
        outputs = stop_all(processes)
        probe.destroy()
    print(replay_output)
    elapsed = time.monotonic() - began
    assert reached, outputs['planner'][1][-3000:]
    assert not probe.collided
    placed = [(x, y) for t, x, y, _, _ in probe.odom]
    # the reproduced run starts when the replayed initial pose puts the robot at the start
    start_pose = scenario.start
    first = next((i for i, (x, y) in enumerate(placed)
                  if abs(x - start_pose.x) < 0.1 and abs(y - start_pose.y) < 0.1), None)
    assert first is not None, f'the robot was never at the start: first odometry {placed[:3]}'
    placed = placed[first:]
    goal = scenario.goal
    x, y = placed[-1]
    assert ((x - goal.x) ** 2 + (y - goal.y) ** 2) ** 0.5 <= 1.0
    deviation = path_deviation(placed, recorded)
    back = path_deviation(recorded, placed)
    print(f'reproduce: recorded path {path_length(recorded):.2f} m, reproduced '
          f'{path_length(placed):.2f} m; largest distance reproduced -> recorded '
          f'{deviation:.3f} m, recorded -> reproduced {back:.3f} m; {elapsed:.1f} s')
    assert deviation <= REPRODUCE_TOLERANCE
    assert back <= REPRODUCE_TOLERANCE
