"""
``replay``: publish a rosbag2 bag's messages with their recorded timing and QoS.

``replay DIR [--rate R] [--topics T ...] [--remap OLD:=NEW ...] [--loop] [--start-offset S]
[--until S]``
reads a bag written by ``record`` or by Jazzy's ``ros2 bag record`` (mcap or sqlite3, metadata
up to version 9, QoS as a YAML list or string) with rosbags and publishes the raw messages,
each topic with the QoS its recorded publishers offered (transient-local topics stay latched for
late subscribers). A missing, empty or corrupt bag, or a message type that is not installed,
stops it with a message and exit code 1.
"""

import argparse
import pathlib
import sys
import time
from typing import Mapping, Sequence

from neurodyn_nav.bag import common
from neurodyn_nav.ros import spin
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

_SLEEP_SLICE = 0.05  # [s] how often a wait looks whether a stop was requested (Ctrl-C, SIGTERM)


def _absolute(topic: str) -> str:
    return topic if topic.startswith('/') else '/' + topic


def parse_remap(text: str) -> tuple:
    """
    Return ``(old, new)`` from ``OLD:=NEW``; ``OLD`` is made absolute as in the bag.

    :raises common.BagError: if ``text`` is not of that form.
    """
    old, sep, new = text.partition(':=')
    if not sep or not old or not new:
        raise common.BagError(f"bad remap '{text}': expected OLD:=NEW, e.g. odom:=/replayed/odom")
    return _absolute(old), new


class Player(Node):
    """Publish the selected topics of a bag; :meth:`play` plays it (once, or in a loop)."""

    def __init__(self, *, bag: pathlib.Path, rate: float = 1.0,
                 topics: Sequence[str] | None = None, remap: Mapping[str, str] | None = None,
                 loop: bool = False, start_offset: float = 0.0, delay: float = 0.0,
                 wait_for: Sequence[str] = (), subscribers: int = 1, hold: float = 0.0,
                 until: float | None = None, **kwargs) -> None:
        """
        Open and check ``bag`` and create one publisher per selected topic.

        :raises common.BagError: if the bag is missing, empty or corrupt, a topic is not in it,
            a message type is not installed, or an option is out of range.
        """
        if not rate > 0.0:
            raise common.BagError(f'--rate must be > 0, not {rate}')
        if start_offset < 0.0 or delay < 0.0 or hold < 0.0:
            raise common.BagError('--start-offset, --delay and --hold must be >= 0')
        if subscribers < 1:
            raise common.BagError(f'--subscribers must be >= 1, not {subscribers}')
        self._subscribers = subscribers
        self._reader = common.open_bag(bag)
        try:
            common.require_messages(self._reader)
            self._connections = self._select(topics)
            classes = {c.topic: common.message_class(c.msgtype) for c in self._connections}
            self._wait_for = [_absolute(topic) for topic in wait_for]
            unknown = sorted(set(self._wait_for) - set(classes))
            if unknown:
                raise common.BagError(f'--wait-for {" ".join(unknown)}: not a replayed topic')
        except common.BagError:
            self._reader.close()
            raise
        self._rate = rate
        self._loop = loop
        self._start = self._reader.start_time + int(start_offset * 1e9)
        self._end = None if until is None else self._reader.start_time + int(until * 1e9)
        if self._start >= self._reader.end_time:
            self._reader.close()
            raise common.BagError(f'--start-offset {start_offset} s is past the end of the bag '
                                  f'({self._reader.duration / 1e9:.3f} s long)')
        self._delay = delay
        self._hold = hold
        super().__init__('replay', **kwargs)
        remap = dict(remap or {})
        self._offered = {}
        for connection in self._connections:
            self._offered.setdefault(connection.topic, []).extend(
                connection.ext.offered_qos_profiles)
        self._outputs = {
            topic: self.create_publisher(classes[topic], remap.get(topic, topic),
                                         common.replay_profile(offered))
            for topic, offered in self._offered.items()}
        self._counts = dict.fromkeys(self._outputs, 0)
        lines = [f'replay: {bag} ({self._reader.message_count} messages, '
                 f'{self._reader.duration / 1e9:.2f} s) at rate {rate:g}'
                 + (f' from {start_offset:g} s' if start_offset else '')
                 + (', looping' if loop else '')]
        lines += [f'  {topic} -> {publisher.topic_name}  '
                  f'({common.describe_qos(self._offered[topic])})'
                  for topic, publisher in self._outputs.items()]
        print('\n'.join(lines), flush=True)

    def _select(self, topics):
        connections = [c for c in self._reader.connections if c.msgcount]
        if topics is None:
            return connections
        wanted = [_absolute(topic) for topic in topics]
        present = {c.topic for c in self._reader.connections}
        missing = [topic for topic in wanted if topic not in present]
        if missing:
            raise common.BagError(f'not in the bag: {" ".join(missing)} '
                                  f'(it has: {" ".join(sorted(present))})')
        return [c for c in connections if c.topic in wanted]

    @property
    def counts(self) -> dict:
        """Return the messages published so far, per recorded topic."""
        return dict(self._counts)

    def play(self) -> None:
        """
        Play the bag (repeatedly with ``loop``), then keep the publishers ``hold`` seconds.

        Playing starts after ``delay`` and once every ``wait_for`` topic has ``subscribers``
        matched subscriptions.

        :raises ExternalShutdownException: on Ctrl-C or SIGTERM, or if ROS is shut down.
        """
        self._sleep_until(time.monotonic() + self._delay)
        for topic in self._wait_for:
            publisher = self._outputs[topic]
            if publisher.get_subscription_count() < self._subscribers:
                print(f'replay: waiting for {self._subscribers} subscriber(s) on '
                      f'{publisher.topic_name}', flush=True)
            while publisher.get_subscription_count() < self._subscribers:
                self._sleep_until(time.monotonic() + _SLEEP_SLICE)
        began = time.monotonic()
        while True:
            self._play_once()
            if not self._loop:
                break
        elapsed = time.monotonic() - began
        for publisher in self._outputs.values():
            publisher.wait_for_all_acked(Duration(seconds=1.0))
        rows = [(topic, self._counts[topic]) for topic in self._outputs]
        print(f'replay: published {sum(self._counts.values())} messages in {elapsed:.2f} s\n'
              + common.format_table(rows, ('topic', 'published')), flush=True)
        self._sleep_until(time.monotonic() + self._hold)

    def _play_once(self) -> None:
        began = time.monotonic()
        for connection, stamp, data in common.read_messages(
                self._reader, self._connections, start=self._start):
            if self._end is not None and stamp > self._end:
                break
            self._sleep_until(began + (stamp - self._start) / 1e9 / self._rate)
            self._outputs[connection.topic].publish(bytes(data))
            self._counts[connection.topic] += 1

    def _sleep_until(self, deadline: float) -> None:
        while True:
            if spin.stop_requested or not self.context.ok():
                raise ExternalShutdownException()
            remaining = deadline - time.monotonic()
            if remaining <= 0.0:
                return
            time.sleep(min(remaining, _SLEEP_SLICE))

    def destroy_node(self) -> None:
        """Close the bag, then destroy the node."""
        try:
            self._reader.close()
        finally:
            super().destroy_node()


def _parse(argv: Sequence[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog='replay', description='Publish a rosbag2 bag with its recorded timing and QoS.')
    parser.add_argument('bag', type=pathlib.Path, metavar='DIR',
                        help='bag folder (or a single .mcap / .db3 file)')
    parser.add_argument('--rate', type=float, default=1.0,
                        help='playback speed factor (default: %(default)s)')
    parser.add_argument('--topics', nargs='+', metavar='TOPIC',
                        help='replay only these topics (default: all)')
    parser.add_argument('--remap', action='append', default=[], metavar='OLD:=NEW',
                        help='publish topic OLD of the bag as NEW (repeatable)')
    parser.add_argument('--loop', action='store_true', help='replay again and again')
    parser.add_argument('--start-offset', type=float, default=0.0, metavar='S',
                        help='skip the first S seconds of the bag')
    parser.add_argument('--until', type=float, default=None, metavar='S',
                        help='play only the messages of the first S seconds of the bag')
    parser.add_argument('--delay', type=float, default=0.0, metavar='S',
                        help='wait S seconds after creating the publishers (discovery)')
    parser.add_argument('--wait-for', nargs='+', default=[], metavar='TOPIC',
                        help='before playing, wait until each of these topics (bag names) has a '
                             'subscriber, so that none of its first messages is lost')
    parser.add_argument('--subscribers', type=int, default=1, metavar='N',
                        help='with --wait-for: wait until each topic has N subscribers (e.g. a '
                             'node and a recorder; default: %(default)s)')
    parser.add_argument('--hold', type=float, default=0.0, metavar='S',
                        help='keep the publishers S seconds after the end, so that late '
                             'subscribers still get the transient-local messages')
    return parser.parse_args(argv)


def main(args=None) -> int:
    """Replay a bag; return the exit code (1 on a bag error)."""
    own, ros = common.split_ros_args(sys.argv if args is None else args)
    options = _parse(own[1:])

    def make_node() -> Player:
        remap = dict(parse_remap(text) for text in options.remap)
        return Player(bag=options.bag, rate=options.rate, topics=options.topics, remap=remap,
                      loop=options.loop, start_offset=options.start_offset,
                      delay=options.delay, wait_for=options.wait_for,
                      subscribers=options.subscribers, hold=options.hold, until=options.until)

    def run(node: Player) -> int:
        node.play()
        return 0

    return spin.run_main('replay', make_node, run, args=own[:1] + ros,
                         errors=(common.BagError,), error_code=1)


if __name__ == '__main__':
    sys.exit(main())
