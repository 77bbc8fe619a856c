"""
``neurodyn-nav bench``, the scale section: the cold start against the number of neurons.

Maps like Nav2's planner benchmark's (:func:`neurodyn_nav.core.worlds.nav2_benchmark_map`: 100 m
x 100 m at 5 cm, random round and square obstacles), planned at several planning resolutions,
with the cold start by sweeps (decision 23) and the paper's synchronous one, each run in a
process of its own (its peak memory is its own). Written to docs/benchmarks.md and
docs/figures/bench_scale.png.
"""

import json
import math
import os
import resource
import statistics
import subprocess
import sys
import time

from neurodyn_nav.core.field import FieldParams
from neurodyn_nav.core.planner import Planner
from neurodyn_nav.core.worlds import nav2_benchmark_map
import numpy as np

#: Nav2 Smac Hybrid-A*'s published figures (its README): (label, cells, low [s], high [s]).
SMAC = (('Smac Hybrid-A*, 147 456 cells, 72 bins', 147_456 * 72, 0.002, 0.020),
        ('Smac Hybrid-A*, 344 128 cells, 72 bins', 344_128 * 72, 0.030, 0.200))
#: (map size [m], planning resolution [m], the cold starts run) of the table
RUNS = ((100.0, 1.0, ('sweep', 'synchronous')), (100.0, 0.5, ('sweep', 'synchronous')),
        (100.0, 1 / 3, ('sweep', 'synchronous')), (100.0, 0.25, ('sweep', 'synchronous')),
        (100.0, 0.2, ('sweep', 'synchronous')), (200.0, 0.2, ('sweep',)))
ROBOT_RADIUS = 0.15  # [m] the small car of config/small_car.yaml
SEED = 1
#: the maps (and their far-apart start and goal) of the 6 M-neuron spread of first commands
SEEDS = (1, 2, 3, 4, 5)
DENSITY = 0.1


def _planner(size, planning_resolution, cold_start, seed, density):
    occupancy = nav2_benchmark_map(seed, size=size, density=density)
    planner = Planner(FieldParams(cold_start=cold_start), robot_radius=ROBOT_RADIUS,
                      horizon=100000, planning_resolution=planning_resolution)
    began = time.perf_counter()
    planner.set_map(occupancy)
    return planner, time.perf_counter() - began


def find_start(*, size: float, planning_resolution: float, seed: int = SEED,
               density: float = DENSITY) -> dict:
    """Return the goal cell and the start neuron of the run (far apart, connected)."""
    from neurodyn_nav.cli.bench import far_apart
    from neurodyn_nav.core import kernel
    kernel.numba_kernel(wait=True)
    planner, _ = _planner(size, planning_resolution, 'sweep', seed, density)
    (sx, sy), goal = far_apart(~planner.planning_mask())
    return {'goal': [int(v) for v in goal],
            'start': list(_reachable_start(planner.field, goal, (sx, sy)))}


def plan_once(*, size: float, planning_resolution: float, cold_start: str, goal, start,
              seed: int = SEED, density: float = DENSITY, steady: bool = False) -> dict:
    """
    Plan one far-apart start and goal on a generated map in this process; return the figures.

    Goal to first command (the first ``planning`` status, with the spreading budget as the
    planner node runs it), goal to a full plan (the rollout from the start ends at the target),
    the passes (sweeps or updates), the process's peak resident memory. ``steady``: then 20
    cycles of the steady rule, and on the landscape settled the reaction to a box near the robot.
    """
    from neurodyn_nav.cli.bench_realtime import plan_to_target
    from neurodyn_nav.core import kernel
    kernel.numba_kernel(wait=True)
    planner, load_s = _planner(size, planning_resolution, cold_start, seed, density)
    field = planner.field
    for _ in range(50):  # the obstacles' input settles before the goal (decision 20)
        if not field.inputs_unsettled:
            break
        planner.cycle(1)
    g = field.geometry
    start, (gx, gy) = tuple(start), goal
    planner.set_pose(*field.pose_of(start))
    began = time.perf_counter()
    planner.set_goal(*g.center(gx, gy))
    result = plan_to_target(planner, max_updates=20000, began=began)
    done = result['reached']
    rollout = field.rollout(planner.present, 100000)
    out = dict(result, size_m=size, planning_resolution=planning_resolution,
               cold_start=cold_start, cells=f'{g.nx} x {g.ny}',
               neurons=int(np.prod(field.shape)), load_s=load_s)
    out.update(hops=len(rollout) - 1,
               distance_m=math.dist(field.pose_of(start)[:2], g.center(gx, gy)))
    if steady and done:
        out.update(_steady(planner, rollout))
    out['peak_mb'] = _peak_mb()
    return out


def _peak_mb() -> float:
    """
    Return this process's peak resident memory [MB].

    VmHWM of /proc/self/status (this program's); ``ru_maxrss`` keeps the parent's peak across
    the fork and exec of a child on Linux (every child had read the 2 GB of the bench).
    """
    try:
        for line in open('/proc/self/status'):
            if line.startswith('VmHWM:'):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _reachable_start(field, goal, start):
    """
    Return the start neuron: of those the goal's activity reaches, the nearest to ``start``.

    Heading 0, in a cell of which the activity reaches every heading, two cells from the nearest
    obstacle (room to go round a box put in its way).

    ``far_apart`` picks cells of the largest 4-connected free region, and on the motion lattice
    some of them have no path to the goal (a gap the car cannot turn through); both cold starts
    then get the same start, found by a field of its own run to its fixed point.
    """
    from neurodyn_nav.core.field import NeuralField
    probe = NeuralField(field.geometry, FieldParams(), obstacles=field.obstacles)
    probe.set_target(*field.geometry.center(*goal))
    probe.begin_sweeps()
    while probe._reach_growing and probe.iterations < 1000:
        probe.sweep(1)
    p, g = probe._pad, probe.geometry
    from neurodyn_nav.core.world import inflate
    reach = probe._reach[:, p:p + g.ny, p:p + g.nx]
    # room to turn: every heading reached, no obstacle within two cells
    ys, xs = np.nonzero(reach.all(axis=0) & ~inflate(field.obstacles, 2.0))
    best = int(np.argmin((xs - start[0]) ** 2 + (ys - start[1]) ** 2))
    return 0, int(ys[best]), int(xs[best])


def _steady(planner, rollout) -> dict:
    """Time the steady cycles after the first command, the reaction on a settled landscape."""
    field = planner.field
    cycles = []
    for _ in range(20):
        began = time.perf_counter()
        planner.cycle(1)
        cycles.append(1000.0 * (time.perf_counter() - began))
    if field.can_sweep:  # settle the landscape (the fixed point), then the steady rule
        quiet = 0
        while quiet < 4 and field.iterations < 100000:
            field.sweep(1)
            quiet = quiet + 1 if field.last_new_positive == 0 and field.last_delta < 1e-6 else 0
    for _ in range(2000):
        planner.cycle(1)
        if field._dirty is None:
            break
    settled = []
    for _ in range(10):
        began = time.perf_counter()
        planner.cycle(1)
        settled.append(1000.0 * (time.perf_counter() - began))
    g = field.geometry
    ahead = rollout[min(10, len(rollout) - 1)]  # a box on the route, about 10 hops ahead
    x, y, _ = field.pose_of(ahead)
    data = np.zeros((g.ny, g.nx), dtype=np.int8)
    ix, iy = g.cell_of(x, y)
    data[max(0, iy - 1):iy + 2, max(0, ix - 1):ix + 2] = 100
    began = time.perf_counter()
    planner.set_obstacles(data, g)
    planner.cycle(1)
    reaction_ms = 1000.0 * (time.perf_counter() - began)
    return {'steady_cycle_ms': float(np.median(cycles)), 'steady_cycle_max_ms': max(cycles),
            'settled_cycle_ms': float(np.median(settled)), 'reaction_ms': reaction_ms}


def _in_child(function: str, options: dict) -> dict:
    code = (f'import json, sys; from neurodyn_nav.cli.bench_scale import {function}; '
            f'print(json.dumps({function}(**json.loads(sys.argv[1]))))')
    result = subprocess.run([sys.executable, '-c', code, json.dumps(options)], check=True,
                            capture_output=True, text=True, env=dict(os.environ))
    return json.loads(result.stdout.strip().splitlines()[-1])


def run_isolated(*, size: float, planning_resolution: float, cold_start: str,
                 steady: bool = False, seed: int = SEED) -> dict:
    """Run :func:`plan_once` in a fresh process (its own peak memory); return its figures."""
    where = _in_child('find_start', {'size': size, 'planning_resolution': planning_resolution,
                                     'seed': seed})
    return _in_child('plan_once', dict(where, size=size, planning_resolution=planning_resolution,
                                       cold_start=cold_start, steady=steady, seed=seed))


def bench_scale(runs=RUNS) -> dict:
    """Run the table's plans, each in its own process; the steady cycle at 6 M neurons."""
    rows = []
    for size, resolution, methods in runs:
        for method in methods:
            steady = method == 'sweep'  # the steady rule is the same after either
            row = run_isolated(size=size, planning_resolution=resolution, cold_start=method,
                               steady=steady)
            print(f'scale: {row}', flush=True)
            rows.append(row)
    seeds = [rows[[r['planning_resolution'] for r in rows].index(0.2)]] + [
        run_isolated(size=100.0, planning_resolution=0.2, cold_start='sweep', seed=seed)
        for seed in SEEDS[1:]]
    for seed, row in zip(SEEDS, seeds):
        row['seed'] = seed
        print(f'scale, seed {seed}: {row}', flush=True)
    fits = {}
    for method in ('sweep', 'synchronous'):
        points = [(r['neurons'], r['first_s']) for r in rows
                  if r['cold_start'] == method and r['size_m'] == 100.0 and r['first_s']]
        if len(points) >= 2:
            n, t = np.log([p[0] for p in points]), np.log([p[1] for p in points])
            fits[method] = float(np.polyfit(n, t, 1)[0])
    return {'rows': rows, 'exponents': fits, 'seeds': seeds}


def scale_plot(results, path) -> None:
    """Write the cold start and the reaction against neurons, Smac's figures beside them."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(12.0, 5.0))
    for method, marker in (('sweep', 'o'), ('synchronous', 's')):
        rows = sorted((r for r in results['rows'] if r['cold_start'] == method and r['first_s']),
                      key=lambda r: r['neurons'])
        if rows:
            slope = results['exponents'].get(method)
            label = f'{method}' + (f' (fitted exponent {slope:.2f})' if slope else '')
            ax.loglog([r['neurons'] for r in rows], [r['first_s'] for r in rows],
                      marker=marker, label=f'neurodyn_nav, cold start: {label}')
    for label, cells, low, high in SMAC:
        ax.plot([cells, cells], [low, high], color='grey', linewidth=4, alpha=0.6)
        ax.annotate(label, (cells, low), textcoords='offset points', xytext=(-4, -10),
                    fontsize=7, color='dimgrey', ha='right')
    ax.axhline(0.2, color='tab:red', linestyle=':', linewidth=1)
    ax.annotate('target at 6 M neurons: 0.2 s', (6e6, 0.2), fontsize=7, color='tab:red',
                xytext=(0, -10), textcoords='offset points', ha='center')
    ax.set_xlabel('neurons (cells x 24 headings); Smac: cells x 72 angle bins')
    ax.set_ylabel('goal to first command [s], in one process')
    ax.set_title('Cold start against map size')
    ax.grid(True, which='both', alpha=0.3)
    ax.legend(fontsize=8, loc='upper left')
    ax.set_ylim(1e-3, 30.0)
    steady = sorted((r for r in results['rows'] if 'reaction_ms' in r),
                    key=lambda r: r['neurons'])
    if steady:
        n = [r['neurons'] for r in steady]
        bx.loglog(n, [r['reaction_ms'] for r in steady], marker='o',
                  label='reaction to a box on the route (layer in, one cycle)')
        bx.loglog(n, [r['settled_cycle_ms'] for r in steady], marker='^',
                  label='a cycle on the settled landscape')
        bx.loglog(n, [r['steady_cycle_ms'] for r in steady], marker='v',
                  label='a cycle right after the first command')
        bx.axhline(25.0, color='tab:red', linestyle=':', linewidth=1)
        bx.axhline(50.0, color='grey', linestyle='--', linewidth=1)
        bx.annotate('20 Hz cycle: 50 ms', (n[0], 50.0), fontsize=7, xytext=(0, 3),
                    textcoords='offset points')
        bx.annotate('reaction target: 25 ms', (n[0], 25.0), fontsize=7, color='tab:red',
                    xytext=(0, 3), textcoords='offset points')
    bx.set_xlabel('neurons')
    bx.set_ylabel('[ms], in one process (the same rule after either cold start)')
    bx.set_title('The steady rule against map size')
    bx.grid(True, which='both', alpha=0.3)
    bx.legend(fontsize=8, loc='upper left')
    fig.suptitle('100 m and 200 m random maps, 10 % obstacles (worlds.nav2_benchmark_map)')
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def scale_section(results, *, load: str = '') -> str:
    """Return the markdown of the scale section."""
    lines = [
        '## Scale: the cold start against the number of neurons', '',
        "Maps like Nav2's planner benchmark's (`worlds.nav2_benchmark_map`, seed 1: "
        '5 cm cells, 10 % random round and square obstacles of 0.5-3 m), the small car '
        '(robot radius 0.15 m), start and goal far apart (`far_apart`), 24 headings, each run '
        'in a fresh process. First command: goal to the first `planning` status with the '
        'spreading budget (`Planner.cycle(1, budget=1.0)`); full plan: until the rollout from '
        'the start ends at the target. Passes: sweeps (decision 23) or synchronous updates. '
        f'Load: {load or "not recorded"}. Figure: docs/figures/bench_scale.png, with Nav2 '
        "Smac Hybrid-A*'s published figures beside it.", '',
        '| map | planning cells | neurons | cold start | first command | full plan | passes '
        '| peak memory |', '|---|---|---|---|---|---|---|---|']
    for r in results['rows']:
        first = ('-' if r['first_s'] is None else
                 f'{1000.0 * r["first_s"]:.0f} ms' if r['first_s'] < 1.0 else
                 f'{r["first_s"]:.2f} s')
        lines.append(
            f'| {r["size_m"]:.0f} m x {r["size_m"]:.0f} m | {r["cells"]} of '
            f'{r["planning_resolution"]:.2g} m | {r["neurons"] / 1e6:.2f} M | {r["cold_start"]}'
            f' | {first} | {r["full_s"]:.2f} s{"" if r["reached"] else " (not reached)"} | '
            f'{r["first_passes"]} / {r["full_passes"]} | {r["peak_mb"]:.0f} MB |')
    fits = results['exponents']
    lines += ['', "Fitted exponent of the first command's time against neurons (100 m maps): "
              + ', '.join(f'{m} {e:.2f}' for m, e in fits.items()) + '.']
    seeds = results.get('seeds', [])
    if seeds:
        firsts = [r['first_s'] for r in seeds if r['first_s'] is not None]
        lines += ['', f'At 6 M neurons on {len(seeds)} maps (seeds '
                  f'{", ".join(str(r["seed"]) for r in seeds)}, each with its far-apart start '
                  'and goal), sweep: goal to first command '
                  + ', '.join(f'{1000.0 * r["first_s"]:.0f} ms ({r["first_passes"]} sweeps, '
                              f'{r["distance_m"]:.0f} m apart)' if r['first_s'] is not None
                              else 'not reached' for r in seeds)
                  + (f'; median {1000.0 * statistics.median(firsts):.0f} ms.' if firsts
                     else '.')]
    topics = results.get('topics')
    if topics and topics['cold_start_s']:
        colds = topics['cold_start_s']
        lines += ['', f'Over topics at {topics["neurons"] / 1e6:.1f} M neurons (the planner node '
                  'as a process with the packaged parameters and config/small_car.yaml, the map '
                  'published by the probe, a fresh process per cold start; the reaction trials '
                  '15 s after the last, its landscape settled): goal to first '
                  f'command median {1000.0 * statistics.median(colds):.0f} ms of {len(colds)} '
                  f'(worst {1000.0 * max(colds):.0f} ms); the reaction to a cell of the layer '
                  'on the command location, layer published to the changed command, median '
                  + (f'{topics["reaction_median_ms"]:.1f} ms, worst '
                     f'{topics["reaction_worst_ms"]:.1f} ms ({len(topics["reaction_ms"])} of '
                     f'{topics["trials"]} trials).' if topics['reaction_ms'] else
                     'not measured.')]
    steady = [r for r in results['rows'] if 'reaction_ms' in r]
    if steady:
        lines += ['', 'The steady rule (the same after either cold start), in one process: a '
                  'cycle right after the first command (median of 20 and worst: the landscape '
                  'is still settling everywhere, and the first cycles sweep the other orders), '
                  'a cycle on the settled landscape (median of 10), and the reaction to a 3 x 3 '
                  'box on the route about 10 hops ahead (layer in, one cycle):', '',
                  '| neurons | cycle after the first command | settled cycle | reaction |',
                  '|---|---|---|---|']
        lines += [f'| {r["neurons"] / 1e6:.2f} M | {r["steady_cycle_ms"]:.0f} ms (worst '
                  f'{r["steady_cycle_max_ms"]:.0f} ms) | {r["settled_cycle_ms"]:.2f} ms | '
                  f'{r["reaction_ms"]:.1f} ms |' for r in steady]
    return '\n'.join(lines) + '\n'


def over_topics_scale(*, cold_starts: int = 3, trials: int = 20) -> dict:
    """
    Time the 6 M-neuron map over topics: goal to first command, the reaction to a box.

    The planner node as a process with the packaged parameters and config/small_car.yaml (0.2 m
    planning cells), the map published by the probe (:func:`bench_realtime.over_topics`).
    """
    from neurodyn_nav.cli import bench_realtime
    from neurodyn_nav.core.config import share_path
    from neurodyn_nav.core.world import coarse_geometry, downsample_factor
    where = _in_child('find_start', {'size': 100.0, 'planning_resolution': 0.2})
    occupancy = nav2_benchmark_map(SEED, density=DENSITY)
    g = coarse_geometry(occupancy.geometry,
                        downsample_factor(occupancy.geometry.resolution, 0.2))
    k, iy, ix = where['start']
    start = g.center(ix, iy) + (2.0 * math.pi * k / 24,)
    goal = g.center(*where['goal'])
    out = bench_realtime.over_topics(
        cold_starts=cold_starts, trials=trials, occupancy=occupancy, start=start, goal=goal,
        params_files=[share_path('config/small_car.yaml')], wait=8.0, timeout=60.0,
        settle=15.0)
    out['neurons'] = g.nx * g.ny * 24
    return out
