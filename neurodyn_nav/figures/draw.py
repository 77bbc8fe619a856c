"""Figures of runs: map, obstacles, activity landscape, path, commands (matplotlib, Agg)."""

import math

import matplotlib

matplotlib.use('Agg')
import matplotlib.patches  # noqa: E402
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


def draw_motion(ax, sim, end):
    """Draw the moving boxes' and the moving goal's tracks up to ``end`` [s], the boxes then."""
    motion = sim.motion
    if not motion.active:
        return
    times = np.linspace(0.0, end, max(2, int(end * 10.0) + 1))
    for i, item in enumerate(motion.boxes):
        track = getattr(item, 'track', None)
        if track is not None:
            xy = np.array([track.at(t) for t in times])
            ax.plot(xy[:, 0], xy[:, 1], ':', color='red', lw=1.0,
                    label='moving boxes (centres)' if i == 0 else None)
        box = item.box_at(end)
        if box is not None:
            ax.add_patch(matplotlib.patches.Rectangle(
                (box[0], box[1]), box[2] - box[0], box[3] - box[1], fill=False, ec='red',
                lw=1.5))
    if motion.moving_goal is not None:
        xy = np.array([motion.moving_goal.at(t)[:2] for t in times])
        ax.plot(xy[:, 0], xy[:, 1], ':', color='gold', lw=1.5, label='moving goal')


def plot_run(result, out_path):
    """
    Write the figure of a run result (from :func:`neurodyn_nav.core.runner.run`).

    The map panel is sized to the map's aspect (no empty bands); in closed loop the steering
    rate and the speed against arc length sit in a column on its right.
    """
    sim = result['_sim']
    has_commands = bool(result.get('commands'))
    g = sim.world.geometry
    aspect = (g.nx * g.resolution) / (g.ny * g.resolution)  # width / height of the map
    height = 7.0  # [in]
    map_width = min(14.0, max(4.0, height * aspect)) + 1.2  # [in] with the colour bar
    side = 5.0 if has_commands else 0.0  # [in]
    fig = plt.figure(figsize=(map_width + side, height + 0.8), layout='constrained')
    if has_commands:
        grid = fig.add_gridspec(2, 2, width_ratios=[map_width, side])
        ax = fig.add_subplot(grid[:, 0])
        ax_u = fig.add_subplot(grid[0, 1])
        ax_v = fig.add_subplot(grid[1, 1], sharex=ax_u)
    else:
        ax = fig.add_subplot(1, 1, 1)
        ax_u = ax_v = None
    draw_world(ax, sim)
    draw_path(ax, result['path'], color='white', label='command poses')
    if result.get('trajectory'):
        traj = np.asarray(result['trajectory'])
        ax.plot(traj[:, 1], traj[:, 2], '-', color='magenta', lw=1.0, label='robot')
    draw_start_goal(ax, result['start'], result['goal'])
    draw_motion(ax, sim, result.get('time_s') or 0.0)
    for event in result.get('events', []):
        ax.plot(event['at'][0], event['at'][1], 'x', color='red', ms=10, mew=2)
    status = 'reached' if result['reached'] else (
        'unreachable' if result['unreachable'] else 'not reached')
    ax.set_title(f"{result['scenario']}: {status}, collided={result['collided']}, "
                 f"path {result['path_length']:.1f} m, {result['steps']} steps, "
                 f"{result['planner']['iterations']} updates", fontsize=10)
    ax.legend(loc='best', fontsize=8, framealpha=0.7)
    if ax_u is not None:
        commands = np.asarray(result['commands'])
        ax_u.plot(commands[:, 0], commands[:, 2], lw=1.0)
        ax_u.set_ylabel('u2 [rad/s]')
        ax_u.set_title(f"steering rate u2 ({result['tracking']} controller)", fontsize=10)
        ax_u.grid(True, alpha=0.3)
        ax_v.plot(commands[:, 0], commands[:, 1], lw=1.0, color='tab:green')
        ax_v.set_xlabel('s [m] (arc length driven)')
        ax_v.set_ylabel('u1 [m/s] (< 0: reverse)')
        ax_v.set_title('speed', fontsize=10)
        ax_v.grid(True, alpha=0.3)
    fig.savefig(out_path, dpi=110)
    plt.close(fig)
