"""
The planner's cold start, reaction latency and CPU use at its default rate, on a real process.

One planner process with config/neurodyn_nav.yaml as shipped (20 cycles/s, one network update
per cycle, the spreading slices of decision 20) on the 90 x 90 x 24 house with door L closed;
the test publishes the map, the goal and a stationary robot's odometry, from the upper-left
corner to the upper-right one (the longest route of the house: 132 lattice hops, 166 m). The
cold start is the time from the publication of the goal to the first command pose. CPU use is
read from /proc/<pid>/stat before the goal, while the activity spreads and once it has settled.
Then, ``TRIALS`` times, a one-cell box is put on the command location (``robot_radius`` 0 for
this test, so that the box covers that cell only): the latency is the time from the publication
of the box to the first command pose that differs (the robot would steer elsewhere); the box is
then removed, and the command comes back. The figures are printed (and drawn into
docs/benchmarks.md by ``neurodyn-nav bench``); the bounds asserted here are loose on purpose.
"""

import math
import os
import random
import statistics
import time

from neurodyn_nav.core.world import load_map
from neurodyn_nav.ros import convert
from neurodyn_nav.ros.params import read_params_file
import pytest
import rclpy
from ros_nav import boxes_msg, map_msg, MAPS, PARAMS, Probe, spin_for, spin_until, start_node
from ros_util import stop

# Wall-clock figures of a real process: a measurement (`make bench` prints them), run by
# `make faults`, not by `make test` (issue 25: no wall-clock pass/fail bounds in make test). Real
# processes in real time on a 2-core machine: a test that misses a deadline once is run again once
# (pytest-rerunfailures); a second miss fails.
pytestmark = [pytest.mark.long, pytest.mark.flaky(reruns=1, reruns_delay=2)]

TRIALS = 20  # loose bounds here; `neurodyn-nav bench` measures 50 trials (issue 10)
MAP = 'house_door_closed'
START = (2.5, 87.5, math.pi)
GOAL = (87.5, 87.5)
WINDOW = 3.0  # [s] of each CPU measurement


def cpu_seconds(pid: int) -> float:
    """Return the user + system CPU time [s] of process ``pid``."""
    with open(f'/proc/{pid}/stat') as stream:
        fields = stream.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def cpu_percent(probe, pid: int, seconds: float) -> float:
    """Spin the probe for ``seconds``; return the planner's CPU use over them [% of a core]."""
    before, began = cpu_seconds(pid), time.monotonic()
    spin_for(probe.node, seconds)
    return 100.0 * (cpu_seconds(pid) - before) / (time.monotonic() - began)


@pytest.fixture(scope='module')
def planner():
    rclpy.init()
    process = start_node('planner', {'neural_field_planner': {'robot_radius': 0.0}})
    probe = Probe('latency_probe')
    yield probe, process
    code, output = stop(process)
    probe.destroy()
    rclpy.try_shutdown()
    print(f'--- planner (exit {code})\n{output[-1500:]}')


def test_reaction_latency_and_cpu_at_the_default_rate(planner):
    probe, process = planner
    defaults = read_params_file(PARAMS)['neural_field_planner']
    assert defaults['update_rate'] == 20.0 and defaults['updates_per_cycle'] == 1
    geometry = load_map(MAPS / f'{MAP}.yaml').geometry
    probe.map_pub.publish(map_msg(MAP, probe.node))
    probe.obstacles_pub.publish(boxes_msg(geometry, [], probe.node))

    robot = list(START)

    def publish_odom():
        probe.odom_pub.publish(convert.odom_to_msg(
            *robot, 0.0, 0.0, frame_id='map', child_frame_id='base_link', stamp=probe.stamp()))

    probe.node.create_timer(0.05, publish_odom)
    probe.wait_for_subscribers(probe.goal_pub)
    assert probe.wait_for_state('waiting for goal', 20.0), probe.state
    idle = cpu_percent(probe, process.pid, WINDOW)
    sent = time.monotonic()
    probe.send_goal(*GOAL)
    assert spin_until(probe.node, lambda: probe.commands and probe.commands[-1][0] > sent,
                      30.0), probe.state
    cold_start = probe.commands[-1][0] - sent
    spreading = cpu_percent(probe, process.pid, WINDOW)
    assert probe.wait_for_state('planning', 30.0), probe.state
    spin_for(probe.node, 15.0 - WINDOW)  # 300 updates: more than the house needs to settle
    settled = cpu_percent(probe, process.pid, WINDOW)
    iterations = int(probe.states[-1][2]['iterations'])
    ms_per_update = float(probe.states[-1][2]['ms_per_update'])

    latencies = []
    trials_began = time.monotonic()
    trials_cpu = cpu_seconds(process.pid)
    for _ in range(TRIALS):
        baseline = probe.commands[-1][1:3]
        x, y = baseline
        spin_for(probe.node, random.uniform(0.0, 0.05))  # any phase of the 50 ms cycle
        published = time.monotonic()
        probe.obstacles_pub.publish(boxes_msg(geometry, [[x, y, x, y]], probe.node))
        assert spin_until(probe.node, lambda: probe.commands[-1][0] > published and tuple(
            probe.commands[-1][1:3]) != tuple(baseline), 5.0), 'the command did not change'
        latencies.append(probe.commands[-1][0] - published)
        probe.obstacles_pub.publish(boxes_msg(geometry, [], probe.node))
        spin_for(probe.node, 0.5)  # the landscape recovers
        # The planner may have stepped its present location through heading changes within
        # the robot's cell (lattice motions that end in the same cell): place the robot 3 m
        # away and back, so that the present location is the neuron nearest to it again.
        robot[0] = START[0] + 3.0
        spin_for(probe.node, 0.3)
        robot[0] = START[0]
        cleared = time.monotonic()
        assert spin_until(probe.node, lambda: probe.commands[-1][0] > cleared + 0.1 and tuple(
            probe.commands[-1][1:3]) == tuple(baseline), 10.0), (
            f'the command did not come back: {baseline} -> {probe.commands[-1]}, '
            f'{probe.states[-1]}, trial {len(latencies)}')
    during = 100.0 * (cpu_seconds(process.pid) - trials_cpu) / (time.monotonic() - trials_began)

    ms = sorted(1000.0 * t for t in latencies)
    print(f'cold start (goal published -> first command pose, {MAP}, 132 hops): '
          f'{cold_start:.3f} s')
    print(f'planner CPU at the default rate (20 cycles/s x 1 update, 90 x 90 x 24 house): '
          f'{idle:.1f} % waiting for a goal, {spreading:.1f} % in the {WINDOW:g} s after the '
          f'first command, {settled:.1f} % settled, {during:.1f} % during the latency trials; '
          f'{iterations} updates at {ms_per_update:.2f} ms each')
    print(f'obstacle reaction latency over {TRIALS} trials (box published -> changed command '
          f'pose): median {statistics.median(ms):.1f} ms, 99th percentile '
          f'{ms[min(len(ms) - 1, int(0.99 * len(ms)))]:.1f} ms, worst {ms[-1]:.1f} ms, best '
          f'{ms[0]:.1f} ms')
    assert len(latencies) == TRIALS
    assert statistics.median(ms) < 150.0 and ms[-1] < 500.0
    assert settled < 25.0
