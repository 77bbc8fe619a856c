"""
Recorders SIGKILLed at random moments while the system runs, and under the load of make faults.

The three nodes (test_faults.py's stack, ``SPEED`` times the paper's speed) drive the robot
between goals; ``record`` records every topic of the system and the probe's numbered messages
(test_bag_kill.py) and is killed with SIGKILL at a random moment, ``KILLS`` times per storage.
After ``bag-reindex`` each bag must open and hold, decoded without an error, every numbered
message from when the recorder received them up to ``--flush-interval`` before the kill, and
every odometry message of the simulator that the probe received in that time (matched by its
stamp) from the bag's first odometry on. The same under the load of test_load.py (obstacle
layers at 50 Hz, goals at 5 Hz; 60 s at least, until ``KILLS`` kills per storage, the storages
in turn). Each kill prints a ``KILL`` line and
each test a summary.

Marked ``long``: collected only with NEURODYN_NAV_LONG=1 (``make faults``; test/conftest.py).
"""

import threading
import time

from nav_msgs.msg import Odometry
from neurodyn_nav.bag import common
from neurodyn_nav.ros.convert import RELIABLE
import numpy as np
import pytest
import rclpy
from ros_nav import boxes_msg, spin_for
from test_bag_kill import check, FLUSH, kill_once, kill_seed, NoLink
from test_faults import _driving_stack, ros  # noqa: F401 (the fixture)
from test_load import _boxes, DURATION, GOAL_EVERY, OBSTACLE_PERIOD, TARGET_PERIOD, TARGETS
from test_ros_bad_messages import restart_run

# Real processes on a loaded 2-core machine: a test that fails is run again once.
pytestmark = [pytest.mark.long, pytest.mark.flaky(reruns=1, reruns_delay=5)]

KILLS = 20  # per storage, with the system running
GOALS = ((45.0, 15.0), (5.0, 15.0))  # driven in turn


class OdometrySeen:
    """The simulator's odometry as the probe received it: stamp [ns] and monotonic time."""

    def __init__(self, node) -> None:
        self.stamps = []
        self.times = []
        node.create_subscription(Odometry, 'odom', self._on_odom, RELIABLE)

    def _on_odom(self, msg) -> None:
        self.stamps.append(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)
        self.times.append(time.monotonic())

    def missing_in(self, bag, until: float) -> tuple:
        """
        Return (due, missing): odometry received from the bag's first to ``until``.

        ``due``: how many the probe received in that time; ``missing``: how many of them the bag
        lacks (by stamp).
        """
        store = common.typestore()
        reader = common.open_bag(bag)
        try:
            stamps = set()
            for connection, _, data in common.read_messages(reader):
                if connection.topic == '/odom':
                    stamp = store.deserialize_cdr(data, connection.msgtype).header.stamp
                    stamps.add(stamp.sec * 10**9 + stamp.nanosec)
        finally:
            reader.close()
        if not stamps:
            return 0, 0
        first = min(stamps)
        due = [stamp for stamp, seen in zip(self.stamps, self.times)
               if stamp >= first and seen <= until]
        return len(due), len(set(due) - stamps)


def _drive(probe, goals=GOALS):
    """Return a function that waits ``seconds`` spinning the probe, sending goals in turn."""
    state = {'next': 0, 'sent': 0.0}

    def pause(seconds: float) -> None:
        end = time.monotonic() + seconds
        while True:
            now = time.monotonic()
            if now - state['sent'] > 12.0:  # about the time to drive from one to the other
                probe.send_goal(*goals[state['next'] % len(goals)])
                state['next'] += 1
                state['sent'] = now
            if now >= end:
                return
            rclpy.spin_once(probe.node, timeout_sec=min(0.01, end - now))
    return pause


def _keep_alive(stack, probe, geometry, odometry, kills: int) -> bool:
    """
    Give the next kill a running system: new nodes if the simulator's odometry has stopped.

    After some recorders were SIGKILLed, the simulator stopped publishing here (its process
    alive, blocked, no log line): docs/bags.md, "A killed recorder". Counted and printed (the
    return value: new nodes started), not a loss of the recorder.
    """
    spin_for(probe.node, 0.2)
    if odometry.times and time.monotonic() - odometry.times[-1] < 1.0:
        return False
    silent = time.monotonic() - odometry.times[-1] if odometry.times else float('inf')
    print(f'KILL system: no odometry for {silent:.1f} s after {kills} kills: new nodes',
          flush=True)
    stack.restart_all()
    restart_run(probe, geometry)
    return True


def _kill_and_count(probe, odometry, tmp_path, storage, after, index, pause) -> tuple:
    """
    Kill one recorder (:func:`test_bag_kill.kill_once`); return (kill, odometry due, missing).

    A recorder whose link with the probe never came up (after many kills, Fast DDS's links on
    this machine sometimes do not: docs/bags.md) received nothing, so nothing of it is due: it
    gives ``None``, counted and printed.
    """
    try:
        kill = kill_once(probe.node, tmp_path / f'{storage}{index}', storage, after,
                         pause=pause, topics=list(common.DEFAULT_TOPICS))
    except NoLink as error:
        print(f'KILL {storage}: no link: {error}', flush=True)
        return None
    due, missing = odometry.missing_in(tmp_path / f'{storage}{index}', kill.moment - FLUSH)
    print(f'{kill.line()}; odometry: due {due}, missing {missing}', flush=True)
    return kill, due, missing


def _summary(name, kills, no_link: int) -> None:
    print(f'KILL {name}: {no_link} recorders without a link to the probe (nothing due)')
    for storage in ('mcap', 'sqlite3'):
        mine = [k for k in kills if k[0].storage == storage]
        if not mine:
            continue
        tails = [k[0].tail for k in mine if k[0].recorded]
        print(f'KILL {name} {storage}: {len(mine)} kills; numbered due '
              f'{sum(k[0].due - k[0].matched for k in mine)}, missing '
              f'{sum(len(k[0].missing()) for k in mine)}; odometry due '
              f'{sum(k[1] for k in mine)}, missing {sum(k[2] for k in mine)}; lost the last '
              f'{min(tails):.2f} to {max(tails):.2f} s (median {np.median(tails):.2f})',
              flush=True)


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_kills_with_the_system_running(tmp_path, ros, storage):  # noqa: F811
    probe, geometry = ros
    odometry = OdometrySeen(probe.node)
    stack = _driving_stack(tmp_path, probe, geometry)
    seed = kill_seed()
    rng = np.random.default_rng(seed)
    pause = _drive(probe)
    kills = []
    restarts = []  # kills after which the nodes were replaced
    no_link = 0
    try:
        index = 0
        while len(kills) < KILLS and index < 2 * KILLS:  # KILLS that had a link
            if _keep_alive(stack, probe, geometry, odometry, index):
                restarts.append(index)
            after = float(rng.uniform(FLUSH, 3.0 * FLUSH))
            kill = _kill_and_count(probe, odometry, tmp_path, storage, after, index, pause)
            index += 1
            if kill is None:
                no_link += 1
            else:
                kills.append(kill)
        assert all(p.poll() is None for p in stack.processes.values())
    finally:
        stack.stop_all()
    print(f'KILL system {storage}: seed {seed}; new nodes before kills {restarts}')
    _summary('system', kills, no_link)
    assert len(kills) >= KILLS, 'too many recorders without a link'
    for kill, _, missing in kills:
        check(kill)
        assert missing == 0


class _Load(threading.Thread):
    """test_load.py's load from a thread (obstacles 50 Hz, goals 5 Hz), ``duration`` at least."""

    def __init__(self, probe, geometry, duration: float = DURATION) -> None:
        super().__init__(daemon=True)
        self.probe, self.geometry, self.duration = probe, geometry, duration
        self.sent = 0
        self.seconds = 0.0
        self.done = threading.Event()  # set: stop once ``duration`` is over

    def run(self) -> None:
        rng = np.random.default_rng(12)
        began = time.monotonic()
        tick = 0
        goal = TARGETS[0]
        while not self.done.is_set() or time.monotonic() - began < self.duration:
            now = time.monotonic()
            pose = self.probe.pose()
            robot = pose[:2] if pose is not None else (25.0, 15.0)
            if tick % GOAL_EVERY == 0:
                target = TARGETS[int((now - began) // TARGET_PERIOD) % len(TARGETS)]
                goal = tuple(np.asarray(target) + rng.uniform(-1.0, 1.0, size=2))
                self.probe.send_goal(*goal)
            self.probe.obstacles_pub.publish(boxes_msg(self.geometry, _boxes(rng, robot, goal),
                                                       self.probe.node))
            self.sent += 1
            tick += 1
            time.sleep(max(0.0, began + tick * OBSTACLE_PERIOD - time.monotonic()))
        self.seconds = time.monotonic() - began


def test_kills_under_load(tmp_path, ros):  # noqa: F811
    probe, geometry = ros
    odometry = OdometrySeen(probe.node)
    stack = _driving_stack(tmp_path, probe, geometry)
    seed = kill_seed()
    rng = np.random.default_rng(seed)
    load = _Load(probe, geometry)
    kills = []
    restarts = []
    try:
        load.start()
        no_link = 0
        index = 0
        while min(sum(k[0].storage == name for k in kills) for name in ('mcap', 'sqlite3')) \
                < KILLS and index < 4 * KILLS:  # KILLS per storage that had a link
            if _keep_alive(stack, probe, geometry, odometry, index):
                restarts.append(index)
            storage = ('mcap', 'sqlite3')[index % 2]
            after = float(rng.uniform(FLUSH, 3.0 * FLUSH))
            kill = _kill_and_count(probe, odometry, tmp_path, storage, after, index,
                                   lambda seconds: spin_for(probe.node, seconds))
            index += 1
            if kill is None:
                no_link += 1
            elif sum(k[0].storage == storage for k in kills) < KILLS:
                kills.append(kill)
        load.done.set()  # it ends once DURATION is over
        load.join()
        assert all(p.poll() is None for p in stack.processes.values())
    finally:
        load.done.set()
        stack.stop_all()
    print(f'KILL load: seed {seed}; {load.sent} obstacle layers sent in {load.seconds:.0f} s; '
          f'new nodes before kills {restarts}')
    _summary('load', kills, no_link)
    assert len(kills) >= 2 * KILLS, 'too many recorders without a link'
    for kill, _, missing in kills:
        check(kill)
        assert missing == 0
