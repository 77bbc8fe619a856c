"""
Faults with the ROS system running (docs/robustness.md, part 3), tested and timed.

Each test starts a fresh stack (one node at a time, :class:`test_ros_bad_messages.Stack`) and a
fresh ROS context for the probe: a SIGKILLed process can leave Fast DDS shared-memory ports that
break later links (docs/ros.md, "The node tests"). The nodes run ``SPEED`` times faster than the
paper (test/ros_nav.py), so their timeouts are the parameter file's divided by ``SPEED``.

Marked ``long``: collected only with NEURODYN_NAV_LONG=1 (``make faults``; test/conftest.py).
Each test prints its measured times (``FAULT ...`` lines; run with ``-s`` to see them).
"""

import math
import signal
import time

from neurodyn_nav.bag import common
from neurodyn_nav.cli.soak import odometry_lost
from neurodyn_nav.core.planner import REACHED
from neurodyn_nav.core.world import load_map
from neurodyn_nav.launcher import wait_for_log
import pytest
import rclpy
from ros_nav import boxes_msg, map_msg, MAPS, Probe, spin_for, spin_until
from test_ros_bad_messages import GOAL, restart_run, Stack, START

# Real processes in real time on a loaded 2-core machine: a miss is run again once.
pytestmark = [pytest.mark.long, pytest.mark.flaky(reruns=1, reruns_delay=2)]

SLACK = 1.0  # [s] allowed beyond a node's timeout on this loaded 2-core machine


class Nodes(Stack):
    """Some of the nodes (all three by default), each logging into a file."""

    def __init__(self, folder, names=('simulator', 'controller', 'planner')) -> None:
        folder.mkdir(parents=True, exist_ok=True)
        self.folder = folder
        self.spec = _spec()  # the bad-messages stack's
        self.processes = {}
        self.logs = {}
        for name in names:
            self.start(name)

    def kill(self, name: str) -> float:
        """SIGKILL node ``name``; return the monotonic time of the kill."""
        process = self.processes.pop(name)
        killed = time.monotonic()
        process.send_signal(signal.SIGKILL)
        process.wait(timeout=10.0)
        self.logs[name].close()
        return killed

    def timeout(self, node: str, name: str) -> float:
        """Return a timeout [s] of the running nodes (the file's, sped up)."""
        return float(self.spec[node][name])


def _spec():
    from ros_nav import overrides
    return overrides(extra={'robot_simulator': {'start_x': START[0], 'start_y': START[1]}})


@pytest.fixture
def ros():
    """Give each test a fresh ROS context and probe (the map, empty obstacles latched)."""
    rclpy.init()
    probe = Probe('fault_probe')
    geometry = load_map(MAPS / 'open_50x30.yaml').geometry
    probe.map_pub.publish(map_msg('open_50x30', probe.node))
    probe.obstacles_pub.publish(boxes_msg(geometry, [], probe.node))
    yield probe, geometry
    probe.destroy()
    rclpy.try_shutdown()


def _driving_stack(folder, probe, geometry) -> Nodes:
    """Start the three nodes and drive the robot towards GOAL (a new stack, at most 3 tries)."""
    for attempt in range(3):
        stack = Nodes(folder / f'stack{attempt}')
        try:
            probe.wait_for_subscribers(probe.goal_pub)
            probe.wait_for_subscribers(probe.initial_pub)
            restart_run(probe, geometry)
            return stack
        except AssertionError as error:
            print(f'fault stack {attempt + 1}: the loop did not close ({error}); a new stack')
            stack.stop_all()
    pytest.fail('three stacks in a row did not close the loop (DDS links missing)')


def _stopped_at(samples, since: float):
    """Return the first time >= ``since`` from which every sample's speed is 0, or None."""
    after = [s for s in samples if s[0] >= since]
    for i, sample in enumerate(after):
        if all(s[4] == 0.0 for s in after[i:]):
            return sample[0]
    return None


def _folder(tmp_path):
    tmp_path.mkdir(parents=True, exist_ok=True)
    return tmp_path


def test_planner_killed_controller_stops_restarted_planner_reaches(tmp_path, ros):
    probe, geometry = ros
    stack = _driving_stack(_folder(tmp_path), probe, geometry)
    try:
        spin_for(probe.node, 0.5)
        killed = stack.kill('planner')
        spin_for(probe.node, 2.0)
        stopped = _stopped_at(probe.odom, killed)
        plan_timeout = stack.timeout('tracking_controller', 'plan_timeout')
        assert stopped is not None, probe.odom[-5:]
        print(f'FAULT planner SIGKILL: robot stopped {stopped - killed:.2f} s after the kill '
              f'(plan_timeout {plan_timeout:.2f} s)')
        assert stopped - killed <= plan_timeout + SLACK
        x0, y0, _ = probe.pose()
        # a new planner: the map is latched, the goal is not (a restarted planner waits for one)
        restarted = time.monotonic()
        stack.start('planner')
        probe.wait_for_subscribers(probe.goal_pub)
        probe.send_goal(*GOAL)
        reached = spin_until(probe.node, lambda: probe.state == REACHED and math.hypot(
            probe.pose()[0] - GOAL[0], probe.pose()[1] - GOAL[1]) < 1.0, 90.0)
        plans = [(t, poses) for t, poses in probe.plans if t > restarted and len(poses)]
        assert plans, 'the restarted planner published no plan'
        first = plans[0][1][0]
        print(f'FAULT planner restarted: first plan {plans[0][0] - restarted:.2f} s after the '
              f'start, begins {math.hypot(first[0] - x0, first[1] - y0):.2f} m from the robot; '
              f'reached {reached}')
        assert math.hypot(first[0] - x0, first[1] - y0) < 1.5  # from the robot's pose
        assert reached, (probe.state, probe.pose())
        assert not probe.collided
    finally:
        stack.stop_all()


def test_simulator_killed_controller_publishes_zero(tmp_path, ros):
    probe, geometry = ros
    stack = _driving_stack(_folder(tmp_path), probe, geometry)
    try:
        spin_for(probe.node, 0.5)
        assert probe.cmd_vel[-1][1] != 0.0
        killed = stack.kill('simulator')
        spin_for(probe.node, 2.0)
        after = [c for c in probe.cmd_vel if c[0] >= killed]
        zero = next((c[0] for c in after if c[1:] == (0.0, 0.0)), None)
        odom_timeout = stack.timeout('tracking_controller', 'odom_timeout')
        assert zero is not None, after[-5:]
        print(f'FAULT simulator SIGKILL: first zero cmd_vel {zero - killed:.2f} s after the '
              f'kill (odom_timeout {odom_timeout:.2f} s); {len(after)} cmd_vel after')
        assert zero - killed <= odom_timeout + SLACK
        assert all(c[1:] == (0.0, 0.0) for c in after if c[0] >= zero)
        assert stack.processes['controller'].poll() is None
        assert stack.processes['planner'].poll() is None
    finally:
        stack.stop_all()


def test_controller_killed_simulator_stops(tmp_path, ros):
    probe, geometry = ros
    stack = _driving_stack(_folder(tmp_path), probe, geometry)
    try:
        spin_for(probe.node, 0.5)
        killed = stack.kill('controller')  # no last zero Twist
        spin_for(probe.node, 2.0)
        stopped = _stopped_at(probe.odom, killed)
        timeout = stack.timeout('robot_simulator', 'cmd_vel_timeout')
        assert stopped is not None, probe.odom[-5:]
        x0, y0 = probe.odom[-1][1:3]
        spin_for(probe.node, 0.5)
        print(f'FAULT controller SIGKILL: robot stopped {stopped - killed:.2f} s after the kill '
              f'(cmd_vel_timeout {timeout:.2f} s)')
        assert stopped - killed <= timeout + SLACK
        assert math.hypot(probe.odom[-1][1] - x0, probe.odom[-1][2] - y0) == 0.0
        assert not probe.collided
    finally:
        stack.stop_all()


def _record(stack, bag, storage):
    """Start the recorder into ``bag`` and wait until it logs (records)."""
    path = stack.folder / f'record_{storage}.log'
    log = open(path, 'w')
    from ros_util import start
    process = start('record', '-o', bag, '--storage', storage, stdout=log)
    process.log = log
    wait_for_log(path, process)
    return process


def _readable(bag) -> tuple:
    """
    Return (messages, odometry rows, error) of ``bag`` (the folder or its file).

    An odometry row: ``(receive time [s], x [m], y [m], |v| [m/s])``.
    """
    target = bag
    if not (bag / 'metadata.yaml').is_file():
        files = sorted(bag.glob('*.mcap')) + sorted(bag.glob('*.db3'))
        if not files:
            return 0, [], 'no storage file'
        target = files[0]
    total, odom = 0, []
    store = common.typestore()
    try:
        reader = common.open_bag(target)
        try:
            for connection, stamp, data in common.read_messages(reader):
                total += 1
                if connection.topic.endswith('odom'):
                    msg = store.deserialize_cdr(data, connection.msgtype)
                    p = msg.pose.pose.position
                    odom.append((stamp / 1e9, p.x, p.y, abs(msg.twist.twist.linear.x)))
        finally:
            reader.close()
    except common.BagError as error:  # the clear error of a bag that cannot be read
        return total, odom, str(error)
    return total, odom, None


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
@pytest.mark.parametrize('sig', [signal.SIGKILL, signal.SIGINT, signal.SIGTERM],
                         ids=['SIGKILL', 'SIGINT', 'SIGTERM'])
def test_recorder_signal(tmp_path, ros, sig, storage):
    """SIGINT / SIGTERM: the bag is complete; SIGKILL: after bag-reindex, all but the last 1 s."""
    probe, geometry = ros
    stack = _driving_stack(_folder(tmp_path), probe, geometry)
    bag = tmp_path / 'bag'
    try:
        recorder = _record(stack, bag, storage)
        # the recorder subscribes after its first log line: count from its odometry subscription
        assert spin_until(probe.node, lambda: probe.node.count_subscribers('/odom') >= 4, 20.0)
        spin_for(probe.node, 0.5)
        first = len(probe.odom)
        spin_for(probe.node, 3.0)
        signalled = time.time()
        recorder.send_signal(sig)
        received = len(probe.odom) - first  # the probe's odometry over the same 3 s
        recorder.wait(timeout=20.0)
        recorder.log.close()
        total, odom, error = _readable(bag)
        lost = odometry_lost(odom, 100.0)  # the simulator's rate [Hz]
        gaps = max((b[0] - a[0] for a, b in zip(odom, odom[1:])), default=float('nan'))
        tail = signalled - odom[-1][0] if odom else float('nan')
        print(f'FAULT recorder {sig.name} ({storage}): exit {recorder.returncode}; '
              f'metadata.yaml {(bag / "metadata.yaml").is_file()}; readable {total} messages, '
              f'{len(odom)} odometry (the probe received {received} in the last 3 s), {lost} of '
              f'them missing, largest gap {gaps:.3f} s, last {tail:.3f} s before the signal; '
              f'error: {error}')
        if sig == signal.SIGKILL:
            # the recorder made its messages durable as it went (docs/bags.md, "A killed
            # recorder"): bag-reindex makes the bag whole, with the odometry up to the kill
            from neurodyn_nav.bag.reindex import reindex
            reindex(bag)
            total, odom, error = _readable(bag)
            assert error is None and (bag / 'metadata.yaml').is_file()
            assert odom and signalled - odom[-1][0] <= 1.5, 'more than one interval lost'
            return
        assert recorder.returncode == 0
        assert (bag / 'metadata.yaml').is_file()
        assert error is None
        # complete: no odometry missing from its first message to the signal (a late timer
        # tick of the simulator on the loaded machine is a gap in time, not a lost message; the
        # recorder's subscriptions start up to a second after its first log line)
        assert len(odom) >= 0.5 * received, (len(odom), received)
        assert lost == 0
        span = odom[-1][0] - odom[0][0]
        assert len(odom) >= 0.8 * 100.0 * span  # no hole while at rest either (100 Hz)
        assert tail < 0.2  # [s] up to the signal
    finally:
        stack.stop_all()


def _odom_source(probe, pose, *, back: float = 0.0):
    """Publish one odometry message at ``pose`` (stamped ``back`` [s] in the past)."""
    from neurodyn_nav.ros import convert
    stamp = probe.node.get_clock().now()
    if back:
        stamp = stamp - rclpy.duration.Duration(seconds=back)
    probe.odom_pub.publish(convert.odom_to_msg(
        *pose, 0.0, 0.0, frame_id='map', child_frame_id='base_link', stamp=stamp.to_msg()))


class _Robot:
    """The probe plays the simulator: a unicycle driven by the latest cmd_vel, 50 Hz."""

    def __init__(self, probe, pose) -> None:
        self.probe = probe
        self.pose = list(pose)

    def feed(self, seconds: float, **kwargs) -> None:
        """Publish odometry for ``seconds``, moving by the latest cmd_vel, spinning the probe."""
        end = time.monotonic() + seconds
        last = time.monotonic()
        while time.monotonic() < end:
            now = time.monotonic()
            if self.probe.cmd_vel:
                _, v, w = self.probe.cmd_vel[-1]
                dt = now - last
                self.pose[0] += v * dt * math.cos(self.pose[2])
                self.pose[1] += v * dt * math.sin(self.pose[2])
                self.pose[2] += w * dt
            last = now
            _odom_source(self.probe, self.pose, **kwargs)
            spin_for(self.probe.node, 0.02)


def test_odometry_stalls_jumps_goes_back_in_time(tmp_path, ros):
    """The probe plays the simulator: odometry that stalls, jumps 5 m, goes back in time."""
    probe, geometry = ros
    stack = Nodes(_folder(tmp_path), names=('controller', 'planner'))
    try:
        probe.wait_for_subscribers(probe.goal_pub)
        probe.wait_for_subscribers(probe.odom_pub, count=3)  # controller, planner, probe
        robot = _Robot(probe, (START[0], START[1], 0.0))
        robot.feed(0.5)
        probe.send_goal(*GOAL)
        end = time.monotonic() + 20.0
        while time.monotonic() < end and not (probe.cmd_vel and probe.cmd_vel[-1][1] > 0.0):
            robot.feed(0.1)
        assert probe.cmd_vel and probe.cmd_vel[-1][1] > 0.0, 'the controller never drove'
        odom_timeout = stack.timeout('tracking_controller', 'odom_timeout')

        # stall: no odometry for 1.5 s
        stalled = time.monotonic()
        spin_for(probe.node, 1.5)
        after = [c for c in probe.cmd_vel if c[0] >= stalled]
        zero = next((c[0] for c in after if c[1:] == (0.0, 0.0)), None)
        plans = [(t, len(p)) for t, p in probe.plans if t >= stalled]
        empty = next((t for t, n in plans if n == 0), None)
        print(f'FAULT odometry stalls: controller zero after '
              f'{None if zero is None else round(zero - stalled, 2)} s (odom_timeout '
              f'{odom_timeout:.2f} s); planner empty plan after '
              f'{None if empty is None else round(empty - stalled, 2)} s; state {probe.state}')
        assert zero is not None and zero - stalled <= odom_timeout + SLACK
        assert empty is not None
        resumed = time.monotonic()
        robot.feed(1.0)
        assert any(c[1] > 0.0 for c in probe.cmd_vel if c[0] >= resumed), 'no resume'

        # jump 5 m ahead (along the route): both take the new pose
        robot.pose[0] += 5.0
        jump = tuple(robot.pose)
        jumped = time.monotonic()
        robot.feed(1.0)
        plans = [(t, p) for t, p in probe.plans if t >= jumped and len(p)]
        assert plans, 'no plan after the jump'
        first = next((t - jumped, p[0]) for t, p in plans
                     if math.hypot(p[0][0] - jump[0], p[0][1] - jump[1]) < 1.5)
        moving = [c for c in probe.cmd_vel if c[0] >= jumped + first[0]]
        print(f'FAULT odometry jumps 5 m: plan from the new pose after {first[0]:.2f} s; '
              f'controller after it: {sum(c[1] > 0 for c in moving)} of {len(moving)} cmd_vel '
              f'forward; state {probe.state}')
        assert moving and moving[-1][1] > 0.0  # it drives on from the new pose
        assert stack.processes['controller'].poll() is None

        # back in time: stamped 2 s before the present (the nodes go by receive time)
        back = time.monotonic()
        robot.feed(1.0, back=2.0)
        after = [c for c in probe.cmd_vel if c[0] >= back + 0.5]
        print(f'FAULT odometry stamped 2 s in the past: {sum(c[1] > 0 for c in after)} of '
              f'{len(after)} cmd_vel forward; state {probe.state}')
        assert after and after[-1][1] > 0.0
        assert all(p.poll() is None for p in stack.processes.values())
        for name in ('controller', 'planner'):
            assert 'Traceback' not in stack.log(name)
    finally:
        stack.stop_all()
