"""
Load (docs/robustness.md, part 4): 60 s of obstacle layers at 50 Hz and goals at 5 Hz.

Planner, controller and simulator run as processes (the stack of test_faults.py, ``SPEED``
times the paper's speed) on the open 50 m x 30 m map. The probe publishes a new obstacles layer
every 20 ms (three random boxes of 1 to 3 m, none within ``CLEAR`` of the robot or of the goal)
and a new goal every 200 ms (within 1 m of a corner target that changes every 5 s). Measured per
10 s window: the planner's cycles (one plan per cycle), the age of the plans when they arrive
(a backlog would make it grow), the inputs published, and each node's resident memory
(/proc/PID/status). Asserted: no collision, a plan in at least 25 % of the planner's 50 ms
cycles of every window (it never stalls; its rate itself depends on the shared machine and is
printed, not asserted), a median plan age in the last window at most 100 ms above the first's,
and resident memory growth below ``RSS_GROWTH`` after the first window.

Marked ``long``: collected only with NEURODYN_NAV_LONG=1 (``make faults``; test/conftest.py).
"""

import math
import pathlib
import time

import numpy as np
import pytest
import rclpy
from ros_nav import boxes_msg, spin_for
from test_faults import _driving_stack, ros  # noqa: F401 (the fixture)

# Real processes in real time on a loaded 2-core machine: a miss is run again once.
pytestmark = [pytest.mark.long, pytest.mark.flaky(reruns=1, reruns_delay=2)]

DURATION = 60.0        # [s]
OBSTACLE_PERIOD = 0.02  # [s] 50 Hz
GOAL_EVERY = 10        # obstacle periods per goal: 5 Hz
TARGET_PERIOD = 5.0    # [s] the corner target changes this often
WINDOW = 10.0          # [s]
CYCLE = 0.05           # [s] the planner's update_rate, 20 Hz
CLEAR = 5.0            # [m] no box this close to the robot or to the goal
RSS_GROWTH = 20.0      # [MB] largest growth of resident memory after the first window
TARGETS = ((42.0, 22.0), (8.0, 22.0), (42.0, 8.0), (8.0, 8.0))


def _rss_mb(pid: int) -> float:
    for line in pathlib.Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1]) / 1024.0
    return float('nan')


def _boxes(rng, robot, goal):
    boxes = []
    while len(boxes) < 3:
        w, h = rng.uniform(1.0, 3.0, size=2)
        x0, y0 = rng.uniform(0.0, 50.0 - w), rng.uniform(0.0, 30.0 - h)
        centre = (x0 + w / 2, y0 + h / 2)
        if min(math.dist(centre, robot), math.dist(centre, goal)) < CLEAR + 1.5:
            continue
        boxes.append((x0, y0, x0 + w, y0 + h))
    return boxes


def test_obstacles_50hz_goals_5hz_for_60s(tmp_path, ros):  # noqa: F811
    probe, geometry = ros
    stack = _driving_stack(tmp_path, probe, geometry)
    rng = np.random.default_rng(12)
    plan_ages = []  # (receive time, age [s])
    node = probe.node

    def on_plan(msg):
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        plan_ages.append((time.monotonic(), time.time() - stamp))

    from nav_msgs.msg import Path
    from neurodyn_nav.ros.convert import RELIABLE
    node.create_subscription(Path, 'plan', on_plan, RELIABLE)
    pids = {name: p.pid for name, p in stack.processes.items()}
    rss = []  # (t, {name: MB})
    sent = {'obstacles': [], 'goals': []}
    try:
        began = time.monotonic()
        tick = 0
        goal = TARGETS[0]
        while time.monotonic() - began < DURATION:
            now = time.monotonic()
            robot = probe.pose()[:2]
            if tick % GOAL_EVERY == 0:
                target = TARGETS[int((now - began) // TARGET_PERIOD) % len(TARGETS)]
                goal = tuple(np.asarray(target) + rng.uniform(-1.0, 1.0, size=2))
                probe.send_goal(*goal)
                sent['goals'].append(now)
            probe.obstacles_pub.publish(boxes_msg(geometry, _boxes(rng, robot, goal), node))
            sent['obstacles'].append(now)
            if tick % 50 == 0:
                rss.append((now, {name: _rss_mb(pid) for name, pid in pids.items()}))
            tick += 1
            next_tick = began + tick * OBSTACLE_PERIOD
            while time.monotonic() < next_tick:
                rclpy.spin_once(node, timeout_sec=max(0.0, next_tick - time.monotonic()))
        spin_for(node, 0.5)
        rss.append((time.monotonic(), {name: _rss_mb(pid) for name, pid in pids.items()}))
        assert all(p.poll() is None for p in stack.processes.values())
    finally:
        stack.stop_all()

    rows = []
    for k in range(int(DURATION // WINDOW)):
        lo, hi = began + k * WINDOW, began + (k + 1) * WINDOW
        cycles = sum(lo <= t < hi for t, _ in plan_ages)
        slots = {int((t - lo) // CYCLE) for t, _ in plan_ages if lo <= t < hi}
        ages = [a for t, a in plan_ages if lo <= t < hi]
        memory = [m for t, m in rss if lo <= t < hi]
        rows.append({
            'window': k, 'plan_hz': cycles / WINDOW, 'slots': len(slots) / (WINDOW / CYCLE),
            'age_median_ms': 1e3 * float(np.median(ages)) if ages else float('nan'),
            'age_p95_ms': 1e3 * float(np.percentile(ages, 95)) if ages else float('nan'),
            'obstacles_hz': sum(lo <= t < hi for t in sent['obstacles']) / WINDOW,
            'goals_hz': sum(lo <= t < hi for t in sent['goals']) / WINDOW,
            'rss_mb': memory[-1] if memory else {}})
    growth = {name: rss[-1][1][name] - rows[0]['rss_mb'][name] for name in pids}
    distance = sum(math.dist(a[1:3], b[1:3]) for a, b in zip(probe.odom, probe.odom[1:]))
    for row in rows:
        print(f"LOAD window {row['window']}: plan {row['plan_hz']:.1f} Hz, "
              f"{100 * row['slots']:.0f} % of the 50 ms cycles with a plan, plan age median "
              f"{row['age_median_ms']:.0f} ms p95 {row['age_p95_ms']:.0f} ms; sent obstacles "
              f"{row['obstacles_hz']:.1f} Hz, goals {row['goals_hz']:.1f} Hz; RSS " +
              ', '.join(f'{n} {m:.1f}' for n, m in row['rss_mb'].items()) + ' MB')
    print('LOAD RSS growth after the first window: ' +
          ', '.join(f'{n} {g:+.1f} MB' for n, g in growth.items()) +
          f'; driven {distance:.1f} m; collided {probe.collided}')
    assert not probe.collided
    assert distance > 20.0  # it drove (towards goals that kept changing)
    # the planner never stalls, and its plans do not arrive later and later (no backlog); its
    # rate itself is the machine's (2 shared cores): printed, never asserted
    assert all(row['slots'] >= 0.25 for row in rows), rows
    assert rows[-1]['age_median_ms'] <= rows[0]['age_median_ms'] + 100.0, rows
    assert all(g < RSS_GROWTH for g in growth.values()), growth
