"""
``neurodyn-nav suite``: the closed loop over 100+ seeded generated worlds (docs/closed_loop.md).

Each world (``neurodyn_nav.core.worlds.generate(seed)``: rooms, mazes with U-turns, clutter,
some with a sudden obstacle) runs headless in closed loop with the neural controller and, for
comparison, the conventional one, with the packaged defaults (config/neurodyn_nav.yaml). The
command prints a table (reached, collisions, livelocks or timeouts, driven length against the
lattice optimum, share driven in reverse, tracking figures), and can write it between the
markers of docs/closed_loop.md and draw the worst world.

Reproduce one world: ``neurodyn-nav suite --seeds 7 --plot out.png`` (same ``--size`` as the
run that showed it), or ``--scenarios DIR`` to write its scenario file for ``neurodyn-nav run``.
"""

import argparse
import dataclasses
import json
import math
import pathlib
import sys
import tempfile
import time

from neurodyn_nav.core.config import load_params, PACKAGED, share_path
from neurodyn_nav.core.field import FieldParams, NeuralField
from neurodyn_nav.core.runner import run
from neurodyn_nav.core.world import World
from neurodyn_nav.core.worlds import generate, KINDS, WorldError
import numpy as np
import yaml

DEFAULT_WORLDS = 102         # seeds 0 .. 101: 34 worlds of each kind
DEFAULT_SIZE = (40, 120)     # [cells a side]
LIVELOCK_RATIO = 3.0         # driven length above this x the optimum counts as a livelock
TIME_FACTOR = 4.0            # simulated time limit: TIME_FACTOR x optimum / v_d + TIME_SLACK
TIME_SLACK = 60.0            # [s]
MAX_WORKERS = 2
BEGIN, END = '<!-- suite:begin -->', '<!-- suite:end -->'


class SuiteError(ValueError):
    """Bad suite input (seeds, sizes, workers, files)."""


# ------------------------------------------------------------------------- the lattice optimum
def _optimum_function():
    """
    Return ``optimum(field, start_neuron) -> float [m]``, the lattice optimum as a length.

    The one switch to another reference. The package's Dijkstra over the field's own motions
    finds the cheapest path as the field weighs it (a backward motion counts more, decision 18
    of docs/planner.md); the suite compares the driven length with that path's plain length.
    """
    from neurodyn_nav.core.lattice_optimum import shortest_path

    def optimum(field, start):
        _, neurons = shortest_path(field, start)
        if not neurons:
            return math.inf
        res = field.geometry.resolution
        return sum(res * math.hypot(b[2] - a[2], b[1] - a[1])
                   for a, b in zip(neurons, neurons[1:]))
    return optimum


def lattice_optimum(world, field_params=None, *, pose=None, with_events=False):
    """
    Return the shortest lattice length [m] to the world's goal (``math.inf``: unreachable).

    From ``pose`` (x, y, yaw) [m, rad] (default the world's start), over the obstacles inflated
    by the world's robot radius, with the events' boxes when ``with_events``.
    """
    params = field_params or FieldParams()
    params = FieldParams(**{**params.__dict__, 'n_theta': world.headings})
    planner_world = World(world.occupancy, robot_radius=world.robot_radius)
    if with_events:
        for event in world.events:
            for box in event.add_obstacles:
                planner_world.add_box(box)
    field = NeuralField(world.occupancy.geometry, params, obstacles=planner_world.occupied())
    field.set_target(world.goal.x, world.goal.y, world.goal.yaw)
    x, y, yaw = pose if pose is not None else (world.start.x, world.start.y, world.start.yaw)
    start = field.neuron_of(x, y, yaw)
    if start is None:
        return math.inf
    return float(_optimum_function()(field, start))


# ------------------------------------------------------------------------- one world
def default_params_path():
    """Return the packaged parameter file (config/neurodyn_nav.yaml)."""
    return share_path(PACKAGED)


def robot_radius_of(params_path):
    """Return the planner's ``robot_radius`` [m] of a parameter file (0 when not set)."""
    spec = yaml.safe_load(pathlib.Path(params_path).read_text()) or {}
    section = (spec.get('neural_field_planner') or {}).get('ros__parameters') or {}
    return float(section.get('robot_radius', 0.0))


def make_world(seed, *, size=DEFAULT_SIZE, params_path=None, field_params=None):
    """Return ``(world, optima)``: the seed's world, reachable on the lattice, and its optima."""
    params_path = params_path or default_params_path()
    radius = robot_radius_of(params_path)
    optima = {}

    def accept(world):
        optima['start'] = lattice_optimum(world, field_params)
        optima['with_events'] = (lattice_optimum(world, field_params, with_events=True)
                                 if world.events else optima['start'])
        return math.isfinite(optima['start']) and math.isfinite(optima['with_events'])

    world = generate(seed, size=size, robot_radius=radius, accept=accept)
    return world, optima


def _event_index(trajectory, at):
    """Return the trajectory row where the car was when an event fired (at = [x, y])."""
    d = np.hypot(trajectory[:, 1] - at[0], trajectory[:, 2] - at[1])
    return int(np.argmin(d))


def _measure(world, result, optima, field_params, v_d):
    """Return the figures of one closed-loop result (plain numbers, JSON-ready)."""
    traj = np.asarray(result['trajectory'], dtype=float)     # t, x, y, yaw
    cmds = np.asarray(result['commands'], dtype=float).reshape(-1, 3)  # s, u1, u2
    driven = float(result['path_length'])
    # the obstacles as they were: the static map, and each box from the moment its event fired
    static = world.obstacle_mask()
    blocked = np.zeros(len(traj), dtype=bool)
    geometry = world.occupancy.geometry
    ix = np.floor(traj[:, 1] / geometry.resolution + 1e-9).astype(int)
    iy = np.floor(traj[:, 2] / geometry.resolution + 1e-9).astype(int)
    off = (ix < 0) | (iy < 0) | (ix >= geometry.nx) | (iy >= geometry.ny)
    ixc, iyc = np.clip(ix, 0, geometry.nx - 1), np.clip(iy, 0, geometry.ny - 1)
    blocked |= off | static[iyc, ixc]
    reference = optima['start']
    fired = [e for e in result['events'] if 'error' not in e]
    for note in fired:
        index = _event_index(traj, note['at'])
        mask = np.zeros_like(static)
        for box in note['add_obstacles']:
            cells = geometry.box_slices(box)
            if cells is not None:
                mask[cells] = True
        blocked[index:] |= mask[iyc[index:], ixc[index:]]
    if fired:
        index = _event_index(traj, fired[-1]['at'])
        before = float(cmds[index - 1, 0]) if index > 0 else 0.0
        after = lattice_optimum(world, field_params, pose=tuple(traj[index, 1:4]),
                                with_events=True)
        reference = before + after
    ratio = driven / reference if reference > 0 and math.isfinite(reference) else math.inf
    ds = np.diff(np.concatenate([[0.0], cmds[:, 0]])) if len(cmds) else np.zeros(0)
    reverse = float(ds[cmds[:, 1] < 0.0].sum()) / driven if driven > 0 else 0.0
    metrics = result['tracking_metrics'] or {}
    hit = np.flatnonzero(blocked)
    livelock = (not result['reached'] and not result['unreachable']) or ratio > LIVELOCK_RATIO
    end = traj[-1]
    row = {
        'reached': bool(result['reached']), 'collided': bool(hit.size),
        'runner_collided': bool(result['collided']), 'unreachable': bool(result['unreachable']),
        'livelock': bool(livelock), 'driven_m': round(driven, 3),
        'optimum_m': round(reference, 3), 'ratio': round(ratio, 4),
        'reverse_share': round(reverse, 4),
        'max_lateral_error_m': round(float(metrics.get('max_lateral_error', 0.0)), 4),
        'max_du2_ds': round(float(metrics.get('max_du2_ds', 0.0)), 3),
        'time_s': float(result['time_s']), 'end': [round(float(v), 3) for v in end[1:4]],
        'events_fired': len(fired), 'wall_time_s': float(result['wall_time_s']),
    }
    if hit.size:
        row['collision_at'] = [round(float(traj[hit[0], 1]), 3), round(float(traj[hit[0], 2]), 3)]
        row['collision_t'] = float(traj[hit[0], 0])
    return row


def run_world(world, tracking, *, params, optima, keep=False):
    """Run one generated world in closed loop; return (figures, result or None)."""
    v_d = float(params.tracking.v_d) if params.tracking is not None else 1.0
    options = dataclasses.replace(
        params.run_options, tracking=tracking,
        max_time=TIME_FACTOR * max(optima['start'], optima['with_events']) / v_d + TIME_SLACK)
    with tempfile.TemporaryDirectory(prefix='neurodyn_suite_') as folder:
        scenario = world.scenario(folder)
        result = run(scenario, field_params=params.field, options=options,
                     tracking_params=params.tracking, car_params=params.car)
    figures = _measure(world, result, optima, params.field, v_d)
    return figures, (result if keep else None)


def evaluate(seed, *, size=DEFAULT_SIZE, trackings=('neural', 'conventional'),
             params_path=None):
    """Generate the seed's world and run it with each controller; return its table row."""
    params_path = params_path or default_params_path()
    params = load_params(params_path)
    started = time.perf_counter()
    row = {'seed': int(seed), 'size_range': list(size)}
    try:
        world, optima = make_world(seed, size=size, params_path=params_path,
                                   field_params=params.field)
    except WorldError as error:
        row['error'] = str(error)
        return row
    row.update({'kind': world.kind, 'name': world.name, 'variant': world.variant,
                'size': list(world.size), 'sudden': bool(world.events),
                'start': [world.start.x, world.start.y, world.start.yaw],
                'goal': [world.goal.x, world.goal.y, world.goal.yaw],
                'optimum_m': round(optima['start'], 3)})
    for tracking in trackings:
        row[tracking], _ = run_world(world, tracking, params=params, optima=optima)
    row['wall_time_s'] = round(time.perf_counter() - started, 2)
    return row


def _evaluate_args(args):
    seed, size, trackings, params_path = args
    try:
        return evaluate(seed, size=size, trackings=trackings, params_path=params_path)
    except Exception as error:  # noqa: B902 - one broken world must not end the suite
        return {'seed': int(seed), 'error': f'{type(error).__name__}: {error}'}


def each_result(function, jobs, workers):
    """Yield ``function(job)`` of every job, in ``workers`` spawned processes (1: here)."""
    if workers == 1 or len(jobs) == 1:
        yield from map(function, jobs)
        return
    import multiprocessing
    pool = multiprocessing.get_context('spawn').Pool(workers)
    try:
        yield from pool.imap_unordered(function, jobs)
    finally:
        pool.close()
        pool.join()


def run_suite(seeds, *, size=DEFAULT_SIZE, trackings=('neural', 'conventional'), workers=2,
              params_path=None, progress=None):
    """Evaluate every seed (``workers`` processes, at most 2); return the rows by seed."""
    if not 1 <= workers <= MAX_WORKERS:
        raise SuiteError(f'workers must be 1 or {MAX_WORKERS}, got {workers}')
    jobs = [(int(s), tuple(size), tuple(trackings), str(params_path or default_params_path()))
            for s in seeds]
    rows = []
    for row in each_result(_evaluate_args, jobs, workers):
        rows.append(row)
        if progress:
            progress(row, len(rows), len(jobs))
    return sorted(rows, key=lambda r: r['seed'])


# ------------------------------------------------------------------------- the table
def failures(row, tracking):
    """Return the reasons one run missed a target (empty: it met them all)."""
    run_row = row.get(tracking)
    if run_row is None:
        return [row.get('error', 'no result')] if 'error' in row else []
    reasons = []
    if run_row['collided']:
        x, y = run_row['collision_at']
        reasons.append(f"collision at ({x:.1f}, {y:.1f}) after {run_row['collision_t']:.1f} s")
    if run_row['unreachable']:
        reasons.append('planner reported the goal unreachable')
    elif not run_row['reached']:
        x, y, _ = run_row['end']
        reasons.append(f"timeout: not reached after {run_row['time_s']:.0f} s, stopped at "
                       f"({x:.1f}, {y:.1f}), driven {run_row['driven_m']:.0f} m")
    if run_row['ratio'] > LIVELOCK_RATIO:
        reasons.append(f"livelock: driven {run_row['ratio']:.2f} x the optimum")
    return reasons


def _stats(rows, tracking):
    runs = [r[tracking] for r in rows if tracking in r]
    if not runs:
        return None
    ratios = np.array([r['ratio'] for r in runs if r['reached']])
    reverse = np.array([r['reverse_share'] for r in runs])
    lateral = np.array([r['max_lateral_error_m'] for r in runs])
    du2 = np.array([r['max_du2_ds'] for r in runs])
    return {
        'worlds': len(runs),
        'reached': sum(r['reached'] for r in runs),
        'collisions': sum(r['collided'] for r in runs),
        'livelocks': sum(r['livelock'] for r in runs),
        'unreachable': sum(r['unreachable'] for r in runs),
        'ratio_mean': float(ratios.mean()) if ratios.size else math.nan,
        'ratio_p95': float(np.percentile(ratios, 95)) if ratios.size else math.nan,
        'ratio_worst': float(ratios.max()) if ratios.size else math.nan,
        'reverse_mean': float(reverse.mean()), 'reverse_max': float(reverse.max()),
        'lateral_p95': float(np.percentile(lateral, 95)), 'lateral_max': float(lateral.max()),
        'du2_median': float(np.median(du2)), 'du2_max': float(du2.max()),
    }


def targets_met(rows, trackings=('neural',)):
    """Return True when every run of ``trackings`` met the targets (and p95 ratio <= 1.15)."""
    for tracking in trackings:
        stats = _stats(rows, tracking)
        if stats is None or any(failures(r, tracking) for r in rows) or any(
                'error' in r for r in rows):
            return False
        if not stats['ratio_p95'] <= 1.15:
            return False
    return True


def table(rows, trackings=('neural', 'conventional')):
    """Return the suite's results as Markdown: a summary per controller and kind, the misses."""
    header = ('| controller | kind | worlds | reached | collisions | livelocks / timeouts | '
              'length / optimum: mean, p95, worst | reverse share: mean, max | '
              'max lateral error: p95, max [m] | max abs(du2/ds): median, max [rad/(s m)] |')
    lines = [header, '|' + '---|' * 10]
    for tracking in trackings:
        for kind in KINDS + ('all',):
            chosen = [r for r in rows if kind == 'all' or r.get('kind') == kind]
            s = _stats(chosen, tracking)
            if s is None:
                continue
            name = f'**{kind}**' if kind == 'all' else kind
            lines.append(
                f"| {tracking} | {name} | {s['worlds']} | "
                f"{100.0 * s['reached'] / s['worlds']:.0f} % | {s['collisions']} | "
                f"{s['livelocks']} | {s['ratio_mean']:.3f}, {s['ratio_p95']:.3f}, "
                f"{s['ratio_worst']:.3f} | {100 * s['reverse_mean']:.1f} %, "
                f"{100 * s['reverse_max']:.1f} % | {s['lateral_p95']:.2f}, "
                f"{s['lateral_max']:.2f} | {s['du2_median']:.1f}, {s['du2_max']:.1f} |")
    misses = []
    for tracking in trackings:
        for r in rows:
            reasons = [r['error']] if 'error' in r else failures(r, tracking)
            if reasons:
                size = 'x'.join(str(n) for n in r.get('size', ()))
                misses.append(f"- {tracking}, seed {r['seed']} ({r.get('variant', '?')}, "
                              f"{size} cells): {'; '.join(reasons)}")
    if misses:
        lines += ['', 'Runs that missed a target:', ''] + misses
    else:
        lines += ['', 'Every run met the targets (reached, no collision, no livelock).']
    return '\n'.join(lines)


def write_section(path, text, *, begin=BEGIN, end=END, title='Closed loop'):
    """Write ``text`` between the markers of ``path`` (creating either); keep the rest."""
    path = pathlib.Path(path)
    block = f'{begin}\n{text.rstrip()}\n{end}'
    if not path.exists():
        path.write_text(f'# {title}\n\n{block}\n')
        return
    content = path.read_text()
    if begin in content and end in content and content.index(begin) < content.index(end):
        head, rest = content.split(begin, 1)
        tail = rest.split(end, 1)[1]
        path.write_text(head + block + tail)
    else:
        path.write_text(content.rstrip() + f'\n\n{block}\n')


def section(rows, *, trackings, command, wall_s, size, plot_name=None):
    """Return the documentation section: what the suite is, its definitions, the table."""
    kinds = {k: sum(r.get('kind') == k for r in rows) for k in KINDS}
    sudden = sum(bool(r.get('sudden')) for r in rows)
    text = [
        '## The closed-loop suite (generated worlds)',
        '',
        f'`{command}` ({len(rows)} worlds: {kinds["rooms"]} rooms, {kinds["maze"]} mazes, '
        f'{kinds["clutter"]} clutter, {sudden} of them with a sudden obstacle; {size[0]} to '
        f'{size[1]} cells of 1 m a side; wall time {wall_s / 60:.1f} min with 2 workers). '
        'Targets: every goal reached, 0 collisions, 0 livelocks or timeouts, length / optimum '
        'p95 <= 1.15. The wall time is mostly the closed loop itself (about 0.07 s per metre '
        'driven, `control_dt` 0.01 s) and the pure-Python lattice optimum; for a quicker look '
        'use `--worlds 30` or `--tracking neural`, and for one world `--seeds 7 --plot out.png`.',
        '',
        table(rows, trackings),
        '',
        '**The worlds** (`neurodyn_nav/core/worlds.py`, deterministic per seed, numpy only): '
        'world `i` is seed `i`, its kind `KINDS[i % 3]`. *rooms*: 2-4 x 2-4 rooms, walls 1 or 2 '
        'cells, doors of 3 or 4 cells (a random spanning tree of doors plus extra ones). '
        '*maze*: a serpentine (walls from alternating sides, start and goal 1 to 4 corridors '
        'apart: the route turns 180 degrees round the end of every wall between them; '
        'corridors 7-12 cells, gaps 5-9) or a recursive-backtracker maze (corridors 7-11 '
        'cells). *clutter*: '
        'boxes of 1-7 cells, 6-16 % of the area. Start and goal have random headings; both are '
        "free after inflating the obstacles by the parameter file's `robot_radius` plus 1 m "
        "more, at least half the free region's geodesic extent apart, and reachable on the "
        'motion lattice (the lattice optimum is finite, with and without the sudden obstacle). '
        'A *sudden obstacle* is a scenario event: when the car comes within 1.5 m of a point '
        '20-45 % along the grid route, a box of 2 or 3 cells appears on the route 6-9 cells '
        'further on.',
        '',
        '**The definitions.** *Reached*: the runner reports the goal reached (the car within '
        '`xy_goal_tolerance` of it and `yaw_goal_tolerance` of its heading). *Collision*: a '
        'trajectory sample (every `control_dt`) in a raw (not inflated) obstacle cell as it '
        'was at that moment, or off the map; the first such point is listed. *Livelock / '
        'timeout*: the run ended without '
        "reaching and without the planner reporting the goal unreachable (the runner's limits; "
        f'the suite sets `max_time` = {TIME_FACTOR:g} x optimum / v_d + {TIME_SLACK:g} s of '
        f'simulated time), or the car drove more than {LIVELOCK_RATIO:g} x the optimum. '
        "*Length / optimum*: the driven length (the car's trajectory) over the lattice optimum "
        "(`core/lattice_optimum.py`: Dijkstra over the planner's motion lattice, cell-centre "
        'distances, from the start neuron to the target neuron; the cheapest path as the field '
        'weighs backward motions, measured by its plain length); with a sudden obstacle the '
        'optimum is the length driven '
        "until the box appeared plus the optimum from the car's pose then, around the box. "
        'Statistics over the reached runs; the car may stop up to `xy_goal_tolerance` short, so '
        'a ratio can be just under 1. *Reverse share*: the distance driven with `u1 < 0` over the '
        "distance driven (from the result's `commands`). *Max lateral error* and *max "
        "abs(du2/ds)*: the runner's `tracking_metrics` per run; the table gives their "
        'distribution over the worlds.',
    ]
    if plot_name:
        text += ['', f'The worst world of the neural run (a missed target first, else the '
                     f'largest length / optimum): ![worst world](figures/{plot_name})']
    return '\n'.join(text)


# ------------------------------------------------------------------------- the figure
def worst_seed(rows, tracking='neural'):
    """Return the seed of the worst run: a missed target first, then the largest ratio."""
    candidates = [r for r in rows if tracking in r]
    if not candidates:
        return None

    def badness(r):
        run_row = r[tracking]
        return (run_row['collided'], run_row['livelock'] or not run_row['reached'],
                run_row['ratio'] if math.isfinite(run_row['ratio']) else 1e9)
    return max(candidates, key=badness)['seed']


def _zoom_on_end(ax, traj, reverse, world, *, seconds=60.0, half=4.0):
    """Inset: the last ``seconds`` [s] of a run that did not reach, ``half`` [m] around it."""
    inset = ax.inset_axes([0.62, 0.02, 0.36, 0.36])
    tail = traj[:, 0] >= traj[-1, 0] - seconds
    x, y = traj[-1, 1], traj[-1, 2]
    mask = world.obstacle_mask(with_events=True)
    extent = (0, mask.shape[1] * world.occupancy.geometry.resolution,
              0, mask.shape[0] * world.occupancy.geometry.resolution)
    inset.imshow(np.ma.masked_where(~mask, np.ones(mask.shape)), origin='lower',
                 extent=extent, cmap='gray_r', vmin=0, vmax=1.2, interpolation='nearest')
    inset.plot(np.where(reverse & tail, np.nan, traj[:, 1]), traj[:, 2], '-', color='tab:blue',
               lw=0.8)
    inset.plot(np.where(reverse & tail, traj[:, 1], np.nan), traj[:, 2], '-', color='tab:red',
               lw=0.8)
    inset.plot(world.goal.x, world.goal.y, '*', color='gold', ms=12, mec='k')
    inset.set_xlim(x - half, x + half)
    inset.set_ylim(y - half, y + half)
    inset.set_title(f'neural, last {seconds:.0f} s', fontsize=7)
    inset.tick_params(labelsize=6)


def plot_world(seed, out_path, *, size=DEFAULT_SIZE, trackings=('neural', 'conventional'),
               params_path=None):
    """Run one seed again with each controller and draw the world, both runs and u2(s)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from neurodyn_nav.figures.draw import draw_start_goal, draw_world

    params_path = params_path or default_params_path()
    params = load_params(params_path)
    world, optima = make_world(seed, size=size, params_path=params_path,
                               field_params=params.field)
    runs = {t: run_world(world, t, params=params, optima=optima, keep=True) for t in trackings}
    fig = plt.figure(figsize=(11, 11))
    grid = fig.add_gridspec(2, 1, height_ratios=[3, 1])
    ax, ax_u = fig.add_subplot(grid[0]), fig.add_subplot(grid[1])
    colours = {'neural': ('tab:blue', 'tab:red'), 'conventional': ('tab:green', 'tab:orange')}
    first = True
    titles = []
    for tracking, (figures, result) in runs.items():
        if first:
            draw_world(ax, result['_sim'], activity=False)
            first = False
        traj = np.asarray(result['trajectory'])
        cmds = np.asarray(result['commands']).reshape(-1, 3)
        forward, backward = colours.get(tracking, ('k', 'm'))
        reverse = np.concatenate([[False], cmds[:, 1] < 0.0])
        xs = np.where(reverse, np.nan, traj[:, 1])
        style = '-' if tracking == 'neural' else '--'
        ax.plot(xs, traj[:, 2], style, color=forward, lw=1.6, label=f'{tracking} forward')
        xr = np.where(reverse, traj[:, 1], np.nan)
        ax.plot(xr, traj[:, 2], style, color=backward, lw=1.6, label=f'{tracking} reverse')
        if figures['collided']:
            ax.plot(*figures['collision_at'], 'X', color='red', ms=12, mec='k',
                    label=f'{tracking} first collision')
        for note in result['events']:
            ax.plot(note['at'][0], note['at'][1], 'x', color='red', ms=10, mew=2)
        if tracking == 'neural' and not figures['reached']:
            _zoom_on_end(ax, traj, reverse, world)
        ax_u.plot(cmds[:, 0], cmds[:, 2], lw=0.8, color=forward, label=tracking)
        status = 'reached' if figures['reached'] else 'NOT reached'
        titles.append(f"{tracking}: {status}, collision {figures['collided']}, "
                      f"length/opt {figures['ratio']:.2f}, reverse "
                      f"{100 * figures['reverse_share']:.0f} %")
    draw_start_goal(ax, [world.start.x, world.start.y], [world.goal.x, world.goal.y])
    for pose, colour in ((world.start, 'lime'), (world.goal, 'gold')):
        ax.arrow(pose.x, pose.y, 2.5 * math.cos(pose.yaw), 2.5 * math.sin(pose.yaw),
                 color=colour, width=0.3, length_includes_head=True)
    ax.set_title(f'seed {seed}: {world.variant}, {world.size[0]} x {world.size[1]} cells\n'
                 + '\n'.join(titles), fontsize=9)
    ax.legend(loc='upper left', fontsize=7, framealpha=0.7)
    ax_u.set_xlabel('s [m] (distance driven)')
    ax_u.set_ylabel('u2 [rad/s]')
    ax_u.grid(True, alpha=0.3)
    ax_u.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out_path, dpi=100)
    plt.close(fig)
    return {t: figures for t, (figures, _) in runs.items()}


# ------------------------------------------------------------------------- the command
def parse_seeds(text):
    """Parse ``3,7,10-19`` into a list of seeds; raise SuiteError."""
    seeds = []
    for part in text.split(','):
        part = part.strip()
        try:
            if '-' in part:
                lo, hi = (int(v) for v in part.split('-', 1))
                if hi < lo:
                    raise ValueError
                seeds.extend(range(lo, hi + 1))
            else:
                seeds.append(int(part))
        except ValueError:
            raise SuiteError(f'--seeds: expected integers and ranges such as 3,7,10-19, got '
                             f'{part!r}') from None
    if any(s < 0 for s in seeds):
        raise SuiteError('--seeds: seeds must be >= 0')
    return seeds


def parse_size(text):
    """Parse ``LO,HI`` (cells a side); raise SuiteError."""
    try:
        lo, hi = (int(v) for v in text.split(','))
    except ValueError:
        raise SuiteError(f'--size: expected LO,HI such as 40,60, got {text!r}') from None
    if not 20 <= lo <= hi <= 400:
        raise SuiteError(f'--size: need 20 <= LO <= HI <= 400, got {lo},{hi}')
    return lo, hi


def main(argv=None):
    """Run the suite; exit 0 (1 with --check when a target is missed, 2 on bad input)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if '--dynamic' in argv:  # the worlds that move: cli/suite_dynamic.py
        from neurodyn_nav.cli import suite_dynamic
        return suite_dynamic.main([a for a in argv if a != '--dynamic'])
    parser = argparse.ArgumentParser(prog='neurodyn-nav suite', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--worlds', type=int, default=DEFAULT_WORLDS,
                        help=f'number of worlds, seeds 0 .. N-1 (default {DEFAULT_WORLDS})')
    parser.add_argument('--seeds', help='these seeds instead, e.g. 3,7,10-19')
    parser.add_argument('--size', default=f'{DEFAULT_SIZE[0]},{DEFAULT_SIZE[1]}',
                        help='LO,HI cells a side (default %(default)s)')
    parser.add_argument('--tracking', default='neural,conventional',
                        help='controllers, comma-separated (default %(default)s)')
    parser.add_argument('--workers', type=int, default=MAX_WORKERS,
                        help=f'processes, 1 or {MAX_WORKERS} (default {MAX_WORKERS})')
    parser.add_argument('--params', metavar='FILE.yaml', help='parameter file (default: the '
                        'packaged config/neurodyn_nav.yaml)')
    parser.add_argument('--doc', metavar='FILE.md', help='write the section between the '
                        f'markers {BEGIN} and {END} of this file')
    parser.add_argument('--plot', metavar='OUT.png', help='draw the worst world (neural)')
    parser.add_argument('--json', metavar='OUT.json', help='write every row as JSON')
    parser.add_argument('--scenarios', metavar='DIR', help='write each world as a scenario '
                        'file + map (for neurodyn-nav run)')
    parser.add_argument('--check', action='store_true',
                        help='exit 1 when a neural run misses a target')
    args = parser.parse_args(argv)
    try:
        seeds = parse_seeds(args.seeds) if args.seeds else None
        if seeds is None:
            if args.worlds < 1:
                raise SuiteError(f'--worlds must be >= 1, got {args.worlds}')
            seeds = list(range(args.worlds))
        size = parse_size(args.size)
        trackings = tuple(t.strip() for t in args.tracking.split(',') if t.strip())
        if not trackings or any(t not in ('neural', 'conventional') for t in trackings):
            raise SuiteError(f'--tracking: neural and/or conventional, got {args.tracking!r}')
        if not 1 <= args.workers <= MAX_WORKERS:
            raise SuiteError(f'--workers must be 1 or {MAX_WORKERS}, got {args.workers}')
        params_path = pathlib.Path(args.params) if args.params else default_params_path()
        load_params(params_path)
        if args.scenarios:
            radius = robot_radius_of(params_path)
            for seed in seeds:
                generate(seed, size=size, robot_radius=radius).write(args.scenarios)
    except (ValueError, OSError) as error:
        print(f'neurodyn-nav suite: error: {error}', file=sys.stderr)
        return 2

    def progress(row, done, total):
        text = '; '.join(f"{t}: {', '.join(failures(row, t)) or 'ok'} "
                         f"({row[t]['ratio']:.2f})" for t in trackings if t in row)
        print(f"[{done}/{total}] seed {row['seed']} {row.get('variant', '')}: "
              f"{row.get('error', text)}", flush=True)

    started = time.perf_counter()
    rows = run_suite(seeds, size=size, trackings=trackings, workers=args.workers,
                     params_path=params_path, progress=progress)
    wall = time.perf_counter() - started
    print()
    print(table(rows, trackings))
    print(f'\n{len(rows)} worlds in {wall:.0f} s')
    if args.json:
        pathlib.Path(args.json).write_text(json.dumps(rows, indent=1))
    plot_name = None
    if args.plot:
        seed = worst_seed(rows)
        if seed is not None:
            plot_world(seed, args.plot, size=size, trackings=trackings, params_path=params_path)
            plot_name = pathlib.Path(args.plot).name
            print(f'worst world: seed {seed}, drawn in {args.plot}')
    if args.doc:
        command = 'neurodyn-nav suite' + ('' if args.seeds is None and args.worlds ==
                                          DEFAULT_WORLDS else f' --seeds {args.seeds}'
                                          if args.seeds else f' --worlds {args.worlds}')
        if size != DEFAULT_SIZE:
            command += f' --size {size[0]},{size[1]}'
        write_section(args.doc, section(rows, trackings=trackings, command=command,
                                        wall_s=wall, size=size, plot_name=plot_name))
    if args.check and not targets_met(rows, ('neural',)):
        return 1
    return 0
