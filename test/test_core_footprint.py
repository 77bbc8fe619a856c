"""The rectangular footprint: radii, Nav2 strings, exact covered cells, collisions, clearance."""

import math
import time

from neurodyn_nav.core.footprint import _dilate, _heading_offsets, _run_tables, \
    circumscribed_mask, Footprint, heading_clearance_masks
from neurodyn_nav.core.world import GridGeometry
import numpy as np
import pytest

CAR = Footprint(length=1.6, width=0.8, rear_overhang=0.3)  # the 1 m car (wheelbase 1 m)
INVALID = 'a footprint that is not a valid rectangle'


def _samples(footprint, x, y, yaw, spacing):
    """Return dense points (n, 2) [m] of the closed rectangle at a pose, edges included."""
    nu = max(2, math.ceil(footprint.length / spacing) + 1)
    nv = max(2, math.ceil(footprint.width / spacing) + 1)
    u = np.linspace(-footprint.rear_overhang, footprint.length - footprint.rear_overhang, nu)
    v = np.linspace(-0.5 * footprint.width, 0.5 * footprint.width, nv)
    uu, vv = (a.ravel() for a in np.meshgrid(u, v))
    c, s = math.cos(yaw), math.sin(yaw)
    return np.column_stack((x + c * uu - s * vv, y + s * uu + c * vv))


def _brute_cells(footprint, geometry, x, y, yaw, spacing):
    """Return the cells (iy, ix) of the dense samples, floored as cell_of does (unclipped)."""
    points = _samples(footprint, x, y, yaw, spacing)
    ix = np.floor((points[:, 0] - geometry.origin_x) / geometry.resolution + 1e-9).astype(int)
    iy = np.floor((points[:, 1] - geometry.origin_y) / geometry.resolution + 1e-9).astype(int)
    return set(zip(iy.tolist(), ix.tolist()))


def _brute_collides(footprint, mask, geometry, x, y, yaw, spacing):
    """Return True when a dense sample is off the map or in an obstacle cell."""
    points = _samples(footprint, x, y, yaw, spacing)
    ix = np.floor((points[:, 0] - geometry.origin_x) / geometry.resolution + 1e-9).astype(int)
    iy = np.floor((points[:, 1] - geometry.origin_y) / geometry.resolution + 1e-9).astype(int)
    if np.any((ix < 0) | (ix >= geometry.nx) | (iy < 0) | (iy >= geometry.ny)):
        return True
    return bool(mask[iy, ix].any())


def _segments_cross(p, q, r, s, eps=1e-12):
    """Return True when closed segments pq and rs meet."""
    def orient(a, b, c):
        return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])

    def on(a, b, c):
        return (min(a[0], b[0]) - eps <= c[0] <= max(a[0], b[0]) + eps
                and min(a[1], b[1]) - eps <= c[1] <= max(a[1], b[1]) + eps)

    d1, d2 = orient(r, s, p), orient(r, s, q)
    d3, d4 = orient(p, q, r), orient(p, q, s)
    if ((d1 > eps and d2 < -eps) or (d1 < -eps and d2 > eps)) and \
            ((d3 > eps and d4 < -eps) or (d3 < -eps and d4 > eps)):
        return True
    return ((abs(d1) <= eps and on(r, s, p)) or (abs(d2) <= eps and on(r, s, q))
            or (abs(d3) <= eps and on(p, q, r)) or (abs(d4) <= eps and on(p, q, s)))


def _inside_convex(polygon, point, eps=1e-12):
    """Return True when point is in the closed convex counter-clockwise polygon."""
    for i in range(len(polygon)):
        a, b = polygon[i], polygon[(i + 1) % len(polygon)]
        if (b[0] - a[0]) * (point[1] - a[1]) - (b[1] - a[1]) * (point[0] - a[0]) < -eps:
            return False
    return True


def _polygons_meet(a, b):
    """Independent overlap test of two closed convex polygons: a vertex inside, or edges cross."""
    if any(_inside_convex(b, p) for p in a) or any(_inside_convex(a, p) for p in b):
        return True
    return any(_segments_cross(a[i], a[(i + 1) % 4], b[j], b[(j + 1) % 4])
               for i in range(4) for j in range(4))


def _random_case(rng):
    footprint = Footprint(length=rng.uniform(0.3, 2.5), width=rng.uniform(0.2, 1.2),
                          rear_overhang=0.0)
    footprint = Footprint(footprint.length, footprint.width,
                          rng.uniform(0.0, footprint.length))
    resolution = rng.choice([0.05, 0.1, 0.25, 0.5, 1.0]) * rng.uniform(0.8, 1.2)
    geometry = GridGeometry(int(rng.integers(8, 40)), int(rng.integers(8, 40)), resolution,
                            rng.uniform(-5, 5), rng.uniform(-5, 5))
    mask = rng.random((geometry.ny, geometry.nx)) < rng.uniform(0.0, 0.15)
    return footprint, geometry, mask


def _random_pose(rng, geometry, slack=0.0):
    width = geometry.nx * geometry.resolution
    height = geometry.ny * geometry.resolution
    return (geometry.origin_x + rng.uniform(-slack, width + slack),
            geometry.origin_y + rng.uniform(-slack, height + slack),
            rng.uniform(-math.pi, math.pi))


# --- the rectangle -------------------------------------------------------------------------------

def test_corners_and_radii_by_hand():
    fp = Footprint(length=2.0, width=1.0, rear_overhang=0.5)
    assert np.allclose(fp.corners(0.0, 0.0, 0.0),
                       [[-0.5, -0.5], [1.5, -0.5], [1.5, 0.5], [-0.5, 0.5]])
    assert np.allclose(fp.corners(1.0, 2.0, 0.5 * math.pi),
                       [[1.5, 1.5], [1.5, 3.5], [0.5, 3.5], [0.5, 1.5]])
    assert np.allclose(fp.corners(0.0, 0.0, math.pi),
                       [[0.5, 0.5], [-1.5, 0.5], [-1.5, -0.5], [0.5, -0.5]])
    assert fp.circumscribed_radius == pytest.approx(math.sqrt(1.5 ** 2 + 0.5 ** 2))
    assert fp.inscribed_radius == pytest.approx(0.5)
    centred = Footprint(length=2.0, width=2.0, rear_overhang=1.0)
    assert centred.circumscribed_radius == pytest.approx(math.sqrt(2.0))
    assert centred.inscribed_radius == pytest.approx(1.0)
    # the reference point on the rear bumper: nothing of the car is behind it
    rear = Footprint(length=1.0, width=0.6, rear_overhang=0.0)
    assert rear.circumscribed_radius == pytest.approx(math.hypot(1.0, 0.3))
    assert rear.inscribed_radius == 0.0
    # the reference point on the front bumper: the far corner is at the back
    front = Footprint(length=1.0, width=0.6, rear_overhang=1.0)
    assert front.circumscribed_radius == pytest.approx(math.hypot(1.0, 0.3))
    assert front.padded(0.1) == Footprint(1.2, 0.8, 1.1)


def test_the_1m_car():
    assert CAR.circumscribed_radius == pytest.approx(math.hypot(1.3, 0.4))
    assert CAR.inscribed_radius == pytest.approx(0.3)
    print(f'\n1 m car {CAR}: circumscribed radius {CAR.circumscribed_radius:.4f} m, '
          f'inscribed radius {CAR.inscribed_radius:.4f} m (about the rear axle)')
    corners = CAR.corners(10.0, 5.0, 0.0)
    assert np.allclose(corners, [[9.7, 4.6], [11.3, 4.6], [11.3, 5.4], [9.7, 5.4]])


@pytest.mark.parametrize('kwargs, field', [
    ({'length': 0.0, 'width': 1.0}, 'length'),
    ({'length': -1.0, 'width': 1.0}, 'length'),
    ({'length': float('nan'), 'width': 1.0}, 'length'),
    ({'length': 1.0, 'width': 0.0}, 'width'),
    ({'length': 1.0, 'width': float('inf')}, 'width'),
    ({'length': 1.0, 'width': 1.0, 'rear_overhang': -0.1}, 'rear_overhang'),
    ({'length': 1.0, 'width': 1.0, 'rear_overhang': 1.5}, 'rear_overhang'),
    ({'length': 1.0, 'width': 1.0, 'rear_overhang': float('nan')}, 'rear_overhang'),
    ({'length': '1.0', 'width': 1.0}, 'length'),
    ({'length': True, 'width': 1.0}, 'length'),
])
def test_bad_rectangles_raise_naming_the_field_and_value(kwargs, field):
    with pytest.raises(ValueError) as error:
        Footprint(**kwargs)
    message = str(error.value)
    assert field in message and INVALID in message
    assert repr(kwargs[field]) in message or str(kwargs[field]) in message


def test_from_polygon_accepts_axis_aligned_rectangles_only():
    corners = [[1.3, -0.4], [1.3, 0.4], [-0.3, 0.4], [-0.3, -0.4]]
    assert Footprint.from_polygon(corners) == CAR
    assert Footprint.from_polygon(corners[::-1]) == CAR
    assert Footprint.from_polygon(corners[1:] + corners[:1]) == CAR
    assert Footprint.from_polygon(corners + corners[:1]) == CAR  # closed ring
    assert Footprint.from_polygon(CAR.polygon()) == CAR
    rounded = [[1.3000001, -0.4], [1.3, 0.4000001], [-0.3, 0.4], [-0.2999999, -0.4]]
    assert Footprint.from_polygon(rounded).length == pytest.approx(1.6, abs=1e-6)
    bad = {
        'not an axis-aligned rectangle': [[1, 0], [0, 1], [-1, 0], [0, -1]],  # rotated
        'has 3 points': [[1, -1], [1, 1], [-1, 0]],
        'has 6 points': [[1, -1], [1, 0], [1, 1], [-1, 1], [-1, 0], [-1, -1]],
        'not an axis-aligned rectangle ': [[1, -1], [-1, 1], [1, 1], [-1, -1]],  # a bow tie
        'centred on the x axis': [[1, -0.2], [1, 0.6], [-1, 0.6], [-1, -0.2]],
        'rear_overhang': [[2, -0.5], [2, 0.5], [0.5, 0.5], [0.5, -0.5]],  # axle behind it
        'pairs': [[1, 2, 3], [4, 5, 6]],
        'non-finite': [[1, -1], [1, 1], [-1, float('nan')], [-1, -1]],
    }
    for phrase, points in bad.items():
        with pytest.raises(ValueError, match=phrase.strip()):
            Footprint.from_polygon(points)


def test_from_string_parses_nav2_footprints():
    text = '[[1.3, -0.4], [1.3, 0.4], [-0.3, 0.4], [-0.3, -0.4]]'
    assert Footprint.from_string(text) == CAR
    assert Footprint.from_string(' [ [1.3,-0.4],[1.3 ,0.4] ,\t[-0.3, 0.4], [-.3, -4e-1]] ') == CAR
    bad = {
        '[]': 'robot_radius',
        '': 'robot_radius',
        '[[1.0, 1.0], [-1.0, 1.0]]': 'at least three points',
        '[[1.0, 1.0, 0.0], [-1.0, 1.0], [-1.0, -1.0]]': 'pairs of numbers',
        '[[[1.0, 1.0]]]': 'depth greater than 2',
        '[[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0]': 'unterminated',
        '[[1.0, 1.0]]]': 'more close',
        '1.0, 1.0': 'depth other than 2',
        '[[1.0, abc], [-1.0, 1.0], [-1.0, -1.0]]': "'abc' at 7 is not a number",
        '[[1.0, nan], [-1.0, 1.0], [-1.0, -1.0], [1, -1]]': 'not finite',
        '[[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0]]': 'has 3 points',
        '[[1, 0], [0, 1], [-1, 0], [0, -1]]': 'not an axis-aligned rectangle',
    }
    for text, phrase in bad.items():
        with pytest.raises(ValueError, match=phrase) as error:
            Footprint.from_string(text)
        assert 'footprint' in str(error.value)
    with pytest.raises(ValueError, match='must be a str'):
        Footprint.from_string([[1, 1]])


# --- covered cells and collisions ----------------------------------------------------------------

def test_covered_cells_are_the_exact_polygon_cell_overlap():
    """Every cell in the bounding box (plus one) is covered iff an independent test meets it."""
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(120):
        footprint, geometry, _ = _random_case(rng)
        x, y, yaw = _random_pose(rng, geometry, slack=1.0)
        covered = set(zip(*(a.tolist() for a in footprint._covered(geometry, x, y, yaw))))
        corners = footprint.corners(x, y, yaw)
        res = geometry.resolution
        gx = (corners[:, 0] - geometry.origin_x) / res
        gy = (corners[:, 1] - geometry.origin_y) / res
        rect = [tuple(p) for p in np.column_stack((gx, gy))]
        for iy in range(math.floor(gy.min()) - 1, math.floor(gy.max()) + 2):
            for ix in range(math.floor(gx.min()) - 1, math.floor(gx.max()) + 2):
                square = [(ix, iy), (ix + 1, iy), (ix + 1, iy + 1), (ix, iy + 1)]
                assert ((iy, ix) in covered) == _polygons_meet(rect, square), (iy, ix)
                checked += 1
    assert checked > 1000


def test_collides_never_misses_what_dense_sampling_finds():
    rng = np.random.default_rng(7)
    hits = misses = 0
    for _ in range(300):
        footprint, geometry, mask = _random_case(rng)
        x, y, yaw = _random_pose(rng, geometry, slack=0.5)
        spacing = geometry.resolution / 8.0
        brute = _brute_cells(footprint, geometry, x, y, yaw, spacing)
        covered = set(zip(*(a.tolist() for a in footprint._covered(geometry, x, y, yaw))))
        # never misses a cell the sampling finds ...
        assert brute <= covered
        # ... and is conservative by at most one cell
        for iy, ix in covered:
            assert any(abs(iy - by) <= 1 and abs(ix - bx) <= 1 for by, bx in brute)
        iy, ix = footprint.cells(geometry, x, y, yaw)
        inside = {(a, b) for a, b in covered if 0 <= a < geometry.ny and 0 <= b < geometry.nx}
        assert set(zip(iy.tolist(), ix.tolist())) == inside
        collided = footprint.collides(mask, geometry, x, y, yaw)
        off_map = len(inside) < len(covered)
        assert collided == (off_map or bool(mask[iy, ix].any()))
        if _brute_collides(footprint, mask, geometry, x, y, yaw, spacing):
            assert collided
            hits += 1
        elif collided:
            misses += 1
    assert hits > 50
    print(f'\ncollides(): {hits} collisions found by sampling, all found; {misses} more '
          'where the rectangle meets a cell between samples or touches a boundary')


def test_collides_edges_and_off_the_map():
    geometry = GridGeometry(20, 10, 0.5, 0.0, 0.0)
    mask = np.zeros((10, 20), dtype=bool)
    assert not CAR.collides(mask, geometry, 5.0, 2.5, 0.3)
    assert CAR.collides(mask, geometry, 0.2, 2.5, 0.0)  # the rear bumper is off the map
    assert not CAR.collides(mask, geometry, 0.35, 2.5, 0.0)
    assert CAR.collides(mask, geometry, 0.35, 2.5, math.pi)  # turned round: the nose is off
    assert CAR.collides(mask, geometry, 9.0, 2.5, 0.0)  # the nose is off the right edge
    mask[5, 12] = True  # the cell [6, 6.5] x [2.5, 3]
    assert CAR.collides(mask, geometry, 5.0, 2.6, 0.0)  # the nose at x = 6.3 is in it
    assert not CAR.collides(mask, geometry, 4.6, 2.6, 0.0)  # nose at 5.9
    assert CAR.collides(mask, geometry, 6.8, 2.6, 0.0)  # the rear bumper at 6.5 touches it
    assert not CAR.collides(mask, geometry, 6.801, 2.6, 0.0)
    assert CAR.collides(mask, geometry, 6.79, 2.6, 0.0)
    with pytest.raises(ValueError, match='shape'):
        CAR.collides(mask.T, geometry, 5.0, 2.5, 0.0)
    with pytest.raises(ValueError, match='finite'):
        CAR.collides(mask, geometry, float('nan'), 2.5, 0.0)


def test_collides_is_fast_enough_for_100_hz():
    rng = np.random.default_rng(1)
    geometry = GridGeometry(400, 400, 0.05, 0.0, 0.0)  # 20 x 20 m at 5 cm
    mask = rng.random((400, 400)) < 0.02
    poses = [(rng.uniform(2, 18), rng.uniform(2, 18), rng.uniform(-3, 3)) for _ in range(2000)]
    for pose in poses[:50]:
        CAR.collides(mask, geometry, *pose)
    start = time.perf_counter()
    for pose in poses:
        CAR.collides(mask, geometry, *pose)
    per_call = (time.perf_counter() - start) / len(poses)
    free = np.zeros_like(mask)
    start = time.perf_counter()
    for pose in poses:
        CAR.collides(free, geometry, *pose)
    per_free = (time.perf_counter() - start) / len(poses)
    print(f'\ncollides() 1.6 x 0.8 m car on 5 cm cells: {per_call * 1e6:.0f} us a call '
          f'(2 % obstacles), {per_free * 1e6:.0f} us on a free window; 100 Hz allows 10000 us')
    assert per_call < 2e-3


# --- clearance masks -----------------------------------------------------------------------------

def _naive_dilate(mask, offsets, r):
    ny, nx = mask.shape
    padded = np.ones((ny + 2 * r, nx + 2 * r), dtype=bool)
    padded[r:r + ny, r:r + nx] = mask
    out = np.zeros_like(mask)
    for row, col in zip(*np.nonzero(offsets)):
        out |= padded[row:row + ny, col:col + nx]
    return out


def test_run_dilation_equals_the_shifts():
    rng = np.random.default_rng(5)
    for _ in range(20):
        ny, nx = rng.integers(3, 30, size=2)
        mask = rng.random((ny, nx)) < 0.1
        r = int(rng.integers(1, 8))
        offsets = rng.random((2 * r + 1, 2 * r + 1)) < 0.5
        padded = np.ones((ny + 2 * r, nx + 2 * r), dtype=bool)
        padded[r:r + ny, r:r + nx] = mask
        tables = _run_tables(padded, 2 * r + 1)
        assert np.array_equal(_dilate(padded, offsets, r, ny, nx, tables),
                              _naive_dilate(mask, offsets, r))


@pytest.mark.parametrize('seed', range(6))
def test_heading_masks_hold_every_colliding_pose_of_their_bin(seed):
    rng = np.random.default_rng(100 + seed)
    footprint, geometry, _ = _random_case(rng)
    geometry = GridGeometry(int(rng.integers(15, 35)), int(rng.integers(15, 35)),
                            geometry.resolution, geometry.origin_x, geometry.origin_y)
    mask = rng.random((geometry.ny, geometry.nx)) < 0.02
    n_theta = int(rng.choice([4, 8, 16, 24]))
    margin = float(rng.choice([0.0, 0.5 * geometry.resolution]))
    masks = heading_clearance_masks(mask, geometry, footprint, n_theta, margin=margin)
    assert masks.shape == (n_theta, geometry.ny, geometry.nx) and masks.dtype == bool
    simple = circumscribed_mask(mask, geometry, footprint, margin=margin)
    assert np.all(masks <= simple[None])  # never beyond the circumscribed disc
    padded = footprint.padded(margin)
    dtheta = 2.0 * math.pi / n_theta
    res = geometry.resolution
    found = 0
    for k in range(n_theta):
        for _ in range(60):
            ix, iy = int(rng.integers(geometry.nx)), int(rng.integers(geometry.ny))
            fx, fy = rng.uniform(0.0, 1.0, size=2)
            if rng.random() < 0.2:  # corners of the cell
                fx, fy = rng.choice([0.0, 0.999999], size=2)
            x = geometry.origin_x + (ix + fx) * res
            y = geometry.origin_y + (iy + fy) * res
            yaw = k * dtheta + rng.choice([-0.5, 0.5, rng.uniform(-0.5, 0.5)]) * dtheta
            if _brute_collides(padded, mask, geometry, x, y, yaw, res / 6.0):
                assert masks[k, iy, ix], (k, iy, ix, x, y, yaw)
                found += 1
    assert found > 20


def test_heading_masks_open_a_corridor_the_circle_closes():
    geometry = GridGeometry(60, 40, 0.1, 0.0, 0.0)  # 6 x 4 m
    mask = np.ones((40, 60), dtype=bool)
    mask[12:28, :] = False  # a 1.6 m corridor along x, y in [1.2, 2.8]
    masks = heading_clearance_masks(mask, geometry, CAR, 24)
    simple = circumscribed_mask(mask, geometry, CAR)
    assert simple.all()  # the 1.36 m disc fits nowhere
    # along the corridor (yaw within 7.5 degrees of 0 or of pi), the 0.8 m wide car fits ...
    assert not masks[0, 19:21, 10:40].any()
    assert not masks[12, 19:21, 20:50].any()
    assert masks[6, 19:21, :].all()  # ... across it, never (1.6 m long)
    assert masks[0, 15].all()  # too near the wall: y = 1.55 - 0.4 is in the wall


def test_clearance_masks_refuse_bad_input_and_take_time():
    geometry = GridGeometry(10, 10, 0.1, 0.0, 0.0)
    mask = np.zeros((10, 10), dtype=bool)
    with pytest.raises(ValueError, match='shape'):
        heading_clearance_masks(mask[:5], geometry, CAR, 8)
    with pytest.raises(ValueError, match='n_theta'):
        heading_clearance_masks(mask, geometry, CAR, 2.5)
    with pytest.raises(ValueError, match='margin'):
        circumscribed_mask(mask, geometry, CAR, margin=-0.1)
    for cells, res in ((100, 1.0), (200, 0.05), (400, 0.05)):
        geometry = GridGeometry(cells, cells, res, 0.0, 0.0)
        mask = np.random.default_rng(0).random((cells, cells)) < 0.02
        start = time.perf_counter()
        heading_clearance_masks(mask, geometry, CAR, 24)
        heading = time.perf_counter() - start
        start = time.perf_counter()
        circumscribed_mask(mask, geometry, CAR)
        simple = time.perf_counter() - start
        offsets, r = _heading_offsets(CAR, res, 24, 0)
        print(f'\n{cells} x {cells} cells of {res} m, 24 headings: heading masks '
              f'{heading * 1e3:.0f} ms (swept shape {2 * r + 1} cells wide, '
              f'{int(offsets.sum())} offsets), circumscribed mask {simple * 1e3:.1f} ms')
