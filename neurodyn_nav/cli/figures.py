"""
``neurodyn-nav figures --out DIR``: the paper's figures, reproduced with this package.

- ``fig3_study41.png``: study 4.1, A the path with no obstacles, B the real-time path with the
  V-shaped obstacles placed in front of the robot (lattice motions, ``--tracking none``);
- ``fig4_tracking.png`` (and ``fig4_tracking_unconstrained.png``): study 4.2, both controllers;
- ``fig5_house.png``: study 4.3 in closed loop with the neural controller, A Door L open, B Door
  L closed, C the steering command ``u2`` of case A in its initial phase;
- ``moving_box.gif`` and ``moving_target.gif``: the closed loop among moving boxes and after a
  walking goal (docs/scenarios.md, "Moving things"), a frame every 0.5 s of simulated time.
"""

import argparse
import pathlib
import sys

from neurodyn_nav.core.config import share_path
from neurodyn_nav.core.field import FieldParams
from neurodyn_nav.core.runner import run, RunOptions
from neurodyn_nav.core.scenario import load_scenario
from neurodyn_nav.figures import fig4 as tracking_figure
from neurodyn_nav.figures.animate import animate_run
from neurodyn_nav.figures.draw import draw_path, draw_start_goal, draw_world, plt
import numpy as np

#: The study figures use the paper's field: symmetric (no reverse penalty), no corner rule.
PAPER_FIELD = FieldParams(reverse_penalty=1.0, corner_safe=False)


def _panel(ax, result, label):
    draw_world(ax, result['_sim'])
    draw_path(ax, result['path'], color='white', label='planned (command poses)')
    if result.get('trajectory'):
        traj = np.asarray(result['trajectory'])
        ax.plot(traj[:, 1], traj[:, 2], '-', color='magenta', lw=1.2, label='robot')
    draw_start_goal(ax, result['start'], result['goal'])
    ax.set_title(f"{label}: path {result['path_length']:.1f} m, "
                 f"{'reached' if result['reached'] else 'NOT reached'}, "
                 f"{'collision' if result['collided'] else 'no collision'}", fontsize=10)
    ax.legend(loc='lower right', fontsize=7, framealpha=0.7)


def fig3(out):
    """Write study 4.1 (Fig. 3); return the two results."""
    free = run(load_scenario(share_path('config/scenarios/study41_free.yaml')),
               field_params=PAPER_FIELD)
    v = run(load_scenario(share_path('config/scenarios/study41_v.yaml')), field_params=PAPER_FIELD)
    fig, axes = plt.subplots(1, 2, figsize=(16, 5.5))
    _panel(axes[0], free, 'A: no obstacles')
    _panel(axes[1], v, 'B: V-shaped obstacles placed suddenly (x: robot there)')
    for event in v['events']:
        axes[1].plot(*event['at'], 'x', color='red', ms=12, mew=3)
    fig.suptitle('Study 4.1: 50 x 30 x 24 neurons, A = 10, mu = 1, r0 = 2, E = 100')
    fig.tight_layout()
    fig.savefig(out / 'fig3_study41.png', dpi=100)
    plt.close(fig)
    return free, v


def fig5(out):
    """Write study 4.3 (Fig. 5) in closed loop with the neural controller; return the results."""
    options = RunOptions(tracking='neural')
    opened = run(load_scenario(share_path('config/scenarios/house_door_open.yaml')),
                 field_params=PAPER_FIELD, options=options)
    closed = run(load_scenario(share_path('config/scenarios/house_door_closed.yaml')),
                 field_params=PAPER_FIELD, options=options)
    fig = plt.figure(figsize=(16, 11))
    grid = fig.add_gridspec(2, 2, height_ratios=[3, 1.2])
    _panel(fig.add_subplot(grid[0, 0]), opened, 'A: Door L open')
    _panel(fig.add_subplot(grid[0, 1]), closed, 'B: Door L closed')
    ax = fig.add_subplot(grid[1, :])
    commands = np.asarray(opened['commands'])
    first = commands[commands[:, 0] <= 25.0]
    ax.plot(first[:, 0], first[:, 2], lw=1.2)
    ax.set_xlabel('distance travelled s [m]')
    ax.set_ylabel('u2 [rad/s]')
    ax.set_title('C: steering command u2 of case A, initial phase (neural controller)')
    ax.grid(True, alpha=0.3)
    fig.suptitle('Study 4.3: 90 x 90 x 24 neurons, closed loop (planner + neural controller + '
                 'car)')
    fig.tight_layout()
    fig.savefig(out / 'fig5_house.png', dpi=100)
    plt.close(fig)
    return opened, closed


def main(argv=None):
    """Write every figure into ``--out`` and print what was written."""
    parser = argparse.ArgumentParser(prog='neurodyn-nav figures', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--out', default='docs/figures', help='output folder')
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    free, v = fig3(out)
    print(f"fig3_study41.png: free path {free['path_length']:.2f} m, V path "
          f"{v['path_length']:.2f} m")
    tracking_figure.main(['--out', str(out)])
    opened, closed = fig5(out)
    print(f"fig5_house.png: door open {opened['path_length']:.2f} m, door closed "
          f"{closed['path_length']:.2f} m (closed loop, neural)")
    for name in ('moving_box', 'moving_target'):
        result = animate_run(load_scenario(share_path(f'config/scenarios/{name}.yaml')),
                             out / f'{name}.gif')
        print(f"{name}.gif: {result['frames']} frames, {result['time_s']:.1f} s, "
              f"{'reached' if result['reached'] else 'not reached'}")
    return 0
