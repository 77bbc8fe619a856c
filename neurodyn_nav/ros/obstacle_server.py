"""
``obstacle_server``: the dynamic obstacle layer's long-lived owner, as map_server owns the map.

::

    ros2 run neurodyn_nav obstacle_server [--ros-args -p map_file:=MAP.yaml]

It holds the layer on the map's grid (the ``map`` topic, or ``map_file``, which it then also
serves on ``map``, transient-local) and publishes it on ``obstacles`` (nav_msgs/OccupancyGrid,
reliable, transient-local) from a publisher that lives as long as the system, so that a node
that starts later gets it. Changes come on the service ``update_obstacles``
(nav_msgs/srv/LoadMap: ``map_url`` is the change, ``add X0 Y0 X1 Y1 ...``, ``remove ...`` or
``clear``; the response carries the whole new layer, ``result`` 0, or 1 with no map yet and 255
for a malformed change). They accumulate: ``add`` adds to the layer the server holds. A layer
published on ``obstacles`` by anyone else (a plain grid, the scenario driver), newer than the
one held, becomes the held layer, and the server publishes it on as its own.
``ros2 run neurodyn_nav obstacles add ...`` is its client (docs/ros.md, "Every node has every
layer").
"""

from nav_msgs.msg import OccupancyGrid
from nav_msgs.srv import LoadMap
from neurodyn_nav.core.world import load_map, MapError, resample
from neurodyn_nav.ros import convert
from neurodyn_nav.ros.clock import stamp_ns, time_msg
from neurodyn_nav.ros.convert import LATCHED
from neurodyn_nav.ros.obstacles import apply_change, ObstacleLayer, parse_change, SERVER_SERVICE
from neurodyn_nav.ros.params import ParameterError, ParameterSet
from neurodyn_nav.ros.spin import spin_node
from rclpy.node import Node


class ObstacleServer(Node):
    """Hold the layer, publish it transient-local, apply the changes sent to it."""

    def __init__(self, **kwargs) -> None:
        """Declare the parameters; publish, subscribe and serve."""
        super().__init__('obstacle_server', **kwargs)
        params = ParameterSet(self)
        map_file = params.declare('map_file', '', 'a map_server YAML map to serve on map and '
                                  "to hold the layer on ('': the map topic's)")
        self._frame = params.declare('frame_id', 'map', 'frame of the map and the layer')
        self._layer = None     # ObstacleLayer on the map's grid
        self._stamp = 0        # [ns] of the layer held
        self._digest = None    # of the layer held (its own messages come back)
        self._publisher = self.create_publisher(OccupancyGrid, 'obstacles', LATCHED)
        self._map_publisher = None
        self._foreign = None   # (data, geometry, stamp) of a layer that came before the map
        self.create_subscription(OccupancyGrid, 'obstacles', self._on_obstacles, LATCHED)
        self.create_service(LoadMap, SERVER_SERVICE, self._on_change)
        if map_file:
            try:
                occupancy = load_map(map_file)
            except (MapError, OSError, ValueError) as error:
                raise ParameterError(f'map_file {map_file}: {error}') from None
            self._map_publisher = self.create_publisher(OccupancyGrid, 'map', LATCHED)
            self._map_publisher.publish(convert.grid_to_msg(
                occupancy.data, occupancy.geometry, frame_id=self._frame,
                stamp=self.get_clock().now().to_msg()))
            self._take_geometry(occupancy.geometry)
        else:
            self.create_subscription(OccupancyGrid, 'map', self._on_map, LATCHED)
        service = self.resolve_service_name(SERVER_SERVICE)
        self.get_logger().info(f'obstacle_server: serving {service}; '
                               + ('the layer on the map of ' + map_file if map_file else
                                  'waiting for a map on ' + self.resolve_topic_name('map')))

    # ---------------------------------------------------------------------------- inputs
    def _on_map(self, msg: OccupancyGrid) -> None:
        try:
            convert.check_frame(msg.header, self._frame, 'map')
            geometry = convert.grid_from_msg(msg)[1]
        except (MapError, ValueError) as error:
            self.get_logger().error(f'ignoring map: {error}')
            return
        self._take_geometry(geometry)

    def _take_geometry(self, geometry) -> None:
        """Hold the layer on ``geometry``: the one held (or one that came before), resampled."""
        if self._layer is not None and self._layer.geometry == geometry:
            return
        source = (self._layer.data(), self._layer.geometry) if self._layer is not None else \
            self._foreign[:2] if self._foreign is not None else None
        data = None
        if source is not None:
            data = source[0] if source[1] == geometry else resample(*source, geometry)
        self._layer = ObstacleLayer(geometry, data)
        self._publish(self._stamp or self._now_ns())
        self.get_logger().info(f'map: {geometry.nx} x {geometry.ny} cells; the layer holds '
                               f'{self._layer.occupied} occupied cells')

    def _on_obstacles(self, msg: OccupancyGrid) -> None:
        """Take a newer layer someone else published, and publish it on as the owner."""
        try:
            convert.check_frame(msg.header, self._frame, 'obstacles')
            data, geometry = convert.grid_from_msg(msg)
        except (MapError, ValueError) as error:
            self.get_logger().error(f'ignoring obstacles: {error}')
            return
        stamp = stamp_ns(msg.header.stamp)
        if convert.layer_digest(data, geometry) == self._digest or stamp and stamp < self._stamp:
            return  # its own, or older than the layer held (unstamped: new, as for the nodes)
        stamp = stamp or self._now_ns()
        if self._layer is None:
            self._foreign, self._stamp = (data, geometry, stamp), stamp
            return
        self._layer = ObstacleLayer(self._layer.geometry, data if geometry ==
                                    self._layer.geometry else resample(data, geometry,
                                                                       self._layer.geometry))
        self._publish(stamp)
        self.get_logger().info(f'obstacles: took a layer published by another node '
                               f'({self._layer.occupied} occupied cells, layer {self._digest})')

    def _on_change(self, request, response):
        if self._layer is None:
            response.result = LoadMap.Response.RESULT_MAP_DOES_NOT_EXIST
            self.get_logger().error(f'change {request.map_url!r} refused: no map yet on '
                                    f'{self.resolve_topic_name("map")}')
            return response
        try:
            action, boxes = parse_change(request.map_url)
        except ValueError as error:
            response.result = LoadMap.Response.RESULT_UNDEFINED_FAILURE
            self.get_logger().error(f'change {request.map_url!r} refused: {error}')
            return response
        before = self._layer.occupied
        for warning in apply_change(self._layer, action, boxes):
            self.get_logger().warning(warning)
        response.map = self._publish(self._now_ns())
        response.result = LoadMap.Response.RESULT_SUCCESS
        self.get_logger().info(f'{action}: {self._layer.occupied} occupied cells (was {before}), '
                               f'layer {self._digest}')
        return response

    # --------------------------------------------------------------------------- output
    def _now_ns(self) -> int:
        return max(self.get_clock().now().nanoseconds, self._stamp + 1)

    def _publish(self, stamp: int) -> OccupancyGrid:
        """Publish the held layer stamped ``stamp`` [ns]; return the message."""
        self._stamp = stamp
        self._digest = convert.layer_digest(self._layer.data(), self._layer.geometry)
        msg = self._layer.to_msg(frame_id=self._frame, stamp=time_msg(stamp))
        self._publisher.publish(msg)
        return msg


def main(args=None) -> int:
    """Run the obstacle server until Ctrl-C or SIGTERM."""
    return spin_node(ObstacleServer, 'obstacle_server', args=args, usage=__doc__)


if __name__ == '__main__':
    raise SystemExit(main())
