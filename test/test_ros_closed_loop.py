"""
The closed loop as real processes: scenario driver, planner, controller, simulator, recorder.

Study 4.1 with the V-shaped obstacles published mid-run and the house where Door L closes as the
robot approaches it: the robot reaches the goal without a collision. The house run is recorded,
and ``neurodyn-nav reproduce`` replays only its inputs (map, obstacles, goal_pose, initialpose)
into fresh planner, controller and simulator nodes: the same goal is reached without a
collision and the trajectory stays within ``REPRODUCE_TOLERANCE`` of the recorded one.
"""

import json
import math
import re
import subprocess
import time

from neurodyn_nav.bag import compare
from neurodyn_nav.core.scenario import load_scenario
import pytest
from ros_nav import overrides, SCENARIOS, SPEED, start_stack, stop_all, summary_of
from ros_util import executable, start, stop

# Real processes in real time on a 2-core machine: a test that misses a deadline once is run
# again once (pytest-rerunfailures); a second miss fails.
pytestmark = pytest.mark.flaky(reruns=1, reruns_delay=2)

#: [m] largest distance between the recorded and the reproduced trajectories of the house
#: (``reproduce`` sends Door L's closing when the new robot has travelled as far as the recorded
#: one: docs/bags.md; the processes' timing is not replayed). Measured 0.11, 2.0 and 2.0 m: the
#: reproduced robot turns away from the closed door at the same lattice step as the recorded
#: one, or one diagonal step (about 2 m) further on.
REPRODUCE_TOLERANCE = 2.5


def run_scenario(name: str, *, timeout: float, bag=None):
    """Run scenario ``name`` with all nodes; return (summary, driver output, node outputs)."""
    path = SCENARIOS / f'{name}.yaml'
    spec = overrides(load_scenario(path))
    processes = {}
    if bag is not None:
        processes['record'] = start('record', '-o', bag)
    processes.update(start_stack(spec))
    # with a recorder, the driver places the robot only once the recorder has matched (its one
    # initial pose and goal are then in the bag: docs/bags.md)
    wait = ['--wait-for', 'recorder'] if bag is not None else []
    driver = start('scenario', path, *wait, '--ros-args', '-p', f'timeout:={timeout:.1f}')
    try:
        driver_code, driver_output = driver.wait(timeout=timeout + 30.0), driver.stdout.read()
    finally:
        if driver.poll() is None:
            driver_code, driver_output = stop(driver)
        outputs = stop_all(processes)
    print(driver_output)
    return summary_of(driver_output), driver_code, outputs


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
    # Door L closed in front of the robot: it went round through the lower rooms (155-160 m),
    # and did not hunt (a door inflated shut by phantom scan cells now and then: 195-591 m)
    assert 150.0 < summary['path_length'] < 190.0
    assert house_run['outputs']['record'][0] == 0, 'the recorder did not close the bag'
    # forward by default (issue 9): when Door L closes the car turns round and drives forward
    share = compare.read_run(house_run['bag']).reverse_share
    print(f'house over ROS: {100 * share:.1f} % of the distance driven in reverse')
    assert share <= 0.15


def test_reproduce_house_run_from_its_bag_inputs(house_run, tmp_path):
    """``neurodyn-nav reproduce`` on the house bag: same goal, no collision, a close path."""
    out = tmp_path / 'reproduced'
    done = subprocess.run(
        executable('neurodyn-nav') + ['reproduce', str(house_run['bag']), '--speed', str(SPEED),
                                      '--out', str(out), '--json'],
        capture_output=True, text=True, timeout=400)
    print(done.stdout[-4000:], done.stderr[-3000:])
    assert done.returncode == 0
    result = json.loads([line for line in done.stdout.splitlines()
                         if line.startswith('{')][-1])
    for name in ('recorded', 'reproduced'):
        assert result[name]['reached'] and not result[name]['collided'], result[name]
        assert result[name]['goal_distance'] <= 1.0
    assert result['trajectory_distance'] <= REPRODUCE_TOLERANCE
