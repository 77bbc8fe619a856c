"""
Every node has every layer (issue 13): obstacle changes in a row, each a separate helper run.

``make test`` runs 10 changes; the 50 of issue 13 are a long test (``make faults``): each run is a
process that starts, discovers the nodes and waits for their acknowledgements, 2.5 s here.

The planner and the simulator run as processes; the test publishes the map. Each change is one
``obstacles`` run with no obstacle server (add, remove or clear of random boxes; ``--subscribers 2
--no-server``; the server is test_ros_obstacle_server.py): it must exit 0
with ``published to 2/2 subscriber(s), all acknowledged``, and afterwards the planner and the
simulator must both hold the layer the helper printed (its fingerprint, logged by both nodes
for every layer they take).
"""

import random
import re
import subprocess
import time

import pytest
import rclpy
from ros_nav import map_msg, overrides, Probe, start_node, stop_all
from ros_util import executable

LAYER = re.compile(r'obstacles: \d+ occupied cells \(layer ([0-9a-f]{8})\)')


def last_layer(path):
    found = LAYER.findall(path.read_text(errors='replace'))
    return found[-1] if found else None


@pytest.fixture()
def nodes(tmp_path):
    rclpy.init()
    probe = Probe('layers_probe')
    spec = overrides()
    logs, processes = {}, {}
    env = {'RCUTILS_LOGGING_BUFFERED_STREAM': '0'}
    for name in ('simulator', 'planner'):
        logs[name] = tmp_path / f'{name}.log'
        processes[name] = start_node(name, spec, stdout=logs[name].open('w'), env=env)
    probe.node.destroy_publisher(probe.obstacles_pub)  # a silent publisher: helpers would wait
    probe.map_pub.publish(map_msg('open_50x30', probe.node))
    yield logs
    stop_all(processes)
    probe.destroy()
    rclpy.try_shutdown()
    for name, path in logs.items():
        print(f'--- {name}\n{path.read_text(errors="replace")[-1500:]}')


@pytest.mark.parametrize('changes', [10, pytest.param(50, marks=pytest.mark.long)])
def test_changes_in_a_row_reach_planner_and_simulator(nodes, changes):
    rng = random.Random(13)
    started = time.monotonic()
    lost = []
    for change in range(changes):
        action = 'clear' if change % 10 == 9 else rng.choice(('add', 'add', 'remove'))
        boxes = []
        if action != 'clear':
            for _ in range(rng.randint(1, 3)):
                x, y = rng.uniform(2, 45), rng.uniform(2, 25)
                boxes += [f'{x:.2f}', f'{y:.2f}', f'{x + rng.uniform(0.5, 4):.2f}',
                          f'{y + rng.uniform(0.5, 4):.2f}']
        done = subprocess.run(executable('obstacles') + [action, *boxes, '--subscribers', '2',
                                                         '--no-server'],
                              capture_output=True, text=True, timeout=60)
        assert done.returncode == 0, (change, done.stdout, done.stderr)
        assert 'published to 2/2 subscriber(s), all acknowledged' in done.stdout, \
            (change, done.stdout, done.stderr)
        digest = re.search(r'layer ([0-9a-f]{8})', done.stdout).group(1)
        # acknowledged means received; the nodes log the layer right after taking it
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline and not all(
                last_layer(path) == digest for path in nodes.values()):
            time.sleep(0.05)
        held = {name: last_layer(path) for name, path in nodes.items()}
        if set(held.values()) != {digest}:
            lost.append((change, action, digest, held))
    print(f'{changes} changes in {time.monotonic() - started:.1f} s, {len(lost)} lost')
    assert not lost, lost
