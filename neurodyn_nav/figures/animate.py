"""
Animated GIFs of closed-loop runs among moving things: the landscape, the car, the boxes, the goal.

Frames are taken from the headless runner (:func:`neurodyn_nav.core.runner.run`'s ``observer``)
every ``every`` seconds of simulated time, and written with matplotlib's Pillow writer.
"""

import math
import pathlib

from neurodyn_nav.core.runner import run, RunOptions
from neurodyn_nav.figures.draw import _extent, matplotlib, plt
import numpy as np


def animate_run(scenario, out_path, *, every: float = 0.5, fps: int = 8,
                tracking: str = 'neural') -> dict:
    """Run ``scenario`` closed loop and write its GIF to ``out_path``; return the run's result."""
    frames = []
    next_frame = [0.0]

    def observe(t, sim, state):
        if t + 1e-9 < next_frame[0]:
            return
        next_frame[0] += every
        activity = sim.field.log_activity().max(axis=0) / math.log(10.0)
        frames.append((t, np.where(np.isfinite(activity), activity, np.nan),
                       sim.world.occupied().copy(), (state.x, state.y, state.yaw),
                       sim.motion.boxes_at(t), sim.planner.goal))

    result = run(scenario, options=RunOptions(tracking=tracking), observer=observe)
    sim = result['_sim']
    geometry = sim.world.geometry
    extent = _extent(geometry)
    trajectory = np.asarray(result['trajectory'])
    finite = np.concatenate([f[1][np.isfinite(f[1])] for f in frames])
    low, high = np.percentile(finite, 2), finite.max()
    width = 8.0
    fig, ax = plt.subplots(figsize=(width, width * geometry.ny / geometry.nx + 0.6))
    image = ax.imshow(frames[0][1], origin='lower', extent=extent, cmap='viridis', vmin=low,
                      vmax=high, interpolation='nearest')
    walls = ax.imshow(np.zeros((geometry.ny, geometry.nx)), origin='lower', extent=extent,
                      cmap='gray_r', vmin=0, vmax=1.2, interpolation='nearest')
    path, = ax.plot([], [], '-', color='magenta', lw=1.2, label='robot')
    car = ax.quiver([0], [0], [1], [0], color='white', angles='xy', scale_units='xy', scale=0.7,
                    width=0.01)
    goal, = ax.plot([], [], '*', color='gold', ms=14, mec='k', label='goal')
    boxes = []
    title = ax.set_title('')
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_aspect('equal')
    ax.legend(loc='upper right', fontsize=7, framealpha=0.7)
    fig.tight_layout()

    def draw(index):
        t, activity, occupied, (x, y, yaw), shown, target = frames[index]
        image.set_data(activity)
        walls.set_data(np.ma.masked_where(~occupied, np.ones(occupied.shape)))
        drawn = trajectory[trajectory[:, 0] <= t + 1e-9]
        path.set_data(drawn[:, 1], drawn[:, 2])
        car.set_offsets([[x, y]])
        car.set_UVC([math.cos(yaw)], [math.sin(yaw)])
        goal.set_data([target[0]], [target[1]])
        for patch in boxes:
            patch.remove()
        boxes.clear()
        for x0, y0, x1, y1 in shown:
            boxes.append(ax.add_patch(matplotlib.patches.Rectangle(
                (x0, y0), x1 - x0, y1 - y0, fill=False, ec='red', lw=2.0)))
        title.set_text(f"{result['scenario']}: t = {t:5.1f} s (log10 activity; inflated "
                       'obstacles grey; boxes red)')
        return [image, walls, path, car, goal, title, *boxes]

    from matplotlib.animation import FuncAnimation, PillowWriter
    animation = FuncAnimation(fig, draw, frames=len(frames), blit=False)
    out_path = pathlib.Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    animation.save(out_path, writer=PillowWriter(fps=fps), dpi=60)
    plt.close(fig)
    result['frames'] = len(frames)
    return result
