"""
A laser scan -> marked and cleared cells: Nav2's obstacle-layer rules, ROS-free (numpy only).

- :class:`ScanParams` and :func:`simulate_scan`: a simulated 2D lidar. Each beam is cast through
  the grid cell by cell (the exact traversal of Amanatides and Woo, vectorised over the beams)
  and reports the distance to the first obstacle cell it enters; a beam that meets none within
  ``range_max`` (or leaves the map) reports ``+inf``, one that meets an obstacle closer than
  ``range_min`` reports ``-inf`` (REP 117).
- :class:`ObstacleLayerParams` and :class:`ScanLayer`: nav2_costmap_2d's ObstacleLayer for one
  laser source. Each scan first clears the cells its rays pass through (up to ``min(reading,
  raytrace_max_range)``, never the cell a reading ends in), then marks the cells its readings
  end in (within ``[obstacle_min_range, obstacle_max_range]``), so a hit is never cleared by
  another ray of the same scan. A ``+inf`` reading (no return) clears up to
  ``raytrace_max_range`` when ``inf_is_valid``; NaN, ``-inf`` and out-of-range readings are
  skipped one by one and counted (:class:`ScanSummary`).

Both walk the rays with the same traversal, so a reading the simulation made on a cell's edge
ends in the cell the ray entered there (the obstacle), not in the free cell before it.
Distances are in metres and angles in radians, poses in the map frame (REP 103); masks are bool
``[iy, ix]`` over a :class:`neurodyn_nav.core.world.GridGeometry`.
"""

from dataclasses import dataclass, field
import math
from typing import Optional, Sequence

from neurodyn_nav.core.world import GridGeometry
import numpy as np

#: [cells] two cell boundaries this close along a ray are crossed at once (the ray passes
#: through a grid vertex and touches neither side cell)
_TIE = 1e-9
#: [cells] a reading this little past the entry of a cell ends in that cell (a reading on a
#: cell's edge ends in the cell beyond it, the one the ray entered there)
_ON_EDGE = 1e-6


@dataclass(frozen=True)
class ScanParams:
    """
    The simulated 2D lidar (the fields of sensor_msgs/LaserScan it fills), at the robot's point.

    Beam ``i`` points at ``angle_min + i * angle_increment`` from the robot's heading, with
    ``angle_increment = (angle_max - angle_min) / (beams - 1)`` (the LaserScan convention: the
    last beam is at ``angle_max``). The defaults are a 12 m, 360-beam, 10 Hz lidar of the kind a
    1 m car carries (RPLIDAR / Hokuyo class).
    """

    range_min: float = 0.1        # [m] closer returns are reported as -inf (REP 117)
    range_max: float = 12.0       # [m] no return within it: +inf
    angle_min: float = -math.pi   # [rad] first beam, from the robot's heading (CCW)
    angle_max: float = math.pi - math.pi / 180.0  # [rad] last beam: 360 beams 1 degree apart
    beams: int = 360              # readings per scan
    noise_std: float = 0.0        # [m] Gaussian range noise; 0: exact ranges (a real lidar's
    #                               0.01-0.03 m would put half the hits on a cell's face into
    #                               the free cell before it, on a 1 m grid a cell of phantom)
    rate: float = 10.0            # [Hz] scans per second of (simulated) time

    @property
    def angle_increment(self) -> float:
        """Return the angle between two beams [rad]."""
        return (self.angle_max - self.angle_min) / (self.beams - 1)

    def angles(self) -> np.ndarray:
        """Return the beams' angles [rad] from the robot's heading, shape (beams,)."""
        return self.angle_min + self.angle_increment * np.arange(self.beams)

    def validate(self) -> 'ScanParams':
        """Raise ValueError naming the first field out of range; return self."""
        for name in ('range_min', 'range_max', 'angle_min', 'angle_max', 'noise_std', 'rate'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                    not math.isfinite(value):
                raise ValueError(f'{name} must be a finite number, got {value!r}')
        if self.range_min < 0.0:
            raise ValueError(f'range_min must be >= 0, got {self.range_min!r}')
        if self.range_max <= self.range_min:
            raise ValueError(f'range_max must be > range_min ({self.range_min}), got '
                             f'{self.range_max!r}')
        if not 0.0 < self.angle_max - self.angle_min <= 2.0 * math.pi + 1e-9:
            raise ValueError(f'angle_max must be above angle_min ({self.angle_min}) by at most '
                             f'2 pi, got {self.angle_max!r}')
        if isinstance(self.beams, bool) or not isinstance(self.beams, int) or self.beams < 2:
            raise ValueError(f'beams must be an integer >= 2, got {self.beams!r}')
        if self.noise_std < 0.0:
            raise ValueError(f'noise_std must be >= 0, got {self.noise_std!r}')
        if self.rate <= 0.0:
            raise ValueError(f'rate must be > 0, got {self.rate!r}')
        return self


@dataclass(frozen=True)
class ObstacleLayerParams:
    """
    Nav2's obstacle-layer rules for one laser source (nav2_costmap_2d ObstacleLayer names).

    Nav2's defaults are obstacle_max_range 2.5 m, raytrace_max_range 3.0 m and inf_is_valid
    false; the ones here differ (comments), the 0.5 m between marking and clearing is Nav2's.
    """

    obstacle_max_range: float = 5.0  # [m] readings up to this mark (Nav2 2.5 m, for robots at
    #                                  0.3-0.5 m/s; the car drives 1 m/s on 1 m cells, turns on a
    #                                  1.5 m radius and keeps 1 m clearance: 5 s of warning)
    obstacle_min_range: float = 0.0  # [m] readings below this do not mark
    raytrace_max_range: float = 6.0  # [m] rays clear up to this (Nav2 3.0 m: 0.5 m beyond
    #                                  marking, so that what is marked can also be cleared)
    raytrace_min_range: float = 0.0  # [m] cells entered closer than this are not cleared
    marking: bool = True             # readings mark the cells they end in
    clearing: bool = True            # rays clear the cells they pass through (Nav2's data
    #                                  sources default to false; the one source here does both)
    inf_is_valid: bool = True        # +inf is a reading (no return, REP 117) that clears up to
    #                                  raytrace_max_range (Nav2 false: old drivers sent inf for
    #                                  faults; the simulated lidar here sends it only for no
    #                                  return, and with false a box removed in the open, with
    #                                  nothing behind it, would never be cleared)
    known_tolerance: float = 0.15    # [m] a reading that ends this close to an obstacle the
    #                                  planner already holds (map, obstacles layer) is that
    #                                  obstacle and marks nothing (not in Nav2; 0: Nav2's rule).
    #                                  On 1 m cells a wall hit that a pose 1 cm off puts in front
    #                                  of the face marked a free cell, inflated into a door
    #                                  (docs/ros.md, "The scan")

    def validate(self) -> 'ObstacleLayerParams':
        """Raise ValueError naming the first field out of range; return self."""
        for name in ('obstacle_max_range', 'obstacle_min_range', 'raytrace_max_range',
                     'raytrace_min_range', 'known_tolerance'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                    math.isnan(value) or value < 0.0 or (name.endswith(('min_range', 'tolerance'))
                                                         and math.isinf(value)):
                raise ValueError(f'{name} must be a number >= 0 (a min range and the tolerance '
                                 f'finite), got {value!r}')
        for low, high in (('obstacle_min_range', 'obstacle_max_range'),
                          ('raytrace_min_range', 'raytrace_max_range')):
            if getattr(self, low) > getattr(self, high):
                raise ValueError(f'{low} ({getattr(self, low)}) must not exceed {high} '
                                 f'({getattr(self, high)})')
        for name in ('marking', 'clearing', 'inf_is_valid'):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f'{name} must be true or false, got {getattr(self, name)!r}')
        return self


@dataclass
class ScanSummary:
    """What one scan did to a :class:`ScanLayer`, for the caller to act on and log (throttled)."""

    marked: int = 0        # cells the scan's readings end in (on the map, marked)
    cleared: int = 0       # cells that were obstacles and the scan's rays cleared
    skipped: int = 0       # readings skipped (NaN, -inf, negative, out of range, inf not valid)
    changed: bool = False  # whether the layer's mask changed
    faults: dict = field(default_factory=dict)  # reason -> readings skipped for it


def _check_pose(pose, name='pose'):
    try:
        x, y, yaw = (float(v) for v in pose)
    except (TypeError, ValueError):
        raise ValueError(f'{name} must be (x, y, yaw), got {pose!r}') from None
    if not all(math.isfinite(v) for v in (x, y, yaw)):
        raise ValueError(f'{name} must be finite, got ({x}, {y}, {yaw})')
    return x, y, yaw


def _number(value, name):
    if isinstance(value, bool):
        raise ValueError(f'{name} must be a number, got {value!r}')
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ValueError(f'{name} must be a number, got {value!r}') from None


def _check_mask(mask, geometry, name='mask'):
    mask = np.asarray(mask, dtype=bool)
    if mask.shape != (geometry.ny, geometry.nx):
        raise ValueError(f'{name} has shape {mask.shape}, expected {(geometry.ny, geometry.nx)} '
                         '(rows = ny, columns = nx)')
    return mask


class _Rays:
    """Rays from one point through a grid: where each runs on it, its first cell, its lines."""

    def __init__(self, geometry, x, y, angles, t_stop):
        """Set up rays from (x, y) [m] at ``angles`` [rad], walked to ``t_stop`` [cells]."""
        angles = np.asarray(angles, dtype=float)
        n = angles.size
        self.nx, self.ny = nx, ny = geometry.nx, geometry.ny
        gx = (x - geometry.origin_x) / geometry.resolution  # [cells]
        gy = (y - geometry.origin_y) / geometry.resolution
        d = (np.cos(angles), np.sin(angles))
        stop = np.broadcast_to(np.asarray(t_stop, dtype=float), (n,))
        # the part [lo, hi) of each ray inside the grid (slabs)
        lo = np.zeros(n)
        hi = np.full(n, np.inf)
        for g, dg, size in ((gx, d[0], nx), (gy, d[1], ny)):
            moving = dg != 0.0
            with np.errstate(divide='ignore', invalid='ignore'):
                ta, tb = (0.0 - g) / dg, (size - g) / dg
            lo = np.where(moving, np.maximum(lo, np.minimum(ta, tb)), lo)
            hi = np.where(moving, np.minimum(hi, np.maximum(ta, tb)), hi)
            if not 0.0 <= g <= size:  # a ray along this axis outside the grid never enters it
                hi = np.where(moving, hi, -np.inf)
        self.on_grid = (lo < hi) & (lo <= stop)
        self.lo = np.where(self.on_grid, lo, 0.0)
        self.hi = np.where(self.on_grid, hi, 0.0)
        #: [cells] where each ray's walk ends: at t_stop or where it leaves the grid
        self.end = np.minimum(np.where(self.on_grid, stop, 0.0), self.hi)
        # the cell each ray is in just after it enters the grid (a tie resolved along the ray)
        self.start = []
        for g, dg, size in ((gx, d[0], nx), (gy, d[1], ny)):
            p = g + self.lo * dg
            self.start.append(np.clip(np.where(dg < 0.0, np.ceil(p) - 1, np.floor(p)), 0,
                                      size - 1).astype(np.int64))
        self.sign = [np.sign(dg).astype(np.int64) for dg in d]
        # the m-th grid line (from 0) a ray crosses along an axis is at base + m * delta
        # [cells]: start + 1, start + 2 ... going up, start, start - 1 ... going down; inf when
        # the ray does not move along it
        self.base, self.delta, self.slope = [], [], []
        for g, dg, i0 in ((gx, d[0], self.start[0]), (gy, d[1], self.start[1])):
            moving = dg != 0.0
            with np.errstate(divide='ignore', invalid='ignore'):
                self.base.append(np.where(moving, (i0 + (dg > 0.0) - g) / dg, np.inf))
                self.delta.append(np.where(moving, 1.0 / np.abs(dg), 0.0))
            self.slope.append(np.abs(dg))

    def cells(self, rays, t_from, t_to):
        """
        Return the cells the ``rays`` (indices) enter in ``[t_from, t_to]`` [cells, (len(rays),)].

        Returns ``(ix, iy, t_in, t_out, valid)``, each (len(rays), m): the cells (one for each
        grid line crossed, and the first cell when ``t_from`` is at or before the ray's entry,
        not in order), the distances [cells] at which the ray enters and leaves them, and
        whether each counts: on the grid, entered in the window and by the walk's end, and of
        more than zero length (a ray through a grid vertex crosses both lines at once and
        touches neither side cell).
        """
        t_from = np.maximum(np.asarray(t_from, dtype=float), self.lo[rays])
        t_to = np.minimum(np.asarray(t_to, dtype=float), self.end[rays])
        width = (t_to - t_from).max(initial=0.0)
        k = int(math.ceil(float(width))) + 2 if np.isfinite(width) else 2  # lines per axis
        base = [b[rays][:, None] for b in self.base]
        delta = [d[rays][:, None] for d in self.delta]
        slope = [s[rays][:, None] for s in self.slope]
        sign = [s[rays][:, None] for s in self.sign]
        start = [s[rays][:, None] for s in self.start]

        def passed(axis, t):
            """Return how many lines along ``axis`` a ray has crossed at ``t`` (a tie: all)."""
            with np.errstate(invalid='ignore'):
                count = np.floor((t + _TIE - base[axis]) * slope[axis]) + 1.0
            return np.fmax(count, 0.0)  # NaN (not moving along it): 0

        lo = self.lo[rays][:, None]
        ix, iy, t_in, t_out = [start[0]], [start[1]], [lo], [np.minimum(base[0], base[1])]
        steps = np.arange(k, dtype=np.int64)[None, :]
        from_entry = bool(np.all(t_from <= self.lo[rays]))  # no line crossed before the window
        for axis in (0, 1):
            other = 1 - axis
            # the lines crossed from t_from on (a line at t_from itself included)
            m = steps
            if not from_entry:
                first = np.fmin(passed(axis, t_from[:, None] - 2.0 * _TIE), 2 ** 62)
                m = first.astype(np.int64) + steps
            t = base[axis] + m * delta[axis]  # the ray enters a cell at each
            count = np.fmin(passed(other, t), 2 ** 62).astype(np.int64)
            index = [None, None]
            index[axis] = start[axis] + sign[axis] * (m + 1)
            index[other] = start[other] + sign[other] * count
            ix.append(index[0])
            iy.append(index[1])
            t_in.append(t)
            t_out.append(np.minimum(base[axis] + (m + 1) * delta[axis],
                                    base[other] + count * delta[other]))
        ix, iy, t_in = (np.concatenate(v, axis=1) for v in (ix, iy, t_in))
        t_out = np.minimum(np.concatenate(t_out, axis=1), self.hi[rays][:, None])
        valid = self.on_grid[rays][:, None] & (t_in >= t_from[:, None]) & \
            (t_in <= t_to[:, None]) & (t_in < self.hi[rays][:, None]) & (t_out - t_in > _TIE) & \
            (ix >= 0) & (ix < self.nx) & (iy >= 0) & (iy < self.ny)
        return ix, iy, t_in, t_out, valid


#: [cells] the window a simulated scan walks at a time: the beams that hit stop there
_WINDOW = 16.0


def simulate_scan(mask: np.ndarray, geometry: GridGeometry, pose: Sequence[float],
                  params: ScanParams, *, rng: Optional[np.random.Generator] = None
                  ) -> np.ndarray:
    """
    Return the ranges [m] a lidar at ``pose`` (x, y, yaw) reads over obstacle ``mask`` [iy, ix].

    The sensor sits at the robot's reference point. A beam reads the distance to the first
    obstacle cell it enters; ``+inf`` when it enters none within ``params.range_max`` (cells
    off the map are no return), ``-inf`` when that cell is closer than ``range_min`` (REP 117).
    With ``noise_std`` > 0, Gaussian noise from ``rng`` (a numpy Generator, required then) is
    added to each finite reading first.
    """
    params.validate()
    x, y, yaw = _check_pose(pose)
    mask = _check_mask(mask, geometry)
    res = geometry.resolution
    rays = _Rays(geometry, x, y, yaw + params.angles(), params.range_max / res)
    hit = np.full(params.beams, np.inf)  # [cells]
    walking = np.flatnonzero(rays.on_grid)
    t_from = 0.0
    while walking.size:
        ix, iy, t_in, _, valid = rays.cells(walking, t_from, t_from + _WINDOW)
        blocked = valid & mask[np.clip(iy, 0, geometry.ny - 1),
                               np.clip(ix, 0, geometry.nx - 1)]
        hit[walking] = np.where(blocked, t_in, np.inf).min(axis=1)
        t_from += _WINDOW
        walking = walking[np.isinf(hit[walking]) & (rays.end[walking] >= t_from)]
    ranges = hit * res
    if params.noise_std > 0.0:
        if rng is None:
            raise ValueError('noise_std > 0 needs rng (a numpy Generator): runs stay '
                             'reproducible')
        finite = np.isfinite(ranges)
        ranges[finite] += rng.normal(0.0, params.noise_std, int(finite.sum()))
    ranges[ranges > params.range_max] = np.inf
    ranges[ranges < params.range_min] = -np.inf
    return ranges


def explained(known: np.ndarray, geometry: GridGeometry, origin: Sequence[float],
              angles: np.ndarray, ranges: np.ndarray, tolerance: float) -> np.ndarray:
    """
    Return, per reading, whether it ends within ``tolerance`` [m] of a ``known`` obstacle cell.

    Reading ``i`` ends at ``origin + ranges[i] * (cos, sin)(angles[i])`` [m, rad]; it is
    explained when the square of half-side ``tolerance`` round that point overlaps a cell of
    ``known`` (bool ``[iy, ix]``). Readings that are not finite are never explained.
    """
    ranges = np.asarray(ranges, dtype=float)
    finite = np.isfinite(ranges)
    r = np.where(finite, ranges, 0.0)
    res = geometry.resolution
    hx = (origin[0] - geometry.origin_x + r * np.cos(angles)) / res  # [cells]
    hy = (origin[1] - geometry.origin_y + r * np.sin(angles)) / res
    t = tolerance / res
    lo_x, hi_x = np.floor(hx - t).astype(np.int64), np.floor(hx + t).astype(np.int64)
    lo_y, hi_y = np.floor(hy - t).astype(np.int64), np.floor(hy + t).astype(np.int64)
    out = np.zeros(ranges.shape, dtype=bool)
    span = int(math.floor(2.0 * t)) + 1  # cells a side of the square can overlap
    for dx in range(span + 1):
        ix = lo_x + dx
        for dy in range(span + 1):
            iy = lo_y + dy
            inside = (ix <= hi_x) & (iy <= hi_y) & (ix >= 0) & (ix < geometry.nx) & \
                (iy >= 0) & (iy < geometry.ny)
            cell = (np.clip(iy, 0, geometry.ny - 1), np.clip(ix, 0, geometry.nx - 1))
            out |= inside & known[cell]
    return out & finite


class ScanLayer:
    """
    A layer of sensed obstacle cells over ``geometry``, updated scan by scan (Nav2's rules).

    The layer holds only what the scans saw; the caller ORs it into the world
    (:meth:`neurodyn_nav.core.world.World.set_sensed`), so clearing here never removes a cell of
    the static map or of another layer (Nav2 combines its layers by maximum).
    """

    def __init__(self, geometry: GridGeometry, params: Optional[ObstacleLayerParams] = None):
        """Create an empty layer over ``geometry`` with ``params`` (None: the defaults)."""
        self.geometry = geometry
        self.params = (params or ObstacleLayerParams()).validate()
        self._mask = np.zeros((geometry.ny, geometry.nx), dtype=bool)
        self.changed = False  # whether the last update() or clear() changed the mask

    @property
    def mask(self) -> np.ndarray:
        """Return the sensed obstacle cells, bool ``[iy, ix]`` (a read-only view)."""
        view = self._mask.view()
        view.flags.writeable = False
        return view

    def clear(self) -> bool:
        """Forget every sensed cell; return whether the mask changed."""
        self.changed = bool(self._mask.any())
        self._mask[:] = False
        return self.changed

    def update(self, ranges: Sequence[float], angle_min: float, angle_increment: float,
               range_min: float, range_max: float, sensor_pose: Sequence[float], *,
               angle_max: Optional[float] = None,
               known: Optional[np.ndarray] = None) -> ScanSummary:
        """
        Clear, then mark, the cells of one scan; return a :class:`ScanSummary`.

        ``ranges`` [m] as sensor_msgs/LaserScan: reading ``i`` at ``angle_min + i *
        angle_increment`` [rad] from the heading of ``sensor_pose`` (x, y, yaw) [m, rad] in the
        map frame, valid within ``[range_min, range_max]``; ``angle_max`` [rad], when given, must
        be the last reading's angle within an increment (drivers count the ends differently).
        ``known``: the obstacle cells the planner already holds, bool ``[iy, ix]``; a reading
        that ends within ``known_tolerance`` of one marks nothing (:func:`explained`). A bad scan
        raises ValueError and leaves the layer as it was; a bad reading is skipped and counted.
        """
        ranges = np.asarray(ranges, dtype=float)
        if ranges.ndim != 1 or ranges.size == 0:
            raise ValueError(f'ranges must be a non-empty 1-D sequence of readings, got shape '
                             f'{ranges.shape}')
        x, y, yaw = _check_pose(sensor_pose, 'sensor_pose')
        angle_min, angle_increment, range_min, range_max = (
            _number(value, name) for name, value in (
                ('angle_min', angle_min), ('angle_increment', angle_increment),
                ('range_min', range_min), ('range_max', range_max)))
        for name, value in (('angle_min', angle_min), ('angle_increment', angle_increment)):
            if not math.isfinite(value):
                raise ValueError(f'{name} must be finite, got {value!r}')
        if angle_increment == 0.0:
            raise ValueError('angle_increment must not be 0')
        span = (ranges.size - 1) * abs(angle_increment)
        if span > 2.0 * math.pi + abs(angle_increment) / 2.0:
            raise ValueError(f'ranges has {ranges.size} readings: at {angle_increment!r} rad '
                             'apart they span more than a full turn (the angles do not match)')
        if angle_max is not None:
            expected = (_number(angle_max, 'angle_max') - angle_min) / angle_increment + 1.0
            if not (math.isfinite(expected) and abs(expected - ranges.size) <= 1.0 + 1e-6):
                raise ValueError(f'ranges has {ranges.size} readings, but angle_min '
                                 f'{angle_min!r} to angle_max {angle_max!r} in steps of '
                                 f'{angle_increment!r} gives {expected:.1f}')
        if math.isnan(range_min) or math.isnan(range_max) or range_min < 0.0:
            raise ValueError(f'range_min and range_max must be numbers, range_min >= 0, got '
                             f'{range_min!r} and {range_max!r}')
        if range_min > range_max:
            raise ValueError(f'range_min ({range_min}) > range_max ({range_max})')
        summary = ScanSummary()
        faults = {
            'nan': np.isnan(ranges),
            '-inf': ranges == -np.inf,
            'negative': np.isfinite(ranges) & (ranges < 0.0),
            'below range_min': np.isfinite(ranges) & (ranges >= 0.0) & (ranges < range_min),
            'above range_max': np.isfinite(ranges) & (ranges > range_max),
        }
        no_return = ranges == np.inf
        if not self.params.inf_is_valid:
            faults['inf (inf_is_valid false)'] = no_return
            no_return = np.zeros_like(no_return)
        bad = np.zeros(ranges.size, dtype=bool)
        for reason, which in faults.items():
            count = int(which.sum())
            if count:
                summary.faults[reason] = count
            bad |= which
        summary.skipped = int(bad.sum())
        good = ~bad
        p = self.params
        res = self.geometry.resolution
        reading = np.where(no_return, np.inf, ranges) / res  # [cells]; inf: no return
        marks = good & ~no_return & (ranges >= p.obstacle_min_range) & \
            (ranges <= p.obstacle_max_range) if p.marking else np.zeros_like(good)
        if known is not None and p.known_tolerance > 0.0:
            known = _check_mask(known, self.geometry, 'known')
            angles = yaw + angle_min + angle_increment * np.arange(ranges.size)
            marks = marks & ~explained(known, self.geometry, (x, y), angles,
                                       np.where(marks, ranges, 0.0), p.known_tolerance)
        clears = good if p.clearing else np.zeros_like(good)
        clear_end = np.minimum(reading, p.raytrace_max_range / res)
        end = reading + _ON_EDGE  # a cell entered before this is one the reading passed into
        stop = np.where(clears, clear_end, 0.0)
        stop = np.where(marks, np.maximum(stop, end), stop)
        walk = np.flatnonzero(clears | marks)
        before = self._mask.copy()
        if walk.size:
            angles = yaw + (angle_min + angle_increment * walk)  # as ScanParams.angles()
            rays = _Rays(self.geometry, x, y, angles, stop[walk])
            ix, iy, t_in, t_out, valid = rays.cells(np.arange(walk.size), 0.0, np.inf)
            ray, _ = np.nonzero(valid)
            ix, iy, t_in, t_out = ix[valid], iy[valid], t_in[valid], t_out[valid]
            beam = walk[ray]
            rt_min = p.raytrace_min_range / res
            clear = clears[beam] & (t_in < clear_end[beam]) & (t_in >= rt_min) & \
                (t_out <= end[beam])
            self._mask[iy[clear], ix[clear]] = False
            mark = marks[beam] & (t_in <= end[beam]) & (end[beam] < t_out)
            self._mask[iy[mark], ix[mark]] = True
            summary.marked = int(np.unique(iy[mark] * self.geometry.nx + ix[mark]).size)
        summary.cleared = int((before & ~self._mask).sum())
        summary.changed = self.changed = not np.array_equal(before, self._mask)
        return summary
