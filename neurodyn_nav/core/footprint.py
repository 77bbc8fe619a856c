"""
A rectangular car footprint: corners, radii, covered cells, collisions and clearance masks.

Frames are REP 103. The car's reference point is the rear axle (the state ``x, y, yaw`` of
:mod:`neurodyn_nav.core.robot`, the origin of ``base_link``); in the car frame the rectangle spans
``x`` in ``[-rear_overhang, length - rear_overhang]`` and ``y`` in ``[-width/2, width/2]``.
Grids are :class:`neurodyn_nav.core.world.GridGeometry` masks indexed ``[iy, ix]``.

Covered cells are an *exact* polygon-cell overlap, not a sampled rasterisation: a cell is covered
when its closed square meets the closed rectangle (a separating-axis test on the two axes of the
grid and the two of the car). Touching counts (within ``1e-6`` of a cell), so a car whose edge
lies on a cell boundary covers the cell beyond it: conservative by that boundary only, never by
more than the cells the rectangle meets.

Decision: the planner's clearance.
    The lattice plans the reference point, one plane of cells per heading bin. Inflating the
    obstacles by the circumscribed radius (:func:`circumscribed_mask`) is safe but treats the
    car as the disc around its rear axle: for the 1.6 x 0.8 m car (rear overhang 0.3 m) that
    disc has radius 1.36 m, so a 2 m doorway the 0.8 m wide car passes with 0.6 m to spare is
    closed. The per-heading swept masks (:func:`heading_clearance_masks`) are exact up to one
    cell: for heading bin ``k`` a reference-point cell is blocked when the footprint, at any yaw
    of the bin and with the reference point anywhere in the cell, meets an obstacle cell or
    leaves the map; that is the obstacle mask dilated by the footprint swept over the bin,
    mirrored. The planner should take the heading masks (one plane per heading is the shape of
    its field already); the circumscribed mask stays for the checks that have no heading (a
    goal cell, a single plane) and as the bound the heading masks never exceed: every heading
    mask is contained in the circumscribed mask of the same footprint and margin.

    The yaws of a bin are sampled with a spacing of ``2 delta`` and each sample's rectangle is
    grown by ``R delta`` (``R`` the circumscribed radius: no point of the car moves further
    when the yaw changes by ``delta``), with ``delta`` chosen so that ``R delta <= res / 4``;
    the reference point's freedom in its cell grows the obstacle cells by one cell (half a cell
    for each). Offsets are then clipped to the circumscribed disc, which every exact offset lies
    in. The dilation is numpy only (no scipy in the core): one OR of two shifted slices of a
    power-of-two run table per row of the swept shape.
"""

from dataclasses import dataclass
import math
import numbers
from typing import Sequence, Tuple

from neurodyn_nav.core.world import GridGeometry, inflate
import numpy as np

#: Closed-overlap tolerance [cells]: a rectangle within this of a cell touches it.
_EPS = 1e-6
#: Largest yaw samples per heading bin of :func:`heading_clearance_masks`.
_MAX_YAW_SAMPLES = 256
_INVALID = 'a footprint that is not a valid rectangle'


def _finite_pose(x, y, yaw):
    """Return the pose as floats, or raise ValueError naming a non-finite value."""
    x, y, yaw = float(x), float(y), float(yaw)
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(yaw)):
        raise ValueError(f'footprint pose must be finite, got x={x}, y={y}, yaw={yaw}')
    return x, y, yaw


def _check_mask(mask, geometry):
    """Return ``mask`` as a bool array, or raise ValueError when it is not the grid's shape."""
    mask = np.asarray(mask, dtype=bool)
    if mask.shape != (geometry.ny, geometry.nx):
        raise ValueError(f'obstacle mask has shape {mask.shape}, expected '
                         f'{(geometry.ny, geometry.nx)} (rows = ny, columns = nx)')
    return mask


@dataclass(frozen=True)
class Footprint:
    """
    A rectangular car footprint about the rear axle (the reference point).

    The constructor validates (:meth:`validate`), so a Footprint is always a valid rectangle.
    """

    length: float  # [m] rear bumper to front bumper
    width: float  # [m]
    rear_overhang: float = 0.0  # [m] rear axle back to the rear bumper, in [0, length]

    def __post_init__(self):
        self.validate()

    def validate(self) -> 'Footprint':
        """Return self, or raise ValueError naming the field that is not a valid rectangle."""
        for name in ('length', 'width', 'rear_overhang'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise ValueError(f'footprint {name} must be a number [m], got {value!r}: '
                                 f'{_INVALID}')
            if not math.isfinite(value):
                raise ValueError(f'footprint {name} must be finite, got {value!r} [m]: '
                                 f'{_INVALID}')
            object.__setattr__(self, name, float(value))
        for name in ('length', 'width'):
            value = getattr(self, name)
            if value <= 0.0:
                raise ValueError(f'footprint {name} must be > 0, got {value!r} [m]: {_INVALID}')
        if not 0.0 <= self.rear_overhang <= self.length:
            raise ValueError(f'footprint rear_overhang must lie in [0, length = {self.length}] '
                             f'(the rear axle inside the car), got {self.rear_overhang!r} [m]: '
                             f'{_INVALID}')
        return self

    @classmethod
    def from_polygon(cls, points: Sequence[Sequence[float]], *,
                     tolerance: float = 1e-6) -> 'Footprint':
        """
        Return the footprint of a Nav2-style polygon ``[[x, y], ...]`` in the car frame [m].

        Only an axis-aligned rectangle centred on the car's x axis is accepted (4 corners in
        order, either direction, optionally closed by repeating the first); ``tolerance`` [m]
        absorbs the rounding of a parameter file.
        """
        try:
            array = np.asarray(points, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f'footprint polygon must be a list of [x, y] pairs [m], got '
                             f'{points!r}') from None
        if array.ndim != 2 or array.shape[1] != 2:
            raise ValueError(f'footprint polygon must be a list of [x, y] pairs [m], got '
                             f'{points!r}')
        if not np.all(np.isfinite(array)):
            raise ValueError(f'footprint polygon has a non-finite coordinate: {points!r}')
        if len(array) == 5 and np.all(np.abs(array[0] - array[4]) <= tolerance):
            array = array[:4]
        if len(array) != 4:
            raise ValueError(f'footprint polygon has {len(array)} points: only an axis-aligned '
                             f'rectangle (4 corners) can be a car footprint, got {points!r}')
        x0, x1 = float(array[:, 0].min()), float(array[:, 0].max())
        y0, y1 = float(array[:, 1].min()), float(array[:, 1].max())
        on_x = (np.abs(array[:, 0] - x0) <= tolerance) | (np.abs(array[:, 0] - x1) <= tolerance)
        on_y = (np.abs(array[:, 1] - y0) <= tolerance) | (np.abs(array[:, 1] - y1) <= tolerance)
        corners = {(bool(abs(px - x1) <= tolerance), bool(abs(py - y1) <= tolerance))
                   for px, py in array}
        step = np.abs(np.roll(array, -1, axis=0) - array) > tolerance
        if not (on_x.all() and on_y.all() and len(corners) == 4
                and np.all(step.sum(axis=1) == 1)):
            raise ValueError(f'footprint polygon {points!r} is not an axis-aligned rectangle '
                             '(4 corners in order, sides along the x and y axes of the car): '
                             'only '
                             'such a rectangle can be a car footprint')
        if abs(y0 + y1) > 2.0 * tolerance:
            raise ValueError(f'footprint polygon {points!r} spans y in [{y0}, {y1}] [m]: the '
                             'rectangle must be centred on the x axis of the car (y from '
                             '-width/2 to width/2)')
        return cls(length=x1 - x0, width=y1 - y0, rear_overhang=-x0)

    @classmethod
    def from_string(cls, text: str, *, tolerance: float = 1e-6) -> 'Footprint':
        """
        Return the footprint of a Nav2 ``footprint`` parameter string ``'[[x, y], ...]'`` [m].

        Parsed as Nav2's ``makeFootprintFromString`` does (brackets, commas, spaces, tabs; at
        least three points; pairs of numbers), then :meth:`from_polygon`. Nav2's ``'[]'`` (use
        ``robot_radius``) has no rectangle and is refused.
        """
        if not isinstance(text, str):
            raise ValueError(f'footprint string must be a str, got {text!r}')
        points = _parse_nav2_points(text)
        return cls.from_polygon(points, tolerance=tolerance)

    def padded(self, margin: float) -> 'Footprint':
        """Return the footprint grown by ``margin`` [m] on every side (Nav2's padding)."""
        margin = float(margin)
        if not (math.isfinite(margin) and margin >= 0.0):
            raise ValueError(f'footprint margin must be a finite number >= 0 [m], got {margin!r}')
        return Footprint(length=self.length + 2.0 * margin, width=self.width + 2.0 * margin,
                         rear_overhang=self.rear_overhang + margin)

    def polygon(self) -> list:
        """Return the corners ``[[x, y], ...]`` [m] in the car frame, counter-clockwise."""
        x0, x1 = -self.rear_overhang, self.length - self.rear_overhang
        half = 0.5 * self.width
        return [[x0, -half], [x1, -half], [x1, half], [x0, half]]

    @property
    def circumscribed_radius(self) -> float:
        """Distance [m] from the reference point to the farthest corner."""
        return math.hypot(max(self.rear_overhang, self.length - self.rear_overhang),
                          0.5 * self.width)

    @property
    def inscribed_radius(self) -> float:
        """Distance [m] from the reference point to the nearest side (0 on the rear bumper)."""
        return min(self.rear_overhang, self.length - self.rear_overhang, 0.5 * self.width)

    def corners(self, x: float, y: float, yaw: float) -> np.ndarray:
        """Return the (4, 2) corners [m] of the car at pose (x, y, yaw), counter-clockwise."""
        x, y, yaw = _finite_pose(x, y, yaw)
        local = np.array(self.polygon())
        c, s = math.cos(yaw), math.sin(yaw)
        return np.column_stack((x + c * local[:, 0] - s * local[:, 1],
                                y + s * local[:, 0] + c * local[:, 1]))

    def _box_cells(self, geometry, x, y, yaw):
        """Return the cell range ``(ix0, ix1, iy0, iy1)`` (inclusive) of the car's bounding box."""
        c, s = math.cos(yaw), math.sin(yaw)
        u0, u1 = -self.rear_overhang, self.length - self.rear_overhang
        v = 0.5 * self.width
        # the bounding box about the reference point: the extreme corners per axis [m]
        x0 = min(c * u0, c * u1) - abs(s) * v
        x1 = max(c * u0, c * u1) + abs(s) * v
        y0 = min(s * u0, s * u1) - abs(c) * v
        y1 = max(s * u0, s * u1) + abs(c) * v
        res = geometry.resolution
        gx, gy = (x - geometry.origin_x) / res, (y - geometry.origin_y) / res  # [cells]
        return (math.floor(gx + x0 / res - _EPS), math.floor(gx + x1 / res + _EPS),
                math.floor(gy + y0 / res - _EPS), math.floor(gy + y1 / res + _EPS))

    def _covered(self, geometry: GridGeometry, x: float, y: float,
                 yaw: float) -> Tuple[np.ndarray, np.ndarray]:
        """Return the cells (iy, ix) the car meets, not clipped to the grid (may be < 0)."""
        x, y, yaw = _finite_pose(x, y, yaw)
        ix0, ix1, iy0, iy1 = self._box_cells(geometry, x, y, yaw)
        res = geometry.resolution
        ix = np.arange(ix0, ix1 + 1)
        iy = np.arange(iy0, iy1 + 1)
        # cell centres relative to the reference point, in cells
        dx = (ix + 0.5) - (x - geometry.origin_x) / res
        dy = (iy + 0.5) - (y - geometry.origin_y) / res
        hit = _overlaps(self, yaw, dx[None, :], dy[:, None], 0.5, res)
        rows, cols = np.nonzero(hit)
        return iy[rows], ix[cols]

    def cells(self, geometry: GridGeometry, x: float, y: float,
              yaw: float) -> Tuple[np.ndarray, np.ndarray]:
        """
        Return the grid cells ``(iy, ix)`` the car at (x, y, yaw) meets, clipped to the grid.

        Exact polygon-cell overlap (closed: touching counts); ``mask[iy, ix]`` indexes them.
        """
        iy, ix = self._covered(geometry, x, y, yaw)
        inside = (ix >= 0) & (ix < geometry.nx) & (iy >= 0) & (iy < geometry.ny)
        return iy[inside], ix[inside]

    def collides(self, mask: np.ndarray, geometry: GridGeometry, x: float, y: float,
                 yaw: float) -> bool:
        """Return True when the car at (x, y, yaw) meets an obstacle cell or leaves the map."""
        mask = _check_mask(mask, geometry)
        x, y, yaw = _finite_pose(x, y, yaw)
        ix0, ix1, iy0, iy1 = self._box_cells(geometry, x, y, yaw)
        res = geometry.resolution
        if ix0 < 0 or iy0 < 0 or ix1 >= geometry.nx or iy1 >= geometry.ny:
            return True  # a corner is off the map (the extreme corners are in the car)
        window = mask[iy0:iy1 + 1, ix0:ix1 + 1]
        if not window.any():
            return False
        dx = (np.arange(ix0, ix1 + 1) + 0.5) - (x - geometry.origin_x) / res
        dy = (np.arange(iy0, iy1 + 1) + 0.5) - (y - geometry.origin_y) / res
        hit = _overlaps(self, yaw, dx[None, :], dy[:, None], 0.5, res)
        return bool(np.any(hit & window))


def _overlaps(footprint, yaw, dx, dy, half, res):
    """
    Return where the car at yaw meets the closed squares of half-side ``half`` [cells].

    ``dx``, ``dy`` [cells] are the squares' centres relative to the reference point (broadcast);
    the grid axes are implied by the callers' bounding boxes, so only the car's axes are tested.
    """
    c, s = math.cos(yaw), math.sin(yaw)
    u0 = -footprint.rear_overhang / res  # [cells] the car's extent along its own x
    u1 = (footprint.length - footprint.rear_overhang) / res
    v1 = 0.5 * footprint.width / res
    reach = half * (abs(c) + abs(s)) + _EPS  # the square's half extent along either car axis
    du = c * dx + s * dy
    dv = c * dy - s * dx
    return (du >= u0 - reach) & (du <= u1 + reach) & (np.abs(dv) <= v1 + reach)


def _parse_nav2_points(text):
    """Return the points of a Nav2 footprint string, or raise ValueError as Nav2 would refuse."""
    where = f'footprint string {text!r}'
    if text.strip() in ('', '[]'):
        raise ValueError(f'{where} is empty: Nav2 then uses robot_radius (a circle), which has '
                         'no rectangle; give the four corners, e.g. [[1.3, -0.4], [1.3, 0.4], '
                         '[-0.3, 0.4], [-0.3, -0.4]]')
    result, current, depth, pos = [], [], 0, 0
    while pos < len(text):
        char = text[pos]
        if char == '[':
            depth += 1
            if depth > 2:
                raise ValueError(f'{where}: array depth greater than 2')
            current = []
            pos += 1
        elif char == ']':
            depth -= 1
            if depth < 0:
                raise ValueError(f'{where}: more close ] than open [')
            if depth == 1:
                result.append(current)
            pos += 1
        elif char in ', \t\n\r':
            pos += 1
        else:
            if depth != 2:
                raise ValueError(f'{where}: numbers at depth other than 2 (char {char!r} at '
                                 f'{pos})')
            end = pos
            while end < len(text) and text[end] not in '[], \t\n\r':
                end += 1
            try:
                value = float(text[pos:end])
            except ValueError:
                raise ValueError(f'{where}: {text[pos:end]!r} at {pos} is not a number') from None
            if not math.isfinite(value):
                raise ValueError(f'{where}: {text[pos:end]!r} at {pos} is not finite')
            current.append(value)
            pos = end
    if depth != 0:
        raise ValueError(f'{where}: unterminated vector string')
    if len(result) < 3:
        raise ValueError(f'{where}: at least three points are needed for a footprint, got '
                         f'{len(result)}')
    for point in result:
        if len(point) != 2:
            raise ValueError(f'{where}: points must be pairs of numbers, found a point with '
                             f'{len(point)} numbers: {point}')
    return result


def _yaw_samples(n_theta, k, radius_cells):
    """Return yaw samples [rad] of heading bin ``k`` and the half spacing ``delta`` [rad]."""
    dtheta = 2.0 * math.pi / n_theta
    # R delta <= 1/4 cell, delta = dtheta / (2 m)
    m = max(1, min(_MAX_YAW_SAMPLES, math.ceil(2.0 * radius_cells * dtheta)))
    delta = 0.5 * dtheta / m
    yaws = k * dtheta - 0.5 * dtheta + (2.0 * np.arange(m) + 1.0) * delta
    return yaws, delta


def _heading_offsets(footprint, res, n_theta, k):
    """
    Return the bool offsets (2r+1, 2r+1) [dy, dx] of heading bin ``k`` and ``r`` [cells].

    Offset (dx, dy) is set when an obstacle cell that far from the reference point's cell can
    meet the car at a yaw of the bin with the reference point anywhere in its cell.
    """
    radius = footprint.circumscribed_radius / res  # [cells]
    bound = radius + math.sqrt(2.0) + _EPS  # every exact offset lies within this of 0
    r = int(math.ceil(bound))
    d = np.arange(-r, r + 1, dtype=float)
    dx, dy = d[None, :], d[:, None]
    yaws, delta = _yaw_samples(n_theta, k, radius)
    # the reference point's cell and the obstacle cell: a square of half-side 1 cell, grown by
    # the motion of the car's points within delta of a sample yaw
    half = 1.0 + radius * delta
    offsets = np.zeros((2 * r + 1, 2 * r + 1), dtype=bool)
    for yaw in yaws:
        c, s = math.cos(yaw), math.sin(yaw)
        # the grid axes: the car's bounding box at this yaw grown by the square
        local = np.array(footprint.polygon()) / res
        bx = c * local[:, 0] - s * local[:, 1]
        by = s * local[:, 0] + c * local[:, 1]
        inside_box = ((dx >= bx.min() - half - _EPS) & (dx <= bx.max() + half + _EPS)
                      & (dy >= by.min() - half - _EPS) & (dy <= by.max() + half + _EPS))
        offsets |= inside_box & _overlaps(footprint, float(yaw), dx, dy, half, res)
    offsets &= dx * dx + dy * dy <= bound * bound
    return offsets, r


def _run_tables(padded, longest):
    """Return tables[j][i, c] = any(padded[i, c:c + 2**j]) for 2**j <= ``longest``."""
    tables = [padded]
    width = 1
    while 2 * width <= longest:
        prev = tables[-1]
        tables.append(prev[:, :-width] | prev[:, width:])
        width *= 2
    return tables


def _dilate(padded, offsets, r, ny, nx, tables):
    """Return out[iy, ix] = any(padded[r + iy + dy, r + ix + dx] for offsets[dy, dx])."""
    out = np.zeros((ny, nx), dtype=bool)
    for row in range(offsets.shape[0]):
        cols = np.flatnonzero(offsets[row])
        if cols.size == 0:
            continue
        # runs of consecutive dx in this row
        breaks = np.flatnonzero(np.diff(cols) > 1)
        starts = np.concatenate(([cols[0]], cols[breaks + 1]))
        ends = np.concatenate((cols[breaks], [cols[-1]]))
        for a, b in zip(starts, ends):
            length = int(b - a + 1)
            j = length.bit_length() - 1
            table = tables[j]
            out |= table[row:row + ny, a:a + nx]
            if length != 1 << j:
                start = int(b) - (1 << j) + 1
                out |= table[row:row + ny, start:start + nx]
    return out


def heading_clearance_masks(mask: np.ndarray, geometry: GridGeometry, footprint: Footprint,
                            n_theta: int, *, margin: float = 0.0) -> np.ndarray:
    """
    Return a bool array (n_theta, ny, nx): True where the reference point would collide.

    Plane ``k`` is heading bin ``k`` (yaws within half a bin of ``2 pi k / n_theta``, as the
    field's ``heading_bin``); a cell is True when the footprint padded by ``margin`` [m], at any
    yaw of the bin with the reference point anywhere in the cell, meets an obstacle cell of
    ``mask`` or leaves the map. Conservative (module docstring), never beyond
    :func:`circumscribed_mask`.
    """
    mask = _check_mask(mask, geometry)
    if int(n_theta) != n_theta or n_theta < 1:
        raise ValueError(f'n_theta must be an integer >= 1, got {n_theta!r}')
    n_theta = int(n_theta)
    padded_fp = footprint.padded(margin)
    res = geometry.resolution
    ny, nx = mask.shape
    shapes = [_heading_offsets(padded_fp, res, n_theta, k) for k in range(n_theta)]
    r = shapes[0][1]
    padded = np.ones((ny + 2 * r, nx + 2 * r), dtype=bool)  # off the map is an obstacle
    padded[r:r + ny, r:r + nx] = mask
    tables = _run_tables(padded, 2 * r + 1)
    out = np.empty((n_theta, ny, nx), dtype=bool)
    for k, (offsets, _) in enumerate(shapes):
        out[k] = _dilate(padded, offsets, r, ny, nx, tables)
    return out


def circumscribed_mask(mask: np.ndarray, geometry: GridGeometry, footprint: Footprint, *,
                       margin: float = 0.0) -> np.ndarray:
    """
    Return a bool array (ny, nx): True where the reference point collides at some yaw.

    The obstacles (off the map included) inflated with :func:`neurodyn_nav.core.world.inflate`
    by the padded footprint's circumscribed radius plus ``sqrt(2)`` cells (the reference point
    and the obstacle anywhere in their cells): it contains every plane of
    :func:`heading_clearance_masks`. ``World(robot_radius=R)`` inflates centre to centre only.
    """
    mask = _check_mask(mask, geometry)
    radius = footprint.padded(margin).circumscribed_radius / geometry.resolution + math.sqrt(2.0)
    radius += _EPS
    r = int(math.ceil(radius))
    ny, nx = mask.shape
    padded = np.ones((ny + 2 * r, nx + 2 * r), dtype=bool)
    padded[r:r + ny, r:r + nx] = mask
    return inflate(padded, radius)[r:r + ny, r:r + nx]
