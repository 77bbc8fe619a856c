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
``0 < d_ij < r0``, else 0 (no connection).
"""

from dataclasses import dataclass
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
    :ivar weights: float array (n_theta, 6), ``w_ij`` (0 where ``d_ij >= r0``).
    """

    n_theta: int
    step_cells: float
    mu: float
    r0: float
    heading_scale: float
    offsets: np.ndarray
    distances: np.ndarray
    weights: np.ndarray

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


def build_lattice(n_theta=24, *, step_cells=1.0, mu=1.0, r0=2.0, heading_scale=1.0):
    """
    Build the motion lattice.

    :param n_theta: number of heading bins (>= 4).
    :param step_cells: arc length of one motion [cells] (> 0).
    :param mu: weight scale of ``f(d) = mu/d`` (> 0).
    :param r0: connection radius in state-space units (> 0).
    :param heading_scale: length of one heading bin in state-space units [cells per bin] (> 0).
    """
    if int(n_theta) != n_theta or n_theta < 4:
        raise ValueError(f'n_theta must be an integer >= 4, got {n_theta!r}')
    for name, value in (('step_cells', step_cells), ('mu', mu), ('r0', r0),
                        ('heading_scale', heading_scale)):
        if not (math.isfinite(value) and value > 0.0):
            raise ValueError(f'{name} must be a finite number > 0, got {value!r}')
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
    return Lattice(n_theta=n_theta, step_cells=float(step_cells), mu=float(mu), r0=float(r0),
                   heading_scale=float(heading_scale), offsets=offsets, distances=distances,
                   weights=weights)
