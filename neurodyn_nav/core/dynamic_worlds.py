"""
Seeded dynamic worlds for ``neurodyn-nav suite --dynamic``: the generated worlds, with motion.

A dynamic world is a generated world (:func:`neurodyn_nav.core.worlds.generate`, 40 to 60 cells
a side by default, no sudden obstacle) plus moving things on its route (core/motion.py), drawn
from the seed. The kinds (``seed % 5``):

- ``patrol``: two or three boxes of 1.5 to 2 m patrol across the route, back and forth, at 0.2 to
  0.5 m/s (at most half the car's speed);
- ``crossing``: a box of 1 to 1.5 m goes back and forth along the route through its narrowest
  place (a doorway, a corridor), at 0.3 to 0.5 m/s: the car meets it head-on;
- ``door``: a 3 x 3 m box shuts the route's narrowest place for 4 to 8 s of every 16 to 30 s;
- ``target``: the goal walks from its place along the free cells, 3 to 6 waypoints, at 0.3 to
  0.7 times the car's speed (once);
- ``mixture``: one or two patrolling boxes and a walking goal.

ROS-free (numpy). :func:`evaluate` runs one world in closed loop and returns the suite's row.
"""

from dataclasses import dataclass, replace
import math

from neurodyn_nav.core.motion import MovingBox, MovingGoal, PeriodicBox, Track
from neurodyn_nav.core.runner import run, RunOptions
from neurodyn_nav.core.worlds import _descend, generate, geodesic, inflate, RESOLUTION
import numpy as np

#: Dynamic kinds, in the order ``seed % 5`` picks them.
KINDS = ('patrol', 'crossing', 'door', 'target', 'mixture')
SIZE = (40, 60)  # [cells] a side
CAR_SPEED = 1.0  # [m/s] the packaged car's v_max: boxes move at most at half of it


@dataclass(frozen=True)
class DynamicWorld:
    """A generated world with moving things: its scenario, kinds and pursuit bound."""

    seed: int
    kind: str          # one of KINDS
    base: str          # the generated world's variant (rooms 3x2, serpentine, clutter ...)
    scenario: object   # core.scenario.Scenario with moving_obstacles / periodic / moving_goal
    bound: float = math.nan  # [s] a walking goal: initial distance / (car - target speed)


def _free_run(free, cell, direction, limit):
    """Return how far [cells] from ``cell`` along ``direction`` the cells stay free (<= limit)."""
    x, y = cell[0] + 0.5, cell[1] + 0.5
    ny, nx = free.shape
    for step in np.arange(0.5, limit + 0.5, 0.5):
        u, v = int(math.floor(x + step * direction[0])), int(math.floor(y + step * direction[1]))
        if not (0 <= u < nx and 0 <= v < ny) or not free[v, u]:
            return step - 0.5
    return float(limit)


def _across(route, i):
    """Return the unit vectors along and across the route at its index ``i``."""
    a, b = route[max(0, i - 2)], route[min(len(route) - 1, i + 2)]
    d = np.array([b[0] - a[0], b[1] - a[1]], dtype=float)
    d /= max(np.hypot(*d), 1e-9)
    return d, np.array([-d[1], d[0]])


def _centre(cell):
    return (cell[0] + 0.5) * RESOLUTION, (cell[1] + 0.5) * RESOLUTION


def _patrols(rng, route, free, count):
    boxes = []
    n = len(route)
    for i in sorted(rng.choice(np.arange(int(0.25 * n), int(0.85 * n)), count, replace=False)):
        _, normal = _across(route, int(i))
        left = _free_run(free, route[i], normal, 8.0)
        right = _free_run(free, route[i], -normal, 8.0)
        if left + right < 3.0:
            continue
        cx, cy = _centre(route[i])
        ends = [(cx + left * normal[0], cy + left * normal[1]),
                (cx - right * normal[0], cy - right * normal[1])]
        if rng.random() < 0.5:
            ends.reverse()
        side = float(rng.uniform(1.5, 2.0))
        boxes.append(MovingBox((side, side), Track(tuple(ends), float(rng.uniform(0.2, 0.5)))))
    return boxes


def _narrowest(route, free):
    """Return the route index in its middle 60 % where the free width across it is smallest."""
    n = len(route)
    best, where = math.inf, n // 2
    for i in range(int(0.2 * n), int(0.8 * n)):
        _, normal = _across(route, i)
        width = _free_run(free, route[i], normal, 10.0) + _free_run(free, route[i], -normal, 10.0)
        if width < best:
            best, where = width, i
    return where


def _walk(rng, free, start, waypoints):
    """Return 1 + ``waypoints`` points [m] of a walk from cell ``start`` through free cells."""
    cells = [start]
    for _ in range(waypoints):
        reach = np.isfinite(geodesic(free, cells[-1]))
        ys, xs = np.nonzero(reach)
        far = np.hypot(xs - cells[-1][0], ys - cells[-1][1]) >= 6.0
        if not far.any():
            break
        k = int(rng.choice(np.flatnonzero(far)))
        path = _descend(geodesic(free, (int(xs[k]), int(ys[k]))), cells[-1])
        cells.extend(path[4::4] + [path[-1]] if len(path) > 4 else path[1:])
        if len(cells) > 4 * waypoints:
            break
    points = [_centre(cells[0])]
    for cell in cells[1:]:
        if _centre(cell) != points[-1]:
            points.append(_centre(cell))
    return tuple(points)


def generate_dynamic(seed: int, folder, *, size=SIZE, robot_radius: float = 1.0) -> DynamicWorld:
    """Return the :class:`DynamicWorld` of ``seed``, its map and scenario written in ``folder``."""
    kind = KINDS[int(seed) % len(KINDS)]
    world = generate(seed, size=size, robot_radius=robot_radius, sudden=False)
    scenario = world.scenario(folder)
    rng = np.random.default_rng(10_000 + int(seed))
    route = list(world.route)
    raw_free = ~world.obstacle_mask()
    free = ~inflate(world.obstacle_mask(), robot_radius / RESOLUTION)
    boxes, doors, goal, bound = [], [], None, math.nan
    if kind in ('patrol', 'mixture'):
        boxes = _patrols(rng, route, raw_free, int(rng.integers(2, 4)) if kind == 'patrol'
                         else int(rng.integers(1, 3)))
    if kind == 'crossing':
        i = _narrowest(route, raw_free)
        a, b = route[max(0, i - 6)], route[min(len(route) - 1, i + 6)]
        side = float(rng.uniform(1.0, 1.5))
        track = Track((_centre(b), _centre(a)), float(rng.uniform(0.3, 0.5)))
        boxes = [MovingBox((side, side), track)]
    if kind == 'door':
        cx, cy = _centre(route[_narrowest(route, raw_free)])
        period = float(rng.uniform(16.0, 30.0))
        doors = [PeriodicBox((cx - 1.5, cy - 1.5, cx + 1.5, cy + 1.5), period,
                             float(rng.uniform(4.0, 8.0)), float(rng.uniform(0.0, period)))]
    if kind in ('target', 'mixture'):
        gx, gy = int(world.goal.x // RESOLUTION), int(world.goal.y // RESOLUTION)
        points = _walk(rng, free, (gx, gy), int(rng.integers(3, 7)))
        if len(points) >= 2:
            speed = float(rng.uniform(0.3, 0.7)) * CAR_SPEED
            goal = MovingGoal(Track(points, speed, 'once'))
            start = scenario.start
            bound = math.hypot(points[0][0] - start.x, points[0][1] - start.y) / \
                (CAR_SPEED - speed)
    scenario = replace(scenario, name=f'{kind}-{seed}', moving_obstacles=tuple(boxes),
                       periodic_obstacles=tuple(doors), moving_goal=goal,
                       goal=scenario.goal if goal is None else
                       replace(scenario.goal, x=goal.at(0.0)[0], y=goal.at(0.0)[1], yaw=None))
    return DynamicWorld(int(seed), kind, world.variant, scenario, bound)


def evaluate(world: DynamicWorld, tracking: str, *, max_time: float = 400.0) -> dict:
    """Run ``world`` in closed loop with ``tracking``; return its row of the dynamic suite."""
    result = run(world.scenario, options=RunOptions(tracking=tracking, max_time=max_time))
    row = {'seed': world.seed, 'kind': world.kind, 'base': world.base, 'tracking': tracking,
           'reached': bool(result['reached']), 'collided': bool(result['collided']),
           'struck': bool(result.get('struck', False)),
           'moving_clearance': result.get('moving_clearance'),
           'time_s': result['time_s'], 'path_length': round(result['path_length'], 3),
           'recoveries': result['recoveries'], 'bound_s': None, 'catch_ratio': None}
    row['driven_into'] = row['collided'] and not row['struck']
    if world.scenario.moving_goal is not None:
        row['bound_s'] = round(world.bound, 3)
        if result['reached']:
            row['catch_ratio'] = round(result['time_s'] / world.bound, 4)
    row['_result'] = result
    return row
