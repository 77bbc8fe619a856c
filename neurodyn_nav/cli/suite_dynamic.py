"""
``neurodyn-nav suite --dynamic``: the closed loop among moving things on seeded worlds.

The worlds are :mod:`neurodyn_nav.core.dynamic_worlds` (patrols, crossings in doorways, periodic
doors, walking targets, mixtures); each runs with both controllers. Printed: a row per world
and run, then the table; ``--doc FILE.md`` writes it between the markers of the file,
``--plot OUT.png`` draws the worst neural run (with the boxes' and the goal's tracks).
"""

import argparse
import json
import math
import pathlib
import statistics
import sys
import tempfile
import time

from neurodyn_nav.cli.suite import each_result, write_section
from neurodyn_nav.core.dynamic_worlds import evaluate, generate_dynamic, KINDS

BEGIN, END = '<!-- dynamic-suite:begin -->', '<!-- dynamic-suite:end -->'
DEFAULT_WORLDS = 60


def _job(args):
    seed, trackings = args
    folder = pathlib.Path(tempfile.mkdtemp(prefix=f'dynamic{seed}-'))
    world = generate_dynamic(seed, folder)
    rows = []
    for tracking in trackings:
        row = evaluate(world, tracking)
        row.pop('_result')
        rows.append(row)
    return rows


def run_suite(seeds, trackings, *, workers=2, progress=None):
    """Return the rows of every seed and controller (``workers`` processes, 1 or 2)."""
    jobs = [(int(seed), tuple(trackings)) for seed in seeds]
    rows = []
    for world_rows in each_result(_job, jobs, workers):
        rows.extend(world_rows)
        if progress:
            for row in world_rows:
                progress(row, len({r['seed'] for r in rows}), len(jobs))
    return sorted(rows, key=lambda r: (r['seed'], r['tracking']))


def _line(row) -> str:
    text = 'reached' if row['reached'] else 'NOT reached'
    if row['collided']:
        text += ', struck by a moving box' if row['struck'] else ', DROVE INTO an obstacle'
    if row['catch_ratio'] is not None:
        text += f", caught at {row['catch_ratio']:.2f} x the bound"
    return (f"seed {row['seed']} {row['kind']} ({row['base']}), {row['tracking']}: {text}; "
            f"{row['time_s']:.1f} s, {row['path_length']:.1f} m")


def table(rows, trackings) -> str:
    """Return the markdown table: per kind and controller, and all."""
    lines = ['| kind | controller | worlds | reached or caught | driven into an obstacle | '
             'struck by a moving box | smallest clearance to a moving box [m] | '
             'catch time / bound (median, max) | driven [m] (median) |',
             '|---|---|---|---|---|---|---|---|---|']
    for kind in KINDS + ('all',):
        for tracking in trackings:
            group = [r for r in rows if r['tracking'] == tracking and kind in ('all', r['kind'])]
            if not group:
                continue
            clear = [r['moving_clearance'] for r in group if r['moving_clearance'] is not None
                     and math.isfinite(r['moving_clearance'])]
            ratios = [r['catch_ratio'] for r in group if r['catch_ratio'] is not None]
            cells = [kind, tracking, str(len(group)), str(sum(r['reached'] for r in group)),
                     str(sum(r['driven_into'] for r in group)),
                     str(sum(r['struck'] for r in group)),
                     f'{min(clear):.2f}' if clear else '-',
                     f'{statistics.median(ratios):.2f}, {max(ratios):.2f}' if ratios else '-',
                     f"{statistics.median(r['path_length'] for r in group):.1f}"]
            lines.append('| ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines)


def worst(rows):
    """Return the worst neural row: driven in, struck, not reached, then the slowest catch."""
    neural = [r for r in rows if r['tracking'] == 'neural'] or rows
    return max(neural, key=lambda r: (r['driven_into'], r['struck'], not r['reached'],
                                      r['catch_ratio'] or 0.0, r['time_s']), default=None)


def main(argv=None) -> int:
    """Run the dynamic suite; exit 0 (2 on bad input)."""
    parser = argparse.ArgumentParser(prog='neurodyn-nav suite --dynamic', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--worlds', type=int, default=DEFAULT_WORLDS,
                        help=f'seeds 0 .. N-1 (default {DEFAULT_WORLDS})')
    parser.add_argument('--tracking', default='neural,conventional')
    parser.add_argument('--workers', type=int, default=2, help='processes, 1 or 2')
    parser.add_argument('--doc', metavar='FILE.md')
    parser.add_argument('--plot', metavar='OUT.png', help='draw the worst neural run')
    parser.add_argument('--json', metavar='OUT.json')
    args = parser.parse_args(argv)
    trackings = tuple(t.strip() for t in args.tracking.split(',') if t.strip())
    if args.worlds < 1 or args.workers not in (1, 2) or not trackings or any(
            t not in ('neural', 'conventional') for t in trackings):
        print('neurodyn-nav suite: error: --worlds >= 1, --workers 1 or 2, --tracking neural '
              'and/or conventional', file=sys.stderr)
        return 2
    began = time.perf_counter()
    rows = run_suite(range(args.worlds), trackings, workers=args.workers,
                     progress=lambda row, done, total: print(f'[{done}/{total}] {_line(row)}',
                                                             flush=True))
    wall = time.perf_counter() - began
    text = table(rows, trackings)
    print(f'\n{text}\n\n{args.worlds} worlds in {wall:.0f} s')
    if args.json:
        pathlib.Path(args.json).write_text(json.dumps(rows, indent=1))
    bad = worst(rows)
    plot_name = None
    if args.plot and bad is not None:
        from neurodyn_nav.figures.draw import plot_run
        world = generate_dynamic(bad['seed'], pathlib.Path(tempfile.mkdtemp()))
        result = evaluate(world, 'neural')['_result']
        plot_run(result, args.plot)
        plot_name = pathlib.Path(args.plot).name
        print(f'worst world: {_line(bad)}; drawn in {args.plot}')
    if args.doc:
        command = 'neurodyn-nav suite --dynamic' + (
            '' if args.worlds == DEFAULT_WORLDS else f' --worlds {args.worlds}')
        failed = [_line(r) for r in rows if r['collided'] or not r['reached']]
        body = [f'`{command}` ({args.worlds} worlds, controllers {", ".join(trackings)}, '
                f'{wall:.0f} s on 2 cores): the kinds of `neurodyn_nav/core/dynamic_worlds.py`, '
                'each on a generated world of 40-60 cells (rooms, maze, clutter). *Driven into*: '
                'a collision the car drove into; *struck*: a moving box or door came onto the '
                'car (its pose before its last step was inside it too). The catch bound: the '
                'initial distance over the speed difference, in open space.', '', text, '']
        if plot_name:
            body += [f'The worst neural run: {_line(bad)}.', '',
                     f'![worst dynamic world](figures/{plot_name})', '']
        if failed:
            body += ['Runs not reached or with a collision:', ''] + [f'- {f}' for f in failed]
        write_section(args.doc, '\n'.join(body), begin=BEGIN, end=END, title='Dynamic worlds')
    return 0
