"""
Study 4.2 as a figure like the paper's Fig. 4, and its numbers.

``python -m neurodyn_nav.figures.fig4 --out DIR`` writes ``DIR/fig4_tracking.png`` (the
project's car) and ``DIR/fig4_tracking_unconstrained.png`` (steering limits that do not bind, as
in the paper) and prints the tracking and smoothness figures of both controllers, the readings of
the paper compared, and the off-path convergence. Panels: A the planned and the actual paths,
B the neural controller's ``u2`` against the distance travelled, C the conventional one's.
"""

import argparse
import math
import os
import sys

from neurodyn_nav.core.robot import CarParams
from neurodyn_nav.core.tracking import TrackingParams
from neurodyn_nav.figures.study42 import (
    off_path_run, reading_comparison, run_study, STUDY_DT, unconstrained_car)
import numpy as np

_CARS = {'project': ('fig4_tracking.png', CarParams),
         'unconstrained': ('fig4_tracking_unconstrained.png', unconstrained_car)}


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='neurodyn-nav figures tracking',
        description="Study 4.2 (the paper's Fig. 4): both tracking controllers on a "
                    'discretised path from (2, 2) to (25, 25).')
    parser.add_argument('--out', required=True, help='output directory (created if missing)')
    parser.add_argument('--dt', type=float, default=STUDY_DT,
                        help=f'closed-loop step [s] (default {STUDY_DT})')
    parser.add_argument('--car', choices=('project', 'unconstrained', 'both'), default='both',
                        help='which car to draw (default both)')
    return parser


def _travelled(series: dict) -> np.ndarray:
    """Distance travelled [m] at each sample (the projection s stands still at outer corners)."""
    return np.concatenate([[0.0], np.cumsum(np.abs(series['u1'][:-1]) * np.diff(series['t']))])


def draw(study: dict, path: str, *, title: str) -> None:
    """Write the three-panel figure of one :func:`run_study` result to ``path`` (PNG)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    poses = study['poses']
    fig = plt.figure(figsize=(12.0, 6.0))
    grid = fig.add_gridspec(2, 2, width_ratios=(1.0, 1.3))
    ax_a = fig.add_subplot(grid[:, 0])
    ax_a.plot(poses[:, 0], poses[:, 1], 'k.-', lw=1.0, ms=4, label='planned (command poses)')
    styles = {'neural': ('tab:blue', '-'), 'conventional': ('tab:red', '--')}
    for kind, (color, style) in styles.items():
        series = study[kind]['series']
        ax_a.plot(series['x'], series['y'], color=color, ls=style, lw=1.4, label=f'{kind}')
    ax_a.set_aspect('equal')
    ax_a.set_xlabel('x [m]')
    ax_a.set_ylabel('y [m]')
    ax_a.set_title('A: planned and actual paths')
    ax_a.legend(loc='upper left', fontsize=8)
    ax_a.grid(True, alpha=0.3)
    for row, kind in enumerate(('neural', 'conventional')):
        ax = fig.add_subplot(grid[row, 1])
        series = study[kind]['series']
        metrics = study[kind]['metrics']
        dist = _travelled(series)
        color = styles[kind][0]
        ax.plot(dist, series['u2_raw'], color=color, lw=1.2, label='generated u2, eqn (8)')
        ax.plot(dist, series['u2'], color='0.4', lw=0.8, ls=':', label='applied (car limits)')
        letter = 'B' if kind == 'neural' else 'C'
        ax.set_title(f'{letter}: {kind} controller: max |du2/ds| = '
                     f"{metrics['max_du2_ds']:.0f} rad/(s m), TV = {metrics['tv_u2']:.0f} rad/s",
                     fontsize=9)
        ax.set_ylabel('u2 [rad/s]')
        ax.grid(True, alpha=0.3)
        ax.legend(loc='upper right', fontsize=7)
        if row == 1:
            ax.set_xlabel('distance travelled s [m]')
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _print_study(label: str, study: dict) -> None:
    print(f'study 4.2, {label} car, dt = {study["dt"]} s:')
    for kind in ('neural', 'conventional'):
        m = study[kind]['metrics']
        print(f'  {kind:<12} max|e1| {m["max_lateral_error"]:.3f} m  RMS e1 '
              f'{m["rms_lateral_error"]:.3f} m  TV(u2) {m["tv_u2"]:.1f} rad/s  '
              f'max|du2/ds| {m["max_du2_ds"]:.1f} rad/(s m)  [applied: TV '
              f'{m["tv_u2_applied"]:.1f}, max|du2/ds| {m["max_du2_ds_applied"]:.1f}]  '
              f'done {m["done"]}')
    print(f'  conventional / neural max|du2/ds| = {study["ratio_max_du2_ds"]:.1f}; '
          f'neural / conventional RMS e1 = {study["ratio_rms_lateral_error"]:.3f}')


def _print_readings(label: str, readings: dict) -> None:
    print(f'readings of the neural controller, {label} car:')
    for name, row in readings.items():
        m = row['study']
        print(f'  {name:<14} 4.2: max|e1| {m["max_lateral_error"]:.3f} m, RMS '
              f'{m["rms_lateral_error"]:.3f} m, max|du2/ds| {m["max_du2_ds"]:.1f}, '
              f'done {m["done"]};  0.5 m offset: settles after {row["offset_settle_s"]:.2f} m, '
              f'max|e1| {row["offset_max_error"]:.3f} m')


def main(argv=None) -> int:
    """Write the figure(s), print the numbers; return 0."""
    args = _parser().parse_args(sys.argv[1:] if argv is None else argv)
    if not args.dt > 0.0:
        print('error: --dt must be positive', file=sys.stderr)
        return 2
    os.makedirs(args.out, exist_ok=True)
    names = ('project', 'unconstrained') if args.car == 'both' else (args.car,)
    for name in names:
        filename, make_car = _CARS[name]
        car = make_car()
        study = run_study(car=car, dt=args.dt)
        path = os.path.join(args.out, filename)
        draw(study, path, title=f'Study 4.2, {name} car (phi_max = {math.degrees(car.phi_max):.1f}'
                                f' deg), paper parameters, dt = {args.dt} s')
        _print_study(name, study)
        _print_readings(name, reading_comparison(car, dt=args.dt))
        print(f'  wrote {path}')
    print('off-path start, 2 m to the side, 45 deg heading error, project car:')
    for kind in ('neural', 'conventional'):
        for offset, heading in ((2.0, math.pi / 4), (2.0, -math.pi / 4)):
            run = off_path_run(TrackingParams(kind=kind), CarParams(), offset=offset,
                               heading_error=heading, dt=args.dt)
            way = 'away from' if heading > 0 else 'towards'
            print(f'  {kind:<12} heading {way:<9} the path: max|e1| '
                  f'{np.max(np.abs(run["lateral_error"])):.2f} m, |e1| < 5 cm after '
                  f'{run["settle_s"]:.1f} m, final |e1| {abs(run["lateral_error"][-1]):.1e} m')
    return 0


if __name__ == '__main__':
    sys.exit(main())
