"""
Obstacles from a laser scan (core/sensing.py), from the ray to the closed loop.

Ray casting against a fine march, Nav2's marking and clearing rules, the world's sensed layer,
and the closed loop round obstacles the map does not show (docs/closed_loop.md, decision 10).
"""

import dataclasses
import math
import multiprocessing
import pathlib
import time

from generated_worlds import first_entered
from neurodyn_nav.core.field import GoalError
from neurodyn_nav.core.planner import Planner
from neurodyn_nav.core.runner import run, RunOptions
from neurodyn_nav.core.scenario import load_scenario
from neurodyn_nav.core.sensing import (explained, ObstacleLayerParams, ScanLayer, ScanParams,
                                       simulate_scan)
from neurodyn_nav.core.world import GridGeometry, inflate, load_map, MapError, OccupancyMap, \
    save_map, World
import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
HIDDEN_BOXES = ROOT / 'config' / 'scenarios' / 'hidden_boxes.yaml'
#: generated worlds (30-40 cells) whose route has a box the map does not show: the suite's
#: sudden obstacle of the seed, there from the start
WORLD_SEEDS = (0, 1, 3, 7, 10)


# ----------------------------------------------------------------------------- helpers
def _march(mask, geometry, x, y, angle, range_max, step):
    """Return the first distance [m] at which a fine march from (x, y) meets an obstacle."""
    t = np.arange(0.0, range_max + step, step)
    px, py = x + t * math.cos(angle), y + t * math.sin(angle)
    ix = np.floor((px - geometry.origin_x) / geometry.resolution).astype(int)
    iy = np.floor((py - geometry.origin_y) / geometry.resolution).astype(int)
    off = (ix < 0) | (iy < 0) | (ix >= geometry.nx) | (iy >= geometry.ny)
    blocked = np.zeros(t.size, dtype=bool)
    blocked[~off] = mask[iy[~off], ix[~off]]
    first_off = np.flatnonzero(off)
    first_hit = np.flatnonzero(blocked)
    if first_hit.size == 0 or (first_off.size and first_off[0] < first_hit[0]):
        return math.inf
    return float(t[first_hit[0]])


def _one_beam(layer, reading, pose, *, range_min=0.0, range_max=20.0):
    """Update ``layer`` with a scan of one beam along the pose's heading."""
    return layer.update([reading], 0.0, 0.01, range_min, range_max, pose)


def _mark(layer, pose, *readings):
    """Mark the cells the one-beam ``readings`` [m] end in (the farthest first: none cleared)."""
    for reading in sorted(readings, reverse=True):
        _one_beam(layer, reading, pose)
    return layer


def _corridor():
    """Return a 30 x 10 grid of 1 m cells and a sensor pose at (0.5, 5.5) facing +x."""
    return GridGeometry(30, 10, 1.0, 0.0, 0.0), (0.5, 5.5, 0.0)


def _scan(layer, truth, pose, params=ScanParams(), **kwargs):
    ranges = simulate_scan(truth, layer.geometry, pose, params, **kwargs)
    return layer.update(ranges, params.angle_min, params.angle_increment, params.range_min,
                        params.range_max, pose), ranges


# ----------------------------------------------------------------------------- ray casting
@pytest.mark.parametrize('seed', range(6))
def test_ray_casting_matches_a_fine_march_on_random_grids(seed):
    rng = np.random.default_rng(seed)
    nx, ny = (int(v) for v in rng.integers(8, 40, size=2))
    res = float(rng.choice([1.0, 0.25, 0.05]))
    geometry = GridGeometry(nx, ny, res, float(rng.uniform(-5, 5)), float(rng.uniform(-5, 5)))
    mask = rng.random((ny, nx)) < 0.12
    free = np.argwhere(~mask)
    params = ScanParams(range_min=0.0, range_max=25.0 * res, beams=91)
    step = 1e-3 * res
    checked = returns = 0
    for _ in range(4):
        iy, ix = free[rng.integers(len(free))]
        x = geometry.origin_x + (ix + rng.random()) * res
        y = geometry.origin_y + (iy + rng.random()) * res
        yaw = float(rng.uniform(-math.pi, math.pi))
        ranges = simulate_scan(mask, geometry, (x, y, yaw), params)
        for angle, reading in zip(yaw + params.angles(), ranges):
            reference = _march(mask, geometry, x, y, angle, params.range_max, step)
            if math.isinf(reference):
                assert reading == math.inf, (angle, reading)
            else:
                returns += 1
                # the march meets the obstacle at most one step after its face
                assert reading <= reference + 1e-9 and reference - reading <= step + 1e-9, \
                    (angle, reading, reference)
            checked += 1
    assert checked == 4 * params.beams and returns > 0.3 * checked


def test_exact_ranges_to_a_wall_and_inf_on_no_return():
    geometry = GridGeometry(20, 11, 1.0, 0.0, 0.0)
    mask = np.zeros((11, 20), dtype=bool)
    mask[:, 10] = True  # a wall whose face is x = 10
    params = ScanParams(range_min=0.1, range_max=12.0, angle_min=-0.5, angle_max=0.5, beams=11)
    ranges = simulate_scan(mask, geometry, (5.5, 5.3, 0.0), params)
    assert ranges == pytest.approx(4.5 / np.cos(params.angles()), abs=1e-12)
    # the other way the map ends (no wall): no return, as a lidar reports it (REP 117)
    back = simulate_scan(mask, geometry, (5.5, 5.3, math.pi), params)
    assert np.all(back == np.inf)
    # an obstacle beyond range_max is no return; one closer than range_min is -inf
    far = ScanParams(range_min=0.1, range_max=4.0, angle_min=-0.1, angle_max=0.1, beams=3)
    assert np.all(simulate_scan(mask, geometry, (5.5, 5.5, 0.0), far) == np.inf)
    assert np.all(simulate_scan(mask, geometry, (9.95, 5.5, 0.0), far) == -np.inf)
    # an empty map: every beam leaves it, wherever the sensor stands on it
    empty = np.zeros((11, 20), dtype=bool)
    assert np.all(simulate_scan(empty, geometry, (0.01, 10.99, 2.0), ScanParams()) == np.inf)


def test_noise_needs_a_generator_and_is_reproducible():
    geometry = GridGeometry(20, 20, 1.0, 0.0, 0.0)
    mask = np.zeros((20, 20), dtype=bool)
    mask[0, :] = mask[-1, :] = mask[:, 0] = mask[:, -1] = True
    exact = simulate_scan(mask, geometry, (9.3, 8.7, 0.4), ScanParams(range_max=20.0))
    noisy = ScanParams(range_max=20.0, noise_std=0.02)
    with pytest.raises(ValueError, match='needs rng'):
        simulate_scan(mask, geometry, (9.3, 8.7, 0.4), noisy)
    a = simulate_scan(mask, geometry, (9.3, 8.7, 0.4), noisy, rng=np.random.default_rng(3))
    b = simulate_scan(mask, geometry, (9.3, 8.7, 0.4), noisy, rng=np.random.default_rng(3))
    assert np.array_equal(a, b)
    error = a - exact
    assert np.all(np.isfinite(exact)) and 0.015 < error.std() < 0.025 and abs(error.mean()) < 0.005


def test_a_360_beam_scan_of_the_house_takes_well_under_a_few_ms():
    occupancy = load_map(ROOT / 'config' / 'maps' / 'house_door_open.yaml')  # 90 x 90
    mask, geometry = occupancy.obstacle_mask(), occupancy.geometry
    params = ScanParams()  # 360 beams of 12 m
    pose = (20.3, 40.2, 1.0)
    layer = ScanLayer(geometry)
    ranges = simulate_scan(mask, geometry, pose, params)
    scan_times, update_times = [], []
    for _ in range(30):
        start = time.perf_counter()
        ranges = simulate_scan(mask, geometry, pose, params)
        middle = time.perf_counter()
        layer.update(ranges, params.angle_min, params.angle_increment, params.range_min,
                     params.range_max, pose)
        scan_times.append(middle - start)
        update_times.append(time.perf_counter() - middle)
    scan_ms, update_ms = 1e3 * np.median(scan_times), 1e3 * np.median(update_times)
    print(f'360-beam scan of the 90 x 90 house: simulate {scan_ms:.2f} ms, layer update '
          f'{update_ms:.2f} ms (median of 30)')
    assert scan_ms < 5.0 and update_ms < 5.0  # (measured 0.6-1.8 ms each, loaded 2 cores)


# ----------------------------------------------------------------------------- the layer
@pytest.mark.parametrize('seed', range(4))
def test_marks_are_true_obstacles_and_clears_never_are(seed):
    """Simulation and layer walk the same cells: no phantom mark, no obstacle cleared."""
    rng = np.random.default_rng(100 + seed)
    geometry = GridGeometry(40, 30, 1.0, 0.0, 0.0)
    truth = rng.random((30, 40)) < 0.1
    layer = ScanLayer(geometry, ObstacleLayerParams(obstacle_max_range=12.0,
                                                    raytrace_max_range=12.0))
    free = np.argwhere(~truth)
    for i in range(12):
        iy, ix = free[rng.integers(len(free))]
        # half of the poses at cell centres, where the 45-degree beams run through grid vertices
        dx, dy = (0.5, 0.5) if i % 2 else rng.random(2)
        yaw = 0.0 if i % 2 else float(rng.uniform(-math.pi, math.pi))
        before = layer.mask.copy()
        summary, _ = _scan(layer, truth, (ix + dx, iy + dy, yaw))
        assert not (layer.mask & ~truth).any(), 'a free cell was marked'
        assert not (before & truth & ~layer.mask).any(), 'an obstacle cell was cleared'
        assert summary.skipped == 0 and summary.marked > 0
    assert layer.mask.sum() > 0.3 * truth.sum()


def _house_poses(truth, count, seed):
    """Return ``count`` random free poses of the house, 1.5 m or more from any wall."""
    rng = np.random.default_rng(seed)
    clear = ~inflate(truth, 1.5)
    free = np.argwhere(clear)
    for iy, ix in free[rng.choice(len(free), count, replace=False)]:
        x, y = ix + rng.random(), iy + rng.random()
        yield x, y, float(rng.uniform(-math.pi, math.pi))


@pytest.mark.parametrize('known_tolerance', [0.15, 0.0])
def test_a_scan_as_a_robot_sends_it_marks_no_phantom_beside_known_walls(known_tolerance):
    """
    A scan through a LaserScan message, read at a pose 3 cm and 0.1 degree off the truth.

    The message's float32 angles and ranges alone move a hit on a wall's face by up to 1e-5 m,
    and the pose and 2 cm of range noise by centimetres. With the map as ``known``
    (known_tolerance 0.15 m) no free cell is marked; with Nav2's rule (0) hits fall in the free
    cells before the faces (over ROS, the house's doors were inflated shut now and then, and
    the robot hunted at them for 400 m).
    """
    house = load_map(ROOT / 'config' / 'maps' / 'house_door_open.yaml')
    truth = house.obstacle_mask()
    params = ScanParams(noise_std=0.02)
    layer = ScanLayer(house.geometry, ObstacleLayerParams(known_tolerance=known_tolerance))
    rng = np.random.default_rng(7)
    f32 = np.float32
    phantoms = set()
    for x, y, yaw in _house_poses(truth, 40, seed=3):
        ranges = simulate_scan(truth, house.geometry, (x, y, yaw), params, rng=rng)
        off = rng.normal(0.0, 1.0, 2)
        off *= 0.03 / np.hypot(*off)
        read_at = (x + off[0], y + off[1], yaw + math.radians(0.1) * rng.choice((-1, 1)))
        layer.update(ranges.astype(f32), f32(params.angle_min), f32(params.angle_increment),
                     f32(params.range_min), f32(params.range_max), read_at,
                     angle_max=f32(params.angle_max), known=truth)
        phantoms |= set(map(tuple, np.argwhere(layer.mask & ~truth)))
    print(f'known_tolerance {known_tolerance} m: {len(phantoms)} phantom cells')
    if known_tolerance > 0.0:
        assert not phantoms
    else:
        assert len(phantoms) > 10


def test_a_box_the_planner_does_not_know_is_marked_beside_a_known_wall():
    geometry, pose = _corridor()
    known = np.zeros((10, 30), dtype=bool)
    known[:, 20:] = True  # a wall the map shows from x = 20 m
    truth = known.copy()
    truth[5, 12] = truth[4, 19] = True  # two boxes it does not: in the open and at the wall
    layer = ScanLayer(geometry, ObstacleLayerParams(obstacle_max_range=25.0,
                                                    raytrace_max_range=25.0))
    params = ScanParams(range_max=25.0)
    for p in (pose, (0.5, 4.5, 0.0), (2.5, 2.5, 0.3)):
        ranges = simulate_scan(truth, geometry, p, params)
        layer.update(ranges, params.angle_min, params.angle_increment, params.range_min,
                     params.range_max, p, known=known)
    assert layer.mask[5, 12] and layer.mask[4, 19]
    assert not (layer.mask & ~truth).any()


def test_explained_is_the_tolerance_square_round_a_hit():
    geometry = GridGeometry(10, 10, 0.5, -1.0, 2.0)  # cells of 0.5 m from (-1, 2)
    known = np.zeros((10, 10), dtype=bool)
    known[4, 6] = True  # x in [2, 2.5), y in [4, 4.5)
    # readings from (-1, 2) to points 0.1 m left of the cell, 0.1 m left of and below its corner,
    # inside it, 0.05 m beyond the grid, and a NaN
    ends = [(1.9, 4.2), (1.9, 3.9), (2.2, 4.2), (3.0, 7.05)]
    angles = np.array([math.atan2(y - 2.0, x + 1.0) for x, y in ends] + [0.0])
    ranges = np.array([math.hypot(x + 1.0, y - 2.0) for x, y in ends] + [math.nan])
    assert explained(known, geometry, (-1.0, 2.0), angles, ranges, 0.15).tolist() == [
        True, True, True, False, False]
    assert explained(known, geometry, (-1.0, 2.0), angles, ranges, 0.05).tolist() == [
        False, False, True, False, False]
    big = explained(known, geometry, (-1.0, 2.0), angles[:2], ranges[:2] - 1.0, 1.2)
    assert big.tolist() == [True, True]  # a square of several cells


def test_a_removed_box_is_cleared_by_a_later_scan():
    geometry = GridGeometry(30, 20, 1.0, 0.0, 0.0)
    truth = np.zeros((20, 30), dtype=bool)
    truth[:, 25] = True  # a wall behind
    box = (slice(8, 12), slice(10, 12))
    truth[box] = True
    layer = ScanLayer(geometry)
    pose = (5.5, 10.2, 0.0)
    summary, _ = _scan(layer, truth, pose)
    assert layer.mask[8:12, 10].all() and summary.changed and summary.marked >= 4
    assert not layer.mask[:, 25].any()  # beyond obstacle_max_range (5 m): not marked
    truth[box] = False  # the box is taken away
    summary, _ = _scan(layer, truth, pose)
    assert not layer.mask[box].any()
    assert summary.cleared == 4 and summary.changed  # the 4 cells of its face that were marked
    summary, _ = _scan(layer, truth, pose)
    assert not summary.changed and summary.cleared == 0 and not layer.changed
    # with nothing behind it, only an inf reading that is valid clears it
    truth[:, 25] = False
    for inf_is_valid, cleared in ((False, False), (True, True)):
        layer = ScanLayer(geometry, ObstacleLayerParams(inf_is_valid=inf_is_valid))
        truth[box] = True
        _scan(layer, truth, pose)
        truth[box] = False
        summary, ranges = _scan(layer, truth, pose)
        assert np.all(ranges == np.inf)
        assert (not layer.mask[box].any()) == cleared, inf_is_valid
        assert summary.skipped == (0 if inf_is_valid else 360)


def test_a_hit_is_not_cleared_by_another_ray_of_the_same_scan():
    geometry = GridGeometry(20, 5, 1.0, 0.0, 0.0)
    pose = (0.5, 0.5, 0.0)
    # beam 0 ends in cell (5, 0); beam 1, 0.05 rad up, runs through that cell to (9, 0)
    for ranges, angle_min, increment in (([5.0, 9.0], 0.0, 0.05), ([9.0, 5.0], 0.05, -0.05)):
        layer = ScanLayer(geometry, ObstacleLayerParams(obstacle_max_range=10.0))
        summary = layer.update(ranges, angle_min, increment, 0.0, 20.0, pose)
        assert layer.mask[0, 5] and layer.mask[0, 9] and summary.marked == 2
        assert layer.mask.sum() == 2


def test_obstacle_max_range_raytrace_max_range_and_min_ranges():
    geometry, pose = _corridor()
    params = ObstacleLayerParams(obstacle_max_range=5.0, raytrace_max_range=10.0)
    layer = ScanLayer(geometry, params)
    assert _one_beam(layer, 6.0, pose).marked == 0 and not layer.mask.any()  # beyond 5 m
    assert _one_beam(layer, 5.0, pose).marked == 1 and layer.mask[5, 5]  # [.., 5 m] inclusive
    # marks at 2, 4 and 5 m (the farthest first: a reading clears the cells before it)
    _one_beam(layer, 3.8, pose)
    _one_beam(layer, 1.7, pose)
    assert np.flatnonzero(layer.mask[5]).tolist() == [2, 4, 5]
    # a ray of no return clears up to raytrace_max_range only, then the cells entered beyond
    # raytrace_min_range only
    short = _mark(ScanLayer(geometry, dataclasses.replace(params, raytrace_max_range=4.2)),
                  pose, 5.0, 3.8, 1.7)
    assert np.array_equal(short.mask, layer.mask)
    summary = _one_beam(short, math.inf, pose)
    assert np.flatnonzero(short.mask[5]).tolist() == [5] and summary.cleared == 2
    near = _mark(ScanLayer(geometry, dataclasses.replace(params, raytrace_min_range=3.0)),
                 pose, 5.0, 3.8, 1.7)
    _one_beam(near, math.inf, pose)
    assert np.flatnonzero(near.mask[5]).tolist() == [2]  # entered at 1.5 m < 3 m: kept
    # obstacle_min_range: a reading closer does not mark, but still clears
    close = ScanLayer(geometry, dataclasses.replace(params, obstacle_min_range=2.0))
    assert _one_beam(close, 1.2, pose).marked == 0 and not close.mask.any()
    # marking and clearing switched off
    off = ScanLayer(geometry, dataclasses.replace(params, marking=False))
    assert _one_beam(off, 3.0, pose).marked == 0 and not off.mask.any()
    keep = ScanLayer(geometry, dataclasses.replace(params, clearing=False))
    _one_beam(keep, 4.0, pose)
    _one_beam(keep, 2.0, pose)
    assert np.flatnonzero(keep.mask[5]).tolist() == [2, 4]


def test_bad_readings_are_skipped_one_by_one_and_counted():
    geometry, pose = _corridor()
    layer = ScanLayer(geometry, ObstacleLayerParams(obstacle_max_range=10.0,
                                                    inf_is_valid=False))
    _one_beam(layer, 8.0, pose)  # a mark at x = 8.5: every bad reading below would pass it
    assert layer.mask[5, 8]
    marked = layer.mask.copy()
    ranges = [math.nan, -math.inf, -1.0, 0.05, 25.0, math.inf, math.nan]
    summary = layer.update(ranges, -0.03, 0.01, 0.1, 20.0, pose)
    assert summary.skipped == 7 and summary.marked == summary.cleared == 0
    assert summary.faults == {'nan': 2, '-inf': 1, 'negative': 1, 'below range_min': 1,
                              'above range_max': 1, 'inf (inf_is_valid false)': 1}
    assert not summary.changed and np.array_equal(layer.mask, marked)
    # one good reading among bad ones still does its work
    summary = layer.update([math.nan, 3.0, -1.0], -0.01, 0.01, 0.1, 20.0, pose)
    assert summary.skipped == 2 and summary.marked == 1 and summary.cleared == 0
    assert layer.mask[5, 3] and layer.mask[5, 8]
    # +inf is a reading when inf_is_valid: it clears up to raytrace_max_range (10 m here)
    valid = _mark(ScanLayer(geometry, ObstacleLayerParams(obstacle_max_range=10.0,
                                                          raytrace_max_range=10.0)),
                  pose, 8.0, 3.0)
    assert np.array_equal(valid.mask, layer.mask)
    summary = _one_beam(valid, math.inf, pose)
    assert summary.skipped == 0 and summary.cleared == 2 and not valid.mask.any()
    _mark(valid, pose, 8.0, 3.0)
    assert _one_beam(valid, math.nan, pose).skipped == 1 and valid.mask.sum() == 2


@pytest.mark.parametrize('change, message', [
    ({'ranges': [1.0, 2.0], 'angle_max': 0.5}, 'ranges has 2 readings, but angle_min'),
    ({'ranges': [1.0] * 400, 'angle_increment': 0.05}, 'more than a full turn'),
    ({'ranges': [[1.0, 2.0]]}, 'non-empty 1-D'),
    ({'ranges': []}, 'non-empty 1-D'),
    ({'sensor_pose': (1.0, math.nan, 0.0)}, 'sensor_pose must be finite'),
    ({'sensor_pose': (1.0, 2.0)}, r'sensor_pose must be \(x, y, yaw\)'),
    ({'angle_increment': 0.0}, 'angle_increment must not be 0'),
    ({'angle_increment': math.nan}, 'angle_increment must be finite'),
    ({'angle_min': math.inf}, 'angle_min must be finite'),
    ({'range_min': 5.0, 'range_max': 1.0}, r'range_min \(5.0\) > range_max \(1.0\)'),
    ({'range_min': math.nan}, 'range_min and range_max must be numbers'),
    ({'range_max': 'far'}, 'range_max must be a number'),
])
def test_a_bad_scan_raises_and_leaves_the_layer(change, message):
    geometry, pose = _corridor()
    layer = ScanLayer(geometry)
    _one_beam(layer, 3.0, pose)
    before, changed = layer.mask.copy(), layer.changed
    scan = {'ranges': [2.0, 2.0, 2.0], 'angle_min': -0.1, 'angle_increment': 0.1,
            'range_min': 0.1, 'range_max': 12.0, 'sensor_pose': pose}
    angle_max = change.pop('angle_max', None)
    scan.update(change)
    with pytest.raises(ValueError, match=message):
        layer.update(**scan, angle_max=angle_max)
    assert np.array_equal(layer.mask, before) and layer.changed == changed
    # the same scan with angle_max right is taken, and within an increment (drivers count the
    # ends differently), but not beyond
    assert layer.update([2.0, 2.0, 2.0], -0.1, 0.1, 0.1, 12.0, pose, angle_max=0.1).changed
    assert layer.update([2.0, 2.0, 2.0], -0.1, 0.1, 0.1, 12.0, pose, angle_max=0.2).skipped == 0
    with pytest.raises(ValueError, match='gives 5.0'):
        layer.update([2.0, 2.0, 2.0], -0.1, 0.1, 0.1, 12.0, pose, angle_max=0.3)


def test_clear_the_mask_is_read_only_and_params_are_checked():
    geometry, pose = _corridor()
    layer = ScanLayer(geometry)
    _one_beam(layer, 3.0, pose)
    with pytest.raises(ValueError):
        layer.mask[0, 0] = True
    assert layer.clear() and not layer.mask.any() and not layer.clear()
    for params, name in ((ScanParams(beams=1), 'beams'),
                         (ScanParams(range_max=0.05), 'range_max'),
                         (ScanParams(rate=0.0), 'rate'),
                         (ScanParams(noise_std=-1.0), 'noise_std'),
                         (ScanParams(angle_max=7.0), 'angle_max'),
                         (ObstacleLayerParams(obstacle_min_range=6.0), 'obstacle_min_range'),
                         (ObstacleLayerParams(raytrace_max_range=math.nan), 'raytrace_max_range'),
                         (ObstacleLayerParams(marking=1), 'marking')):
        with pytest.raises(ValueError, match=name):
            params.validate()
    with pytest.raises(ValueError, match='mask has shape'):
        simulate_scan(np.zeros((3, 3), dtype=bool), geometry, pose, ScanParams())


# ----------------------------------------------------------------------------- world, planner
def _open_map(nx=30, ny=20):
    data = np.zeros((ny, nx), dtype=np.int8)
    data[0, :] = 100  # a static wall along the bottom
    return OccupancyMap(GridGeometry(nx, ny, 1.0, 0.0, 0.0), data)


def test_the_sensed_layer_is_ored_inflated_and_cleared_only_by_the_scan():
    occupancy = _open_map()
    world = World(occupancy, robot_radius=1.0)
    dynamic = np.zeros((20, 30), dtype=bool)
    dynamic[10, 20] = True
    world.set_dynamic(dynamic)
    sensed = np.zeros((20, 30), dtype=bool)
    sensed[5, 5] = sensed[0, 3] = True  # one new cell, one over the static wall
    assert world.set_sensed(sensed)
    assert world.raw_mask()[5, 5] and world.occupied()[5, 6] and world.occupied()[6, 5]
    assert np.array_equal(world.raw_mask(), occupancy.obstacle_mask() | dynamic | sensed)
    assert world.in_obstacle(5.5, 5.5) and not world.is_free(6.5, 5.5)
    # cells over the static map change nothing: the inflated cells are kept
    occupied = world.occupied()
    over = np.zeros_like(sensed)
    over[0, 3:9] = True
    over[5, 5] = True
    assert not world.set_sensed(over) and world.occupied() is occupied
    # the events' remove and a new dynamic layer leave the sensed cells
    world.remove_box([5.0, 5.0, 5.5, 5.5])
    world.set_dynamic(np.zeros_like(dynamic))
    assert world.raw_mask()[5, 5] and world.sensed_mask[5, 5]
    # clearing the sensed layer never removes a static cell or a dynamic one
    world.set_dynamic(dynamic)
    assert world.set_sensed(None)
    assert np.array_equal(world.raw_mask(), occupancy.obstacle_mask() | dynamic)
    assert np.array_equal(world.occupied(), inflate(occupancy.obstacle_mask() | dynamic, 1.0))
    assert not world.set_sensed(np.zeros((0, 0), dtype=bool))  # empty: cleared already
    with pytest.raises(MapError, match='sensed layer has shape'):
        world.set_sensed(np.zeros((3, 3), dtype=bool))


def test_a_scan_clearing_through_a_wall_leaves_the_wall_in_world_and_field():
    occupancy = _open_map()
    planner = Planner(robot_radius=0.0)
    planner.set_map(occupancy)
    planner.set_goal(25.5, 10.5)
    layer = ScanLayer(occupancy.geometry, ObstacleLayerParams(obstacle_max_range=25.0,
                                                              raytrace_max_range=30.0))
    wall = np.zeros((20, 30), dtype=bool)
    wall[:, 12] = True  # a wall the map does not have
    _scan(layer, wall | occupancy.obstacle_mask(), (5.5, 10.5, 0.0))
    assert layer.mask[:, 12].sum() >= 5 and layer.mask[0].any()  # the static wall seen too
    assert not planner.set_sensed(layer.mask)
    assert planner.field.obstacles[10, 12] and planner.world.raw_mask()[10, 12]
    # the wall is gone: every ray runs through its cells, and the static ones stay
    summary = layer.update(np.full(360, math.inf), -math.pi, math.pi / 180, 0.1, 12.0,
                           (5.5, 10.5, 0.0))
    assert summary.changed and summary.cleared >= 5
    planner.set_sensed(layer.mask)
    assert not planner.world.raw_mask()[10, 12] and not planner.field.obstacles[10, 12]
    assert planner.world.raw_mask()[0].all() and planner.field.obstacles[0].all()


def test_planner_set_sensed_blocks_the_goal_and_keeps_the_layer_across_maps():
    occupancy = _open_map()
    planner = Planner(robot_radius=1.0)
    sensed = np.zeros((20, 30), dtype=bool)
    sensed[10, 25] = True
    assert not planner.set_sensed(sensed)  # no map yet: kept for it
    planner.set_map(occupancy)
    assert planner.world.sensed_mask[10, 25] and planner.field.obstacles[10, 26]
    planner.set_goal(20.5, 10.5)
    blocked = np.zeros_like(sensed)
    blocked[10, 21] = True  # inflated by 1 m it covers the goal
    assert planner.set_sensed(blocked) and planner.goal_blocked
    planner.set_pose(5.5, 10.5, 0.0)
    assert planner.cycle().reason == 'the obstacles cover the goal'
    with pytest.raises(MapError):
        planner.set_sensed(np.zeros((2, 2), dtype=bool))
    assert planner.goal_blocked and planner.world.sensed_mask[10, 21]
    assert not planner.set_sensed(None) and planner.field.target_cell is not None
    planner.set_sensed(sensed)
    planner.set_map(occupancy)  # the same geometry: the sensed cells stay
    assert planner.world.sensed_mask[10, 25]
    planner.set_map(_open_map(31, 20))  # another: they are gone with it
    assert not planner.world.sensed_mask.any()


# ----------------------------------------------------------------------------- the closed loop
def _true_mask(scenario):
    """Return the scenario's true obstacles (map and hidden boxes) and its geometry."""
    occupancy = load_map(scenario.map_path)
    mask = occupancy.obstacle_mask().copy()
    for box in scenario.hidden_obstacles:
        cells = occupancy.geometry.box_slices(box)
        mask[cells] = True
    return mask, occupancy.geometry


def _hidden_world(seed, folder):
    """Write generated world ``seed`` with its sudden obstacle as a hidden box; return the path."""
    from neurodyn_nav.cli.suite import lattice_optimum
    from neurodyn_nav.core.worlds import generate

    world = generate(seed, size=(30, 40), sudden=True,
                     accept=lambda w: math.isfinite(lattice_optimum(w, with_events=True)))
    boxes = [box for event in world.events for box in event.add_obstacles]
    folder = pathlib.Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    save_map(folder / f'{world.name}_map.yaml', world.occupancy)
    text = dataclasses.replace(world, events=()).scenario_yaml(f'{world.name}_map.yaml')
    text += 'hidden_obstacles: [' + ', '.join(
        '[' + ', '.join(str(v) for v in box) + ']' for box in boxes) + ']\n'
    path = folder / f'{world.name}.yaml'
    path.write_text(text)
    return path


def _closed_loop(job):
    """Run one closed loop (a spawned worker); return its picklable figures."""
    source, sensing, tracking, folder = job
    path = _hidden_world(source, folder) if isinstance(source, int) else source
    result = run(load_scenario(path),
                 options=RunOptions(tracking=tracking, sensing=sensing, max_time=200.0))
    figures = {key: result.get(key) for key in ('reached', 'collided', 'unreachable', 'time_s',
                                                'path_length', 'recoveries', 'sensing',
                                                'trajectory', 'scenario')}
    figures['path'] = str(path)
    return figures


@pytest.fixture(scope='module')
def closed_loops(tmp_path_factory):
    folder = tmp_path_factory.mktemp('hidden_worlds')
    jobs = [(str(HIDDEN_BOXES), sensing, tracking, None)
            for sensing, tracking in ((True, 'neural'), (True, 'conventional'), (False, 'neural'))]
    jobs += [(seed, True, 'neural', str(folder / str(seed))) for seed in WORLD_SEEDS]
    with multiprocessing.get_context('spawn').Pool(2) as pool:
        results = pool.map(_closed_loop, jobs)
    return {(job[0], job[1], job[2]): result for job, result in zip(jobs, results)}


@pytest.mark.parametrize('tracking', ['neural', 'conventional'])
def test_hidden_boxes_are_sensed_and_driven_round(closed_loops, tracking):
    result = closed_loops[(str(HIDDEN_BOXES), True, tracking)]
    sensing = result['sensing']
    print(f"hidden_boxes {tracking}, sensing: reached {result['reached']} in {result['time_s']} s,"
          f" {result['path_length']:.1f} m, {sensing}")
    assert result['reached'] and not result['collided'] and not result['unreachable']
    mask, geometry = _true_mask(load_scenario(HIDDEN_BOXES))
    assert first_entered(result['trajectory'], mask, geometry) is None
    assert sensing['hidden_cells'] == 40 and sensing['hidden_cells_sensed'] >= 20
    assert sensing['scans'] == pytest.approx(10 * result['time_s'], abs=2)
    assert result['path_length'] < 1.4 * 40.0


def test_without_sensing_the_car_drives_into_the_first_hidden_box(closed_loops):
    result = closed_loops[(str(HIDDEN_BOXES), False, 'neural')]
    assert result['collided'] and not result['reached'] and result['sensing'] is None
    x, y = result['trajectory'][-1][1:3]
    assert 14.0 <= x < 14.1 and 11.0 <= y < 18.0  # at the face of the box at x = 14 m


def test_options_for_sensing_are_checked():
    with pytest.raises(ValueError, match='sensing needs a closed loop'):
        RunOptions(sensing=True).validate()
    with pytest.raises(ValueError, match='scan must be a ScanParams'):
        RunOptions(tracking='neural', sensing=True, scan={'beams': 10}).validate()
    with pytest.raises(ValueError, match='beams'):
        RunOptions(tracking='neural', sensing=True, scan=ScanParams(beams=0)).validate()
    with pytest.raises(ValueError, match='sensing must be true or false'):
        RunOptions(tracking='neural', sensing='yes').validate()
    # the lattice run on hidden_boxes: the hidden box counts for collisions there too
    result = run(load_scenario(HIDDEN_BOXES))
    assert result['collided'] and result['hidden_obstacles'][0] == [14.0, 11.0, 15.5, 17.5]


def test_a_start_inside_a_hidden_obstacle_is_refused(tmp_path):
    text = HIDDEN_BOXES.read_text().replace('../maps/', f'{ROOT / "config" / "maps"}/')
    path = tmp_path / 'inside.yaml'
    path.write_text(text + '  - [4.0, 14.0, 6.0, 16.0]\n')
    with pytest.raises(GoalError, match='inside.yaml: start .* is inside a hidden obstacle'):
        run(load_scenario(path), options=RunOptions(tracking='neural', sensing=True))


@pytest.mark.parametrize('seed', WORLD_SEEDS)
def test_generated_worlds_with_a_hidden_box_on_the_route(closed_loops, seed):
    result = closed_loops[(seed, True, 'neural')]
    sensing = result['sensing']
    print(f"{result['scenario']}: reached {result['reached']} in {result['time_s']} s, "
          f"{result['path_length']:.1f} m, recoveries {result['recoveries']}, {sensing}")
    assert result['reached'] and not result['collided'] and not result['unreachable']
    mask, geometry = _true_mask(load_scenario(result['path']))
    assert first_entered(result['trajectory'], mask, geometry) is None
    assert sensing['hidden_cells_sensed'] > 0  # the box was in its way, and seen
