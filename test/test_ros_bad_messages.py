"""
Bad messages and lost peers, with planner, controller and simulator as processes.

An OccupancyGrid whose data length does not match its size, a NaN pose (odometry, goal, initial
pose), a goal off the map or inside an obstacle and an unreachable goal are each logged with a
reason, and the nodes keep running on their last good state; where the robot cannot go on, it
stops. The controller stops the robot on stale odometry and with its last command at shutdown;
the simulator stops it on a stale cmd_vel.
"""

import math
import signal
import subprocess
import time

from geometry_msgs.msg import Twist
from nav_msgs.msg import OccupancyGrid
from neurodyn_nav.core.world import load_map
from neurodyn_nav.launcher import wait_for_log
from neurodyn_nav.ros import convert
from neurodyn_nav.ros.convert import RELIABLE
import pytest
import rclpy
from ros_nav import boxes_msg, map_msg, MAPS, overrides, Probe, spin_for, spin_until, start_node

# Real processes in real time on a 2-core machine: a test that misses a deadline once is run
# again once (pytest-rerunfailures); a second miss fails.
pytestmark = pytest.mark.flaky(reruns=1, reruns_delay=2)

START = (5.0, 15.0, 0.0)
GOAL = (45.0, 15.0)


class Stack:
    """The three nodes, each logging into a file the tests read while it runs."""

    def __init__(self, folder) -> None:
        self.folder = folder
        self.spec = overrides(extra={'robot_simulator': {'start_x': START[0],
                                                         'start_y': START[1]}})
        self.processes = {}
        self.logs = {}
        for name in ('simulator', 'controller', 'planner'):
            self.start(name)

    def start(self, name: str, timeout: float = 20.0) -> None:
        """Start node ``name`` and wait for its first log line (its node exists by then)."""
        path = self.folder / f'{name}.log'
        before = path.stat().st_size if path.exists() else 0
        self.logs[name] = open(path, 'a')
        self.processes[name] = start_node(name, self.spec, stdout=self.logs[name])
        # one node at a time: its DDS participant is up before the next one starts
        wait_for_log(path, self.processes[name], since=before, timeout=timeout)

    def log(self, name: str) -> str:
        return (self.folder / f'{name}.log').read_text()

    def stop(self, name: str, sig=signal.SIGINT) -> int:
        process = self.processes.pop(name)
        process.send_signal(sig)
        try:
            process.wait(timeout=10.0)
        except subprocess.TimeoutExpired:  # a hung node, replaced: the tests see the code
            process.kill()
            process.wait()
        self.logs[name].close()
        return process.returncode

    def stop_all(self) -> None:
        for name in list(self.processes):
            self.stop(name)

    def restart_all(self) -> None:
        """Replace every node by a new process (in the same log files)."""
        self.stop_all()
        for name in ('simulator', 'controller', 'planner'):
            self.start(name)


ASIDE = (5.0, 10.0, 0.0)  # a placement away from the simulator's start: proves the link


def placed_at(probe, pose, tries: int = 10) -> bool:
    """Place the robot at ``pose``; return True once the odometry shows it there."""
    # an initial pose sent before a restarted simulator has matched the probe is lost: resend
    for _ in range(tries):
        probe.place(*pose)
        if spin_until(probe.node, lambda: probe.pose() is not None and math.hypot(
                probe.pose()[0] - pose[0], probe.pose()[1] - pose[1]) < 0.05, 1.0):
            return True
    return False


def _loop_closes(probe, geometry) -> bool:
    """
    Return True when every link the tests use works.

    The robot is placed aside first (initialpose to the simulator, odometry back: the simulator
    starts at START, so a loop could close without the placement link), then at START, and the
    controller must drive it towards GOAL (goal to the planner, plan to the controller, cmd_vel
    to the simulator and the probe, planner_status to the probe).
    """
    probe.obstacles_pub.publish(boxes_msg(geometry, [], probe.node))
    if not (placed_at(probe, ASIDE, tries=5) and placed_at(probe, START, tries=5)):
        return False
    probe.send_goal(*GOAL)
    return spin_until(probe.node, lambda: probe.pose() is not None and probe.cmd_vel and
                      probe.pose()[0] > START[0] + 1.0 and probe.state == 'planning', 20.0)


def diagnosis(stack, probe) -> str:
    """Return what the probe and the node processes show: for a failure's message."""
    now = time.monotonic()
    ages = {name: f'{now - records[-1][0]:.1f} s ago' if records else 'never'
            for name, records in (('odom', probe.odom), ('cmd_vel', probe.cmd_vel),
                                  ('planner_status', probe.states))}
    codes = {name: process.poll() for name, process in stack.processes.items()}
    tails = '\n'.join(f'--- {name} (last lines)\n' + '\n'.join(stack.log(name).splitlines()[-6:])
                      for name in stack.logs)
    return f'probe last received {ages}; exit codes {codes}; state {probe.state}\n{tails}'


@pytest.fixture(scope='module')
def system(tmp_path_factory):
    rclpy.init()
    probe = Probe('bad_probe')
    geometry = load_map(MAPS / 'open_50x30.yaml').geometry
    probe.map_pub.publish(map_msg('open_50x30', probe.node))
    probe.obstacles_pub.publish(boxes_msg(geometry, [], probe.node))
    stack = Stack(tmp_path_factory.mktemp('bad'))  # its loop is checked before each test
    yield stack, probe, geometry
    stack.stop_all()
    probe.destroy()
    rclpy.try_shutdown()


def replace_until_the_loop_closes(stack, probe, geometry) -> None:
    """
    Make sure every link of ``stack`` works: else replace its nodes, at most three times.

    The tests are about the nodes, not about discovery: on this machine a DDS link between two
    participants of the loop is, now and then, never established or lost later (docs/ros.md,
    "The node tests"). It is checked before every test, so that a broken link fails neither the
    test nor the tests after it (a module fixture outlives a test and its rerun).
    """
    for attempt in range(4):
        if attempt:
            print(f'bad-messages stack {attempt}: a link of the loop is missing; new nodes\n'
                  f'{diagnosis(stack, probe)}')
            stack.restart_all()
        # planner and simulator on initialpose; a missing match is a missing link: replace
        matched = spin_until(probe.node, lambda: probe.goal_pub.get_subscription_count() >= 1 and
                             probe.initial_pub.get_subscription_count() >= 2, 20.0)
        if matched and _loop_closes(probe, geometry):
            return
    pytest.fail(f'four stacks in a row did not close the loop (DDS links missing)\n'
                f'{diagnosis(stack, probe)}')


@pytest.fixture(autouse=True)
def healthy(system):
    """Before each test: the loop closes (or the nodes are replaced until it does)."""
    stack, probe, geometry = system
    replace_until_the_loop_closes(stack, probe, geometry)


def waits_for(stack, name, text, timeout=5.0, since=0) -> bool:
    deadline = time.monotonic() + timeout
    while text not in stack.log(name)[since:]:
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)
    return True


def moving(probe, seconds=0.5) -> bool:
    """Return True when the robot moves more than 0.5 m within ``seconds`` (from now)."""
    spin_for(probe.node, 0.1)
    x0, y0, _ = probe.pose()
    spin_for(probe.node, seconds)
    x1, y1, _ = probe.pose()
    return math.hypot(x1 - x0, y1 - y0) > 0.5


def restart_run(probe, geometry, goal=GOAL, boxes=()):
    probe.obstacles_pub.publish(boxes_msg(geometry, list(boxes), probe.node))
    assert placed_at(probe, START), 'the simulator did not take the initial pose'
    probe.send_goal(*goal)
    assert spin_until(probe.node, lambda: probe.pose()[0] > START[0] + 1.0, 20.0), probe.state


def test_lost_peers_stop_the_robot(system):
    stack, probe, geometry = system
    restart_run(probe, geometry)
    # a controller stopped with Ctrl-C: its last command is a zero Twist
    assert stack.stop('controller') == 0
    spin_for(probe.node, 1.0)
    assert probe.cmd_vel[-1][1:] == (0.0, 0.0), probe.cmd_vel[-5:]
    # a controller lost without a last command: the simulator stops on the stale cmd_vel. The
    # probe plays that controller and falls silent. (Killing a node with SIGKILL does the same,
    # but Fast DDS 2.14's shared-memory transport can keep a killed process's port half alive,
    # so that later processes of this machine stop exchanging a topic: eProsima/Fast-DDS#5053,
    # #5469, ros2/rmw_fastrtps#812. It broke the simulator's cmd_vel in later runs here.)
    driver = probe.node.create_publisher(Twist, 'cmd_vel', RELIABLE)
    forward = Twist()
    forward.linear.x = 1.0
    began = time.monotonic()
    # 2.5 s at least: the simulator's stale warning is throttled to one per 2 s
    while time.monotonic() < began + 2.5 or (
            probe.odom[-1][4] == 0.0 and time.monotonic() < began + 10.0):
        driver.publish(forward)
        spin_for(probe.node, 0.02)
    assert probe.odom[-1][4] != 0.0, 'the simulator should follow the cmd_vel of the probe'
    since = len(stack.log('simulator'))
    probe.node.destroy_publisher(driver)
    assert waits_for(stack, 'simulator', 'cmd_vel is stale: the robot stops', since=since)
    spin_for(probe.node, 0.5)
    assert not moving(probe)
    assert probe.odom[-1][4] == 0.0
    stack.start('controller')
    assert spin_until(probe.node, lambda: probe.odom[-1][4] != 0.0, 20.0)
    # no odometry any more: the controller stops the robot
    assert spin_until(probe.node, lambda: probe.cmd_vel and probe.cmd_vel[-1][1] != 0.0, 5.0)
    since = len(stack.log('controller'))
    stack.stop('simulator')
    assert waits_for(stack, 'controller', 'odometry is stale: stopping', since=since)
    stopped = time.monotonic()
    assert spin_until(probe.node, lambda: probe.cmd_vel[-1][0] > stopped + 0.2, 5.0)
    assert probe.cmd_vel[-1][1:] == (0.0, 0.0)
    stack.start('simulator')
    count = len(probe.odom)
    assert spin_until(probe.node, lambda: len(probe.odom) > count + 10, 20.0)


def test_grid_with_wrong_data_length_is_ignored(system):
    stack, probe, geometry = system
    restart_run(probe, geometry)
    bad = OccupancyGrid()
    bad.header.frame_id = 'map'
    bad.info.width, bad.info.height, bad.info.resolution = 50, 30, 1.0
    bad.info.origin.orientation.w = 1.0
    bad.data = [0] * 10
    probe.map_pub.publish(bad)
    probe.obstacles_pub.publish(bad)
    reason = 'grid data has 10 cells, but width x height = 50 x 30 = 1500'
    assert waits_for(stack, 'planner', f'ignoring map: {reason}')
    assert waits_for(stack, 'planner', f'ignoring obstacles: {reason}')
    assert waits_for(stack, 'simulator', f'ignoring map: {reason}')
    assert moving(probe), 'the robot should go on with the last good map'
    assert probe.state == 'planning'
    probe.map_pub.publish(map_msg('open_50x30', probe.node))


def test_nan_poses_are_ignored(system):
    stack, probe, geometry = system
    restart_run(probe, geometry)
    nan = float('nan')

    def bad_odom():
        probe.odom_pub.publish(convert.odom_to_msg(
            nan, 15.0, 0.0, 1.0, 0.0, frame_id='map', child_frame_id='base_link',
            stamp=probe.stamp()))

    bad_odom()
    probe.send_goal(nan, 10.0)
    probe.place(nan, 10.0, 0.0)
    assert waits_for(stack, 'planner', 'ignoring odometry: position (nan, 15.0, 0.0) is not '
                     'finite')
    # one sample can meet a busy machine: publish again (the log is throttled to one per 2 s)
    for _ in range(5):
        if waits_for(stack, 'controller', 'ignoring odometry: position (nan', timeout=2.5):
            break
        bad_odom()
    assert waits_for(stack, 'controller', 'ignoring odometry: position (nan', timeout=0.1)
    assert waits_for(stack, 'planner', 'ignoring goal: position (nan, 10.0, 0.0) is not finite')
    assert waits_for(stack, 'simulator', 'ignoring initialpose: position (nan, 10.0, 0.0) is not '
                     'finite; the robot stays where it is')
    assert moving(probe)
    assert spin_until(probe.node, lambda: probe.states[-1][2]['goal'].startswith(
        '45.000 15.000'), 3.0)


def test_goal_off_the_map_or_inside_an_obstacle_is_refused(system):
    """As in Nav2, a refused goal gives the old one up: the robot stops, the status says why."""
    stack, probe, geometry = system
    for goal, why in (((100.0, 100.0), 'goal (100.000, 100.000) is off the map'),
                      ((30.5, 3.5), 'goal (30.500, 3.500) is inside an obstacle')):
        restart_run(probe, geometry, boxes=[[30.0, 2.0, 31.9, 5.9]])
        probe.send_goal(*goal)
        assert waits_for(stack, 'planner', f'goal refused: {why}')
        assert probe.wait_for_state('refused', 5.0), probe.state
        reason = probe.states[-1][2].get('reason', '')
        assert why in reason and 'goal' not in probe.states[-1][2], probe.states[-1]
        assert not moving(probe, 1.0), 'the robot should stop'
        spin_for(probe.node, 1.5)  # it stays refused until the next goal
        assert probe.state == 'refused'


def test_unreachable_goal_stops_the_robot(system):
    stack, probe, geometry = system
    ring = [[36.0, 21.0, 44.9, 21.9], [36.0, 28.0, 44.9, 28.9], [36.0, 21.0, 36.9, 28.9],
            [44.0, 21.0, 44.9, 28.9]]  # walls round the cells 37..43 x 22..27
    # The same planner as the earlier, reachable goals: their activity still lingers (it fades
    # but stays positive in the log domain); the reach of the new goal tells (docs/planner.md).
    probe.obstacles_pub.publish(boxes_msg(geometry, ring, probe.node))
    probe.place(*START)
    probe.send_goal(40.5, 24.5)
    assert probe.wait_for_state('unreachable', 30.0), probe.state
    assert waits_for(stack, 'planner', 'goal unreachable: the activity of the goal has stopped '
                     'spreading without reaching the robot')
    assert not moving(probe, 1.0)
    assert all(v == 0.0 for _, v, _ in probe.cmd_vel[-10:])
    assert not probe.collided
    # stop_hold (1 s) after the stop the controller falls silent, so that teleop can take over
    spin_for(probe.node, 1.0)
    count = len(probe.cmd_vel)
    spin_for(probe.node, 1.0)
    assert len(probe.cmd_vel) == count, probe.cmd_vel[count:count + 5]
    # the same planner goes on: a reachable goal gets the robot moving again
    restart_run(probe, geometry)
    assert probe.state == 'planning'
