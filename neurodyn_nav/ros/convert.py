"""
Messages to and from the core's arrays and tuples, the QoS profiles, the checks of messages.

Each ``*_from_msg`` function raises ValueError (MapError for grids) with the reason when a message
cannot be used, so that a node can log it and keep its last good state.
"""

import math
import zlib

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, Quaternion
from nav_msgs.msg import OccupancyGrid, Odometry, Path
from neurodyn_nav.core import planner as states
from neurodyn_nav.core.quaternion import quaternion_from_yaw, yaw_from_quaternion
from neurodyn_nav.core.world import GridGeometry, MapError, OccupancyMap, occupied_cells
import numpy as np
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

#: map, obstacles, activity, collision: as map_server offers its map (late subscribers get it).
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: Everything else: reliable, volatile, keep-last 10.
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
#: Sensor data (scan): best effort, keep-last 5, as rclpy's qos_profile_sensor_data (a reliable
#: subscriber, such as a recorder's, would not match; a best-effort one matches both kinds)
SENSOR = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT)

#: Planner states (PlanStatus.state) and the diagnostic level each is reported with.
_LEVELS = {
    states.PLANNING: DiagnosticStatus.OK,
    states.REACHED: DiagnosticStatus.OK,
    states.WAITING_FOR_MAP: DiagnosticStatus.WARN,
    states.WAITING_FOR_GOAL: DiagnosticStatus.WARN,
    states.WAITING_FOR_POSE: DiagnosticStatus.WARN,
    states.WAITING_FOR_ACTIVITY: DiagnosticStatus.WARN,
    states.UNREACHABLE: DiagnosticStatus.ERROR,
    states.COLLIDED: DiagnosticStatus.ERROR,
    states.CANCELLED: DiagnosticStatus.OK,
    states.REFUSED: DiagnosticStatus.ERROR,
}


def yaw_to_quaternion(yaw: float) -> Quaternion:
    """Return the quaternion of a rotation by ``yaw`` [rad] about +z."""
    x, y, z, w = quaternion_from_yaw(yaw)
    return Quaternion(x=x, y=y, z=z, w=w)


def quaternion_to_yaw(q) -> float:
    """Return the yaw [rad] of quaternion ``q``, None for all-zero (yaw_from_quaternion)."""
    return yaw_from_quaternion(q.x, q.y, q.z, q.w)


def pose_from_msg(pose) -> tuple:
    """
    Return ``(x, y, yaw)`` [m, rad] of a geometry_msgs/Pose; yaw None for a zero quaternion.

    :raises ValueError: if the position or orientation is not finite.
    """
    x, y = pose.position.x, pose.position.y
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(pose.position.z)):
        raise ValueError(f'position ({x}, {y}, {pose.position.z}) is not finite')
    return float(x), float(y), quaternion_to_yaw(pose.orientation)


def check_frame(header, frame_id: str, what: str) -> None:
    """Raise ValueError unless ``header.frame_id`` is ``frame_id`` (or empty)."""
    frame = header.frame_id.lstrip('/')
    if frame and frame != frame_id.lstrip('/'):
        raise ValueError(f"{what} is in frame '{header.frame_id}', expected '{frame_id}' "
                         '(no transform is looked up: publish in that frame)')


def geometry_from_info(info) -> GridGeometry:
    """
    Return the GridGeometry of a nav_msgs/MapMetaData.

    :raises MapError: for a rotated origin, a bad size or resolution.
    """
    q = info.origin.orientation
    yaw = quaternion_to_yaw(q) if any((q.x, q.y, q.z, q.w)) else 0.0
    if yaw is None or abs(yaw) > 1e-6 or abs(q.x) > 1e-6 or abs(q.y) > 1e-6:
        raise MapError(f'grid origin is rotated (yaw {yaw}): only axis-aligned grids are '
                       'supported')
    return GridGeometry(nx=int(info.width), ny=int(info.height),
                        resolution=float(info.resolution),
                        origin_x=float(info.origin.position.x),
                        origin_y=float(info.origin.position.y))


def grid_from_msg(msg: OccupancyGrid) -> tuple:
    """
    Return ``(data int8 [iy, ix], GridGeometry)`` of an OccupancyGrid.

    :raises MapError: if the data length does not match width x height, or the geometry is bad.
    """
    info = msg.info
    expected = int(info.width) * int(info.height)
    if len(msg.data) != expected:
        raise MapError(f'grid data has {len(msg.data)} cells, but width x height = '
                       f'{info.width} x {info.height} = {expected}')
    geometry = geometry_from_info(info)
    data = np.asarray(msg.data, dtype=np.int8).reshape(geometry.ny, geometry.nx)
    return data, geometry


def map_from_msg(msg: OccupancyGrid) -> OccupancyMap:
    """Return the OccupancyMap of an OccupancyGrid (see :func:`grid_from_msg`)."""
    data, geometry = grid_from_msg(msg)
    return OccupancyMap(geometry=geometry, data=data)


def grid_to_msg(data, geometry: GridGeometry, *, frame_id: str, stamp) -> OccupancyGrid:
    """Return an OccupancyGrid of ``data`` [iy, ix] (int8 -1..100) in ``geometry``."""
    msg = OccupancyGrid()
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp
    msg.info.map_load_time = stamp
    msg.info.resolution = float(geometry.resolution)
    msg.info.width = int(geometry.nx)
    msg.info.height = int(geometry.ny)
    msg.info.origin.position.x = float(geometry.origin_x)
    msg.info.origin.position.y = float(geometry.origin_y)
    msg.info.origin.orientation.w = 1.0
    msg.data = np.asarray(data, dtype=np.int8).ravel().tolist()
    return msg


def layer_digest(data, geometry: GridGeometry) -> str:
    """
    Return a short fingerprint (8 hex digits) of an obstacle layer: its occupied cells and grid.

    The ``obstacles`` helper prints it, the planner and the simulator log it for every layer
    they take, so that one can see (and test) that every node holds the same layer.
    """
    occupied = np.ascontiguousarray(occupied_cells(data))
    grid = repr((geometry.nx, geometry.ny, geometry.resolution, geometry.origin_x,
                 geometry.origin_y)).encode()
    return f'{zlib.crc32(np.packbits(occupied).tobytes(), zlib.crc32(grid)):08x}'


#: The layer each node holds, reported by the node (diagnostic_msgs/KeyValue: key its fully
#: qualified name, value :func:`layer_digest`; transient-local): the ``obstacles`` helper checks
#: it after a change (docs/ros.md, "Every node has every layer").
HELD_TOPIC = 'obstacles_held'
#: Reading the reports: every publisher's last one (transient-local, a deep history).
HELD_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def held_msg(node, data, geometry: GridGeometry) -> KeyValue:
    """Return the report that ``node`` holds the layer ``data`` on ``geometry``."""
    return KeyValue(key=node.get_fully_qualified_name(), value=layer_digest(data, geometry))


def activity_to_msg(log_activity, geometry: GridGeometry, *, frame_id: str,
                    stamp) -> OccupancyGrid:
    """
    Return the activity landscape as an OccupancyGrid for RViz.

    Each cell shows ln(activity) of its most active heading, scaled linearly from the least
    (1) to the most active cell (100) of the present landscape; -1 where no heading has positive
    activity (obstacles, cells the activity has not reached).
    """
    top = np.max(log_activity, axis=0)
    finite = np.isfinite(top)
    data = np.full(top.shape, -1, dtype=np.int8)
    if finite.any():
        low, high = float(top[finite].min()), float(top[finite].max())
        span = max(high - low, 1e-12)
        data[finite] = np.clip(np.rint(1.0 + 99.0 * (top[finite] - low) / span), 1, 100)
    return grid_to_msg(data, geometry, frame_id=frame_id, stamp=stamp)


def pose_stamped(x: float, y: float, yaw, *, frame_id: str, stamp) -> PoseStamped:
    """Return a PoseStamped at (x, y) with ``yaw`` [rad] (None: the all-zero quaternion)."""
    msg = PoseStamped()
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp
    msg.pose.position.x = float(x)
    msg.pose.position.y = float(y)
    if yaw is None:
        msg.pose.orientation = Quaternion(x=0.0, y=0.0, z=0.0, w=0.0)
    else:
        msg.pose.orientation = yaw_to_quaternion(float(yaw))
    return msg


def path_to_msg(poses, *, frame_id: str, stamp) -> Path:
    """Return a nav_msgs/Path of poses ``((x, y, yaw), ...)``."""
    msg = Path()
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp
    msg.poses = [pose_stamped(x, y, yaw, frame_id=frame_id, stamp=stamp) for x, y, yaw in poses]
    return msg


def path_from_msg(msg: Path) -> np.ndarray:
    """
    Return the poses of a Path as an array (N, 3) [x, y, yaw]; N = 0 for an empty path.

    :raises ValueError: if a pose is not finite or has no heading.
    """
    poses = np.zeros((len(msg.poses), 3))
    for i, stamped in enumerate(msg.poses):
        x, y, yaw = pose_from_msg(stamped.pose)
        if yaw is None:
            raise ValueError(f'plan pose {i} has no orientation (all-zero quaternion)')
        poses[i] = (x, y, yaw)
    return poses


def odom_from_msg(msg: Odometry) -> tuple:
    """
    Return ``(x, y, yaw, v, yaw_rate)`` of an Odometry message [m, rad, m/s, rad/s].

    :raises ValueError: if the pose or twist is not finite or has no orientation.
    """
    x, y, yaw = pose_from_msg(msg.pose.pose)
    if yaw is None:
        raise ValueError('odometry orientation is the all-zero quaternion')
    v, w = msg.twist.twist.linear.x, msg.twist.twist.angular.z
    if not (math.isfinite(v) and math.isfinite(w)):
        raise ValueError(f'odometry twist ({v}, {w}) is not finite')
    return x, y, yaw, float(v), float(w)


def odom_to_msg(x: float, y: float, yaw: float, v: float, yaw_rate: float, *, frame_id: str,
                child_frame_id: str, stamp) -> Odometry:
    """Return an Odometry of the pose in ``frame_id`` and the twist in ``child_frame_id``."""
    msg = Odometry()
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp
    msg.child_frame_id = child_frame_id
    msg.pose.pose.position.x = float(x)
    msg.pose.pose.position.y = float(y)
    msg.pose.pose.orientation = yaw_to_quaternion(float(yaw))
    msg.twist.twist.linear.x = float(v)
    msg.twist.twist.angular.z = float(yaw_rate)
    return msg


def status_to_msg(status, *, name: str, hardware_id: str, stamp,
                  values=()) -> DiagnosticArray:
    """
    Return a DiagnosticArray with one status: ``message`` is the PlanStatus state.

    ``name`` is the node's full name (``/r1/neural_field_planner``), so that an aggregator of
    ``/diagnostics`` tells two robots apart; ``hardware_id`` names the robot.

    ``values`` are extra ``(key, value)`` pairs; ms per update and iterations are always there.
    """
    entry = DiagnosticStatus(level=_LEVELS.get(status.state, DiagnosticStatus.WARN), name=name,
                             message=status.state, hardware_id=hardware_id)
    pairs = [('ms_per_update', f'{status.ms_per_update:.3f}'),
             ('iterations', str(status.iterations))]
    if getattr(status, 'reason', ''):
        pairs.append(('reason', status.reason))
    if status.command is not None:
        pairs.append(('command', '{:.3f} {:.3f} {:.4f}'.format(*status.command)))
    pairs += [(key, str(value)) for key, value in values]
    entry.values = [KeyValue(key=key, value=value) for key, value in pairs]
    msg = DiagnosticArray()
    msg.header.stamp = stamp
    msg.status = [entry]
    return msg
