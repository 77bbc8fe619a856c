"""
``neurodyn-nav bench``: planner and controller figures (printed, and as JSON with ``--json``).

Speed is measured here, never by timed tests. For each grid: the cost of one full update (every
neuron recomputed, the worst case and what the paper's "linear in the number of neurons" refers
to), and the mean cost per update over a whole run (the log-domain update recomputes only the
region that changed, so a settled landscape costs almost nothing).

The kernel table (:func:`bench_kernels`) times one full update of each update form at 50 x 30,
90 x 90, 200 x 200 and 400 x 400 cells x 24 headings, next to a scipy.sparse CSR product over the
same weights (the plain update ``a x + g (W x+ + I)``) and a large numpy copy (memory bandwidth),
all in the same process; it rewrites its section of docs/benchmarks.md and
docs/figures/bench_kernel.png. docs/benchmarks.md is assembled from sections (one function
each, :data:`SECTIONS`); a section not run this time is kept as it was.
"""

import argparse
import json
import math
import pathlib
import time

from neurodyn_nav.core.config import share_path
from neurodyn_nav.core.field import FieldParams, NeuralField
from neurodyn_nav.core.planner import Planner, PLANNING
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


KERNEL_GRIDS = ((50, 30), (90, 90), (200, 200), (400, 400))
#: Update forms timed in the kernel table: (label, FieldParams keywords).
KERNEL_FORMS = (
    ('ext numba', {'kernel': 'numba'}),
    ('ext numba threaded', {'kernel': 'numba', 'kernel_threads': 0}),
    ('ext numpy', {'kernel': 'numpy'}),
    ('log-sum-exp', {'kernel': 'logsumexp'}),
    ('plain (underflows)', {'log_domain': False}),
)


def _landscape(field):
    """Give every free neuron a positive activity, ln x falling 2.3 per cell from the target."""
    g = field.geometry
    iy, ix = np.mgrid[0:g.ny, 0:g.nx]
    tx, ty = field.target_cell
    hops = np.hypot(ix - tx, iy - ty)
    k = np.arange(field.n_theta)[:, None, None]
    log_x = math.log(field.params.E) - 2.3 * hops[None] - 0.1 * (k % 7)
    field.set_log_activity(log_x)


def _settled_log_activity(geometry):
    """
    Return ln(x) of the field over ``geometry``, run from :func:`_landscape` to its fixed point.

    Every form is timed from this state: the steady cost of a full update, not the transient of
    the first updates after an artificial landscape (renormalisations, the general rule).
    """
    field = NeuralField(geometry, FieldParams())
    field.set_target(geometry.nx * 0.8, geometry.ny * 0.8)
    _landscape(field)
    for _ in range(min(2 * (geometry.nx + geometry.ny), 400)):  # past the transient
        field.update()
        if field.settled:
            break
    return field.log_activity()


def csr_weights(field):
    """Return the field's lateral weights as a scipy.sparse CSR matrix over all neurons."""
    import scipy.sparse
    g = field.geometry
    n = field.n_theta * g.ny * g.nx
    index = np.arange(n).reshape(field.shape)
    iy, ix = np.mgrid[0:g.ny, 0:g.nx]
    rows, cols, values = [], [], []
    for k in range(field.n_theta):
        for _, dx, dy, k2, w, oi in field._lookup[k]:
            jy, jx = iy + dy, ix + dx
            ok = (jy >= 0) & (jy < g.ny) & (jx >= 0) & (jx < g.nx)
            if field._free is not None:
                ok &= field._free[oi]
            rows.append(index[k][ok])
            cols.append(index[k2, jy[ok], jx[ok]])
            values.append(np.full(int(ok.sum()), w))
    return scipy.sparse.csr_matrix(
        (np.concatenate(values), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))


def _best_ms(function, repeats, *, min_seconds=0.25, max_repeats=500):
    """
    Return the best wall time of ``function`` [ms] over at least ``repeats`` calls.

    Calls go on until ``min_seconds`` have passed (at most ``max_repeats``), so that a form that
    takes 0.2 ms is timed over as many calls as the shared machine's noise needs, as one that
    takes 50 ms is; every form and the CSR reference get the same rule.
    """
    times = []
    began = time.perf_counter()
    while True:
        start = time.perf_counter()
        function()
        times.append(1000.0 * (time.perf_counter() - start))
        enough = time.perf_counter() - began >= min_seconds or len(times) >= max_repeats
        if len(times) >= repeats and enough:
            return float(min(times))


def bench_kernels(*, grids=KERNEL_GRIDS, repeats=5):
    """
    Time one full update of every update form and the CSR reference per grid [ms].

    Every form starts from the same settled landscape (:func:`_settled_log_activity`: every free
    neuron positive), is given ``touch()`` (every neuron recomputed) and timed over at least
    ``repeats`` updates and 0.25 s (:func:`_best_ms`); the best time counts (the machine is
    shared). The CSR reference is
    ``a x + g (W max(x, 0) + I)`` with ``W`` the same weights (corner masks, reverse penalty) in
    CSR form.
    """
    from neurodyn_nav.core import kernel
    from neurodyn_nav.core.world import GridGeometry
    kernel.numba_kernel(wait=True)
    big = np.ones(64 * 1024 * 1024 // 8)  # 64 MB
    copy = np.empty_like(big)
    copy_ms = _best_ms(lambda: np.copyto(copy, big), repeats)
    bandwidth = 2 * big.nbytes / (copy_ms / 1000.0) / 1e9  # read + write [GB/s]
    rows = []
    for nx, ny in grids:
        geometry = GridGeometry(nx, ny, 1.0, 0.0, 0.0)
        row = {'grid': f'{nx} x {ny} x 24', 'neurons': nx * ny * 24}
        settled = _settled_log_activity(geometry)
        for label, keywords in KERNEL_FORMS:
            if label.startswith('ext numba') and kernel.numba_kernel() is None:
                row[label] = None
                continue
            field = NeuralField(geometry, FieldParams(**keywords))
            field.set_target(nx * 0.8, ny * 0.8)
            field.set_log_activity(settled)

            def full():
                field.touch()
                field.update()
            row[label] = _best_ms(full, repeats)
        weights = csr_weights(field)
        x = np.random.default_rng(0).random(weights.shape[0])
        inputs = np.zeros_like(x)
        decay, gain = field._decay, field._gain
        row['CSR product'] = _best_ms(
            lambda: decay * x + gain * (weights @ np.maximum(x, 0.0) + inputs), repeats)
        state = np.zeros(row['neurons'] * 2)  # mantissa + exponent (or ln|x| + sign) ~16 B
        target = np.empty_like(state)
        row['state copy'] = _best_ms(lambda: np.copyto(target, state), repeats)
        rows.append(row)
        print(f"kernels {row['grid']:>18}: " + ', '.join(
            f'{k} {v:.2f} ms' for k, v in row.items()
            if k not in ('grid', 'neurons') and v is not None), flush=True)
    labels = [label for label, _ in KERNEL_FORMS] + ['CSR product', 'state copy']
    fits = {}
    for label in labels:
        points = [(r['neurons'], r[label]) for r in rows if r.get(label)]
        if len(points) >= 2:
            n, t = np.log([p[0] for p in points]), np.log([p[1] for p in points])
            fits[label] = float(np.polyfit(n, t, 1)[0])
    import os
    return {'rows': rows, 'labels': labels, 'fit_exponent': fits,
            'load_average': [round(v, 2) for v in os.getloadavg()], 'cpus': os.cpu_count(),
            'copy_bandwidth_gb_s': bandwidth, 'numba': kernel.numba_error() or 'compiled'}


def kernel_plot(results, path):
    """Write the cost of one full update against neurons (log-log) to ``path`` (PNG)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(8, 5.5))
    for label in results['labels']:
        points = [(r['neurons'], r[label]) for r in results['rows'] if r.get(label)]
        if points:
            fit = results['fit_exponent'].get(label)
            name = f'{label} (slope {fit:.2f})' if fit is not None else label
            style = '--' if label in ('CSR product', 'state copy') else '-o'
            ax.loglog(*zip(*points), style, label=name)
    ax.set_xlabel('neurons (cells x 24 headings)')
    ax.set_ylabel('one full update [ms]')
    ax.set_title('Cost of one full update against neurons (best time, this machine)')
    ax.grid(True, which='both', alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def kernel_section(results):
    """Return the markdown of the kernel table."""
    labels = results['labels']
    lines = ['## Kernel: one full update', '',
             'Every neuron recomputed (`touch()` then `update()`), the best time of at least 5 '
             'calls and 0.25 s of calls (at most 500), from the same '
             'settled landscape (every free neuron positive, the fixed point of the field: the '
             'steady cost, not the transient after an artificial start), on an obstacle-free '
             'grid with the default '
             'corner masks and reverse penalty. The CSR product is the plain update '
             '`a x + g (W max(x, 0) + I)` with scipy.sparse over the same weights; the state '
             'copy is a numpy copy of 16 bytes per neuron. Measured in one process by '
             '`neurodyn-nav bench` (numba kernel: ' + results['numba'] + f"; {results['cpus']} "
             f"CPUs, load average {results['load_average'][0]} when it ended: on a shared "
             'machine the absolute times vary, the ratios within one run less).', '',
             '| grid | neurons | ' + ' | '.join(labels) + ' |',
             '|---|---|' + '---|' * len(labels)]
    for row in results['rows']:
        cells = []
        for label in labels:
            value = row.get(label)
            cells.append('-' if value is None else
                         f'{value:.2f} ms ({row["neurons"] / value / 1000:.0f} M/s)')
        lines.append(f"| {row['grid']} | {row['neurons']:,} | " + ' | '.join(cells) + ' |')
    lines.append('')
    lines.append('(M/s: million neuron updates per second.) Fitted exponent of cost against '
                 'neurons: ' + ', '.join(f'{k} {v:.2f}'
                                         for k, v in results['fit_exponent'].items()) + '. '
                 'Memory bandwidth (a 64 MB numpy copy, read + write): '
                 f"{results['copy_bandwidth_gb_s']:.1f} GB/s.")
    lines.append('')
    lines.append('![cost of one full update against neurons](figures/bench_kernel.png)')
    return '\n'.join(lines) + '\n'


#: Sections of docs/benchmarks.md in their order: name -> title line (others add theirs).
SECTIONS = ('kernel', 'cold start', 'reaction over topics', 'nav2 maps')
_HEADER = ('# Benchmarks\n\nWritten by `neurodyn-nav bench` (sections are rewritten by the '
           'benchmark that measures them; the others are kept).\n')


def write_section(path, name, markdown):
    """Replace (or add) section ``name`` of the markdown file ``path``, keeping the others."""
    path = pathlib.Path(path)
    text = path.read_text() if path.exists() else _HEADER
    start, end = f'<!-- section: {name} -->', f'<!-- end: {name} -->'
    block = f'{start}\n{markdown}{end}\n'
    if start in text and end in text:
        before, rest = text.split(start, 1)
        after = rest.split(end, 1)[1].lstrip('\n')
        text = before + block + ('\n' + after if after else '')
    else:
        text = text.rstrip('\n') + '\n\n' + block
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)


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
        if status.state == PLANNING and field.at_target(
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
DOCS = pathlib.Path(__file__).resolve().parents[2] / 'docs'  # the source tree's docs/


def scale(docs):
    """Run the scale section (cli/bench_scale.py); write it and its figure; return it."""
    import os
    from neurodyn_nav.cli import bench_scale
    load = 'load average {:.2f} / {:.2f} / {:.2f} at the start'.format(*os.getloadavg())
    results = bench_scale.bench_scale()
    results['topics'] = bench_scale.over_topics_scale()
    bench_scale.scale_plot(results, docs / 'figures' / 'bench_scale.png')
    write_section(docs / 'benchmarks.md', 'scale', bench_scale.scale_section(results, load=load))
    print(f'wrote the scale section of {docs / "benchmarks.md"}', flush=True)
    return results


def main(argv=None):
    """Print the benchmark figures."""
    parser = argparse.ArgumentParser(prog='neurodyn-nav bench', description=__doc__)
    parser.add_argument('--json', metavar='OUT.json', help='also write the figures as JSON')
    parser.add_argument('--maps', metavar='DIR', default=None,
                        help='folder with the Nav2 maps (default: the shipped config/maps/nav2)')
    parser.add_argument('--quick', action='store_true', help='skip the Nav2 maps')
    parser.add_argument('--kernels-only', action='store_true',
                        help='only the kernel table (docs/benchmarks.md, bench_kernel.png)')
    parser.add_argument('--scale-only', action='store_true',
                        help='only the scale section (docs/benchmarks.md, bench_scale.png)')
    parser.add_argument('--docs', metavar='DIR', default=str(DOCS),
                        help='folder of benchmarks.md and figures/ (default: the source docs/)')
    args = parser.parse_args(argv)
    out = {'grids': {}, 'scenarios': {}, 'nav2_maps': {}, 'controller_us_per_command': {}}
    docs = pathlib.Path(args.docs)
    if args.scale_only:
        out['scale'] = scale(docs)
        if args.json:
            pathlib.Path(args.json).write_text(json.dumps(out, indent=1))
        return 0
    if not args.kernels_only:  # first in the file: the table of the targets, filled in below
        write_section(docs / 'benchmarks.md', 'headline', '## Headline\n\n(being measured)\n')
    kernels = bench_kernels()
    out['kernels'] = kernels
    kernel_plot(kernels, docs / 'figures' / 'bench_kernel.png')
    write_section(docs / 'benchmarks.md', 'kernel', kernel_section(kernels))
    print(f'wrote {docs / "benchmarks.md"} and {docs / "figures" / "bench_kernel.png"}')
    if args.kernels_only:
        if args.json:
            pathlib.Path(args.json).write_text(json.dumps(out, indent=1))
        return 0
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
    from neurodyn_nav.cli import bench_realtime as realtime  # issue 10: cold start, reaction
    out['cold_start'] = realtime.core_cold_start()
    out['topics'] = realtime.over_topics(cold_starts=6)  # a shared machine: a sturdier median
    write_section(docs / 'benchmarks.md', 'cold start',
                  realtime.cold_start_section(out['cold_start'], out['topics']))
    write_section(docs / 'benchmarks.md', 'reaction over topics',
                  realtime.reaction_section(out['topics']))
    print(f'cold start over topics {out["topics"]["cold_start_s"]} s; reaction median '
          f'{out["topics"]["reaction_median_ms"]} ms, worst {out["topics"]["reaction_worst_ms"]}'
          ' ms', flush=True)
    if not args.quick:
        out['scale'] = scale(docs)
        out['nav2_maps'] = realtime.bench_nav2(names=NAV2_MAPS)
        write_section(docs / 'benchmarks.md', 'nav2 maps', realtime.nav2_section(out['nav2_maps']))
    write_section(docs / 'benchmarks.md', 'headline', realtime.headline_section(out))
    realtime.place_first(docs / 'benchmarks.md', 'headline')
    for kind in ('neural', 'conventional'):
        out['controller_us_per_command'][kind] = round(bench_controller(kind), 1)
        print(f'{kind:>18} controller: {out["controller_us_per_command"][kind]} us per command')
    if args.json:
        pathlib.Path(args.json).write_text(json.dumps(out, indent=1))
    return 0
