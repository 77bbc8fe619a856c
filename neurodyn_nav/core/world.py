"""
Grid geometry, ROS map_server maps, and the static + dynamic obstacle layers.

Arrays are indexed ``[iy, ix]`` (row-major, ``index = ix + iy*width`` as in
nav_msgs/OccupancyGrid); cell (0, 0) is the one whose lower-left corner is the map origin, and
``iy`` grows with y. An image row 0 is the *top* of the map (the largest y), so images are
flipped when loaded.
"""

from dataclasses import dataclass
import math
import pathlib

import numpy as np
import yaml

FREE = 0
OCCUPIED = 100
UNKNOWN = -1
#: An occupancy value from this up is an obstacle (nav_msgs/OccupancyGrid, map_server, Nav2).
OCCUPIED_THRESHOLD = 50


def occupied_cells(data):
    """Return the bool mask ``data >= OCCUPIED_THRESHOLD`` of an occupancy grid ``[iy, ix]``."""
    return np.asarray(data) >= OCCUPIED_THRESHOLD


class MapError(ValueError):
    """A map file or grid that cannot be used; the message names the file and the problem."""


@dataclass(frozen=True)
class GridGeometry:
    """Size, resolution and origin of a grid."""

    nx: int            # cells along x (width)
    ny: int            # cells along y (height)
    resolution: float  # [m / cell]
    origin_x: float    # [m] x of the lower-left corner of cell (0, 0)
    origin_y: float    # [m]

    def __post_init__(self):
        if self.nx < 1 or self.ny < 1:
            raise MapError(f'grid size must be at least 1 x 1, got {self.nx} x {self.ny}')
        if not (math.isfinite(self.resolution) and self.resolution > 0.0):
            raise MapError(f'resolution must be a finite number > 0, got {self.resolution!r}')
        if not (math.isfinite(self.origin_x) and math.isfinite(self.origin_y)):
            raise MapError(f'origin must be finite, got ({self.origin_x}, {self.origin_y})')

    def cell_of(self, x, y):
        """
        Return the cell ``(ix, iy)`` that contains point (x, y) [m], or None outside the grid.

        A point belongs to the cell that contains it; a point on a shared edge belongs to the cell
        above/right of it (``floor``).
        """
        if not (math.isfinite(x) and math.isfinite(y)):
            return None
        ix = math.floor((x - self.origin_x) / self.resolution + 1e-9)
        iy = math.floor((y - self.origin_y) / self.resolution + 1e-9)
        if 0 <= ix < self.nx and 0 <= iy < self.ny:
            return ix, iy
        return None

    def center(self, ix, iy):
        """Return the centre (x, y) [m] of cell (ix, iy)."""
        return (self.origin_x + (ix + 0.5) * self.resolution,
                self.origin_y + (iy + 0.5) * self.resolution)

    def box_slices(self, box):
        """
        Return ``(rows, cols)`` slices of the cells a box [x0, y0, x1, y1] (m) covers.

        Cells are inclusive: every cell that contains a point of the box, clipped to the grid.
        Returns None when the box lies wholly outside the grid.
        """
        x0, y0, x1, y1 = (float(v) for v in box)
        if not all(math.isfinite(v) for v in (x0, y0, x1, y1)):
            raise MapError(f'box has a non-finite coordinate: {box!r}')
        x0, x1 = min(x0, x1), max(x0, x1)
        y0, y1 = min(y0, y1), max(y0, y1)
        res = self.resolution
        ix0 = max(0, math.floor((x0 - self.origin_x) / res + 1e-9))
        iy0 = max(0, math.floor((y0 - self.origin_y) / res + 1e-9))
        ix1 = min(self.nx - 1, math.floor((x1 - self.origin_x) / res + 1e-9))
        iy1 = min(self.ny - 1, math.floor((y1 - self.origin_y) / res + 1e-9))
        if ix0 > ix1 or iy0 > iy1:
            return None
        return slice(iy0, iy1 + 1), slice(ix0, ix1 + 1)


@dataclass
class OccupancyMap:
    """A static occupancy grid: values FREE (0), OCCUPIED (100) or UNKNOWN (-1), ``[iy, ix]``."""

    geometry: GridGeometry
    data: np.ndarray

    def __post_init__(self):
        self.data = np.asarray(self.data, dtype=np.int8)
        expected = (self.geometry.ny, self.geometry.nx)
        if self.data.shape != expected:
            raise MapError(f'grid data has shape {self.data.shape}, expected {expected} '
                           '(rows = ny, columns = nx)')

    def obstacle_mask(self, *, unknown_is_obstacle=True):
        """Return a bool array ``[iy, ix]``: True where the cell is an obstacle."""
        mask = occupied_cells(self.data)
        if unknown_is_obstacle:
            mask |= self.data < 0
        return mask


def inflate(mask, radius_cells):
    """Dilate an obstacle mask by a disc of ``radius_cells`` (cell centres within the disc)."""
    radius_cells = float(radius_cells)
    if radius_cells <= 0.0:
        return mask.copy()
    r = int(math.floor(radius_cells + 1e-9))
    out = mask.copy()
    ny, nx = mask.shape
    for dy in range(-r, r + 1):
        for dx in range(-r, r + 1):
            if (dx == 0 and dy == 0) or dx * dx + dy * dy > radius_cells ** 2 + 1e-9:
                continue
            src = mask[max(0, -dy):ny - max(0, dy), max(0, -dx):nx - max(0, dx)]
            out[max(0, dy):ny - max(0, -dy), max(0, dx):nx - max(0, -dx)] |= src
    return out


def changed_box(new, old, grow=0):
    """Return the box ``(y0, y1, x0, x1)`` of the cells where ``new != old``, or None."""
    diff = new != old
    rows = np.flatnonzero(diff.any(axis=1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero(diff.any(axis=0))
    ny, nx = new.shape
    return (max(0, int(rows[0]) - grow), min(ny, int(rows[-1]) + 1 + grow),
            max(0, int(cols[0]) - grow), min(nx, int(cols[-1]) + 1 + grow))


def inflate_changed(mask, old_mask, old_inflated, radius_cells):
    """Return ``inflate(mask, radius_cells)`` from that of ``old_mask``: the changed box only."""
    r = int(math.floor(max(0.0, float(radius_cells)) + 1e-9))
    box = changed_box(mask, old_mask, grow=r)
    if box is None:
        return old_inflated
    ny, nx = mask.shape
    y0, y1, x0, x1 = box
    a0, a1, b0, b1 = max(0, y0 - r), min(ny, y1 + r), max(0, x0 - r), min(nx, x1 + r)
    out = old_inflated.copy()
    out[y0:y1, x0:x1] = inflate(mask[a0:a1, b0:b1], radius_cells)[y0 - a0:y1 - a0,
                                                                  x0 - b0:x1 - b0]
    return out


def _read_pnm(path):
    """Read a binary or ASCII PGM (P5/P2) with comments; return uint8/uint16 array (rows, cols)."""
    raw = path.read_bytes()
    tokens = []
    pos = 0
    while len(tokens) < 4:
        if pos >= len(raw):
            raise MapError(f'{path}: truncated PGM header')
        char = raw[pos:pos + 1]
        if char == b'#':
            end = raw.find(b'\n', pos)
            pos = len(raw) if end < 0 else end + 1
        elif char.isspace():
            pos += 1
        else:
            start = pos
            while pos < len(raw) and not raw[pos:pos + 1].isspace() and raw[pos:pos + 1] != b'#':
                pos += 1
            tokens.append(raw[start:pos])
    magic = tokens[0]
    if magic not in (b'P5', b'P2'):
        raise MapError(f'{path}: not a PGM image (magic {magic!r}, expected P5 or P2)')
    try:
        width, height, maxval = (int(t) for t in tokens[1:4])
    except ValueError:
        raise MapError(f'{path}: bad PGM header {tokens!r}') from None
    if width < 1 or height < 1 or not 0 < maxval < 65536:
        raise MapError(f'{path}: bad PGM size or maxval ({width} x {height}, {maxval})')
    if magic == b'P5':
        pos += 1  # exactly one whitespace byte after maxval
        dtype = np.dtype('>u2') if maxval > 255 else np.dtype('u1')
        count = width * height
        body = np.frombuffer(raw, dtype=dtype, count=-1, offset=pos) if pos < len(raw) else []
        if len(body) < count:
            raise MapError(f'{path}: truncated PGM data ({len(body)} of {count} pixels)')
        pixels = np.asarray(body[:count], dtype=np.float64)
    else:
        values = raw[pos:].split()
        if len(values) < width * height:
            raise MapError(f'{path}: truncated PGM data ({len(values)} of {width * height})')
        try:
            pixels = np.array([int(v) for v in values[:width * height]], dtype=np.float64)
        except ValueError:
            raise MapError(f'{path}: bad PGM data: pixels must be integers') from None
    return pixels.reshape(height, width) / maxval


def _read_image(path):
    """Return the image as float brightness in [0, 1], shape (rows, cols), row 0 at the top."""
    if not path.is_file():
        raise MapError(f'{path}: map image not found')
    if path.suffix.lower() in ('.pgm', '.pnm'):
        return _read_pnm(path)
    try:
        from PIL import Image
    except ImportError:  # pragma: no cover - matplotlib brings Pillow
        raise MapError(f'{path}: reading {path.suffix} images needs Pillow') from None
    try:
        with Image.open(path) as image:
            if image.mode in ('LA', 'RGBA', 'PA'):
                image = image.convert('LA')
                array = np.asarray(image, dtype=np.float64)[:, :, 0]
            else:
                array = np.asarray(image.convert('L'), dtype=np.float64)
    except OSError as error:
        raise MapError(f'{path}: cannot read image: {error}') from None
    return array / 255.0


def load_map(yaml_path):
    """
    Load a ROS map_server map (YAML + PGM/PNG) into an :class:`OccupancyMap`.

    Honours ``resolution``, ``origin`` (its yaw must be 0: the grid is axis-aligned),
    ``negate``, ``occupied_thresh``, ``free_thresh`` and ``mode`` (trinary, the default, scale or
    raw), as map_server does: with ``p = (255 - value)/255`` (or ``value/255`` when negated),
    ``p > occupied_thresh`` is occupied, ``p < free_thresh`` free, anything else unknown.
    """
    yaml_path = pathlib.Path(yaml_path)
    if not yaml_path.is_file():
        raise MapError(f'{yaml_path}: map file not found')
    try:
        spec = yaml.safe_load(yaml_path.read_text())
    except yaml.YAMLError as error:
        raise MapError(f'{yaml_path}: not valid YAML: {error}') from None
    if not isinstance(spec, dict):
        raise MapError(f'{yaml_path}: expected a mapping with image, resolution, origin')

    def field(name, default=None):
        if name not in spec:
            if default is None:
                raise MapError(f'{yaml_path}: missing field {name!r}')
            return default
        return spec[name]

    def number(name, default=None):
        value = field(name, default)
        try:
            value = float(value)
        except (TypeError, ValueError):
            raise MapError(f'{yaml_path}: field {name!r} must be a number, '
                           f'got {value!r}') from None
        if not math.isfinite(value):
            raise MapError(f'{yaml_path}: field {name!r} must be finite, got {value!r}')
        return value

    image = field('image')
    resolution = number('resolution')
    if resolution <= 0.0:
        raise MapError(f"{yaml_path}: field 'resolution' must be > 0, got {resolution}")
    origin = field('origin')
    if not (isinstance(origin, (list, tuple)) and len(origin) == 3):
        raise MapError(f"{yaml_path}: field 'origin' must be [x, y, yaw], got {origin!r}")
    try:
        origin = [float(v) for v in origin]
    except (TypeError, ValueError):
        raise MapError(f"{yaml_path}: field 'origin' must hold numbers, got {origin!r}") from None
    if abs(origin[2]) > 1e-9:
        raise MapError(f'{yaml_path}: rotated map origins (yaw {origin[2]}) are not supported')
    negate = int(number('negate', 0))
    occupied_thresh = number('occupied_thresh', 0.65)
    free_thresh = number('free_thresh', 0.196)
    if not 0.0 <= free_thresh <= occupied_thresh <= 1.0:
        raise MapError(f'{yaml_path}: need 0 <= free_thresh <= occupied_thresh <= 1, got '
                       f'{free_thresh} and {occupied_thresh}')
    mode = str(field('mode', 'trinary'))
    if mode not in ('trinary', 'scale', 'raw'):
        raise MapError(f"{yaml_path}: field 'mode' must be trinary, scale or raw, got {mode!r}")
    brightness = _read_image(yaml_path.parent / str(image))
    if mode == 'raw':
        data = np.clip(np.rint(brightness * 255.0), -1, 100)
        data[brightness * 255.0 > 100] = UNKNOWN
    else:
        p = brightness if negate else 1.0 - brightness
        data = np.full(p.shape, UNKNOWN, dtype=np.int16)
        occupied = p > occupied_thresh
        free = p < free_thresh
        if mode == 'trinary':
            data[occupied] = OCCUPIED
        else:
            between = ~occupied & ~free
            data[between] = np.rint(99.0 * (p[between] - free_thresh)
                                    / max(occupied_thresh - free_thresh, 1e-12))
            data[occupied] = OCCUPIED
        data[free] = FREE
    rows, cols = data.shape
    geometry = GridGeometry(nx=cols, ny=rows, resolution=resolution,
                            origin_x=origin[0], origin_y=origin[1])
    return OccupancyMap(geometry=geometry, data=np.flipud(data).astype(np.int8))


def save_map(yaml_path, occupancy_map, *, image_name=None):
    """Write an :class:`OccupancyMap` as map_server YAML + binary PGM (trinary)."""
    yaml_path = pathlib.Path(yaml_path)
    image_name = image_name or yaml_path.with_suffix('.pgm').name
    geometry = occupancy_map.geometry
    pixels = np.full(occupancy_map.data.shape, 205, dtype=np.uint8)
    pixels[occupancy_map.data == FREE] = 254
    pixels[occupied_cells(occupancy_map.data)] = 0
    pixels = np.flipud(pixels)
    header = f'P5\n# neurodyn_nav map\n{geometry.nx} {geometry.ny}\n255\n'.encode()
    (yaml_path.parent / image_name).write_bytes(header + pixels.tobytes())
    yaml_path.write_text(
        f'image: {image_name}\nmode: trinary\nresolution: {geometry.resolution}\n'
        f'origin: [{geometry.origin_x}, {geometry.origin_y}, 0.0]\nnegate: 0\n'
        'occupied_thresh: 0.65\nfree_thresh: 0.25\n')


class World:
    """
    The planner's world: a static map plus a dynamic obstacle layer and a sensed one, inflated.

    ``occupied = inflate((static and not removed) or added or sensed, robot_radius)``. Boxes added
    or removed while running change the layers, never the static map itself, so a removal can be
    undone. The sensed layer (a laser scan's, :mod:`neurodyn_nav.core.sensing`) is independent of
    both: only :meth:`set_sensed` changes it, and clearing it never removes a static or a dynamic
    cell (Nav2 combines its layers by maximum).
    """

    def __init__(self, static_map, *, robot_radius=0.0, unknown_is_obstacle=True):
        """Create the world from an :class:`OccupancyMap`; ``robot_radius`` in [m] (>= 0)."""
        if not (math.isfinite(robot_radius) and robot_radius >= 0.0):
            raise MapError(f'robot_radius must be a finite number >= 0, got {robot_radius!r}')
        self.static_map = static_map
        self.geometry = static_map.geometry
        self.robot_radius = float(robot_radius)
        self._static = static_map.obstacle_mask(unknown_is_obstacle=unknown_is_obstacle)
        shape = self._static.shape
        self._added = np.zeros(shape, dtype=bool)
        self._removed = np.zeros(shape, dtype=bool)
        self._sensed = np.zeros(shape, dtype=bool)
        self._occupied = self._raw = None
        self._last = None  # (raw, occupied) of the last inflation, for the next one

    @property
    def static_mask(self):
        """Obstacle cells of the static map (not inflated)."""
        return self._static

    @property
    def added_mask(self):
        """Cells of the dynamic layer (not inflated)."""
        return self._added

    @property
    def sensed_mask(self):
        """Cells of the sensed layer (not inflated)."""
        return self._sensed

    @property
    def known_mask(self):
        """Obstacle cells of the map and the dynamic layer (not inflated, not sensed)."""
        return (self._static & ~self._removed) | self._added

    def raw_mask(self):
        """Obstacle cells before inflation: ``(static and not removed) or added or sensed``."""
        if self._raw is None:
            self._raw = (self._static & ~self._removed) | self._added | self._sensed
        return self._raw

    def occupied(self):
        """
        Obstacle cells after inflation by the robot radius (cached until the layers change).

        After a change, only the box of the cells that changed, grown by the radius, is inflated
        again (a layer change on a large map costs its box, not the map); the result is the
        whole map's inflation (tested).
        """
        if self._occupied is None:
            radius_cells = self.robot_radius / self.geometry.resolution
            raw = self.raw_mask()
            last = self._last
            self._occupied = (inflate(raw, radius_cells) if last is None else
                              inflate_changed(raw, last[0], last[1], radius_cells))
            self._last = (raw, self._occupied)
        return self._occupied

    def add_box(self, box):
        """Mark the cells of box [x0, y0, x1, y1] (m) as obstacles; return the cell count."""
        cells = self.geometry.box_slices(box)
        if cells is None:
            return 0
        self._added[cells] = True
        self._removed[cells] = False
        self._occupied = self._raw = None
        return int(self._added[cells].size)

    def remove_box(self, box):
        """Clear box [x0, y0, x1, y1] (m) in the static and dynamic layers; return cell count."""
        cells = self.geometry.box_slices(box)
        if cells is None:
            return 0
        self._added[cells] = False
        self._removed[cells] = True
        self._occupied = self._raw = None
        return int(self._added[cells].size)

    def set_dynamic(self, mask):
        """Replace the whole dynamic layer with a bool mask ``[iy, ix]`` of the map's shape."""
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != self._static.shape:
            raise MapError(f'dynamic layer has shape {mask.shape}, expected {self._static.shape}')
        self._added = mask.copy()
        self._removed[:] = False
        self._occupied = self._raw = None

    def set_sensed(self, mask) -> bool:
        """
        Replace the sensed layer with a bool mask ``[iy, ix]`` of the map's shape.

        None or an empty mask clears it. Returns True when the world's obstacle cells
        (:meth:`raw_mask`) changed: a sensed cell over a static or dynamic one changes nothing,
        and the inflated cells are then kept (a caller can skip re-planning).
        """
        if mask is None or np.size(mask) == 0:
            mask = np.zeros(self._static.shape, dtype=bool)
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != self._static.shape:
            raise MapError(f'sensed layer has shape {mask.shape}, expected {self._static.shape}')
        if np.array_equal(mask, self._sensed):
            return False
        before = self.raw_mask()
        self._sensed = mask.copy()
        self._raw = (self._static & ~self._removed) | self._added | self._sensed
        if np.array_equal(self._raw, before):
            return False
        self._occupied = None
        return True

    def set_layer(self, data, geometry):
        """
        Replace the dynamic layer with an occupancy grid ``data`` [iy, ix] in ``geometry``.

        Cells of ``OCCUPIED_THRESHOLD`` or more are obstacles; a grid in another geometry is
        resampled onto the map's (:func:`resample`). An empty grid clears the layer.
        """
        data = np.asarray(data)
        if data.shape != (geometry.ny, geometry.nx):
            raise MapError(f'obstacle grid data has shape {data.shape}, expected '
                           f'{(geometry.ny, geometry.nx)}')
        if geometry != self.geometry:
            data = resample(data, geometry, self.geometry)
        self.set_dynamic(occupied_cells(data))

    def is_free(self, x, y):
        """Return True when (x, y) [m] is inside the map and not an (inflated) obstacle."""
        cell = self.geometry.cell_of(x, y)
        return cell is not None and not self.occupied()[cell[1], cell[0]]

    def in_obstacle(self, x, y):
        """
        Return True when (x, y) [m] is in an obstacle cell (not inflated) or off the map.

        The one collision test of the closed loop: the headless runner, the simulator node and
        the scenario driver all judge the car's reference point (the rear axle) with it.
        """
        cell = self.geometry.cell_of(x, y)
        return cell is None or bool(self.raw_mask()[cell[1], cell[0]])


def downsample_factor(resolution, planning_resolution):
    """
    Return the integer factor that takes cells of ``resolution`` to ``planning_resolution`` [m].

    The largest factor whose coarse cell is no larger than ``planning_resolution`` (at least 1);
    None or a planning resolution at or below the map's gives 1: the map's own resolution.
    """
    if planning_resolution is None:
        return 1
    if not (math.isfinite(planning_resolution) and planning_resolution >= 0.0):
        raise MapError(f'planning_resolution must be a finite number >= 0, got '
                       f'{planning_resolution!r}')
    return max(1, int(math.floor(planning_resolution / resolution + 1e-9)))


def coarse_geometry(geometry, factor):
    """Return ``geometry`` reduced by ``factor``: the same origin, cells ``factor`` times wider."""
    if factor == 1:
        return geometry
    return GridGeometry(-(-geometry.nx // factor), -(-geometry.ny // factor),
                        geometry.resolution * factor, geometry.origin_x, geometry.origin_y)


def downsample(mask, factor):
    """
    Reduce a bool obstacle mask ``[iy, ix]`` by an integer ``factor``, conservatively.

    A coarse cell is an obstacle when any of its fine cells is (Nav2 Smac's
    ``downsample_costmap`` takes the costliest cell too); the part of an edge cell that lies
    beyond the map counts as an obstacle. Pass the mask after inflation.
    """
    mask = np.asarray(mask, dtype=bool)
    if factor == 1:
        return mask
    ny, nx = mask.shape
    cy, cx = -(-ny // factor), -(-nx // factor)
    padded = np.ones((cy * factor, cx * factor), dtype=bool)
    padded[:ny, :nx] = mask
    return padded.reshape(cy, factor, cx, factor).any(axis=(1, 3))


def downsample_changed(mask, old_mask, old_coarse, factor):
    """Return ``downsample(mask, factor)`` from that of ``old_mask``: the changed box only."""
    if factor == 1:
        return np.asarray(mask, dtype=bool)
    box = changed_box(mask, old_mask)
    if box is None:
        return old_coarse
    y0, y1, x0, x1 = box
    cy0, cy1, cx0, cx1 = y0 // factor, -(-y1 // factor), x0 // factor, -(-x1 // factor)
    out = old_coarse.copy()
    # the coarse cells of the box, reduced as the whole map is (the edge padded as obstacles)
    out[cy0:cy1, cx0:cx1] = downsample(
        np.asarray(mask, dtype=bool)[cy0 * factor:cy1 * factor, cx0 * factor:cx1 * factor],
        factor)
    return out


def resample(data, source, target):
    """
    Resample a grid ``data`` [iy, ix] in ``source`` geometry onto ``target`` geometry.

    Each target cell takes the value of the source cell containing its centre; target cells
    outside the source grid get ``UNKNOWN``-like -1 values (as an int8 array).
    """
    ix = np.arange(target.nx)
    iy = np.arange(target.ny)
    cx = target.origin_x + (ix + 0.5) * target.resolution
    cy = target.origin_y + (iy + 0.5) * target.resolution
    sx = np.floor((cx - source.origin_x) / source.resolution + 1e-9).astype(np.int64)
    sy = np.floor((cy - source.origin_y) / source.resolution + 1e-9).astype(np.int64)
    valid_x = (sx >= 0) & (sx < source.nx)
    valid_y = (sy >= 0) & (sy < source.ny)
    out = np.full((target.ny, target.nx), -1, dtype=np.int8)
    # rows, then columns (a fancy index over both was 2-3 x slower on 2000 x 2000)
    sub = np.asarray(data).take(sy[valid_y], axis=0).take(sx[valid_x], axis=1)
    if valid_y.all() and valid_x.all():
        return np.ascontiguousarray(sub, dtype=np.int8)
    out[np.ix_(valid_y, valid_x)] = sub
    return out
