"""
``neurodyn-nav bench``: planner and controller figures (printed, and as JSON with ``--json``).

Speed is measured here, never by timed tests. For each grid: the cost of one full update (every
neuron recomputed, the worst case and what the paper's "linear in the number of neurons" refers
to), and the mean cost per update over a whole run (the log-domain update recomputes only the
region that changed, so a settled landscape costs almost nothing).
"""

import argparse
import json
import math
import pathlib
import time

from neurodyn_nav.core.config import share_path
from neurodyn_nav.core.field import FieldParams, NeuralField
from neurodyn_nav.core.planner import Planner
from neurodyn_nav.core.robot import CarParams, CarState
from neurodyn_nav.core.runner import run
from neurodyn_nav.core.scenario import load_scenario
from neurodyn_nav.core.tracking import TrackingController, TrackingParams
from neurodyn_nav.core.world import load_map
import numpy as np


def full_update_ms(field, *, repeats=5):
    """Return the median wall time of one full update [ms] (every neuron recomputed)."""
    times = []
    for _ in range(repeats):
        field.touch()
        start = time.perf_counter()
        field.update()
        times.append(1000.0 * (time.perf_counter() - start))
    return float(np.median(times))


def bench_grid(nx, ny, *, log_domain=True, repeats=5):
    """Full-update cost on an obstacle-free nx x ny x 24 grid with a settled landscape."""
    from neurodyn_nav.core.world import GridGeometry
    field = NeuralField(GridGeometry(nx, ny, 1.0, 0.0, 0.0), FieldParams(log_domain=log_domain))
    field.set_target(nx * 0.8, ny * 0.8)
    field.update(nx + ny)
    return full_update_ms(field, repeats=repeats)


def bench_scenario(path):
    """Run a shipped scenario headless; return its planner figures."""
    result = run(load_scenario(path))
    sim = result['_sim']
    return {'neurons': result['planner']['neurons'], 'updates': result['planner']['iterations'],
            'mean_ms_per_update': result['planner']['ms_per_update'],
            'full_update_ms': full_update_ms(sim.field), 'path_length_m': result['path_length'],
            'reached': result['reached'], 'wall_time_s': result['wall_time_s']}


def far_apart(free):
    """
    Pick a start and a goal cell far apart in the largest free region (4-connected BFS).

    Returns ``((ix, iy), (ix, iy))``: the goal is the cell farthest from a cell near the region's
    centroid, and the start the cell farthest from that goal.
    """
    from collections import deque
    ny, nx = free.shape

    def bfs(seed):
        dist = np.full(free.shape, -1, dtype=np.int64)
        dist[seed[1], seed[0]] = 0
        queue = deque([seed])
        while queue:
            x, y = queue.popleft()
            for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                u, v = x + dx, y + dy
                if 0 <= u < nx and 0 <= v < ny and free[v, u] and dist[v, u] < 0:
                    dist[v, u] = dist[y, x] + 1
                    queue.append((u, v))
        return dist

    ys, xs = np.nonzero(free)
    centre = np.argmin((xs - xs.mean()) ** 2 + (ys - ys.mean()) ** 2)
    dist = bfs((int(xs[centre]), int(ys[centre])))
    gy, gx = np.unravel_index(np.argmax(dist), dist.shape)
    dist = bfs((int(gx), int(gy)))
    sy, sx = np.unravel_index(np.argmax(dist), dist.shape)
    return (int(sx), int(sy)), (int(gx), int(gy))


def bench_nav2_map(path, *, robot_radius=0.15, max_updates=4000):
    """Plan on a real Nav2 map (5 cm cells, 24 headings) between two far-apart free cells."""
    planner = Planner(FieldParams(), robot_radius=robot_radius, horizon=100000)
    t0 = time.perf_counter()
    planner.set_map(load_map(path))
    load_s = time.perf_counter() - t0
    world, field = planner.world, planner.field
    (sx, sy), (gx, gy) = far_apart(~world.occupied())
    geometry = world.geometry
    planner.set_goal(*geometry.center(gx, gy))
    planner.set_pose(*geometry.center(sx, sy), 0.0)
    t0 = time.perf_counter()
    status = None
    while field.iterations < max_updates:
        status = planner.cycle(10)
        if status.state == 'planning' and field.at_target(
                field.rollout(planner.present, 100000)[-1]):
            break
    plan_s = time.perf_counter() - t0
    rollout = field.rollout(planner.present, 100000)
    length = sum(math.hypot(b[2] - a[2], b[1] - a[1]) for a, b in zip(rollout, rollout[1:]))
    return {'neurons': int(np.prod(field.shape)), 'map_load_s': round(load_s, 3),
            'start': [round(v, 3) for v in geometry.center(sx, sy)],
            'goal': [round(v, 3) for v in geometry.center(gx, gy)],
            'updates_to_plan': field.iterations, 'plan_s': round(plan_s, 2),
            'mean_ms_per_update': round(field.ms_per_update, 2),
            'full_update_ms': round(full_update_ms(field, repeats=3), 1),
            'hops': len(rollout) - 1, 'path_m': round(length * geometry.resolution, 2),
            'reached_goal': field.at_target(rollout[-1]), 'state': status.state}


def bench_controller(kind, *, steps=20000):
    """Return the controller's cost per command [us] on a straight path."""
    controller = TrackingController(TrackingParams(kind=kind), CarParams())
    poses = np.array([[i, 0.0, 0.0] for i in range(200)], dtype=float)
    controller.set_path(poses)
    state = CarState(0.0, 0.3, 0.1, 0.0)
    start = time.perf_counter()
    for _ in range(steps):
        controller.command(state, 0.01)
    return 1e6 * (time.perf_counter() - start) / steps


NAV2_MAPS = ('tb3_sandbox', 'smoothers_world', 'depot')


def main(argv=None):
    """Print the benchmark figures."""
    parser = argparse.ArgumentParser(prog='neurodyn-nav bench', description=__doc__)
    parser.add_argument('--json', metavar='OUT.json', help='also write the figures as JSON')
    parser.add_argument('--maps', metavar='DIR', default=None,
                        help='folder with the Nav2 maps (default: the shipped config/maps/nav2)')
    parser.add_argument('--quick', action='store_true', help='skip the Nav2 maps')
    args = parser.parse_args(argv)
    out = {'grids': {}, 'scenarios': {}, 'nav2_maps': {}, 'controller_us_per_command': {}}
    for nx, ny in ((50, 30), (90, 90)):
        for log in (True, False):
            key = f'{nx}x{ny}x24 {"log" if log else "plain"}'
            out['grids'][key] = round(bench_grid(nx, ny, log_domain=log), 2)
            print(f'full update {key:>18}: {out["grids"][key]:8.2f} ms', flush=True)
    for name in ('study41_free', 'study41_v', 'house_door_open', 'house_door_closed'):
        figures = bench_scenario(share_path(f'config/scenarios/{name}.yaml'))
        out['scenarios'][name] = figures
        print(f'{name:>18}: {figures["updates"]} updates, mean {figures["mean_ms_per_update"]:.2f}'
              f' ms/update (full {figures["full_update_ms"]:.2f} ms), run '
              f'{figures["wall_time_s"]:.2f} s', flush=True)
    maps = pathlib.Path(args.maps) if args.maps else share_path('config/maps/nav2')
    if not args.quick and maps.is_dir():
        for name in NAV2_MAPS:
            figures = bench_nav2_map(maps / f'{name}.yaml')
            out['nav2_maps'][name] = figures
            print(f'{name:>18}: {figures["neurons"]} neurons, plan in {figures["plan_s"]} s '
                  f'({figures["updates_to_plan"]} updates, mean {figures["mean_ms_per_update"]}'
                  f' ms, full {figures["full_update_ms"]} ms), {figures["hops"]} hops, '
                  f'{figures["path_m"]} m, reached goal {figures["reached_goal"]}', flush=True)
    for kind in ('neural', 'conventional'):
        out['controller_us_per_command'][kind] = round(bench_controller(kind), 1)
        print(f'{kind:>18} controller: {out["controller_us_per_command"][kind]} us per command')
    if args.json:
        pathlib.Path(args.json).write_text(json.dumps(out, indent=1))
    return 0
