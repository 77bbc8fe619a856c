"""
Ctrl-C while a node is busy with incoming messages: a clean stop, every time.

A signal that raised ``KeyboardInterrupt`` inside rclpy's message conversion came out of
pybind11 as ``RuntimeError: Unable to convert call argument``: the node died with a traceback,
exit code 1 and without the controller's last zero Twist (about 1 stop in 5 under load). The
nodes now only record the request in the handler and leave the spin loop between callbacks
(:mod:`neurodyn_nav.ros.spin`). Each node here is flooded with the messages it converts (long
plans, odometry, velocity commands) and stopped with SIGINT at a random moment, several times.
"""

import random
import signal
import subprocess
import time

from geometry_msgs.msg import PoseWithCovarianceStamped, Twist
from nav_msgs.msg import Odometry, Path
from neurodyn_nav.ros import convert
from neurodyn_nav.ros.convert import RELIABLE
import numpy as np
import pytest
import rclpy
from ros_nav import overrides, spin_for, start_node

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


def _stop_while_flooding(node, process, seconds, *, commands, ready=lambda: True):
    """Flood; ``seconds`` after ``ready()`` send SIGINT; keep flooding until the process ends."""
    plan, odom, cmd = _messages(node)
    signalled = None
    start = None
    deadline = time.monotonic() + 20.0
    while process.poll() is None:
        now = time.monotonic()
        if start is None and (ready() or now > deadline):
            start = now
        if signalled is None and start is not None and now - start > seconds:
            process.send_signal(signal.SIGINT)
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
