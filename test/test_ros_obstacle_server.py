"""
The obstacle layer's long-lived owner: helper runs as the README shows them, none lost.

Planner and simulator as processes, the obstacle server serving the open 50 x 30 map. Each
``obstacles add`` (10 in ``make test``, 50 in ``make faults``) is its own process with no
extra flag; after each, both nodes report (on ``obstacles_held``) the digest of the whole
accumulated layer, computed here independently. A simulator restarted between two changes gets
the layer from the server, and holds the next.
"""

import re

from diagnostic_msgs.msg import KeyValue
from neurodyn_nav.core.world import load_map
from neurodyn_nav.ros import convert
from neurodyn_nav.ros.obstacles import ObstacleLayer
import pytest
import rclpy
from ros_nav import MAPS, overrides, spin_until, start_node
from ros_util import start, stop

NODES = ('/neural_field_planner', '/robot_simulator')


@pytest.fixture(scope='module')
def system():
    rclpy.init()
    spec = overrides(extra={'robot_simulator': {'start_x': 5.0, 'start_y': 15.0}})
    processes = {'server': start('obstacle_server', '--ros-args', '-p',
                                 f'map_file:={MAPS / "open_50x30.yaml"}'),
                 'planner': start_node('planner', spec),
                 'simulator': start_node('simulator', spec)}
    node = rclpy.create_node('held_probe')
    held = {}
    node.create_subscription(KeyValue, convert.HELD_TOPIC,
                             lambda msg: held.__setitem__(msg.key, msg.value),
                             convert.HELD_QOS)
    geometry = load_map(MAPS / 'open_50x30.yaml').geometry
    empty = convert.layer_digest(ObstacleLayer(geometry).data(), geometry)
    # both nodes hold the server's empty layer (transient-local, however late they matched)
    assert spin_until(node, lambda: all(held.get(n) == empty for n in NODES), 60.0), held
    yield node, held, geometry, processes, spec
    for name in reversed(list(processes)):
        code, output = stop(processes[name])
        print(f'--- {name} (exit {code})\n{output[-2000:]}')
    node.destroy_node()
    rclpy.try_shutdown()


def helper(node, *args, timeout=60.0):
    """Run ``obstacles ARGS`` as the README shows it; return (exit code, output)."""
    process = start('obstacles', *args)
    assert spin_until(node, lambda: process.poll() is not None, timeout), 'obstacles hangs'
    return process.returncode, process.stdout.read()


def box(i):
    x, y = 10.0 + (i % 10) * 3.5, 2.0 + (i // 10) * 5.0
    return (x, y, x + 2.0, y + 2.0)


@pytest.mark.parametrize('runs', [10, pytest.param(50, marks=pytest.mark.long)])
def test_helper_runs_each_held_by_both_nodes(system, runs):
    node, held, geometry, processes, spec = system
    code, output = helper(node, 'clear')
    assert code == 0, output
    expected = ObstacleLayer(geometry)
    digest = convert.layer_digest(expected.data(), geometry)
    failures = []
    for i in range(runs):
        if i == runs // 2:  # a node restarted between two changes
            stop(processes['simulator'])
            processes['simulator'] = start_node('simulator', spec)
            assert spin_until(node, lambda: held.get(NODES[1]) == digest, 60.0), \
                'the restarted simulator did not get the layer from the server'
        expected.add(box(i))
        digest = convert.layer_digest(expected.data(), geometry)
        code, output = helper(node, 'add', *(f'{v:g}' for v in box(i)))
        printed = re.search(r'layer ([0-9a-f]+)', output)
        if code != 0 or printed is None or printed.group(1) != digest:
            failures.append((i, code, output))
            continue
        # the helper exits once both report it: their reports are here too
        if not spin_until(node, lambda: all(held.get(n) == digest for n in NODES), 5.0):
            failures.append((i, 'not held', dict(held)))
    print(f'{runs} helper runs: {runs - len(failures)} held by both nodes')
    assert not failures, failures[:3]
    assert expected.occupied == runs * 9  # a 2 x 2 m box from cell edge to edge: 3 x 3 cells


def test_remove_and_clear_accumulate_on_the_held_layer(system):
    node, held, geometry, processes, spec = system
    for args in (('clear',), ('add', *(f'{v:g}' for v in box(0))),
                 ('add', *(f'{v:g}' for v in box(1)))):
        code, output = helper(node, *args)
        assert code == 0, output
    code, output = helper(node, 'remove', *(f'{v:g}' for v in box(0)))
    found = re.search(r'holds (\d+) occupied', output)
    assert code == 0 and found, output
    assert int(found.group(1)) == 9  # box 1's
    code, output = helper(node, 'clear')
    assert code == 0 and 'holds 0 occupied' in output, output
    empty = convert.layer_digest(ObstacleLayer(geometry).data(), geometry)
    assert all(held.get(n) == empty for n in NODES)


def test_a_plain_grid_becomes_the_held_layer(system):
    """A direct publisher of obstacles keeps working; the server publishes its layer on."""
    from nav_msgs.msg import OccupancyGrid
    from neurodyn_nav.ros.convert import LATCHED
    node, held, geometry, processes, spec = system
    publisher = node.create_publisher(OccupancyGrid, 'obstacles', LATCHED)
    layer = ObstacleLayer(geometry)
    layer.add((30.0, 20.0, 32.0, 22.0))
    msg = layer.to_msg(frame_id='map', stamp=node.get_clock().now().to_msg())
    msg.header.stamp.sec = msg.header.stamp.nanosec = 0  # unstamped, as `ros2 topic pub`
    digest = convert.layer_digest(layer.data(), geometry)
    owned = []  # the server publishes it on, stamped: it holds it
    node.create_subscription(OccupancyGrid, 'obstacles', lambda m: owned.append(
        m.header.stamp.sec > 0 and convert.layer_digest(*convert.grid_from_msg(m)) == digest),
        LATCHED)
    publisher.publish(msg)
    assert spin_until(node, lambda: all(held.get(n) == digest for n in NODES), 10.0), held
    assert spin_until(node, lambda: any(owned), 10.0), 'the server did not take the grid'
    node.destroy_publisher(publisher)
    code, output = helper(node, 'add', '40', '20', '42', '22')  # builds on the plain grid
    assert code == 0 and 'holds 18 occupied' in output, output


def test_a_request_not_answered_is_sent_again():
    """A reply lost (here: delayed past RESEND) is made up for by the request sent again."""
    import threading
    import time

    from nav_msgs.srv import LoadMap
    from neurodyn_nav.ros import obstacles
    from rclpy.callback_groups import ReentrantCallbackGroup
    from rclpy.executors import MultiThreadedExecutor
    own = not rclpy.ok()
    if own:
        rclpy.init()
    server = rclpy.create_node('slow_server')
    calls = []
    slow_done = threading.Event()

    def serve(request, response):
        calls.append(request.map_url)
        if len(calls) == 1:
            time.sleep(obstacles.RESEND + 2.0)  # the first reply comes too late
            slow_done.set()
        response.result = LoadMap.Response.RESULT_SUCCESS
        return response
    server.create_service(LoadMap, 'slow_update', serve, callback_group=ReentrantCallbackGroup())
    executor = MultiThreadedExecutor(num_threads=2)
    executor.add_node(server)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    client_node = rclpy.create_node('resending_client')
    try:
        client = client_node.create_client(LoadMap, 'slow_update')
        assert client.wait_for_service(timeout_sec=20.0)
        began = time.monotonic()
        future = obstacles._call(client_node, client, LoadMap.Request(map_url='add 1 2 3 4'),
                                 timeout=20.0)
        took = time.monotonic() - began
        assert future is not None and future.result().result == LoadMap.Response.RESULT_SUCCESS
        assert calls[:2] == ['add 1 2 3 4'] * 2
        assert obstacles.RESEND <= took < obstacles.RESEND + 2.0, took
    finally:
        slow_done.wait(10.0)
        time.sleep(0.5)  # its late reply sent, before the nodes go
        executor.shutdown()
        client_node.destroy_node()
        server.destroy_node()
        if own:
            rclpy.try_shutdown()
