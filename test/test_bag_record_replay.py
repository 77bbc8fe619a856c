"""
``record`` and ``replay`` as real processes.

The recorder loses nothing on a reliable topic at a high rate and closes a readable bag on SIGINT
and SIGTERM; it never overwrites a bag. It subscribes to the system's topics before they have a
publisher (a one-shot initial pose is in the bag) and subscribes again to match a publisher that
offers less (best effort, volatile). Replay keeps the recorded timing (scaled by ``--rate``)
and QoS (a late transient-local subscriber still gets the map), honours ``--topics``,
``--remap``, ``--start-offset``, ``--until`` and ``--loop``, reads bags as Jazzy's
``ros2 bag record`` writes them (mcap and sqlite3, QoS as YAML list or string), and fails
clearly on a bad bag.
"""

import re
import signal
import subprocess
import time

from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import OccupancyGrid, Odometry
from neurodyn_nav.bag import common
import numpy as np
import pytest
import rclpy
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from ros_nav import spin_for, spin_until
from ros_util import executable, start, stop
from std_msgs.msg import UInt32
from test_bag_report import grid_msg, odom_msg, write_bag
import yaml

LOSS_MESSAGES = 3000  # published on a reliable topic while the recorder runs
LOSS_RATE = 500.0  # Hz
LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
ODOM_PERIOD = 0.05  # s, in the replay bags
ODOM_COUNT = 40


@pytest.fixture(scope='module')
def node():
    rclpy.init()
    test_node = rclpy.create_node('bag_test')
    yield test_node
    test_node.destroy_node()
    rclpy.try_shutdown()


def wait_for_recorder(publisher, process, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while publisher.get_subscription_count() == 0:
        if process.poll() is not None:
            pytest.fail(f'record exited early:\n{process.stdout.read()}')
        if time.monotonic() > deadline:
            pytest.fail('record did not subscribe in time')
        time.sleep(0.02)


def publish_sequence(publisher, count: int, rate: float) -> float:
    """Publish ``UInt32`` 0..count-1 at ``rate`` Hz; return the rate achieved."""
    began = time.monotonic()
    for index in range(count):
        delay = began + index / rate - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        publisher.publish(UInt32(data=index))
    return count / (time.monotonic() - began)


def recorded(bag, topic: str) -> list:
    """Return the decoded messages of ``topic`` in ``bag`` (rosbags, in bag order)."""
    reader = common.open_bag(bag)
    try:
        store = common.typestore()
        return [store.deserialize_cdr(data, connection.msgtype)
                for connection, _, data in common.read_messages(reader)
                if connection.topic == topic]
    finally:
        reader.close()


def bag_topics(bag) -> dict:
    """Return ``{topic: topic_metadata}`` from a bag's metadata.yaml."""
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    return {entry['topic_metadata']['name']: dict(entry['topic_metadata'],
                                                  count=entry['message_count'])
            for entry in info['topics_with_message_count']}


def test_record_loses_nothing_and_closes_on_sigint(node, tmp_path):
    bag = tmp_path / 'loss'
    process = start('record', '-o', bag, '--topics', 'loss_seq', 'loss_map')
    sequence = node.create_publisher(UInt32, 'loss_seq', 10)  # reliable, keep-last 10
    latched = node.create_publisher(OccupancyGrid, 'loss_map', LATCHED)
    latched.publish(OccupancyGrid())  # before the recorder subscribed: it is transient-local
    try:
        wait_for_recorder(sequence, process)
        rate = publish_sequence(sequence, LOSS_MESSAGES, LOSS_RATE)
        assert sequence.wait_for_all_acked(Duration(seconds=10.0))
        code, output = stop(process)
    finally:
        node.destroy_publisher(sequence)
        node.destroy_publisher(latched)
    print(output)
    numbers = [msg.data for msg in recorded(bag, '/loss_seq')]
    print(f'loss test (mcap, SIGINT): published {LOSS_MESSAGES} at {rate:.0f} Hz, '
          f'recorded {len(numbers)}, missing {len(set(range(LOSS_MESSAGES)) - set(numbers))}')
    assert code == 0
    assert numbers == list(range(LOSS_MESSAGES))
    assert re.search(rf'/loss_seq\s+std_msgs/msg/UInt32\s+{LOSS_MESSAGES}\b', output)
    assert len(recorded(bag, '/loss_map')) == 1
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert (info['version'], info['storage_identifier']) == (9, 'mcap')
    topics = bag_topics(bag)
    assert topics['/loss_map']['offered_qos_profiles'][0]['durability'] == 'transient_local'
    assert topics['/loss_seq']['offered_qos_profiles'][0]['reliability'] == 'reliable'
    assert topics['/loss_seq']['type_description_hash'].startswith('RIHS01_')


def test_record_closes_a_readable_bag_on_sigterm(node, tmp_path):
    bag = tmp_path / 'term'
    process = start('record', '-o', bag, '--topics', 'term_seq', '--storage', 'sqlite3')
    sequence = node.create_publisher(UInt32, 'term_seq', 10)
    try:
        wait_for_recorder(sequence, process)
        rate = publish_sequence(sequence, 1000, 1000.0)
        assert sequence.wait_for_all_acked(Duration(seconds=10.0))
        process.send_signal(signal.SIGTERM)
        code = process.wait(timeout=15)
        output = process.stdout.read()
    finally:
        node.destroy_publisher(sequence)
    print(output)
    numbers = [msg.data for msg in recorded(bag, '/term_seq')]
    print(f'loss test (sqlite3, SIGTERM): published 1000 at {rate:.0f} Hz, '
          f'recorded {len(numbers)}')
    assert code == 0
    assert sorted(numbers) == list(range(1000))
    assert (bag / 'term.db3').is_file()
    assert bag_topics(bag)['/term_seq']['count'] == 1000


def test_record_refuses_to_overwrite(tmp_path):
    bag = tmp_path / 'existing'
    bag.mkdir()
    (bag / 'keep.txt').write_text('precious')
    done = subprocess.run(executable('record') + ['-o', str(bag)], capture_output=True,
                          text=True, timeout=60)
    print(done.stdout, done.stderr)
    assert done.returncode == 1
    assert 'already exists' in done.stderr and 'never overwrites' in done.stderr
    assert sorted(path.name for path in bag.iterdir()) == ['keep.txt']


def _wait(predicate, process, what: str, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if process.poll() is not None:
            pytest.fail(f'record exited early:\n{process.stdout.read()}')
        if time.monotonic() > deadline:
            pytest.fail(f'timed out waiting until {what}')
        time.sleep(0.02)


def test_record_keeps_a_one_shot_message_and_adapts_to_offers(node, tmp_path):
    bag = tmp_path / 'oneshot'
    process = start('record', '-o', bag)
    try:
        # subscribed to initialpose while nobody publishes it
        _wait(lambda: node.count_subscribers('/initialpose') > 0, process,
              'record subscribes to /initialpose')
        initial = node.create_publisher(PoseWithCovarianceStamped, 'initialpose', 10)
        _wait(lambda: initial.get_subscription_count() > 0, process, 'the initial pose matches')
        initial.publish(PoseWithCovarianceStamped())  # once, as the scenario driver does
        assert initial.wait_for_all_acked(Duration(seconds=5.0))
        # as `ros2 topic pub` by default: a volatile map; and a best-effort odometry
        volatile_map = node.create_publisher(OccupancyGrid, 'map', QoSProfile(depth=1))
        best_effort = node.create_publisher(
            Odometry, 'odom', QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
        _wait(lambda: volatile_map.get_subscription_count() > 0 and
              best_effort.get_subscription_count() > 0, process,
              'record subscribes again to match the volatile map and the best-effort odom')
        volatile_map.publish(OccupancyGrid())
        assert volatile_map.wait_for_all_acked(Duration(seconds=5.0))
        for _ in range(20):
            best_effort.publish(Odometry())
            time.sleep(0.01)
        time.sleep(0.5)
        code, output = stop(process)
    finally:
        for publisher in list(node.publishers):
            node.destroy_publisher(publisher)
    print(output)
    assert code == 0
    topics = bag_topics(bag)
    assert topics['/initialpose']['count'] == 1
    assert topics['/map']['count'] == 1
    assert topics['/odom']['count'] >= 18  # best effort on loopback: nearly all
    assert topics['/map']['offered_qos_profiles'][0]['durability'] == 'volatile'
    assert topics['/odom']['offered_qos_profiles'][0]['reliability'] == 'best_effort'
    assert topics['/initialpose']['type_description_hash'].startswith('RIHS01_')


def replay_messages(count: int = ODOM_COUNT):
    """Map (latched) at 0 s, then ``count`` odometry messages every 50 ms, x = index."""
    cells = np.zeros((10, 12))
    cells[4, 3:9] = 100
    messages = [('/map', 'nav_msgs/msg/OccupancyGrid', 0.0, grid_msg(0.0, cells))]
    messages += [('/odom', 'nav_msgs/msg/Odometry', i * ODOM_PERIOD,
                  odom_msg(i * ODOM_PERIOD, float(i), 0.0)) for i in range(count)]
    return messages


def test_replay_keeps_timing_and_qos(node, tmp_path):
    bag = write_bag(tmp_path / 'jazzy_mcap', replay_messages(), storage='mcap')
    odom = []
    subscription = node.create_subscription(
        Odometry, '/odom', lambda msg: odom.append((time.monotonic(), msg.pose.pose.position.x)),
        100)
    process = start('replay', bag, '--wait-for', 'odom', '--hold', '5.0')
    maps = []
    try:
        assert spin_until(node, lambda: odom, timeout=30.0), 'no odometry replayed'
        spin_for(node, 1.0)  # the map went out at the start: subscribe late
        late = node.create_subscription(OccupancyGrid, '/map', maps.append, LATCHED)
        assert spin_until(node, lambda: maps and len(odom) >= ODOM_COUNT, timeout=10.0)
        offers = {topic: node.get_publishers_info_by_topic(topic)[0].qos_profile
                  for topic in ('/map', '/odom')}
        code, output = stop(process)
    finally:
        node.destroy_subscription(subscription)
        if maps:
            node.destroy_subscription(late)
    print(output)
    assert code == 0
    assert [x for _, x in odom] == [float(i) for i in range(ODOM_COUNT)]
    span = odom[-1][0] - odom[0][0]
    gaps = np.diff([t for t, _ in odom])
    print(f'replay at rate 1: span {span:.3f} s (recorded {(ODOM_COUNT - 1) * ODOM_PERIOD} s), '
          f'median gap {np.median(gaps) * 1e3:.1f} ms')
    assert abs(span - (ODOM_COUNT - 1) * ODOM_PERIOD) < 0.2
    assert abs(np.median(gaps) - ODOM_PERIOD) < 0.01
    assert maps[0].info.width == 12 and maps[0].data[4 * 12 + 3] == 100
    assert offers['/map'].durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert offers['/odom'].durability == DurabilityPolicy.VOLATILE
    assert offers['/odom'].reliability == ReliabilityPolicy.RELIABLE


def test_replay_rate_topics_remap_offset_sqlite3(node, tmp_path):
    bag = write_bag(tmp_path / 'jazzy_db3', replay_messages(), storage='sqlite3',
                    qos_as_string=True)
    remapped, original = [], []
    subscriptions = [
        node.create_subscription(Odometry, '/replayed/odom',
                                 lambda msg: remapped.append((time.monotonic(), msg)), 100),
        node.create_subscription(Odometry, '/odom', original.append, 100)]
    process = start('replay', bag, '--rate', '2', '--topics', 'odom', '--remap',
                    'odom:=/replayed/odom', '--start-offset', '1.0', '--wait-for', 'odom',
                    '--hold', '5.0')
    try:
        assert spin_until(node, lambda: len(remapped) >= ODOM_COUNT // 2, timeout=30.0)
        spin_for(node, 0.3)
        map_publishers = node.count_publishers('/map')
        code, output = stop(process)
    finally:
        for subscription in subscriptions:
            node.destroy_subscription(subscription)
    print(output)
    assert code == 0
    xs = [msg.pose.pose.position.x for _, msg in remapped]
    assert xs == [float(i) for i in range(ODOM_COUNT // 2, ODOM_COUNT)]
    span = remapped[-1][0] - remapped[0][0]
    print(f'replay at rate 2 from 1 s: span {span:.3f} s (expected '
          f'{(ODOM_COUNT // 2 - 1) * ODOM_PERIOD / 2:.3f} s)')
    assert abs(span - (ODOM_COUNT // 2 - 1) * ODOM_PERIOD / 2) < 0.1
    assert original == [] and map_publishers == 0
    assert '/odom -> /replayed/odom' in output


def test_replay_loops(node, tmp_path):
    bag = write_bag(tmp_path / 'short', replay_messages(count=5))
    xs = []
    subscription = node.create_subscription(
        Odometry, '/odom', lambda msg: xs.append(msg.pose.pose.position.x), 100)
    process = start('replay', bag, '--loop', '--rate', '2', '--wait-for', 'odom')
    try:
        assert spin_until(node, lambda: len(xs) >= 12, timeout=30.0)
        code, output = stop(process)
    finally:
        node.destroy_subscription(subscription)
    print(output)
    assert code == 0
    first = xs.index(0.0)
    assert xs[first:first + 10] == [0.0, 1.0, 2.0, 3.0, 4.0] * 2


def test_replay_until(node, tmp_path):
    bag = write_bag(tmp_path / 'until', replay_messages(count=10))
    xs = []
    subscription = node.create_subscription(
        Odometry, '/odom', lambda msg: xs.append(msg.pose.pose.position.x), 100)
    process = start('replay', bag, '--until', '0.12', '--wait-for', 'odom')
    try:
        assert spin_until(node, lambda: process.poll() is not None, timeout=30.0)
        spin_for(node, 0.5)
    finally:
        node.destroy_subscription(subscription)
    print(process.stdout.read())
    assert process.returncode == 0
    assert xs == [0.0, 1.0, 2.0]  # recorded at 0, 0.05 and 0.10 s of the bag


def _corrupt_storage(bag):
    storage = next(bag.glob('*.mcap'))
    storage.write_bytes(storage.read_bytes()[:300])


@pytest.mark.parametrize('case, expected', [
    ('missing', 'does not exist'),
    ('not a bag', 'no metadata.yaml'),
    ('empty', 'has no messages'),
    ('corrupt metadata', 'corrupt'),
    ('corrupt storage', 'corrupt'),
    ('unknown type', "unknown message type 'neurodyn_mystery_msgs/msg/Mystery'"),
    ('unknown topic', 'not in the bag: /nowhere'),
])
def test_replay_bad_bags_exit_nonzero(tmp_path, case, expected):
    bag = tmp_path / 'bag'
    args = []
    if case == 'not a bag':
        bag.mkdir()
    elif case == 'empty':
        write_bag(bag, [])
    elif case.startswith('corrupt'):
        write_bag(bag, replay_messages())
        if case == 'corrupt metadata':
            (bag / 'metadata.yaml').write_text('rosbag2_bagfile_information: [unclosed\n')
        else:
            _corrupt_storage(bag)
    elif case == 'unknown type':
        write_bag(bag, replay_messages(count=2) + [
            ('/mystery', 'neurodyn_mystery_msgs/msg/Mystery', 0.5, b'\x00\x01\x00\x00\x07\x00')],
            types={'/mystery': ('neurodyn_mystery_msgs/msg/Mystery', 'int16 x\n')})
    elif case == 'unknown topic':
        write_bag(bag, replay_messages(count=2))
        args = ['--topics', 'nowhere']
    done = subprocess.run(executable('replay') + [str(bag), *args], capture_output=True,
                          text=True, timeout=60)
    print(done.stdout, done.stderr)
    assert done.returncode == 1
    assert done.stderr.startswith('replay: error:') and expected in done.stderr
