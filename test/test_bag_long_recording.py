"""
A long recording of the running system: file size per minute, the recorder's memory, losses.

The three nodes (test_faults.py's stack, ``SPEED`` times the paper's speed, their full rates)
drive the robot to one corner of the open map after another, a new obstacle box every 5 s;
``record`` records every topic of the system and the probe's numbered messages (``RATE`` Hz,
test_bag_kill.py) for ``NEURODYN_NAV_RECORD_MINUTES`` (default 30) minutes. Every minute the
test prints the storage file's size and the recorder's resident memory (/proc/PID/status
VmRSS). At the end the recorder is killed with SIGKILL, the bag reindexed (timed) and read:
every numbered message from when the recorder received them up to ``--flush-interval`` before
the kill must be in it, and every odometry message the probe received from the bag's first one
on; the odometry must have no hole by travel (soak.odometry_lost) before the last interval; the
recorder's memory must not grow by more than ``RSS_GROWTH`` after the first minute.

Marked ``long``: collected only with NEURODYN_NAV_LONG=1 (``make soak``; test/conftest.py).
``NEURODYN_NAV_RECORD_STORAGE=sqlite3`` records into SQLite 3.
"""

import math
import os
import pathlib
import signal
import time

from neurodyn_nav.bag import common, reindex
import numpy as np
import pytest
import rclpy
from ros_nav import boxes_msg
from ros_util import start
from test_bag_kill import FLUSH, KILLABLE, number_of, Numbers, wait_receiving
from test_bag_kill_long import OdometrySeen
from test_faults import _driving_stack, ros  # noqa: F401 (the fixture)
from test_load import _boxes, _rss_mb, TARGETS

pytestmark = [pytest.mark.long]

MINUTES = float(os.environ.get('NEURODYN_NAV_RECORD_MINUTES', '30'))
STORAGE = os.environ.get('NEURODYN_NAV_RECORD_STORAGE', 'mcap')
RATE = 50.0  # [Hz] the probe's numbered messages
RSS_GROWTH = 20.0  # [MB] largest growth of the recorder's memory after the first minute


def _read(bag, topic: str) -> tuple:
    """Return (numbers of ``topic``, odometry rows (stamp, x, y, |v|), count per topic)."""
    store = common.typestore()
    numbers, odom, counts = [], [], {}
    reader = common.open_bag(bag)
    try:
        for connection, stamp, data in common.read_messages(reader):
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
            if connection.topic == topic:
                numbers.append(number_of(store.deserialize_cdr(data, connection.msgtype)))
            elif connection.topic == '/odom':
                msg = store.deserialize_cdr(data, connection.msgtype)
                p = msg.pose.pose.position
                odom.append((stamp, p.x, p.y, abs(msg.twist.twist.linear.x)))
    finally:
        reader.close()
    return numbers, odom, counts


def test_a_long_recording(tmp_path, ros):  # noqa: F811
    probe, geometry = ros
    node = probe.node
    odometry = OdometrySeen(node)
    stack = _driving_stack(tmp_path, probe, geometry)
    bag = tmp_path / 'long'
    topic = '/long/odom'
    log = (tmp_path / 'record.log').open('w')
    recorder = start('record', '-o', bag, '--storage', STORAGE, '--flush-interval', FLUSH,
                     '--topics', topic, *common.DEFAULT_TOPICS, stdout=log, env=KILLABLE)
    rng = np.random.default_rng(7)
    minutes = []  # (minute, storage file size [B], recorder RSS [MB], probe odometry)
    numbers = None
    try:
        deadline = time.monotonic() + 30.0
        while node.count_subscribers(topic) == 0 and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.01)
        numbers = Numbers(node, topic, rate=RATE)
        matched = numbers.published_by(wait_receiving(
            numbers.publisher, recorder, pathlib.Path(log.name),
            pause=lambda s: rclpy.spin_once(node, timeout_sec=s)))
        began = time.monotonic()
        storage_file = next(bag.glob('*.mcap'), None) or next(bag.glob('*.db3'))
        minutes.append((0, storage_file.stat().st_size, _rss_mb(recorder.pid), 0))
        target = 0
        goal = TARGETS[0]
        next_box = began
        next_goal = began
        while time.monotonic() - began < MINUTES * 60.0:
            now = time.monotonic()
            pose = probe.pose() or (25.0, 15.0, 0.0)
            if now >= next_goal or math.dist(pose[:2], goal) < 1.0:
                target += 1
                goal = TARGETS[target % len(TARGETS)]
                probe.send_goal(*goal)
                next_goal = now + 30.0
            if now >= next_box:
                probe.obstacles_pub.publish(boxes_msg(geometry, _boxes(rng, pose[:2], goal)[:1],
                                                      node))
                next_box = now + 5.0
            if now - began >= 60.0 * (minutes[-1][0] + 1):
                minutes.append((minutes[-1][0] + 1, storage_file.stat().st_size,
                                _rss_mb(recorder.pid), len(odometry.stamps)))
                m, size, rss, _ = minutes[-1]
                print(f'LONG minute {m}: {size / 1e6:.1f} MB (+'
                      f'{(size - minutes[-2][1]) / 1e6:.2f} MB), recorder RSS {rss:.1f} MB',
                      flush=True)
            assert recorder.poll() is None, 'the recorder died'
            rclpy.spin_once(node, timeout_sec=0.01)
        moment = time.monotonic()
        recorder.send_signal(signal.SIGKILL)
        recorder.wait(timeout=20.0)
        assert all(p.poll() is None for p in stack.processes.values())
    finally:
        if recorder.poll() is None:
            recorder.kill()
            recorder.wait()
        log.close()
        if numbers is not None:
            numbers.stop()
        stack.stop_all()
    size = storage_file.stat().st_size
    result = reindex.reindex(bag)
    print('\n'.join(result.lines()))
    recorded, odom, counts = _read(bag, topic)
    due = numbers.published_by(moment - FLUSH)
    missing = sorted(set(range(matched, due)) - set(recorded))
    odom_due, odom_missing = odometry.missing_in(bag, moment - FLUSH)
    tail = moment - numbers.times[recorded[-1]] if recorded else float('nan')
    span = max(1e-9, (odom[-1][0] - odom[0][0]) / 1e9) if len(odom) > 1 else float('nan')
    growth = minutes[-1][2] - minutes[1][2] if len(minutes) > 1 else float('nan')
    rates = [(b[1] - a[1]) / 1e6 for a, b in zip(minutes, minutes[1:])]
    print(f'LONG {STORAGE}: {MINUTES:g} min, {result.messages} messages on {result.topics} '
          f'topics, {size / 1e6:.1f} MB ({np.mean(rates):.2f} MB/min, {min(rates):.2f} to '
          f'{max(rates):.2f}); recorder RSS {minutes[0][2]:.1f} MB at the start, '
          f'{minutes[1][2]:.1f} MB after 1 min, {minutes[-1][2]:.1f} MB at the end '
          f'({growth:+.1f} MB); reindexed in {result.seconds:.1f} s; numbered: due '
          f'{due - matched}, missing {len(missing)}, lost the last {tail:.2f} s at the kill; '
          f'odometry: {len(odom)} in the bag ({len(odom) / span:.1f} Hz), due {odom_due}, missing '
          f'{odom_missing}')
    print('LONG counts: ' + ', '.join(f'{t} {c}' for t, c in sorted(counts.items())))
    assert recorded == sorted(set(recorded))
    assert not missing, missing[:20]
    assert odom_missing == 0
    assert growth < RSS_GROWTH
