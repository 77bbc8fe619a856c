"""
``obstacles``: add and remove boxes in the dynamic obstacle layer from the shell.

::

    ros2 run neurodyn_nav obstacles add X0 Y0 X1 Y1 [X0 Y0 X1 Y1 ...]
    ros2 run neurodyn_nav obstacles remove X0 Y0 X1 Y1 [...]
    ros2 run neurodyn_nav obstacles clear
    ros2 run neurodyn_nav obstacles clear --map config/maps/open_50x30.yaml --hold inf
    ros2 run neurodyn_nav obstacle_server --ros-args -p map_file:=config/maps/open_50x30.yaml

A box is ``[x0, y0, x1, y1]`` in metres (map frame); it covers every cell that contains a point
of it. ``remove`` changes the dynamic layer only: cells of the static map stay obstacles.

With an obstacle server running (``ros2 run neurodyn_nav obstacle_server``, the layer's
long-lived owner: :mod:`neurodyn_nav.ros.obstacle_server`), the helper is its client: it sends
the change, the server applies it to the layer it holds (changes accumulate) and publishes it,
and the helper exits 0 only once every node that reports the layer it holds (the planner and the
simulator, on ``obstacles_held``) holds the new one; else exit 3 with what each holds
(``--ack-timeout``). The check is made by the nodes, not by DDS acknowledgements.

With no server within ``--server-wait`` (or with ``--no-server`` or ``--map``), the helper
publishes the layer itself, as before the server: it takes the present layer (the newest
``obstacles`` message, else an empty layer on the ``map``'s grid), changes it and publishes the
whole layer on ``obstacles`` (transient-local, stamped now), waits until every subscriber has
acknowledged it and exits; ``--hold S`` keeps it published S more seconds (``inf``: until
Ctrl-C) for subscribers that start later. A subscriber that matches after the helper has gone
never gets that layer: the server is the way (docs/ros.md, "Every node has every layer").
``--map FILE.yaml`` (a map_server map) also publishes that map on ``map`` (transient-local)
while it holds. The printed ``layer`` fingerprint is the one the nodes log and report.
"""

import argparse
import math
import sys

from diagnostic_msgs.msg import KeyValue
from nav_msgs.msg import OccupancyGrid
from nav_msgs.srv import LoadMap
from neurodyn_nav.core.world import (FREE, GridGeometry, load_map, MapError, OccupancyMap,
                                     OCCUPIED, occupied_cells, resample, World)
from neurodyn_nav.ros import convert, spin
from neurodyn_nav.ros.clock import NodeTime
from neurodyn_nav.ros.convert import LATCHED
import numpy as np
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.utilities import remove_ros_args

SETTLE = 0.3  # [s] the subscriber counts must hold this long before the layer goes out
#: The obstacle server's service (ros/obstacle_server.py).
SERVER_SERVICE = 'update_obstacles'
#: The obstacle server's node name (a server renamed is found within --server-wait only).
SERVER_NODE = 'obstacle_server'


class ObstacleLayer:
    """The dynamic obstacle layer on one grid: boxes added and removed (core World cells)."""

    def __init__(self, geometry: GridGeometry, data=None) -> None:
        """Start from ``data`` [iy, ix] (OCCUPIED_THRESHOLD and up occupied), or an empty layer."""
        self.geometry = geometry
        self._world = World(OccupancyMap(geometry, np.zeros((geometry.ny, geometry.nx))))
        if data is not None:
            self._world.set_dynamic(occupied_cells(data))

    def add(self, box) -> int:
        """Add box [x0, y0, x1, y1] [m]; return the number of cells it covers on the grid."""
        return self._world.add_box(box)

    def remove(self, box) -> int:
        """Remove box [x0, y0, x1, y1] [m] from the layer; return the cells it covers."""
        return self._world.remove_box(box)

    def clear(self) -> None:
        """Empty the layer."""
        self._world.set_dynamic(np.zeros((self.geometry.ny, self.geometry.nx), dtype=bool))

    @property
    def occupied(self) -> int:
        """Return the number of occupied cells."""
        return int(self._world.added_mask.sum())

    def data(self) -> np.ndarray:
        """Return the layer as occupancy values [iy, ix]: OCCUPIED or FREE."""
        return np.where(self._world.added_mask, OCCUPIED, FREE).astype(np.int8)

    def to_msg(self, *, frame_id: str, stamp) -> OccupancyGrid:
        """Return the whole layer as an OccupancyGrid."""
        return convert.grid_to_msg(self.data(), self.geometry, frame_id=frame_id, stamp=stamp)


ACTIONS = ('add', 'remove', 'clear')


def change_text(action: str, boxes) -> str:
    """Return a change as the obstacle server takes it: ``add X0 Y0 X1 Y1 ...`` or ``clear``."""
    return ' '.join([action] + [repr(float(v)) for box in boxes for v in box])


def parse_change(text: str):
    """
    Return ``(action, boxes)`` of a change text (:func:`change_text`).

    :raises ValueError: naming what is wrong (an unknown action, boxes not of four finite
        numbers, boxes given to ``clear``).
    """
    words = str(text).split()
    if not words or words[0] not in ACTIONS:
        raise ValueError(f'a change is one of {", ".join(ACTIONS)} and its boxes, got {text!r}')
    action, values = words[0], words[1:]
    if action == 'clear':
        if values:
            raise ValueError('clear takes no boxes')
        return action, []
    if not values or len(values) % 4:
        raise ValueError(f'give boxes as X0 Y0 X1 Y1 (four numbers per box), got {text!r}')
    try:
        numbers = [float(v) for v in values]
    except ValueError:
        raise ValueError(f'box coordinates must be numbers, got {" ".join(values)}') from None
    if not all(math.isfinite(v) for v in numbers):
        raise ValueError('box coordinates must be finite')
    return action, [numbers[i:i + 4] for i in range(0, len(numbers), 4)]


def apply_change(layer: 'ObstacleLayer', action: str, boxes) -> list:
    """Apply a change to ``layer``; return warnings (a box outside the grid)."""
    warnings = []
    if action == 'clear':
        layer.clear()
    for box in boxes:
        cells = layer.add(box) if action == 'add' else layer.remove(box)
        if cells == 0:
            warnings.append(f'box {box} lies outside the grid: nothing to {action}')
    return warnings


class ObstaclesHelper(Node):
    """Listen for the present layer and the map, then publish the changed layer once."""

    def __init__(self, **kwargs) -> None:
        """Subscribe to ``obstacles`` and ``map`` (both transient-local)."""
        super().__init__('obstacles_helper', **kwargs)
        self.map_geometry = None
        self.layer = None  # (data, geometry, stamp ns) of the newest obstacles message
        self.publisher = self.create_publisher(OccupancyGrid, 'obstacles', LATCHED)
        self.create_subscription(OccupancyGrid, 'map', self._on_map, LATCHED)
        self.create_subscription(OccupancyGrid, 'obstacles', self._on_obstacles, LATCHED)
        self.held = {}  # node -> the layer digest it reports holding
        self.create_subscription(KeyValue, convert.HELD_TOPIC, self._on_held,
                                 convert.HELD_QOS)

    def _on_held(self, msg: KeyValue) -> None:
        self.held[msg.key] = msg.value

    def _on_map(self, msg: OccupancyGrid) -> None:
        try:
            self.map_geometry = convert.grid_from_msg(msg)[1]
        except MapError as error:
            self.get_logger().warning(f'ignoring map: {error}')

    def _on_obstacles(self, msg: OccupancyGrid) -> None:
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if self.layer is not None and stamp < self.layer[2]:
            return
        try:
            data, geometry = convert.grid_from_msg(msg)
        except MapError as error:
            self.get_logger().warning(f'ignoring obstacles: {error}')
            return
        self.layer = (data, geometry, stamp)

    def other_publishers(self) -> int:
        """Return how many other publishers ``obstacles`` has (whose layer we should read)."""
        return max(0, self.count_publishers(self.publisher.topic_name) - 1)


def _parse(argv):
    parser = argparse.ArgumentParser(
        prog='obstacles', description='Add or remove boxes [m] in the dynamic obstacle layer.')
    parser.add_argument('action', choices=('add', 'remove', 'clear'))
    parser.add_argument('coordinates', nargs='*', metavar='X0 Y0 X1 Y1',
                        help='one or more boxes, four numbers each [m]')
    parser.add_argument('--wait', type=float, default=10.0, metavar='S',
                        help='wait up to S seconds for the map, the present layer and the '
                             'subscribers '
                             '(default: %(default)s)')
    parser.add_argument('--subscribers', type=int, default=0, metavar='N',
                        help='wait (up to --wait) until at least N nodes subscribe to obstacles; '
                             'fewer is an error, exit 3 (default: %(default)s, every node '
                             'the graph shows)')
    parser.add_argument('--ack-timeout', type=float, default=5.0, metavar='S',
                        help='every subscriber must acknowledge the layer within S seconds, '
                             'else exit 3 (default: %(default)s)')
    parser.add_argument('--hold', type=float, default=0.0, metavar='S',
                        help='keep publishing S seconds after every subscriber has the layer '
                             '(inf: until Ctrl-C; default: %(default)s)')
    parser.add_argument('--server-wait', type=float, default=3.0, metavar='S',
                        help='wait up to S seconds for the obstacle server to show on the graph '
                             '(then publish the layer myself; default: %(default)s)')
    parser.add_argument('--no-server', action='store_true',
                        help='publish the layer myself even if an obstacle server runs')
    parser.add_argument('--frame-id', default='map', help='frame of the layer')
    parser.add_argument('--map', metavar='FILE.yaml', default=None,
                        help='also publish this map_server map on map (and use its grid), '
                             'e.g. with clear --hold inf as the map server of a session')
    options = parser.parse_args(argv)
    try:
        options.action, options.boxes = parse_change(
            ' '.join([options.action] + list(options.coordinates)))
    except ValueError as error:
        parser.error(str(error))
    return options


def _settle_subscribers(node: ObstaclesHelper, options) -> int:
    """
    Wait until every subscriber of ``obstacles`` on the graph is matched; return their number.

    The graph (``count_subscribers``) learns of a node before its subscription is matched to our
    publisher: a layer published in between would miss it (issue 13: "published to 1/2
    subscriber(s)"). So the helper waits until the matched count has caught up with the graph
    and neither changed for ``SETTLE`` seconds, and for at least ``--subscribers`` other ones.
    Our own subscription (to read the present layer) counts on both sides and is not reported.
    """
    topic = node.publisher.topic_name
    clock = NodeTime(node)
    state = {'seen': None, 'since': clock.now()}

    def settled() -> bool:
        graph = node.count_subscribers(topic)
        matched = node.publisher.get_subscription_count()
        if (graph, matched) != state['seen']:
            state['seen'], state['since'] = (graph, matched), clock.now()
        others = matched - 1
        return matched >= graph and others >= options.subscribers and \
            clock.now() - state['since'] >= SETTLE

    spin.spin_until_stopped(node, until=settled, timeout=options.wait)
    return max(0, node.publisher.get_subscription_count() - 1)


def _reporters(node) -> set:
    """Return the nodes that report the layer they hold (the planner, the simulator)."""
    infos = node.get_publishers_info_by_topic(node.resolve_topic_name(convert.HELD_TOPIC))
    return {f'{i.node_namespace.rstrip("/")}/{i.node_name}' for i in infos}


def _wait_held(node, digest: str, options):
    """
    Wait until every reporting node holds ``digest``, the set of them steady for ``SETTLE``.

    Returns ``(ok, {node: digest held or None})``.
    """
    clock = NodeTime(node)
    state = {'seen': None, 'since': clock.now()}

    def done() -> bool:
        reporters = _reporters(node)
        if reporters != state['seen']:
            state['seen'], state['since'] = reporters, clock.now()
        return len(reporters) >= options.subscribers and all(
            node.held.get(name) == digest for name in reporters) and \
            clock.now() - state['since'] >= SETTLE

    ok = spin.spin_until_stopped(node, until=done, timeout=options.ack_timeout)
    return ok, {name: node.held.get(name) for name in sorted(_reporters(node))}


#: [s] a request not answered within this is sent again (within ``--wait``)
RESEND = 2.0


def _call(node, client, request, *, timeout: float):
    """
    Call the service; return the first answered future, or None after ``timeout`` [s].

    A server that has just started lists its service before its reply writer has matched this
    client, and a reply sent in that window is lost (seen in make test, test_ros_params); the
    request is sent again every :data:`RESEND` s. The changes are set operations (add, remove,
    clear), so a change applied twice is applied once.
    """
    clock = NodeTime(node)
    end = clock.now() + timeout
    futures = [client.call_async(request)]

    def answered():
        return next((f for f in futures if f.done()), None)
    while True:
        left = end - clock.now()
        spin.spin_until_stopped(node, until=lambda: answered() is not None,
                                timeout=max(0.0, min(RESEND, left)))
        if answered() is not None or spin.stop_requested or clock.now() >= end:
            return answered()
        futures.append(client.call_async(request))


def _via_server(node: ObstaclesHelper, options):
    """Send the change to the obstacle server; return the exit code, or None with no server."""
    client = node.create_client(LoadMap, SERVER_SERVICE)
    service = node.resolve_service_name(SERVER_SERVICE)
    clock = NodeTime(node)
    began = clock.now()

    def on_graph() -> bool:  # a server (the graph lists our own client's service too)
        return node.count_services(service) > 0

    def server_publishes() -> bool:
        # the server's publisher of the layer can show before its service (seen under load)
        return any(i.node_name == SERVER_NODE for i in
                   node.get_publishers_info_by_topic(node.publisher.topic_name))

    def decided() -> bool:
        # ready; or on the graph (then it becomes ready); or no server within --server-wait.
        # Decision: no earlier "absent" (seeing the nodes that take the layer for a while):
        # discovery can show the server a second or more after them (seen in make test)
        return client.service_is_ready() or on_graph() or server_publishes() or \
            clock.now() - began >= options.server_wait
    spin.spin_until_stopped(node, until=decided, timeout=options.wait)
    if not client.service_is_ready():
        if not (on_graph() or server_publishes()):
            return None
        spin.spin_until_stopped(node, until=client.service_is_ready, timeout=options.wait)
        if not client.service_is_ready():
            print(f'obstacles: error: the obstacle server ({service}) is on the graph but its '
                  f'service did not become ready within {options.wait:g} s', file=sys.stderr)
            return 3
    future = _call(node, client, LoadMap.Request(
        map_url=change_text(options.action, options.boxes)), timeout=options.wait)
    if spin.stop_requested:
        return 0
    if future is None:
        print(f'obstacles: error: the obstacle server did not answer within {options.wait:g} s',
              file=sys.stderr)
        return 3
    response = future.result()
    if response.result != LoadMap.Response.RESULT_SUCCESS:
        why = {LoadMap.Response.RESULT_MAP_DOES_NOT_EXIST: 'it has no map yet'}.get(
            response.result, f'result {response.result} (see its log)')
        print(f'obstacles: error: the obstacle server refused the change: {why}',
              file=sys.stderr)
        return 3
    data, geometry = convert.grid_from_msg(response.map)
    digest = convert.layer_digest(data, geometry)
    occupied = int(occupied_cells(data).sum())
    ok, held = _wait_held(node, digest, options)
    nodes = ', '.join(name.lstrip('/') for name in held) or 'no node yet'
    print(f'obstacles: {options.action}: the obstacle server holds {occupied} occupied cells of '
          f'{geometry.nx} x {geometry.ny}, layer {digest}; ', end='')
    if ok:
        print(f'held by {nodes}', flush=True)
        return 0
    missing = ', '.join(f'{name.lstrip("/")} holds {value or "no layer"}'
                        for name, value in held.items() if value != digest)
    print('NOT held by every node', flush=True)
    print(f'obstacles: error: within {options.ack_timeout:g} s: {missing or "too few nodes"} '
          f'(--subscribers {options.subscribers})', file=sys.stderr, flush=True)
    return 3


def _run(node: ObstaclesHelper, options) -> int:
    log = node.get_logger()
    if options.map is None and not options.no_server:
        code = _via_server(node, options)
        if code is not None:
            return code
        print(f'obstacles: no obstacle server ({SERVER_SERVICE}) on the graph: publishing the '
              'layer myself, which lives only as long as this helper '
              '(--hold; `ros2 run neurodyn_nav obstacle_server` owns it for good)', flush=True)
    if options.map is not None:
        try:
            occupancy = load_map(options.map)
        except (MapError, OSError, ValueError) as error:
            print(f'obstacles: error: --map {options.map}: {error}', file=sys.stderr)
            return 1
        map_pub = node.create_publisher(OccupancyGrid, 'map', LATCHED)
        map_pub.publish(convert.grid_to_msg(occupancy.data, occupancy.geometry,
                                            frame_id=options.frame_id,
                                            stamp=node.get_clock().now().to_msg()))
        node.map_geometry = occupancy.geometry
    # the map, and the present layer if someone publishes one
    spin.spin_until_stopped(node, until=lambda: node.map_geometry is not None and (
        node.layer is not None or node.other_publishers() == 0), timeout=options.wait)
    spin.spin_until_stopped(
        node, until=lambda: node.layer is not None or node.other_publishers() == 0, timeout=0.5)
    if spin.stop_requested:
        return 0
    if node.map_geometry is not None:
        geometry = node.map_geometry
        data = None
        if node.layer is not None:
            data = node.layer[0] if node.layer[1] == geometry else resample(
                node.layer[0], node.layer[1], geometry)
    elif node.layer is not None:
        data, geometry = node.layer[0], node.layer[1]
    elif options.action == 'clear':
        data, geometry = None, GridGeometry(1, 1, 1.0, 0.0, 0.0)  # no occupied cell: clears
    else:
        print(f'obstacles: error: no map on {node.resolve_topic_name("map")} and no obstacles '
              f'layer on {node.publisher.topic_name} within {options.wait:g} s: start the '
              'scenario driver (or a map server) first, or give more --wait',
              file=sys.stderr)
        return 1
    layer = ObstacleLayer(geometry, data)
    before = layer.occupied
    for warning in apply_change(layer, options.action, options.boxes):
        log.warning(warning)
    expected = _settle_subscribers(node, options)
    if spin.stop_requested:
        print('obstacles: stopped before the layer was published', file=sys.stderr)
        return 0
    if expected < options.subscribers:
        print(f'obstacles: error: {expected} subscriber(s) of {node.publisher.topic_name} '
              f'within {options.wait:g} s, expected {options.subscribers}: layer not published',
              file=sys.stderr)
        return 3
    node.publisher.publish(layer.to_msg(frame_id=options.frame_id,
                                        stamp=node.get_clock().now().to_msg()))
    # every matched subscriber acknowledges (reliable); one that joins meanwhile gets the layer
    # from the transient-local history, so wait again until the count no longer grows
    acked = True
    for _ in range(5):
        acked = node.publisher.wait_for_all_acked(Duration(seconds=options.ack_timeout))
        now = max(0, node.publisher.get_subscription_count() - 1)
        if not acked or now <= expected:
            break
        expected = now
    digest = convert.layer_digest(layer.data(), geometry)
    print(f'obstacles: {options.action}: layer of {geometry.nx} x {geometry.ny} cells now has '
          f'{layer.occupied} occupied (was {before}), layer {digest}; ', end='', flush=True)
    if not acked:
        print(f'NOT acknowledged by every subscriber within {options.ack_timeout:g} s',
              flush=True)
        print(f'obstacles: error: the layer was lost by at least one of the {expected} '
              f'subscriber(s) of {node.publisher.topic_name}: the nodes may disagree; run it '
              'again', file=sys.stderr, flush=True)
        return 3
    print(f'published to {expected}/{expected} subscriber(s), all acknowledged', flush=True)
    spin.spin_until_stopped(node, timeout=options.hold)
    return 0


def main(args=None) -> int:
    """Change the obstacle layer once and exit (0 on success)."""
    argv = sys.argv if args is None else args
    options = _parse(remove_ros_args(argv)[1:])
    return spin.run_main('obstacles', ObstaclesHelper, lambda node: _run(node, options),
                         args=argv)


if __name__ == '__main__':
    raise SystemExit(main())
