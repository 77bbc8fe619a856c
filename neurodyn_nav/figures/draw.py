"""Figures of runs: map, obstacles, activity landscape, path, commands (matplotlib, Agg)."""

import math

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def _extent(geometry):
    return (geometry.origin_x, geometry.origin_x + geometry.nx * geometry.resolution,
            geometry.origin_y, geometry.origin_y + geometry.ny * geometry.resolution)


def draw_world(ax, sim, *, activity=True):
    """Draw the activity landscape (log10, max over headings), static and added obstacles."""
    geometry = sim.world.geometry
    extent = _extent(geometry)
    if activity:
        log10 = sim.field.log_activity().max(axis=0) / math.log(10.0)
        finite = np.isfinite(log10)
        if finite.any():
            shown = np.where(finite, log10, np.nan)
            image = ax.imshow(shown, origin='lower', extent=extent, cmap='viridis',
                              interpolation='nearest')
            plt.colorbar(image, ax=ax, fraction=0.046, pad=0.02,
                         label='log10 activity (max over headings)')
    static = np.ma.masked_where(~sim.world.static_mask, np.ones(sim.world.static_mask.shape))
    ax.imshow(static, origin='lower', extent=extent, cmap='gray_r', vmin=0, vmax=1.2,
              interpolation='nearest')
    added = sim.world.added_mask
    if added.any():
        ax.imshow(np.ma.masked_where(~added, np.ones(added.shape)), origin='lower',
                  extent=extent, cmap='autumn', vmin=0, vmax=1, interpolation='nearest')
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_aspect('equal')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')


def draw_path(ax, poses, *, color='white', label='path', arrows=True, lw=1.5):
    """Draw a pose sequence [[x, y, yaw], ...] with heading arrows."""
    poses = np.asarray(poses, dtype=float)
    if poses.size == 0:
        return
    ax.plot(poses[:, 0], poses[:, 1], '-', color=color, lw=lw, label=label)
    if arrows and poses.shape[1] >= 3:
        every = max(1, len(poses) // 40)
        sub = poses[::every]
        ax.quiver(sub[:, 0], sub[:, 1], np.cos(sub[:, 2]), np.sin(sub[:, 2]), color=color,
                  angles='xy', scale_units='xy', scale=1.0, width=0.004, headwidth=3)


def draw_start_goal(ax, start, goal):
    """Mark the start and the goal."""
    ax.plot(start[0], start[1], 'o', color='lime', ms=9, mec='k', label='start')
    ax.plot(goal[0], goal[1], '*', color='gold', ms=14, mec='k', label='goal')


def plot_run(result, out_path):
    """Write the figure of a run result (from :func:`neurodyn_nav.core.runner.run`)."""
    sim = result['_sim']
    has_commands = bool(result.get('commands'))
    fig = plt.figure(figsize=(11, 8.5 if has_commands else 7))
    if has_commands:
        grid = fig.add_gridspec(2, 1, height_ratios=[3, 1])
        ax = fig.add_subplot(grid[0])
        ax_u = fig.add_subplot(grid[1])
    else:
        ax = fig.add_subplot(1, 1, 1)
        ax_u = None
    draw_world(ax, sim)
    draw_path(ax, result['path'], color='white', label='command poses')
    if result.get('trajectory'):
        traj = np.asarray(result['trajectory'])
        ax.plot(traj[:, 1], traj[:, 2], '-', color='magenta', lw=1.0, label='robot')
    draw_start_goal(ax, result['start'], result['goal'])
    for event in result.get('events', []):
        ax.plot(event['at'][0], event['at'][1], 'x', color='red', ms=10, mew=2)
    status = 'reached' if result['reached'] else (
        'unreachable' if result['unreachable'] else 'not reached')
    ax.set_title(f"{result['scenario']}: {status}, collided={result['collided']}, "
                 f"path {result['path_length']:.1f} m, {result['steps']} steps, "
                 f"{result['planner']['iterations']} updates")
    ax.legend(loc='upper left', fontsize=8, framealpha=0.7)
    if ax_u is not None:
        commands = np.asarray(result['commands'])
        ax_u.plot(commands[:, 0], commands[:, 2], lw=1.0)
        ax_u.set_xlabel('s [m]')
        ax_u.set_ylabel('u2 [rad/s]')
        ax_u.set_title(f"steering rate u2 against arc length ({result['tracking']} controller)")
        ax_u.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(out_path, dpi=110)
    plt.close(fig)
