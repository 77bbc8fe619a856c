"""
Helpers shared by ``record``, ``replay`` and ``bag-report``.

QoS profiles between rclpy and the bag metadata, message types (rosbags typestore for writing
and reading, ``pkg.msg`` modules for publishing and subscribing), and bag readers that fail with
a clear message.

This module must not import rclpy at module level: ``bag-report`` uses it and runs without ROS.
(:func:`replay_profile` imports rclpy when called; :func:`qos_from_rclpy` only reads attributes.)
"""

from collections.abc import Iterable, Iterator, Sequence
import functools
import importlib
import os
import pathlib
import sys

from rosbags.interfaces import (
    Connection,
    Nodetype,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import Reader
from rosbags.typesys import get_types_from_msg, get_typestore, Stores

#: Topics of a neurodyn_nav run, relative to the recorder's namespace: the inputs (map,
#: obstacles, goal_pose, initialpose), the robot (odom, cmd_vel), the planner and controller
#: outputs and the status topics.
DEFAULT_TOPICS = (
    'map', 'obstacles', 'goal_pose', 'initialpose', 'odom', 'command_pose', 'plan', 'cmd_vel',
    'activity', 'planner_status', 'tracking_error', 'steering_rate', 'collision',
)

#: The inputs of a run: everything ``reproduce`` replays into fresh nodes.
INPUT_TOPICS = ('map', 'obstacles', 'goal_pose', 'initialpose')
#: Key in a bag's metadata ``custom_data``: the run's parameters, JSON ``{node: {name: value}}``
#: (the parameter file with the launcher's overrides), so that ``reproduce`` starts alike nodes.
PARAMETERS_KEY = 'neurodyn_nav.parameters'

#: rosbag2's QoS time for "infinite" (RMW_DURATION_INFINITE), as Jazzy writes it.
_INFINITE_NS = 2**63 - 1
_INFINITE = QosTime(*divmod(_INFINITE_NS, 10**9))
#: The magic that begins and ends an MCAP file (a file without it at its end was never closed).
MCAP_MAGIC = b'\x89MCAP0\r\n'


def _system_qos(depth: int, durability: QosDurability) -> Qos:
    """Return the QoS the nodes offer (ros/convert.py): reliable, keep-last ``depth``."""
    return Qos(history=QosHistory.KEEP_LAST, depth=depth, reliability=QosReliability.RELIABLE,
               durability=durability, deadline=_INFINITE, lifespan=_INFINITE,
               liveliness=QosLiveliness.AUTOMATIC, liveliness_lease_duration=_INFINITE,
               avoid_ros_namespace_conventions=False)


_LATCHED = _system_qos(1, QosDurability.TRANSIENT_LOCAL)
_RELIABLE = _system_qos(10, QosDurability.VOLATILE)

#: Type and offered QoS of each topic of the system, by the last component of its name (as
#: ros/convert.py's LATCHED and RELIABLE). ``record`` subscribes to these at once, before any
#: publisher is seen, so that a one-shot message sent right after its publisher started (the
#: scenario driver's initial pose) is in the bag; a publisher that offers less (best effort,
#: volatile) makes it subscribe again to match, a publisher of another type is recorded as such.
KNOWN_TOPICS = {
    'map': ('nav_msgs/msg/OccupancyGrid', _LATCHED),
    'obstacles': ('nav_msgs/msg/OccupancyGrid', _LATCHED),
    'goal_pose': ('geometry_msgs/msg/PoseStamped', _RELIABLE),
    'initialpose': ('geometry_msgs/msg/PoseWithCovarianceStamped', _RELIABLE),
    'odom': ('nav_msgs/msg/Odometry', _RELIABLE),
    'command_pose': ('geometry_msgs/msg/PoseStamped', _RELIABLE),
    'plan': ('nav_msgs/msg/Path', _RELIABLE),
    'cmd_vel': ('geometry_msgs/msg/Twist', _RELIABLE),
    'activity': ('nav_msgs/msg/OccupancyGrid', _LATCHED),
    'planner_status': ('diagnostic_msgs/msg/DiagnosticArray', _RELIABLE),
    'tracking_error': ('geometry_msgs/msg/Vector3Stamped', _RELIABLE),
    'steering_rate': ('geometry_msgs/msg/Vector3Stamped', _RELIABLE),
    'collision': ('std_msgs/msg/Bool', _LATCHED),
}
#: History depth used on replay when the bag does not know it (remote publishers are recorded
#: with ``history: unknown, depth: 0``): volatile topics, transient-local (latched) topics.
_REPLAY_DEPTH = 100
_REPLAY_LATCHED_DEPTH = 1


class BagError(Exception):
    """A bag cannot be written, read or replayed; the message says why."""


def split_ros_args(argv: Sequence[str]) -> tuple:
    """
    Split ``argv`` (program name first) into ``(own, ros)``: the ``--ros-args`` sections.

    Only what follows ``--ros-args`` (up to ``--``) goes to rclpy, so that an option of ours such
    as ``--remap OLD:=NEW`` is not taken for a (deprecated) ROS remapping rule.
    """
    own, ros = [], []
    inside = False
    for arg in argv:
        if arg == '--ros-args':
            inside = True
            ros.append(arg)
        elif inside and arg == '--':
            inside = False
        else:
            (ros if inside else own).append(arg)
    return own, ros


# --- QoS ----------------------------------------------------------------------------------------


def _policy(enum, value, default):
    """Return the member of rosbags QoS ``enum`` named like rclpy policy ``value``."""
    name = getattr(value, 'name', None)
    if name is None or name not in enum.__members__:
        return default
    return enum[name]


def _qos_time(duration) -> QosTime:
    nanoseconds = min(int(duration.nanoseconds), _INFINITE_NS)
    return QosTime(*divmod(nanoseconds, 10**9))


def qos_from_rclpy(profile) -> Qos:
    """Convert an rclpy ``QoSProfile`` (e.g. a publisher's offered QoS) to a rosbags ``Qos``."""
    return Qos(
        history=_policy(QosHistory, profile.history, QosHistory.UNKNOWN),
        depth=int(profile.depth),
        reliability=_policy(QosReliability, profile.reliability, QosReliability.UNKNOWN),
        durability=_policy(QosDurability, profile.durability, QosDurability.UNKNOWN),
        deadline=_qos_time(profile.deadline),
        lifespan=_qos_time(profile.lifespan),
        liveliness=_policy(QosLiveliness, profile.liveliness, QosLiveliness.UNKNOWN),
        liveliness_lease_duration=_qos_time(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


def is_latched(offered: Sequence[Qos]) -> bool:
    """Return True if any recorded publisher offered transient-local durability."""
    return any(qos.durability == QosDurability.TRANSIENT_LOCAL for qos in offered)


def is_reliable(offered: Sequence[Qos]) -> bool:
    """Return True if the recorded publishers offered reliable delivery (or nothing is known)."""
    return not offered or any(qos.reliability == QosReliability.RELIABLE for qos in offered)


def replay_profile(offered: Sequence[Qos]):
    """
    Return the rclpy ``QoSProfile`` to replay a topic recorded with ``offered`` profiles.

    Reliability and durability are the strongest any recorded publisher offered (a reliable,
    transient-local offer serves every subscriber the original publishers served); history and
    depth are the recorded ones when known, else keep-last 100 (keep-last 1 for transient-local
    topics, so that a late subscriber gets the latest latched message, as from the original).
    Deadline, lifespan and liveliness are the first recorded publisher's.
    """
    from rclpy.duration import Duration
    from rclpy.qos import (
        DurabilityPolicy,
        HistoryPolicy,
        LivelinessPolicy,
        QoSProfile,
        ReliabilityPolicy,
    )

    latched = is_latched(offered)
    known = [qos for qos in offered if qos.history in (QosHistory.KEEP_LAST, QosHistory.KEEP_ALL)]
    if any(qos.history == QosHistory.KEEP_ALL for qos in known):
        history, depth = HistoryPolicy.KEEP_ALL, max(1, max(qos.depth for qos in known))
    elif known and max(qos.depth for qos in known) > 0:
        history, depth = HistoryPolicy.KEEP_LAST, max(qos.depth for qos in known)
    else:
        history = HistoryPolicy.KEEP_LAST
        depth = _REPLAY_LATCHED_DEPTH if latched else _REPLAY_DEPTH
    profile = QoSProfile(
        history=history, depth=depth,
        reliability=(ReliabilityPolicy.RELIABLE if is_reliable(offered)
                     else ReliabilityPolicy.BEST_EFFORT),
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
    if offered:
        first = offered[0]
        for name in ('deadline', 'lifespan', 'liveliness_lease_duration'):
            sec, nsec = getattr(first, name)
            if 0 < sec * 10**9 + nsec < _INFINITE_NS:
                setattr(profile, name, Duration(seconds=sec, nanoseconds=nsec))
        if first.liveliness in (QosLiveliness.AUTOMATIC, QosLiveliness.MANUAL_BY_TOPIC):
            profile.liveliness = LivelinessPolicy[first.liveliness.name]
    return profile


def describe_qos(offered: Sequence[Qos]) -> str:
    """Return a short text for recorded QoS profiles, e.g. ``reliable transient_local``."""
    if not offered:
        return 'no QoS recorded'
    texts = sorted({f'{qos.reliability.name.lower()} {qos.durability.name.lower()}'
                    for qos in offered})
    return ', '.join(texts)


# --- message types ------------------------------------------------------------------------------


def message_class(msgtype: str):
    """
    Return the Python message class of ``msgtype`` (``pkg/msg/Name``) by importing ``pkg.msg``.

    :raises BagError: if the type's package is not installed (or not sourced).
    """
    parts = msgtype.split('/')
    if len(parts) != 3 or not all(parts):
        raise BagError(f"unknown message type '{msgtype}': expected 'package/msg/Name'")
    package, kind, name = parts
    try:
        module = importlib.import_module(f'{package}.{kind}')
    except ImportError as error:
        raise BagError(f"unknown message type '{msgtype}': cannot import {package}.{kind} "
                       f'({error}); install and source the package that defines it') from None
    try:
        return getattr(module, name)
    except AttributeError:
        raise BagError(f"unknown message type '{msgtype}': {package}.{kind} has no {name} "
                       '(is the installed package older than the bag?)') from None


@functools.lru_cache(maxsize=None)
def typestore():
    """
    Return the rosbags typestore of ROS 2 Jazzy (definitions, hashes, CDR (de)serialisation).

    Types it lacks are added from their ``.msg`` files by :func:`ensure_type`.
    """
    return get_typestore(Stores.ROS2_JAZZY)


def _share_dirs() -> Iterator[pathlib.Path]:
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix:
            yield pathlib.Path(prefix) / 'share'
    yield pathlib.Path(sys.prefix) / 'share'


def _referenced_types(kind, detail) -> Iterator[str]:
    if kind == Nodetype.NAME:
        yield detail
    elif kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
        yield from _referenced_types(*detail[0])


def ensure_type(msgtype: str) -> None:
    """
    Make sure the typestore knows ``msgtype`` and every type it uses.

    A type missing from the Jazzy typestore is read from ``share/<pkg>/msg/<Name>.msg`` of an
    install prefix (``AMENT_PREFIX_PATH``, the Python prefix).

    :raises BagError: if a definition cannot be found.
    """
    store = typestore()
    pending = [msgtype]
    while pending:
        name = pending.pop()
        if name not in store.fielddefs:
            package, _, short = name.partition('/msg/')
            paths = [share / package / 'msg' / f'{short}.msg' for share in _share_dirs()]
            path = next((path for path in paths if path.is_file()), None)
            if path is None:
                raise BagError(f"unknown message type '{name}': no definition in the rosbags "
                               f'Jazzy typestore and no {package}/msg/{short}.msg installed')
            store.register(get_types_from_msg(path.read_text(), name))
        for _, (kind, detail) in store.fielddefs[name][1]:
            pending.extend(ref for ref in _referenced_types(kind, detail)
                           if ref not in store.fielddefs)


# --- reading bags -------------------------------------------------------------------------------


def open_bag(path) -> Reader:
    """
    Open the rosbag2 bag at ``path`` (a bag folder, or one ``.mcap`` / ``.db3`` file).

    :raises BagError: if the bag is missing, is not a bag, or cannot be read.
    """
    path = pathlib.Path(path)
    if not path.exists():
        raise BagError(f'no bag at {path}: it does not exist')
    if path.is_dir() and not (path / 'metadata.yaml').is_file():
        storage = sorted(path.glob('*.mcap')) + sorted(path.glob('*.db3'))
        if not storage:
            raise BagError(f'{path} is not a rosbag2 bag: it has no metadata.yaml, nor any '
                           '.mcap or .db3 file')
        if unfinished(storage[0]):
            raise BagError(f'{path} is an unfinished bag (no metadata.yaml, {storage[0].name} '
                           f'never closed: its recorder was killed?): run '
                           f'neurodyn-nav bag-reindex {path}')
        raise BagError(f'{path} is not a rosbag2 bag: it has no metadata.yaml; to read the '
                       f'storage file alone, pass {storage[0]}, or rebuild metadata.yaml: '
                       f'neurodyn-nav bag-reindex {path}')
    try:
        reader = Reader(path)
        reader.open()
    except Exception as error:  # rosbags, yaml, sqlite and struct errors alike
        files = [path] if path.is_file() else sorted(path.glob('*.mcap'))
        folder = path.parent if path.is_file() else path
        hint = (f'; a recording that was never closed: run neurodyn-nav bag-reindex {folder}'
                if any(unfinished(file) for file in files) else '')
        raise BagError(f'cannot read the bag {path}: {error or type(error).__name__} '
                       f'(corrupt or not a rosbag2 bag){hint}') from None
    return reader


def unfinished(path: pathlib.Path) -> bool:
    """
    Return True if the storage file ``path`` was never closed (its recorder was killed).

    An MCAP file without the magic at its end; an SQLite database beside a journal of a
    transaction left open.
    """
    path = pathlib.Path(path)
    try:
        if path.suffix == '.mcap':
            size = path.stat().st_size
            with path.open('rb') as stream:
                head = stream.read(8)
                stream.seek(max(0, size - 8))
                return head == MCAP_MAGIC and stream.read(8) != MCAP_MAGIC
        if path.suffix == '.db3':
            journal = path.with_name(path.name + '-journal')
            return journal.is_file() and journal.stat().st_size > 0
    except OSError:
        return False
    return False


def read_messages(reader: Reader, connections: Iterable[Connection] = (),
                  *, start: int | None = None) -> Iterator[tuple[Connection, int, bytes]]:
    """
    Yield ``(connection, timestamp_ns, raw_cdr)`` in time order, with a clear read error.

    :raises BagError: if the storage turns out to be corrupt while reading.
    """
    try:
        yield from reader.messages(list(connections), start=start)
    except Exception as error:
        raise BagError(f'cannot read the messages of {reader.path}: '
                       f'{error or type(error).__name__} (corrupt bag?)') from None


def require_messages(reader: Reader) -> None:
    """Raise :class:`BagError` if the bag has no message at all."""
    if reader.message_count == 0:
        raise BagError(f'the bag {reader.path} is empty: it has no messages')


def _is_number(text: str) -> bool:
    if text == '-':
        return True
    try:
        float(text)
    except ValueError:
        return False
    return True


def format_table(rows: Sequence[Sequence[object]], header: Sequence[str]) -> str:
    """Return ``rows`` as a text table under ``header``; numeric columns are right-aligned."""
    cells = [[str(cell) for cell in row] for row in [header, *rows]]
    widths = [max(len(row[i]) for row in cells) for i in range(len(header))]
    numeric = [bool(rows) and all(_is_number(row[i]) for row in cells[1:])
               for i in range(len(header))]
    return '\n'.join(
        '  '.join(cell.rjust(width) if right else cell.ljust(width)
                  for cell, width, right in zip(row, widths, numeric)).rstrip()
        for row in cells)
