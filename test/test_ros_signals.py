"""
Ctrl-C while a node is busy with incoming messages: a clean stop, every time.

A signal that raised ``KeyboardInterrupt`` inside rclpy's message conversion came out of
pybind11 as ``RuntimeError: Unable to convert call argument``: the node died with a traceback,
exit code 1 and without the controller's last zero Twist (about 1 stop in 5 under load). The
nodes now only record the request in the handler and leave the spin loop between callbacks
(:mod:`neurodyn_nav.ros.spin`). Each node here is flooded with the messages it converts (long
plans, odometry, velocity commands) and stopped with SIGINT at a random moment, several times.
The recorder, flooded too, closes a complete bag on SIGINT and SIGTERM; the scenario driver,
the replay and the obstacles helper, which share the nodes' ``main()``
(:func:`neurodyn_nav.ros.spin.run_main`), stop on either signal with their exit codes.
"""

import random
import signal
import subprocess
import time

from geometry_msgs.msg import PoseWithCovarianceStamped, Twist
from nav_msgs.msg import Odometry, Path
from neurodyn_nav.bag import common
from neurodyn_nav.ros import convert
from neurodyn_nav.ros.convert import RELIABLE
import numpy as np
import pytest
import rclpy
from ros_nav import overrides, SCENARIOS, spin_for, spin_until, start_node
from ros_util import start
from test_bag_record_replay import replay_messages
from test_bag_report import write_bag

STOPS = 4  # SIGINTs per node


@pytest.fixture(scope='module')
def flood():
    rclpy.init()
    node = rclpy.create_node('signal_probe')
    node.plan_pub = node.create_publisher(Path, 'plan', RELIABLE)
    node.odom_pub = node.create_publisher(Odometry, 'odom', RELIABLE)
    node.cmd_pub = node.create_publisher(Twist, 'cmd_vel', RELIABLE)
    node.initial_pub = node.create_publisher(PoseWithCovarianceStamped, 'initialpose', RELIABLE)
    node.received = []  # (v, w) of every cmd_vel from the node under test
    node.create_subscription(Twist, 'cmd_vel', lambda m: node.received.append(
        (m.linear.x, m.angular.z)), RELIABLE)
    yield node
    node.destroy_node()
    rclpy.try_shutdown()


def _messages(node):
    """Return a long plan along +x, odometry on it, and a forward command."""
    xs = np.linspace(0.0, 40.0, 800)
    poses = np.column_stack([xs, np.full_like(xs, 15.0), np.zeros_like(xs)])
    plan = convert.path_to_msg(poses, frame_id='map', stamp=node.get_clock().now().to_msg())
    odom = Odometry()
    odom.header.frame_id = 'map'
    odom.child_frame_id = 'base_link'
    odom.pose.pose.position.x, odom.pose.pose.position.y = 2.0, 15.0
    odom.pose.pose.orientation.w = 1.0
    cmd = Twist()
    cmd.linear.x = 1.0
    return plan, odom, cmd


def _stop_while_flooding(node, process, seconds, *, commands, ready=lambda: True,
                         signum=signal.SIGINT):
    """Flood; ``seconds`` after ``ready()`` send ``signum``; flood on until the process ends."""
    plan, odom, cmd = _messages(node)
    signalled = None
    start = None
    deadline = time.monotonic() + 20.0
    while process.poll() is None:
        now = time.monotonic()
        if start is None and (ready() or now > deadline):
            start = now
        if signalled is None and start is not None and now - start > seconds:
            process.send_signal(signum)
            signalled = now
        if signalled is not None and now - signalled > 10.0:
            process.kill()
            break
        node.plan_pub.publish(plan)
        for _ in range(5):
            odom.header.stamp = node.get_clock().now().to_msg()
            node.odom_pub.publish(odom)
            if commands:
                node.cmd_pub.publish(cmd)
        rclpy.spin_once(node, timeout_sec=0.002)
    output = process.communicate()[0]
    return process.returncode, output


@pytest.mark.parametrize('name', ['controller', 'planner', 'simulator'])
def test_sigint_under_load_stops_cleanly(flood, name):
    spec = overrides(extra={'robot_simulator': {'start_x': 2.0, 'start_y': 15.0}})
    rng = random.Random(7)
    for attempt in range(STOPS):
        process = start_node(name, spec, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + 20.0
        # a topic only the node under test subscribes to (the probe takes cmd_vel itself):
        # a SIGINT before the node is up would only interrupt Python's imports
        topic, publisher = {'controller': ('plan', flood.plan_pub),
                            'planner': ('odom', flood.odom_pub),
                            'simulator': ('initialpose', flood.initial_pub)}[name]
        while publisher.get_subscription_count() == 0 and time.monotonic() < deadline:
            spin_for(flood, 0.05)
        assert publisher.get_subscription_count() > 0, f'{name} did not subscribe to {topic}'
        flood.received.clear()
        driving = (lambda: any(v != 0.0 for v, _ in flood.received)) if name == 'controller' \
            else (lambda: True)
        code, output = _stop_while_flooding(flood, process, rng.uniform(0.0, 1.0),
                                            commands=name == 'simulator', ready=driving)
        assert code == 0, f'{name}, stop {attempt + 1}: exit code {code}\n{output[-3000:]}'
        assert 'Traceback' not in output, output[-3000:]
        if name == 'controller':
            spin_for(flood, 0.3)
            moving = [v for v, _ in flood.received if v != 0.0]
            assert moving, 'the controller should have driven on the plan before the stop'
            assert flood.received[-1] == (0.0, 0.0), flood.received[-5:]


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM])
def test_record_under_load_closes_its_bag(flood, tmp_path, signum):
    bag = tmp_path / 'flood'
    process = start('record', '-o', bag)
    # the recorder subscribes to the system's topics at once: odometry is recorded from then on
    assert spin_until(flood, lambda: flood.odom_pub.get_subscription_count() > 0, 20.0), \
        'record did not subscribe to odom'
    code, output = _stop_while_flooding(flood, process, 1.0, commands=True, signum=signum)
    print(output[-2000:])
    assert code == 0 and 'Traceback' not in output
    reader = common.open_bag(bag)  # metadata.yaml written, storage readable: a complete bag
    try:
        counts = {c.topic: c.msgcount for c in reader.connections}
        assert sum(1 for _ in common.read_messages(reader)) == reader.message_count
    finally:
        reader.close()
    assert counts['/odom'] > 100 and counts['/plan'] > 10 and counts['/cmd_vel'] > 100, counts


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM])
@pytest.mark.parametrize('name, expected', [('scenario', 130), ('replay', 0), ('obstacles', 0)])
def test_tools_stop_on_a_signal(flood, tmp_path, name, expected, signum):
    """The driver (no simulator: it places the robot forever), a replay and a helper holding."""
    if name == 'scenario':
        args, topic = [SCENARIOS / 'study41_free.yaml'], '/map'
    elif name == 'replay':
        args, topic = [write_bag(tmp_path / 'bag', replay_messages(count=5)), '--hold', 'inf'], \
            '/map'  # not /odom: the probe publishes odometry itself
    else:
        args, topic = ['clear', '--wait', '0.5', '--hold', 'inf'], '/obstacles'
    process = start(name, *args)
    assert spin_until(flood, lambda: flood.count_publishers(topic) > 0, 20.0), \
        f'{name} never published {topic}'
    spin_for(flood, 1.0)
    process.send_signal(signum)
    try:
        output = process.communicate(timeout=10.0)[0]
    except subprocess.TimeoutExpired:
        process.kill()
        output = process.communicate()[0]
    print(output[-2000:])
    assert process.returncode == expected, output[-2000:]
    assert 'Traceback' not in output
