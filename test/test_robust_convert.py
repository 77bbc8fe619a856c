"""
Message conversion fuzzed with hypothesis (issue 12, part 2): ros/convert.py, no processes.

Random OccupancyGrids, poses, odometry and paths, good and bad: a good message converts and
comes back the same; a bad one raises ValueError (MapError for grids) with a reason, never any
other exception, so that a node logs it and keeps its last good state.
"""

import math

from geometry_msgs.msg import Pose, Quaternion
from hypothesis import given, HealthCheck, settings, strategies as st
from nav_msgs.msg import OccupancyGrid, Path
from neurodyn_nav.core.world import GridGeometry, MapError
from neurodyn_nav.ros import convert
import numpy as np
import pytest

# a loaded machine (make test on 2 cores) must not turn slow data generation into a failure
BOUNDED = settings(max_examples=60, deadline=None, derandomize=True,
                   suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
FINITE = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)
ANY_FLOAT = st.floats(allow_nan=True, allow_infinity=True)


def _stamp():
    from builtin_interfaces.msg import Time
    return Time(sec=1, nanosec=2)


@st.composite
def geometries(draw):
    """Draw a valid GridGeometry (up to 30 x 30 cells)."""
    return GridGeometry(nx=draw(st.integers(1, 30)), ny=draw(st.integers(1, 30)),
                        resolution=draw(st.floats(1e-3, 10.0)),
                        origin_x=draw(FINITE), origin_y=draw(FINITE))


@BOUNDED
@given(geometries(), st.data())
def test_a_grid_round_trips(geometry, data):
    cells = np.array(data.draw(st.lists(st.integers(-1, 100), min_size=geometry.nx * geometry.ny,
                                        max_size=geometry.nx * geometry.ny)),
                     dtype=np.int8).reshape(geometry.ny, geometry.nx)
    msg = convert.grid_to_msg(cells, geometry, frame_id='map', stamp=_stamp())
    back, back_geometry = convert.grid_from_msg(msg)
    assert np.array_equal(back, cells)
    assert back_geometry.nx == geometry.nx and back_geometry.ny == geometry.ny
    assert math.isclose(back_geometry.resolution, geometry.resolution, rel_tol=1e-6)
    assert convert.map_from_msg(msg).data.shape == (geometry.ny, geometry.nx)


@BOUNDED
@given(st.integers(0, 40), st.integers(0, 40), st.integers(0, 2000), ANY_FLOAT,
       st.tuples(ANY_FLOAT, ANY_FLOAT, ANY_FLOAT, ANY_FLOAT), ANY_FLOAT)
def test_any_grid_converts_or_raises_a_map_error(width, height, length, resolution, q, origin_x):
    msg = OccupancyGrid()
    msg.info.width, msg.info.height = width, height
    msg.info.resolution = resolution
    msg.info.origin.position.x = origin_x
    msg.info.origin.orientation = Quaternion(x=q[0], y=q[1], z=q[2], w=q[3])
    msg.data = [0] * length
    try:
        data, geometry = convert.grid_from_msg(msg)
    except ValueError as error:  # MapError is one
        assert str(error)
        return
    assert data.shape == (height, width) and length == width * height
    assert geometry.resolution > 0.0 and math.isfinite(geometry.resolution)
    assert math.isfinite(geometry.origin_x)


@BOUNDED
@given(st.integers(1, 30), st.integers(1, 30), st.integers(0, 1000))
def test_a_size_mismatch_is_a_map_error_with_the_counts(width, height, length):
    msg = OccupancyGrid()
    msg.info.width, msg.info.height, msg.info.resolution = width, height, 1.0
    msg.info.origin.orientation.w = 1.0
    msg.data = [0] * length
    if length == width * height:
        convert.grid_from_msg(msg)
        return
    with pytest.raises(MapError, match=f'grid data has {length} cells, but width x height = '
                       f'{width} x {height} = {width * height}'):
        convert.grid_from_msg(msg)


@BOUNDED
@given(st.floats(-math.pi, math.pi), st.floats(1e-3, 1e3))
def test_a_rotated_grid_origin_is_refused(yaw, scale):
    msg = OccupancyGrid()
    msg.info.width = msg.info.height = 2
    msg.info.resolution = 1.0
    q = convert.yaw_to_quaternion(yaw)
    msg.info.origin.orientation = Quaternion(x=q.x * scale, y=q.y * scale, z=q.z * scale,
                                             w=q.w * scale)
    msg.data = [0] * 4
    if abs(yaw) <= 1e-6:
        convert.grid_from_msg(msg)
    else:
        with pytest.raises(MapError, match='grid origin is rotated'):
            convert.grid_from_msg(msg)


@BOUNDED
@given(st.tuples(ANY_FLOAT, ANY_FLOAT, ANY_FLOAT, ANY_FLOAT))
def test_any_quaternion_gives_a_yaw_none_or_a_value_error(q):
    quaternion = Quaternion(x=q[0], y=q[1], z=q[2], w=q[3])
    if not all(math.isfinite(v) for v in q):
        with pytest.raises(ValueError, match='non-finite'):
            convert.quaternion_to_yaw(quaternion)
        return
    yaw = convert.quaternion_to_yaw(quaternion)
    if not any(q):
        assert yaw is None
        return
    assert math.isfinite(yaw) and -math.pi <= yaw <= math.pi
    norm = math.sqrt(sum(v * v for v in q))
    if 1e-100 < norm < 1e100:  # the yaw of the normalised rotation: the same
        unit = Quaternion(x=q[0] / norm, y=q[1] / norm, z=q[2] / norm, w=q[3] / norm)
        other = convert.quaternion_to_yaw(unit)
        assert abs(math.remainder(other - yaw, 2 * math.pi)) < 1e-6


@BOUNDED
@given(st.floats(-50.0, 50.0))
def test_yaw_round_trips(yaw):
    back = convert.quaternion_to_yaw(convert.yaw_to_quaternion(yaw))
    assert abs(math.remainder(back - yaw, 2 * math.pi)) < 1e-9


@BOUNDED
@given(ANY_FLOAT, ANY_FLOAT, ANY_FLOAT, st.tuples(ANY_FLOAT, ANY_FLOAT, ANY_FLOAT, ANY_FLOAT))
def test_any_pose_converts_or_raises_a_value_error(x, y, z, q):
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = x, y, z
    pose.orientation = Quaternion(x=q[0], y=q[1], z=q[2], w=q[3])
    try:
        px, py, yaw = convert.pose_from_msg(pose)
    except ValueError as error:
        assert 'not finite' in str(error) or 'non-finite' in str(error)
        assert not all(math.isfinite(v) for v in (x, y, z) + q)
        return
    assert (px, py) == (x, y) and all(math.isfinite(v) for v in (x, y, z) + q)
    assert yaw is None or math.isfinite(yaw)


@BOUNDED
@given(FINITE, FINITE, st.floats(-4.0, 4.0), FINITE, FINITE, ANY_FLOAT)
def test_odometry_round_trips_and_a_bad_twist_is_refused(x, y, yaw, v, w, bad):
    msg = convert.odom_to_msg(x, y, yaw, v, w, frame_id='map', child_frame_id='base_link',
                              stamp=_stamp())
    bx, by, byaw, bv, bw = convert.odom_from_msg(msg)
    assert (bx, by, bv, bw) == (x, y, v, w)
    assert abs(math.remainder(byaw - yaw, 2 * math.pi)) < 1e-9
    msg.twist.twist.angular.z = bad
    if math.isfinite(bad):
        convert.odom_from_msg(msg)
    else:
        with pytest.raises(ValueError, match='odometry twist'):
            convert.odom_from_msg(msg)
    msg.pose.pose.orientation = Quaternion(x=0.0, y=0.0, z=0.0, w=0.0)
    with pytest.raises(ValueError):
        convert.odom_from_msg(msg)


POSES = st.lists(st.tuples(FINITE, FINITE, st.floats(-math.pi, math.pi)), max_size=30)


@BOUNDED
@given(POSES, st.data())
def test_a_path_round_trips_empty_one_pose_or_long(poses, data):
    msg = convert.path_to_msg(poses, frame_id='map', stamp=_stamp())
    back = convert.path_from_msg(msg)
    assert back.shape == (len(poses), 3)
    for (x, y, yaw), row in zip(poses, back):
        assert (row[0], row[1]) == (x, y)
        assert abs(math.remainder(row[2] - yaw, 2 * math.pi)) < 1e-9
    if poses:  # one bad pose anywhere: the whole path is refused
        i = data.draw(st.integers(0, len(poses) - 1))
        bad = data.draw(st.sampled_from(['nan', 'inf', 'zero quaternion']))
        if bad == 'zero quaternion':
            msg.poses[i].pose.orientation = Quaternion(x=0.0, y=0.0, z=0.0, w=0.0)
        else:
            msg.poses[i].pose.position.y = float(bad)
        with pytest.raises(ValueError):
            convert.path_from_msg(msg)


@BOUNDED
@given(st.text(max_size=12))
def test_a_frame_other_than_map_is_refused_with_its_name(frame):
    msg = Path()
    msg.header.frame_id = frame
    if frame.lstrip('/') in ('', 'map'):
        convert.check_frame(msg.header, 'map', 'plan')
    else:
        with pytest.raises(ValueError, match="plan is in frame '(.|\\n)*', expected 'map'"):
            convert.check_frame(msg.header, 'map', 'plan')


@BOUNDED
@given(geometries(), st.data())
def test_the_activity_grid_holds_values_from_minus_1_to_100(geometry, data):
    shape = (4, geometry.ny, geometry.nx)
    values = data.draw(st.lists(st.one_of(st.just(-math.inf), st.floats(-1e300, 1e300)),
                                min_size=int(np.prod(shape)), max_size=int(np.prod(shape))))
    msg = convert.activity_to_msg(np.array(values).reshape(shape), geometry, frame_id='map',
                                  stamp=_stamp())
    cells = np.array(msg.data)
    assert cells.size == geometry.nx * geometry.ny
    assert cells.min() >= -1 and cells.max() <= 100
