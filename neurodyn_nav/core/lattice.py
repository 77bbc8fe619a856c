"""
The nonholonomic motion lattice: which neurons one motion of the car reaches.

A neuron is a configuration (ix, iy, k): the centre of grid cell (ix, iy) and the heading
``theta_k = 2*pi*k/n_theta`` measured from +x, counter-clockwise (REP 103). One motion is one
step of arc length ``step_cells`` (cells) with a control pair from
``{-v_max, +v_max} x {-K_max, 0, +K_max}`` (paper section 2), where ``K_max`` is chosen so that a
turn changes the heading by exactly one bin: ``K_max = (2*pi/n_theta) / step``. The end point of
the motion is rounded to the grid, which gives at most six neighbours per neuron.

Symmetry (``w_ij = w_ji``, paper section 3.2) needs the neighbour relation itself to be symmetric.
Rounding the six end points separately could break that at exact halves, so only the three forward
motions are rounded; each backward motion is the exact reverse of a forward motion that arrives at
this heading (driving backward with the same curvature retraces the arc). Halves round away from
zero after rounding to 9 decimals, so mirror-image headings get mirror-image offsets.

The distance ``d_ij = |p_i - p_j|`` is taken in the state space S with one cell and one heading bin
as unit lengths (``heading_scale`` cells per bin, default 1), and ``w_ij = mu/d_ij`` for
``0 < d_ij < r0``, else 0 (no connection). With ``reverse_penalty`` > 1 the backward motions get
``w_ij / reverse_penalty`` (docs/planner.md, decision 18): then ``w_ij = w_ji`` no longer holds,
since the reverse of a forward motion is a backward one.

Corner rule (docs/planner.md, decision 9): a motion whose straight segment between the two cell
centres passes through or touches an obstacle cell (closed cells, corners included) is not a
connection. :func:`segment_cells` lists the cells a segment touches and :func:`motion_masks`
turns an obstacle grid into one bool mask per distinct offset, "the motion with this offset from
this cell is free". Both directions of a motion share the segment, so the rule keeps the
neighbour relation symmetric.
"""

from dataclasses import dataclass
from fractions import Fraction
import functools
import math

import numpy as np

#: Order of the six motions: ties in the ascent are broken by this order.
MOTION_NAMES = ('forward', 'forward-left', 'forward-right',
                'backward', 'backward-left', 'backward-right')


def _round_half_away(value):
    value = round(float(value), 9)
    return int(math.copysign(math.floor(abs(value) + 0.5), value))


def _forward_offset(theta, curvature, step):
    """End point (dx, dy) in cells of a forward arc of length ``step`` from heading ``theta``."""
    if curvature == 0.0:
        return step * math.cos(theta), step * math.sin(theta)
    end = theta + curvature * step
    return ((math.sin(end) - math.sin(theta)) / curvature,
            (math.cos(theta) - math.cos(end)) / curvature)


@dataclass(frozen=True)
class Lattice:
    """
    Neighbour offsets and lateral weights for every heading bin.

    :ivar offsets: int array (n_theta, 6, 3) of (dx, dy, dk) per heading and motion; ``dk`` is the
        signed change of heading bin (wraps around ``n_theta``).
    :ivar distances: float array (n_theta, 6), ``d_ij`` in state-space units.
    :ivar weights: float array (n_theta, 6), ``w_ij`` (0 where ``d_ij >= r0``), backward ones
        divided by ``reverse_penalty``.
    :ivar preference: float array (n_theta, 6), ``rho_ij`` of the ascent: 1 for forward motions,
        ``1/reverse_penalty`` for backward ones.
    """

    n_theta: int
    step_cells: float
    mu: float
    r0: float
    heading_scale: float
    offsets: np.ndarray
    distances: np.ndarray
    weights: np.ndarray
    reverse_penalty: float = 1.0
    preference: np.ndarray = None

    @property
    def pad(self):
        """Largest |dx| or |dy| of any motion, in cells."""
        return int(np.abs(self.offsets[:, :, :2]).max())

    @property
    def k_max(self):
        """Largest curvature of the lattice's turns [1/cell]."""
        return (2.0 * math.pi / self.n_theta) / self.step_cells

    def motions(self, k):
        """Yield ``(slot, dx, dy, k_next, weight)`` for the connected motions of heading ``k``."""
        for slot in range(6):
            weight = self.weights[k, slot]
            if weight > 0.0:
                dx, dy, dk = (int(v) for v in self.offsets[k, slot])
                yield slot, dx, dy, (k + dk) % self.n_theta, float(weight)


def build_lattice(n_theta=24, *, step_cells=1.0, mu=1.0, r0=2.0, heading_scale=1.0,
                  reverse_penalty=1.0):
    """
    Build the motion lattice.

    :param n_theta: number of heading bins (>= 4).
    :param step_cells: arc length of one motion [cells] (> 0).
    :param mu: weight scale of ``f(d) = mu/d`` (> 0).
    :param r0: connection radius in state-space units (> 0).
    :param heading_scale: length of one heading bin in state-space units [cells per bin] (> 0).
    :param reverse_penalty: backward motions' weights are divided by it (>= 1; 1: the paper).
    """
    if int(n_theta) != n_theta or n_theta < 4:
        raise ValueError(f'n_theta must be an integer >= 4, got {n_theta!r}')
    for name, value in (('step_cells', step_cells), ('mu', mu), ('r0', r0),
                        ('heading_scale', heading_scale)):
        if not (math.isfinite(value) and value > 0.0):
            raise ValueError(f'{name} must be a finite number > 0, got {value!r}')
    if not (math.isfinite(reverse_penalty) and reverse_penalty >= 1.0):
        raise ValueError(f'reverse_penalty must be a finite number >= 1, got {reverse_penalty!r}')
    n_theta = int(n_theta)
    dtheta = 2.0 * math.pi / n_theta
    k_max = dtheta / step_cells
    # forward[k] = [(dx, dy, dk) for straight, left, right]
    forward = []
    for k in range(n_theta):
        theta = k * dtheta
        row = []
        for curvature, dk in ((0.0, 0), (k_max, 1), (-k_max, -1)):
            dx, dy = _forward_offset(theta, curvature, step_cells)
            row.append((_round_half_away(dx), _round_half_away(dy), dk))
        forward.append(row)
    offsets = np.zeros((n_theta, 6, 3), dtype=np.int64)
    for k in range(n_theta):
        offsets[k, 0:3] = forward[k]
        # Backward straight: reverse of forward straight into k (from k itself).
        dx, dy, _ = forward[k][0]
        offsets[k, 3] = (-dx, -dy, 0)
        # Backward with +K: heading falls one bin; reverse of forward-left from k-1 into k.
        dx, dy, _ = forward[(k - 1) % n_theta][1]
        offsets[k, 4] = (-dx, -dy, -1)
        # Backward with -K: heading rises one bin; reverse of forward-right from k+1 into k.
        dx, dy, _ = forward[(k + 1) % n_theta][2]
        offsets[k, 5] = (-dx, -dy, 1)
    if np.any(np.all(offsets[:, :, :2] == 0, axis=2)):
        raise ValueError(f'step_cells={step_cells} is too short: a motion stays in its cell')
    spatial = np.hypot(offsets[:, :, 0], offsets[:, :, 1])
    distances = np.sqrt(spatial ** 2 + (heading_scale * offsets[:, :, 2]) ** 2)
    weights = np.where((distances > 0.0) & (distances < r0), mu / distances, 0.0)
    preference = np.ones((n_theta, 6))
    preference[:, 3:] = 1.0 / reverse_penalty  # slots 3-5 are the backward motions
    weights = weights * preference
    return Lattice(n_theta=n_theta, step_cells=float(step_cells), mu=float(mu), r0=float(r0),
                   heading_scale=float(heading_scale), offsets=offsets, distances=distances,
                   weights=weights, reverse_penalty=float(reverse_penalty),
                   preference=preference)


@functools.lru_cache(maxsize=None)  # exact fractions are slow: an obstacle change waited 8 ms
def segment_cells(dx, dy):
    """
    Return the cells ``(cx, cy)`` (relative to the start cell) that a motion's segment touches.

    The segment runs from the centre of the start cell to the centre of the cell ``(dx, dy)``
    away; a cell counts when the closed segment meets the closed cell (an edge or a corner is
    enough). Computed with exact fractions, so ``segment_cells(-dx, -dy)`` is exactly the same
    set of cells seen from the other end.
    """
    dx, dy = int(dx), int(dy)
    half = Fraction(1, 2)
    cells = []
    for cy in range(min(0, dy) - 1, max(0, dy) + 2):
        for cx in range(min(0, dx) - 1, max(0, dx) + 2):
            lo, hi = Fraction(0), Fraction(1)
            for d, c in ((dx, cx), (dy, cy)):
                if d == 0:
                    if not c - half <= 0 <= c + half:  # centre 1/2 within [c, c + 1]
                        lo, hi = Fraction(1), Fraction(0)
                    continue
                a, b = (c - half) / d, (c + half) / d
                lo, hi = max(lo, min(a, b)), min(hi, max(a, b))
            if lo <= hi:
                cells.append((cx, cy))
    return tuple(cells)


def distinct_offsets(lattice):
    """Return the distinct ``(dx, dy)`` of the lattice's motions and, per (k, slot), its index."""
    offsets = sorted({(int(dx), int(dy)) for dx, dy in lattice.offsets[:, :, :2].reshape(-1, 2)})
    index = {offset: i for i, offset in enumerate(offsets)}
    table = np.array([[index[(int(dx), int(dy))] for dx, dy, _ in row]
                      for row in lattice.offsets], dtype=np.int64)
    return offsets, table


def motion_masks(obstacles, offsets, *, out=None, region=None):
    """
    Return bool ``[n_offsets, ny, nx]``: True where the motion with that offset is free.

    A motion from cell ``(ix, iy)`` with offset ``(dx, dy)`` is free when every cell its segment
    touches (:func:`segment_cells`, the start and end cells included) is on the map and not an
    obstacle. ``out`` is updated in place; ``region = (y0, y1, x0, x1)`` recomputes only those
    start cells (the caller grows a changed box by the longest motion).
    """
    obstacles = np.asarray(obstacles, dtype=bool)
    ny, nx = obstacles.shape
    pad = max([1] + [max(abs(dx), abs(dy)) for dx, dy in offsets]) + 1
    free = np.zeros((ny + 2 * pad, nx + 2 * pad), dtype=bool)
    free[pad:pad + ny, pad:pad + nx] = ~obstacles
    if out is None:
        out = np.zeros((len(offsets), ny, nx), dtype=bool)
    y0, y1, x0, x1 = region if region is not None else (0, ny, 0, nx)
    y0, x0, y1, x1 = max(0, y0), max(0, x0), min(ny, y1), min(nx, x1)
    if y0 >= y1 or x0 >= x1:
        return out
    for i, (dx, dy) in enumerate(offsets):
        mask = np.ones((y1 - y0, x1 - x0), dtype=bool)
        for cx, cy in segment_cells(dx, dy):
            mask &= free[pad + y0 + cy:pad + y1 + cy, pad + x0 + cx:pad + x1 + cx]
        out[i, y0:y1, x0:x1] = mask
    return out
