"""
``record``: record a running system's topics into a rosbag2 bag, with the rosbags library.

``record -o DIR [--topics T ...] [--storage mcap|sqlite3] [--custom-data KEY=VALUE ...]``
subscribes raw (no deserialisation) to the topics (by default
:data:`~neurodyn_nav.bag.common.DEFAULT_TOPICS`, relative to the node's namespace): at once to
the system's topics, with their known type and QoS
(:data:`~neurodyn_nav.bag.common.KNOWN_TOPICS`), and to others as soon as each has a publisher,
with the type and the QoS the graph reports. It writes a rosbag2 bag (metadata version 9, as
Jazzy's ``ros2 bag record`` writes it) with each topic's offered QoS profiles and the receive
timestamps. Every half ``--flush-interval`` (default 1 s) it makes what it has received durable
(:mod:`~neurodyn_nav.bag.durable`: the MCAP chunk written, the SQLite transaction committed, the
file synced), so that a SIGKILL loses at most the messages of the last interval; ``neurodyn-nav
bag-reindex DIR`` then makes the killed bag whole. Stop it with Ctrl-C (SIGINT) or SIGTERM: it
takes what the middleware has already received, closes the bag (index, metadata.yaml) and
prints what it wrote.
"""

import argparse
import datetime
import functools
import pathlib
import sys
import time
from typing import Sequence

from neurodyn_nav.bag import common, durable
from neurodyn_nav.ros import spin
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import QosDurability, QosReliability

_STORAGES = durable.STORAGES
_BURST = 100  # messages of one topic taken per callback at most, so no topic starves the others
_DRAIN = 1000  # messages of one topic taken from the middleware at most before a flush
#: [s] default longest time a received message stays in memory only (lost to a SIGKILL).
FLUSH_INTERVAL = 1.0


def _request_qos(offered) -> QoSProfile:
    """
    Return the subscription QoS that matches every offer and loses nothing it can keep.

    Reliable (transient-local) only if all publishers offer it, as rosbag2 adapts its request
    to the offers; keep-all history so that a burst waits in the middleware, not dropped.
    """
    reliable = all(qos.reliability == QosReliability.RELIABLE for qos in offered)
    latched = all(qos.durability == QosDurability.TRANSIENT_LOCAL for qos in offered)
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def _compatible(request: QoSProfile, offer) -> bool:
    """Return True if a publisher offering ``offer`` (rosbags ``Qos``) matches ``request``."""
    if request.reliability == ReliabilityPolicy.RELIABLE and \
            offer.reliability == QosReliability.BEST_EFFORT:
        return False
    return not (request.durability == DurabilityPolicy.TRANSIENT_LOCAL
                and offer.durability == QosDurability.VOLATILE)


class _Topic:
    """One recorded topic: its subscription, its bag connection (once known) and the offers."""

    def __init__(self, name: str, msgtype: str, offered: list, *, known: bool) -> None:
        self.name = name
        self.msgtype = msgtype
        self.offered = offered  # rosbags Qos of the publishers seen (or those of the system)
        self.known = known  # subscribed from common.KNOWN_TOPICS, before any publisher was seen
        self.subscription = None
        self.connection = None  # added to the bag at the first message or publisher
        self.publishers = 0  # publishers seen at the last look at the graph


class Recorder(Node):
    """Record topics raw into a rosbag2 bag; :meth:`close` (or ``destroy_node``) finishes it."""

    def __init__(self, *, output: pathlib.Path, topics: Sequence[str] = common.DEFAULT_TOPICS,
                 storage: str = 'mcap', discovery_period: float = 0.1,
                 custom_data: dict | None = None, flush_interval: float = FLUSH_INTERVAL,
                 sync: bool = True, **kwargs) -> None:
        """
        Create the bag folder ``output`` and start recording ``topics``.

        Topics of the system (:data:`~neurodyn_nav.bag.common.KNOWN_TOPICS`) are subscribed at
        once with their known type and QoS; the others as soon as the graph shows a publisher.
        ``custom_data`` (str to str) goes into metadata.yaml's ``custom_data``. Every
        ``flush_interval / 2`` seconds what the middleware holds is taken and everything
        received is made durable (``sync``: and synced to the disk), so that no received
        message stays in memory only for longer than ``flush_interval``.

        :raises common.BagError: if ``output`` exists (a bag is never overwritten), the storage
            is unknown or ``flush_interval`` is not positive.
        """
        if storage not in _STORAGES:
            raise common.BagError(f"unknown storage '{storage}': use one of {sorted(_STORAGES)}")
        if not 0.0 < flush_interval < float('inf'):
            raise common.BagError(f'--flush-interval must be > 0 s, not {flush_interval}')
        self._output = pathlib.Path(output)
        if self._output.exists():
            raise common.BagError(_exists_message(self._output))
        self._writer = durable.DurableWriter(self._output, storage=storage,
                                             custom_data=custom_data, sync=sync)
        super().__init__('recorder', **kwargs)
        if self._output.exists():
            raise common.BagError(_exists_message(self._output))
        self._writer.create()
        self._closed = False
        self._recorded = {}  # resolved name -> _Topic
        self._storage = storage
        self._flushes = 0
        self._flush_seconds = []  # the duration of each flush [s], for the summary
        self._topics = {}  # resolved name -> the name asked for
        for name in topics:
            self._topics.setdefault(self.resolve_topic_name(name), name)
        self._counts = {}
        self._skipped = set()
        self._first_stamp = None
        self._last_stamp = None
        self._flushed_at = time.monotonic()
        self._flush_timer = self.create_timer(flush_interval / 2.0, self.flush)
        for topic, asked in self._topics.items():
            known = common.KNOWN_TOPICS.get(asked.rsplit('/', 1)[-1])
            if known is not None:
                self._subscribe(topic, known[0], [known[1]], known=True)
                # the first topics receive while the others are subscribed (a second or more
                # on a loaded machine, before the node spins): made durable meanwhile too
                if time.monotonic() - self._flushed_at >= flush_interval / 2.0:
                    self.flush()
        self._timer = self.create_timer(discovery_period, self._discover)
        print(f'record: recording {len(self._topics)} topics into {self._output} ({storage}, '
              f'durable every {flush_interval / 2.0:g} s)', flush=True)
        self._discover()
        self.flush()

    @property
    def counts(self) -> dict:
        """Return the messages written so far, per topic."""
        return dict(self._counts)

    def _discover(self) -> None:
        """Look at the graph: subscribe to new topics, adapt to the publishers' offers."""
        types = None
        for topic in self._topics:
            if topic in self._skipped:
                continue
            state = self._recorded.get(topic)
            if state is not None and self.count_publishers(topic) == state.publishers:
                continue
            if types is None:
                types = dict(self.get_topic_names_and_types())
            publishers = self.get_publishers_info_by_topic(topic) if topic in types else []
            if state is None:
                if publishers:
                    self._subscribe(topic, publishers[0].topic_type,
                                    self._offers(publishers, publishers[0].topic_type),
                                    known=False, publishers=publishers)
            else:
                self._adapt(state, publishers)

    @staticmethod
    def _offers(publishers, msgtype: str) -> list:
        return [common.qos_from_rclpy(info.qos_profile)
                for info in publishers if info.topic_type == msgtype]

    def _adapt(self, state: _Topic, publishers) -> None:
        """Take the graph's news of a subscribed topic: its type, hash and QoS offers."""
        state.publishers = len(publishers)
        if not publishers:
            return
        msgtype = publishers[0].topic_type
        if msgtype != state.msgtype and not self._counts.get(state.name):
            self.get_logger().warning(f'{state.name} is published as {msgtype}, not '
                                      f'{state.msgtype}: recording {msgtype}')
            self._unsubscribe(state)
            self._subscribe(state.name, msgtype, self._offers(publishers, msgtype), known=False,
                            publishers=publishers)
            return
        offered = self._offers(publishers, state.msgtype)
        if not offered:
            return
        if state.known:  # the graph's offers replace the assumed one
            state.offered, state.known = offered, False
        else:
            state.offered.extend(qos for qos in offered if qos not in state.offered)
        if state.connection is None:
            self._connect(state, publishers)
        request = state.subscription.qos_profile
        if not all(_compatible(request, qos) for qos in offered):
            self.get_logger().info(f'{state.name}: a publisher offers '
                                   f'{common.describe_qos(offered)}: subscribing again to match')
            self._take_pending(state, float('inf'))
            self.destroy_subscription(state.subscription)
            self._listen(state, _request_qos(state.offered))

    def _subscribe(self, topic: str, msgtype: str, offered: list, *, known: bool,
                   publishers=()) -> None:
        others = sorted({info.topic_type for info in publishers} - {msgtype})
        if others:
            self.get_logger().warning(f'{topic} has publishers of several types; recording '
                                      f'{msgtype}, not {", ".join(others)}')
        try:
            common.message_class(msgtype)
            common.ensure_type(msgtype)
        except common.BagError as error:
            self.get_logger().error(f'not recording {topic}: {error}')
            self._skipped.add(topic)
            return
        state = _Topic(topic, msgtype, offered, known=known)
        self._recorded[topic] = state
        self._counts.setdefault(topic, 0)
        if publishers:
            self._connect(state, publishers)
        self._listen(state, _request_qos(offered))
        state.publishers = len(publishers)
        self.get_logger().info(f'recording {topic} [{msgtype}] ({common.describe_qos(offered)}'
                               + (', subscribed before any publisher' if known else '') + ')')

    def _listen(self, state: _Topic, request: QoSProfile) -> None:
        state.subscription = self.create_subscription(
            common.message_class(state.msgtype), state.name,
            functools.partial(self._on_message, state), request, raw=True)

    def _unsubscribe(self, state: _Topic) -> None:
        self.destroy_subscription(state.subscription)
        del self._recorded[state.name]

    def _connect(self, state: _Topic, publishers=()) -> None:
        """Add ``state``'s topic to the bag, with the publishers' type hash when known."""
        store = common.typestore()
        rihs01 = next((str(info.topic_type_hash) for info in publishers
                       if info.topic_type == state.msgtype), '')
        if not rihs01.startswith('RIHS01_'):
            rihs01 = store.hash_rihs01(state.msgtype)
        elif rihs01 != store.hash_rihs01(state.msgtype):
            self.get_logger().warning(f'{state.name}: the definition of {state.msgtype} in the '
                                      "rosbags typestore differs from the publisher's (type hash)")
        state.connection = self._writer.add_connection(
            state.name, state.msgtype,
            msgdef=store.generate_msgdef(state.msgtype, ros_version=2)[0],
            rihs01=rihs01, offered_qos_profiles=state.offered)

    def _on_message(self, state: _Topic, data: bytes, info: dict) -> None:
        self._write(state, data, info.get('received_timestamp') or time.time_ns())
        # A burst: take what else is waiting here, cheaper than one executor round per message.
        self._take_pending(state, _BURST)

    def _write(self, state: _Topic, data: bytes, stamp: int) -> None:
        if state.connection is None:  # the first message came before the graph showed its source
            publishers = self.get_publishers_info_by_topic(state.name)
            offered = self._offers(publishers, state.msgtype)
            if offered:
                state.offered, state.known = offered, False
            self._connect(state, publishers)
        self._writer.write(state.connection, stamp, data)
        self._counts[state.name] += 1
        if self._first_stamp is None:
            self._first_stamp = stamp
        self._last_stamp = stamp

    def _take_pending(self, state: _Topic, limit: float) -> None:
        """Write up to ``limit`` messages the middleware holds for ``state``'s subscription."""
        subscription = state.subscription
        taken = 0
        while taken < limit:
            try:
                with subscription.handle:
                    message = subscription.handle.take_message(subscription.msg_type, True)
            except Exception:  # handle already gone: nothing more to take
                return
            if message is None:
                return
            data, info = message
            self._write(state, data, info.get('received_timestamp') or time.time_ns())
            taken += 1

    def flush(self) -> int:
        """
        Take what the middleware holds, then make every received message durable.

        Returns how many messages were made durable (0: nothing was pending, no write).
        """
        if self._closed:
            return 0
        self._flushed_at = time.monotonic()
        for state in list(self._recorded.values()):
            self._take_pending(state, _DRAIN)
        if not self._writer.pending:
            return 0
        began = time.monotonic()
        count = self._writer.flush()
        self._flushes += 1
        self._flush_seconds.append(time.monotonic() - began)
        del self._flush_seconds[:-1000]  # the latest ones: memory stays flat
        return count

    def close(self) -> None:
        """
        Close the bag (index, metadata.yaml) and print a summary.

        First writes what the middleware has received but the executor has not taken yet.
        """
        if self._closed:
            return
        self._closed = True
        for state in self._recorded.values():
            self._take_pending(state, float('inf'))
        self._writer.close()
        print(self._summary(), flush=True)

    def _summary(self) -> str:
        total = sum(self._counts.values())
        span = ((self._last_stamp - self._first_stamp) / 1e9) if self._first_stamp else 0.0
        rows = [(topic, state.msgtype, self._counts[topic])
                for topic, state in self._recorded.items() if state.connection is not None]
        lines = [f'record: wrote {self._output} ({self._storage}, rosbag2 metadata version 9): '
                 f'{total} messages over {span:.2f} s']
        if self._flushes:
            longest = max(self._flush_seconds) * 1e3
            lines.append(f'made durable {self._flushes} times while recording (the latest '
                         f'{len(self._flush_seconds)} took at most {longest:.1f} ms)')
        if rows:
            lines.append(common.format_table(rows, ('topic', 'type', 'count')))
        missing = [topic for topic in self._topics
                   if topic not in self._recorded or self._recorded[topic].connection is None]
        if missing:
            lines.append(f'not recorded (no publisher, or unknown type): {" ".join(missing)}')
        return '\n'.join(lines)

    def destroy_node(self) -> None:
        """Close the bag, then destroy the node."""
        try:
            self.close()
        finally:
            super().destroy_node()


def _exists_message(output: pathlib.Path) -> str:
    return (f'{output} already exists; record never overwrites a bag: '
            'pass another -o DIR or remove it first')


def _parse(argv: Sequence[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog='record', description='Record topics into a rosbag2 bag (stop with Ctrl-C).')
    stamp = datetime.datetime.now().strftime('rosbag2_%Y_%m_%d-%H_%M_%S')
    parser.add_argument('-o', '--output', type=pathlib.Path, default=pathlib.Path(stamp),
                        help='bag folder to create (must not exist; default: %(default)s)')
    parser.add_argument('--topics', nargs='+', default=list(common.DEFAULT_TOPICS),
                        metavar='TOPIC',
                        help='topics to record, relative names in the node namespace '
                             '(default: the neurodyn_nav topics)')
    parser.add_argument('--storage', choices=sorted(_STORAGES), default='mcap',
                        help='storage plugin (default: %(default)s)')
    parser.add_argument('--custom-data', action='append', default=[], metavar='KEY=VALUE',
                        help="store KEY: VALUE in metadata.yaml's custom_data (repeatable; as "
                             'ros2 bag record --custom-data)')
    parser.add_argument('--flush-interval', type=float, default=FLUSH_INTERVAL, metavar='S',
                        help='make what was received durable at least every S seconds (it '
                             'flushes every S/2): a SIGKILL loses at most the last S, and '
                             'neurodyn-nav bag-reindex DIR opens the bag (default: %(default)s)')
    parser.add_argument('--no-sync', action='store_true',
                        help='do not fsync the storage at each flush (a killed process loses '
                             'nothing more; a power cut may)')
    options = parser.parse_args(argv)
    options.custom = {}
    for text in options.custom_data:
        key, sep, value = text.partition('=')
        if not sep or not key:
            parser.error(f"--custom-data '{text}': expected KEY=VALUE")
        options.custom[key] = value
    return options


def main(args=None) -> int:
    """Record until Ctrl-C or SIGTERM; return the exit code."""
    own, ros = common.split_ros_args(sys.argv if args is None else args)
    options = _parse(own[1:])
    if options.output.exists():
        print(f'record: error: {_exists_message(options.output)}', file=sys.stderr)
        return 1
    # Ctrl-C and SIGTERM only request the stop (ros/spin.py): never an exception in the middle
    # of a write; destroying the node then closes the bag.
    return spin.run_main(
        'record', lambda: Recorder(output=options.output, topics=options.topics,
                                   storage=options.storage, custom_data=options.custom,
                                   flush_interval=options.flush_interval,
                                   sync=not options.no_sync),
        args=own[:1] + ros, errors=(common.BagError,), error_code=1)


if __name__ == '__main__':
    sys.exit(main())
