"""
``neurodyn-nav bag-report DIR [--plot OUT.png]``: look at a bag without ROS.

Reads the bag with rosbags alone (this module must never import rclpy), prints the per-topic
message counts and rates and the run's outcome (from ``collision``, std_msgs/Bool, and
``planner_status``, diagnostic_msgs/DiagnosticArray, whichever are present), and plots the
trajectory (``odom``) over the map (``map``) with the ``obstacles`` grids as they changed, and
the velocity commands (``cmd_vel``) against time.
"""

import argparse
import dataclasses
import datetime
import pathlib
import sys
from typing import Sequence

from neurodyn_nav.bag import common, compare
from neurodyn_nav.core.world import occupied_cells

_MAX_OBSTACLE_LAYERS = 8  # distinct obstacle grids drawn (evenly sampled, first and last kept)


@dataclasses.dataclass
class _Grid:
    stamp: float
    origin: tuple
    resolution: float
    cells: object  # numpy array (height, width) of int8 occupancy


@dataclasses.dataclass
class _Run:
    """What a bag says about a run; times are seconds since the bag's first message."""

    duration: float = 0.0
    topics: list = dataclasses.field(default_factory=list)  # (topic, type, count, rate)
    odom: list = dataclasses.field(default_factory=list)  # (t, x, y)
    cmd_vel: list = dataclasses.field(default_factory=list)  # (t, v, omega)
    map_grid: _Grid | None = None
    obstacles: list = dataclasses.field(default_factory=list)  # distinct _Grid in time order
    goal: tuple | None = None
    plan: list = dataclasses.field(default_factory=list)  # (x, y) of the last plan
    collision_seen: bool = False
    collided_at: float | None = None
    status_seen: bool = False
    reached_at: float | None = None
    last_status: str = ''

    def outcome(self) -> str:
        """Return the run's outcome in a sentence."""
        if self.collided_at is not None:
            text = f'collided at {self.collided_at:.2f} s'
            if self.reached_at is not None:
                text += f' (the planner reported the goal reached at {self.reached_at:.2f} s)'
            return text
        if self.reached_at is not None:
            tail = ('no collision reported' if self.collision_seen
                    else 'collision topic not recorded')
            return f'reached the goal at {self.reached_at:.2f} s, {tail}'
        if self.status_seen:
            last = self.last_status or 'no status text'
            tail = ', no collision reported' if self.collision_seen else ''
            return f"goal not reached (planner's last status: '{last}'){tail}"
        if self.collision_seen:
            return 'unknown (no planner_status recorded), no collision reported'
        return 'unknown (neither planner_status nor collision recorded)'


def _grid(msg, stamp: float) -> _Grid | None:
    info = msg.info
    if len(msg.data) != info.width * info.height:
        return None
    cells = msg.data.reshape(info.height, info.width)  # row iy, column ix (index ix + iy*w)
    return _Grid(stamp, (info.origin.position.x, info.origin.position.y), info.resolution, cells)


def _same_grid(a: _Grid, b: _Grid) -> bool:
    return (a.origin == b.origin and a.resolution == b.resolution
            and a.cells.shape == b.cells.shape and bool((a.cells == b.cells).all()))


def _basename(topic: str) -> str:
    return topic.rsplit('/', 1)[-1]


def _read_run(reader) -> _Run:
    """Read every message once; decode only the topics the report looks at."""
    store = common.typestore()
    start = reader.start_time
    run = _Run(duration=reader.duration / 1e9)
    stamps = {}

    def decode(connection, data, expected):
        if connection.msgtype not in expected:
            return None
        try:
            return store.deserialize_cdr(data, connection.msgtype)
        except Exception:  # a message that does not match its type: leave it out
            return None

    for connection, stamp, data in common.read_messages(reader):
        stamps.setdefault(connection.id, []).append(stamp)
        t = (stamp - start) / 1e9
        name = _basename(connection.topic)
        if name == 'odom' and (msg := decode(connection, data, ('nav_msgs/msg/Odometry',))):
            position = msg.pose.pose.position
            run.odom.append((t, position.x, position.y))
        elif name == 'cmd_vel' and (msg := decode(connection, data, (
                'geometry_msgs/msg/Twist', 'geometry_msgs/msg/TwistStamped'))):
            twist = getattr(msg, 'twist', msg)
            run.cmd_vel.append((t, twist.linear.x, twist.angular.z))
        elif name in ('map', 'obstacles') and (
                msg := decode(connection, data, ('nav_msgs/msg/OccupancyGrid',))):
            grid = _grid(msg, t)
            if grid is None:
                continue
            if name == 'map':
                run.map_grid = grid
            elif not run.obstacles or not _same_grid(run.obstacles[-1], grid):
                run.obstacles.append(grid)
        elif name == 'goal_pose' and (
                msg := decode(connection, data, ('geometry_msgs/msg/PoseStamped',))):
            run.goal = (msg.pose.position.x, msg.pose.position.y)
        elif name == 'plan' and (msg := decode(connection, data, ('nav_msgs/msg/Path',))):
            run.plan = [(p.pose.position.x, p.pose.position.y) for p in msg.poses]
        elif name == 'collision' and (msg := decode(connection, data, ('std_msgs/msg/Bool',))):
            run.collision_seen = True
            if msg.data and run.collided_at is None:
                run.collided_at = t
        elif name == 'planner_status' and (
                msg := decode(connection, data, ('diagnostic_msgs/msg/DiagnosticArray',))):
            run.status_seen = True
            texts = [status.message.strip() for status in msg.status if status.message.strip()]
            if texts:
                run.last_status = texts[-1]
    for connection in reader.connections:
        times = stamps.get(connection.id, [])
        span = (times[-1] - times[0]) / 1e9 if len(times) > 1 else 0.0
        rate = f'{(len(times) - 1) / span:.2f}' if span > 0 else '-'
        run.topics.append((connection.topic, connection.msgtype, len(times), rate))
    return run


def _summary(path: pathlib.Path, reader, run: _Run) -> str:
    lines = [f'bag: {path}']
    if reader.message_count:
        began = datetime.datetime.fromtimestamp(reader.start_time / 1e9, datetime.timezone.utc)
        lines.append(f'{reader.message_count} messages on {len(run.topics)} topics over '
                     f'{run.duration:.2f} s, from {began:%Y-%m-%d %H:%M:%S} UTC')
    else:
        lines.append(f'no messages ({len(run.topics)} topics)')
    lines.append(common.format_table(run.topics, ('topic', 'type', 'count', 'rate_hz')))
    if run.odom:
        _, x, y = run.odom[-1]
        path_length = sum(((b[1] - a[1]) ** 2 + (b[2] - a[2]) ** 2) ** 0.5
                          for a, b in zip(run.odom, run.odom[1:]))
        lines.append(f'odom: {len(run.odom)} poses, travelled {path_length:.2f} m, '
                     f'last at ({x:.2f}, {y:.2f})')
    lines.append(f'outcome: {run.outcome()}')
    return '\n'.join(lines)


def _draw_grid(axes, grid: _Grid, *, image, **kwargs) -> None:
    height, width = grid.cells.shape
    x0, y0 = grid.origin
    extent = (x0, x0 + width * grid.resolution, y0, y0 + height * grid.resolution)
    axes.imshow(image, origin='lower', extent=extent, interpolation='nearest', **kwargs)


def _plot(run: _Run, out: pathlib.Path) -> None:
    """Write the trajectory-over-map and velocity-commands figure to ``out`` (PNG, Agg)."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch
    import numpy as np

    figure = Figure(figsize=(13, 6), layout='constrained')
    grid_spec = figure.add_gridspec(2, 2, width_ratios=(1.2, 1))
    world = figure.add_subplot(grid_spec[:, 0])
    speed = figure.add_subplot(grid_spec[0, 1])
    turn = figure.add_subplot(grid_spec[1, 1], sharex=speed)
    handles = []
    if run.map_grid is not None:
        cells = run.map_grid.cells.astype(float)
        shade = np.where(cells < 0, 0.75, 1.0 - np.clip(cells, 0, 100) / 100.0)
        _draw_grid(world, run.map_grid, image=shade, cmap='gray', vmin=0.0, vmax=1.0)
    layers = run.obstacles
    if len(layers) > _MAX_OBSTACLE_LAYERS:
        keep = np.linspace(0, len(layers) - 1, _MAX_OBSTACLE_LAYERS).round().astype(int)
        layers = [layers[i] for i in sorted(set(keep))]
    colours = matplotlib.colormaps['autumn'](np.linspace(0.0, 0.85, max(len(layers), 1)))
    for grid, colour in zip(layers, colours):
        occupied = occupied_cells(grid.cells)
        image = np.zeros(occupied.shape + (4,))
        image[occupied] = (*colour[:3], 0.45)
        _draw_grid(world, grid, image=image)
        handles.append(Patch(color=colour, alpha=0.6, label=f'obstacles at {grid.stamp:.1f} s'))
    if run.plan:
        xs, ys = zip(*run.plan)
        handles += world.plot(xs, ys, '--', color='tab:green', lw=1.2, label='last plan')
    if run.odom:
        _, xs, ys = zip(*run.odom)
        handles += world.plot(xs, ys, '-', color='tab:blue', lw=2.0, label='trajectory (odom)')
        handles += world.plot(xs[:1], ys[:1], 'o', color='tab:blue', label='start')
        if run.collided_at is not None:
            t, x, y = min(run.odom, key=lambda pose: abs(pose[0] - run.collided_at))
            handles += world.plot([x], [y], 'X', color='black', ms=12, label='collision')
    if run.goal is not None:
        handles += world.plot(*run.goal, '*', color='tab:red', ms=16, label='goal')
    if run.map_grid is None and not run.odom:
        world.text(0.5, 0.5, 'no map or odom in the bag', ha='center', transform=world.transAxes)
    world.set_aspect('equal')
    world.set_xlabel('x [m]')
    world.set_ylabel('y [m]')
    world.set_title(f'run: {run.outcome()}', fontsize=10)
    if handles:
        world.legend(handles=handles, loc='best', fontsize=8)
    if run.cmd_vel:
        ts, vs, ws = zip(*run.cmd_vel)
        speed.plot(ts, vs, color='tab:blue')
        turn.plot(ts, ws, color='tab:orange')
    else:
        speed.text(0.5, 0.5, 'no cmd_vel in the bag', ha='center', transform=speed.transAxes)
    speed.set_ylabel('linear.x [m/s]')
    speed.set_title('velocity commands (cmd_vel)', fontsize=10)
    turn.set_ylabel('angular.z [rad/s]')
    turn.set_xlabel('time since the first message [s]')
    for axes in (speed, turn):
        axes.grid(True, alpha=0.3)
    figure.savefig(out, dpi=100)


def _parse(argv: Sequence[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog='neurodyn-nav bag-report',
        description='Summarise and plot a rosbag2 bag of a run (rosbags only, no ROS needed).')
    parser.add_argument('bag', type=pathlib.Path, metavar='DIR',
                        help='bag folder (or a single .mcap / .db3 file)')
    parser.add_argument('--plot', type=pathlib.Path, metavar='OUT.png',
                        help='write the trajectory and velocity-command figure here')
    return parser.parse_args(argv)


def _reached_at(path) -> float | None:
    """
    Return when [s since the bag's first message] the run reached its last goal, or None.

    The one rule of the bag tools (:attr:`neurodyn_nav.bag.compare.Run.reached_at`, as the
    scenario driver judges): the planner reports this goal reached, or the robot is within the
    driver's tolerances of it.
    """
    try:
        recorded = compare.read_run(path)
        reached = recorded.reached_at
    except common.BagError:  # a bag of the old parameter names: no verdict
        return None
    return None if reached is None else reached + recorded.started


def main(argv=None) -> int:
    """Print the report of a bag (and write its plot); return the exit code."""
    options = _parse(sys.argv[1:] if argv is None else argv)
    try:
        reader = common.open_bag(options.bag)
        try:
            common.require_messages(reader)
            run = _read_run(reader)
            run.reached_at = _reached_at(options.bag)
            print(_summary(options.bag, reader, run), flush=True)
        finally:
            reader.close()
    except common.BagError as error:
        print(f'bag-report: error: {error}', file=sys.stderr)
        return 1
    if options.plot is not None:
        options.plot.parent.mkdir(parents=True, exist_ok=True)
        _plot(run, options.plot)
        print(f'plot: {options.plot}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
