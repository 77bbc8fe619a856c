"""
``record``: record a running system's topics into a rosbag2 bag, with the rosbags library.

``record -o DIR [--topics T ...] [--storage mcap|sqlite3]`` subscribes raw (no
deserialisation) to the topics (by default :data:`~neurodyn_nav.bag.common.DEFAULT_TOPICS`,
relative to the node's namespace) as soon as each has a publisher, with the type and the QoS
the graph reports, and writes a rosbag2 bag (metadata version 9, as Jazzy's ``ros2 bag record``
writes it) with each topic's offered QoS profiles and the receive timestamps. Stop it with
Ctrl-C (SIGINT) or SIGTERM: it takes what the middleware has already received, closes the bag
(index, metadata.yaml) and prints what it wrote.
"""

import argparse
import datetime
import functools
import pathlib
import signal
import sys
import time
from typing import Sequence

from neurodyn_nav.bag import common
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import QosDurability, QosReliability
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError

_STORAGES = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
_BURST = 100  # messages of one topic taken per callback at most, so no topic starves the others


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


class Recorder(Node):
    """Record topics raw into a rosbag2 bag; :meth:`close` (or ``destroy_node``) finishes it."""

    def __init__(self, *, output: pathlib.Path, topics: Sequence[str] = common.DEFAULT_TOPICS,
                 storage: str = 'mcap', discovery_period: float = 0.1, **kwargs) -> None:
        """
        Create the bag folder ``output`` and start discovering ``topics``.

        :raises common.BagError: if ``output`` exists (a bag is never overwritten) or the
            storage is unknown.
        """
        if storage not in _STORAGES:
            raise common.BagError(f"unknown storage '{storage}': use one of {sorted(_STORAGES)}")
        self._output = pathlib.Path(output)
        try:
            self._writer = Writer(self._output, version=9, storage_plugin=_STORAGES[storage])
        except WriterError:
            raise common.BagError(_exists_message(self._output)) from None
        super().__init__('recorder', **kwargs)
        try:
            self._writer.open()
        except WriterError:
            raise common.BagError(_exists_message(self._output)) from None
        self._storage = storage
        self._topics = list(dict.fromkeys(self.resolve_topic_name(name) for name in topics))
        self._recorded = {}  # topic -> (subscription, connection)
        self._counts = {}
        self._skipped = set()
        self._first_stamp = None
        self._last_stamp = None
        self._closed = False
        self._timer = self.create_timer(discovery_period, self._discover)
        print(f'record: recording {len(self._topics)} topics into {self._output} ({storage})',
              flush=True)
        self._discover()

    @property
    def counts(self) -> dict:
        """Return the messages written so far, per topic."""
        return dict(self._counts)

    def _discover(self) -> None:
        pending = [topic for topic in self._topics
                   if topic not in self._recorded and topic not in self._skipped]
        if not pending:
            return
        types = dict(self.get_topic_names_and_types())
        for topic in pending:
            publishers = self.get_publishers_info_by_topic(topic) if topic in types else []
            if publishers:
                self._subscribe(topic, publishers)

    def _subscribe(self, topic: str, publishers) -> None:
        msgtype = publishers[0].topic_type
        others = sorted({info.topic_type for info in publishers} - {msgtype})
        if others:
            self.get_logger().warning(f'{topic} has publishers of several types; recording '
                                      f'{msgtype}, not {", ".join(others)}')
        try:
            msg_class = common.message_class(msgtype)
            common.ensure_type(msgtype)
        except common.BagError as error:
            self.get_logger().error(f'not recording {topic}: {error}')
            self._skipped.add(topic)
            return
        store = common.typestore()
        rihs01 = str(publishers[0].topic_type_hash)
        if not rihs01.startswith('RIHS01_'):
            rihs01 = store.hash_rihs01(msgtype)
        elif rihs01 != store.hash_rihs01(msgtype):
            self.get_logger().warning(f'{topic}: the definition of {msgtype} in the rosbags '
                                      "typestore differs from the publisher's (type hash)")
        offered = [common.qos_from_rclpy(info.qos_profile)
                   for info in publishers if info.topic_type == msgtype]
        connection = self._writer.add_connection(
            topic, msgtype, msgdef=store.generate_msgdef(msgtype, ros_version=2)[0],
            rihs01=rihs01, offered_qos_profiles=offered)
        subscription = self.create_subscription(
            msg_class, topic, functools.partial(self._on_message, connection),
            _request_qos(offered), raw=True)
        self._recorded[topic] = (subscription, connection)
        self._counts[topic] = 0
        self.get_logger().info(f'recording {topic} [{msgtype}] ({common.describe_qos(offered)})')

    def _on_message(self, connection, data: bytes, info: dict) -> None:
        self._write(connection, data, info.get('received_timestamp') or time.time_ns())
        # A burst: take what else is waiting here, cheaper than one executor round per message.
        self._take_pending(self._recorded[connection.topic][0], connection, _BURST)

    def _write(self, connection, data: bytes, stamp: int) -> None:
        self._writer.write(connection, stamp, data)
        self._counts[connection.topic] += 1
        if self._first_stamp is None:
            self._first_stamp = stamp
        self._last_stamp = stamp

    def _take_pending(self, subscription, connection, limit: float) -> None:
        """Write up to ``limit`` messages the middleware holds for ``subscription``."""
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
            self._write(connection, data, info.get('received_timestamp') or time.time_ns())
            taken += 1

    def close(self) -> None:
        """
        Close the bag (index, metadata.yaml) and print a summary.

        First writes what the middleware has received but the executor has not taken yet.
        """
        if self._closed:
            return
        self._closed = True
        for subscription, connection in self._recorded.values():
            self._take_pending(subscription, connection, float('inf'))
        self._writer.close()
        print(self._summary(), flush=True)

    def _summary(self) -> str:
        total = sum(self._counts.values())
        span = ((self._last_stamp - self._first_stamp) / 1e9) if self._first_stamp else 0.0
        rows = [(topic, connection.msgtype, self._counts[topic])
                for topic, (_, connection) in self._recorded.items()]
        lines = [f'record: wrote {self._output} ({self._storage}, rosbag2 metadata version 9): '
                 f'{total} messages over {span:.2f} s']
        if rows:
            lines.append(common.format_table(rows, ('topic', 'type', 'count')))
        missing = [topic for topic in self._topics if topic not in self._recorded]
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
    return parser.parse_args(argv)


def main(args=None) -> int:
    """Record until Ctrl-C or SIGTERM; return the exit code."""
    own, ros = common.split_ros_args(sys.argv if args is None else args)
    options = _parse(own[1:])
    if options.output.exists():
        print(f'record: error: {_exists_message(options.output)}', file=sys.stderr)
        return 1
    # rclpy chains SIGINT to Python's handler, whose KeyboardInterrupt could land in the middle of
    # a write; with the default disposition underneath, Ctrl-C just shuts ROS down, as SIGTERM.
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    rclpy.init(args=own[:1] + ros)
    node = None
    code = 0
    try:
        node = Recorder(output=options.output, topics=options.topics, storage=options.storage)
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except common.BagError as error:
        print(f'record: error: {error}', file=sys.stderr)
        code = 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
