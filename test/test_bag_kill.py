"""
A recorder killed with SIGKILL: after ``bag-reindex`` its bag opens and lost only the end.

A probe node publishes numbered messages (``RATE`` Hz, from a thread); ``record``
runs as a process and is killed with SIGKILL at a random moment, several times, with both
storages. After ``neurodyn-nav bag-reindex`` each bag is read: every message must decode to
its number, in order, without a duplicate, and every message the probe published from when
the recorder received (acknowledged) them up to ``--flush-interval`` before the kill must be in
it. The kill
moments are drawn with a printed seed (``NEURODYN_NAV_KILL_SEED`` replays them). The long
versions (20+ kills per storage with the system running, the load of ``make faults``, a long
recording) are in test/test_bag_kill_long.py.
"""

import dataclasses
import os
import pathlib
import signal
import threading
import time

from nav_msgs.msg import Odometry
from neurodyn_nav.bag import common, reindex, report
import numpy as np
import pytest
import rclpy
from rclpy.duration import Duration
from rclpy.qos import QoSProfile, ReliabilityPolicy
from ros_util import start

RATE = 200.0  # [Hz] numbered messages
FLUSH = 1.0  # [s] the recorder's --flush-interval (its default)
KILLS = 4  # per storage
# Real processes on a loaded 2-core machine: now and then Fast DDS links no new recorder for a
# while (docs/bags.md, "A killed recorder and Fast DDS"); a test that meets that is run again.
pytestmark = pytest.mark.flaky(reruns=1, reruns_delay=5)
PUBLISHED_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
#: The environment of a recorder that will be SIGKILLed: DDS over UDP only. A process killed
#: while it has Fast DDS's shared-memory transport leaves its ports half alive, and the other
#: processes of the machine then lose links (the system's odometry stopped reaching the
#: controller after 3 kills; docs/bags.md, "A killed recorder").
KILLABLE = {'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4'}


class NoLink(AssertionError):
    """The recorder matched but never received: a DDS link that did not come up."""


def kill_seed() -> int:
    """Return the seed of the kill moments: NEURODYN_NAV_KILL_SEED, else a new one."""
    text = os.environ.get('NEURODYN_NAV_KILL_SEED')
    return int(text) if text else int(time.time_ns() % 2**31)


def numbered(index: int) -> Odometry:
    """Return message number ``index``: an Odometry at x = index, y = -index."""
    msg = Odometry()
    msg.header.frame_id = 'numbered'
    msg.pose.pose.position.x = float(index)
    msg.pose.pose.position.y = -float(index)
    return msg


def number_of(msg) -> int:
    """Return the number of a decoded :func:`numbered` message (or fail: corrupt)."""
    x, y = msg.pose.pose.position.x, msg.pose.pose.position.y
    assert x == -y and x == int(x) and msg.header.frame_id == 'numbered', (x, y)
    return int(x)


class Numbers:
    """Publish numbered messages 0, 1, 2 ... at ``rate`` Hz from a thread; keep their times."""

    def __init__(self, node, topic: str, rate: float = RATE) -> None:
        self.publisher = node.create_publisher(Odometry, topic, PUBLISHED_QOS)
        self.rate = rate
        self.times = []  # monotonic time of publication, by number
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        began = time.monotonic()
        index = 0
        while not self._stop.is_set():
            delay = began + index / self.rate - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            self.times.append(time.monotonic())
            self.publisher.publish(numbered(index))
            index += 1

    def published_by(self, moment: float) -> int:
        """Return how many numbers were published up to monotonic time ``moment``."""
        return int(np.searchsorted(np.asarray(self.times), moment, side='right'))

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)


@dataclasses.dataclass
class Kill:
    """One recorder killed: what was published, what the reindexed bag holds."""

    storage: str
    after: float  # [s] from the recorder receiving to the kill
    matched: int  # numbers published when the recorder had received all of them
    killed: int  # numbers published up to the kill
    due: int  # numbers published up to one flush interval before the kill
    recorded: list  # the numbers in the bag, in order
    tail: float  # [s] from the last recorded number's publication to the kill
    report_code: int
    moment: float  # monotonic time of the kill

    def missing(self) -> list:
        """Return the numbers up to ``due`` the bag lacks, from the first it had received on."""
        return sorted(set(range(self.matched, self.due)) - set(self.recorded))

    def line(self) -> str:
        return (f'KILL {self.storage}: killed {self.after:.2f} s after it received; published '
                f'{self.killed}; due {self.due - self.matched} (numbers {self.matched} to '
                f'{self.due - 1}: received, up to {FLUSH:g} s before the kill); recorded '
                f'{len(self.recorded)} (from {self.recorded[0] if self.recorded else "-"} to '
                f'{self.recorded[-1] if self.recorded else "-"}), missing of the due '
                f'{len(self.missing())}; lost the last {self.tail:.2f} s')


def numbers_in(bag, topic: str) -> list:
    """Return the numbers of ``topic`` in ``bag`` in bag order (each must decode)."""
    store = common.typestore()
    reader = common.open_bag(bag)
    try:
        return [number_of(store.deserialize_cdr(data, connection.msgtype))
                for connection, _, data in common.read_messages(reader)
                if connection.topic == topic]
    finally:
        reader.close()


def wait_receiving(publisher, process, log: pathlib.Path, *, pause=time.sleep,
                   timeout: float = 30.0, ack_timeout: float = 10.0) -> float:
    """
    Wait until the recorder ``process`` receives ``publisher``'s messages; return since when.

    Matched is not enough: messages published before the match are acknowledged at once (a
    volatile reader never gets them). So: until it has acknowledged those published after the
    match. It receives every message published from the returned (monotonic) time on.
    """
    deadline = time.monotonic() + timeout
    while publisher.get_subscription_count() == 0:
        if process.poll() is not None:
            pytest.fail(f'record exited early:\n{log.read_text()}')
        if time.monotonic() > deadline:
            pytest.fail(f'record did not match in time:\n{log.read_text()}')
        pause(0.005)
    pause(0.05)
    if not publisher.wait_for_all_acked(Duration(seconds=ack_timeout)):
        raise NoLink(f'record matched but acknowledged nothing in {ack_timeout:g} s')
    return time.monotonic()


def kill_once(node, bag: pathlib.Path, storage: str, after: float, *, topics=(),
              pause=time.sleep) -> Kill:
    """
    Start ``record`` into ``bag``, SIGKILL it ``after`` s after it receives; reindex, read.

    ``topics``: more topics to record; ``pause(seconds)``: how to wait (spin a probe meanwhile).

    The numbers go on a topic of this kill's own, ``/BAG/odom`` (so that the match seen is this
    recorder's: a killed one stays matched until its DDS lease runs out). Named like one of the
    system's topics, it is subscribed as the recorder starts, before its publisher exists: the
    publisher then starts sending to a reader that knows it (a reader created after the writer
    may wait for the writer's next heartbeat, seconds, before it receives anything).
    """
    topic = f'/{bag.name}/odom'
    log = bag.with_name(bag.name + '.log')
    with log.open('w') as output:
        process = start('record', '-o', bag, '--storage', storage, '--flush-interval', FLUSH,
                        '--topics', topic, *topics, stdout=output, env=KILLABLE)
        numbers = None
        try:
            deadline = time.monotonic() + 30.0
            while node.count_subscribers(topic) == 0:
                assert process.poll() is None, log.read_text()
                assert time.monotonic() < deadline, f'record never subscribed\n{log.read_text()}'
                pause(0.005)
            numbers = Numbers(node, topic)
            matched = numbers.published_by(wait_receiving(numbers.publisher, process, log,
                                                          pause=pause))
            pause(after)
            moment = time.monotonic()
            process.send_signal(signal.SIGKILL)
        finally:
            if process.poll() is None:
                process.kill()
            process.wait(timeout=20.0)
            if numbers is not None:
                numbers.stop()
                node.destroy_publisher(numbers.publisher)
    killed = numbers.published_by(moment)
    due = numbers.published_by(moment - FLUSH)
    with pytest.raises(common.BagError, match='bag-reindex'):  # says what to run
        common.open_bag(bag)
    reindex.reindex(bag)
    recorded = numbers_in(bag, topic)
    last = recorded[-1] if recorded else None
    tail = moment - numbers.times[last] if last is not None else float('nan')
    code = report.main([str(bag)])
    return Kill(storage, after, matched, killed, due, recorded, tail, code, moment)


def check(kill: Kill) -> None:
    """Assert what a killed recorder must keep (module docstring)."""
    assert kill.report_code == 0
    assert kill.recorded == sorted(set(kill.recorded)), 'out of order or duplicated'
    assert not kill.missing(), (kill.line(), kill.missing()[:20])
    assert all(number < kill.killed for number in kill.recorded)


@pytest.fixture(scope='module')
def node():
    rclpy.init()
    probe = rclpy.create_node('kill_probe')
    yield probe
    probe.destroy_node()
    rclpy.try_shutdown()


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_killed_recorder_loses_at_most_one_interval(node, tmp_path, storage):
    seed = kill_seed()
    rng = np.random.default_rng(seed)
    kills = []
    no_link = 0
    for index in range(KILLS):
        after = float(rng.uniform(FLUSH, 2.0 * FLUSH))  # something is due: more than FLUSH
        for attempt in range(3):  # a recorder that never received is no result: another one
            try:
                kills.append(kill_once(node, tmp_path / f'{storage}{index}_{attempt}',
                                       storage, after))
                break
            except NoLink as error:
                no_link += 1
                print(f'KILL {storage}: no link: {error}')
                time.sleep(2.0)
        else:
            pytest.fail('three recorders in a row without a link to the probe')
        print(kills[-1].line())
    print(f'KILL {storage}: seed {seed} (NEURODYN_NAV_KILL_SEED); {len(kills)} kills '
          f'({no_link} recorders without a link), due '
          f'{sum(max(0, k.due - k.matched) for k in kills)}, missing of the due '
          f'{sum(len(k.missing()) for k in kills)}, lost the last '
          f'{min(k.tail for k in kills):.2f} to {max(k.tail for k in kills):.2f} s')
    for kill in kills:
        check(kill)
