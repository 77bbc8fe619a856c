"""Seeded random worlds for the field tests: clutter and walls on a small grid."""

import math

from neurodyn_nav.core.field import FieldParams, NeuralField
from neurodyn_nav.core.world import GridGeometry
import numpy as np


def random_world(seed, *, nx=40, ny=30, clutter=0.08, walls=3):
    """Return ``(obstacles [iy, ix], rng)``: scattered cells and a few straight walls."""
    rng = np.random.default_rng(seed)
    mask = rng.random((ny, nx)) < clutter
    for _ in range(walls):
        if rng.random() < 0.5:
            y, x0 = rng.integers(3, ny - 3), rng.integers(0, nx // 2)
            mask[y, x0:x0 + rng.integers(5, nx // 2)] = True
        else:
            x, y0 = rng.integers(3, nx - 3), rng.integers(0, ny // 2)
            mask[y0:y0 + rng.integers(5, ny // 2), x] = True
    return mask, rng


def random_problem(seed, params=None, **kwargs):
    """Return ``(field, start neuron)`` on a random world, the goal (any heading) set."""
    mask, rng = random_world(seed, **kwargs)
    ny, nx = mask.shape
    free = np.argwhere(~mask)
    (sy, sx), (gy, gx) = free[rng.integers(len(free))], free[rng.integers(len(free))]
    field = NeuralField(GridGeometry(nx, ny, 1.0, 0.0, 0.0), params or FieldParams(),
                        obstacles=mask)
    field.set_target(gx + 0.5, gy + 0.5)
    return field, (int(rng.integers(field.n_theta)), int(sy), int(sx))


def settle(field, limit=3000):
    """Update until the field has settled (at most ``limit`` updates)."""
    for _ in range(limit):
        field.update()
        if field.settled:
            break
    return field


def segment_touches_obstacle(obstacles, a, b):
    """
    Return True when the segment between the centres of cells a and b meets an obstacle cell.

    Independent of segment_cells: the segment is sampled at every grid-line crossing and the
    midpoints between them, and each point is looked up in every closed cell that holds it.
    """
    (_, iy, ix), (_, jy, jx) = a, b
    dx, dy = jx - ix, jy - iy
    ts = {0.0, 1.0}
    for d in (dx, dy):
        if d:
            ts |= {(n + 0.5) / abs(d) for n in range(abs(d))}
    ts = sorted(ts)
    ny, nx = obstacles.shape
    for t in ts + [(u + v) / 2 for u, v in zip(ts, ts[1:])]:
        x, y = ix + 0.5 + t * dx, iy + 0.5 + t * dy
        for cx in {math.floor(x), math.ceil(x) - 1}:
            for cy in {math.floor(y), math.ceil(y) - 1}:
                if not (0 <= cx < nx and 0 <= cy < ny) or obstacles[cy, cx]:
                    return True
    return False


def first_entered(trajectory, mask, geometry):
    """Return the first (x, y) of a run's trajectory in a cell of ``mask`` or off the map."""
    xy = np.asarray(trajectory, dtype=float)[:, 1:3]
    ix = np.floor((xy[:, 0] - geometry.origin_x) / geometry.resolution).astype(int)
    iy = np.floor((xy[:, 1] - geometry.origin_y) / geometry.resolution).astype(int)
    off = (ix < 0) | (iy < 0) | (ix >= geometry.nx) | (iy >= geometry.ny)
    inside = off.copy()
    inside[~off] = mask[iy[~off], ix[~off]]
    hits = np.flatnonzero(inside)
    return None if hits.size == 0 else tuple(xy[hits[0]])
