"""
A run as its bag tells it, and the comparison of two runs (``neurodyn-nav reproduce``).

Reads a bag with rosbags alone (this module must never import rclpy): the inputs (map,
obstacles, goals, initial poses), the robot's odometry, the planner's ``reached`` statuses, the
simulator's collision flag and the run's parameters (metadata ``custom_data``, written by the
launcher). A run starts at its first goal: its trajectory, path length and outcome count from
there. Two runs are compared by their outcome, final pose, path length and the largest distance
between their trajectories (:func:`trajectory_distance`).
"""

import dataclasses
import json
import math
import pathlib

from neurodyn_nav.bag import common
from neurodyn_nav.core.config import packaged_params
from neurodyn_nav.core.planner import REACHED, within_goal
from neurodyn_nav.core.quaternion import yaw_from_quaternion
import numpy as np
import yaml

#: The driver's parameters renamed by issue 13 (a bag recorded before is refused, naming them).
_RENAMED = {'goal_tolerance': 'xy_goal_tolerance', 'goal_yaw_tolerance': 'yaw_goal_tolerance'}
_SAME_GOAL = 1e-3  # [m] a planner status is about a goal this close to it


def _pose(pose, *, any_yaw=None) -> tuple:
    """Return (x, y, yaw) of a Pose; the all-zero quaternion gives ``any_yaw``."""
    q = pose.orientation
    yaw = yaw_from_quaternion(q.x, q.y, q.z, q.w)
    return (pose.position.x, pose.position.y, any_yaw if yaw is None else yaw)


@dataclasses.dataclass
class Run:
    """What a bag says about a run; times [s] are since the bag's first message."""

    bag: pathlib.Path
    duration: float = 0.0  # [s]
    inputs: dict = dataclasses.field(default_factory=dict)  # input topic -> messages
    first_input: float | None = None  # [s] time of the first input message
    goals: list = dataclasses.field(default_factory=list)  # (t, x, y, yaw or None)
    initial_poses: list = dataclasses.field(default_factory=list)  # (t, x, y, yaw)
    odom: list = dataclasses.field(default_factory=list)  # (t, x, y, yaw)
    reached_reports: list = dataclasses.field(default_factory=list)  # (t, goal x, goal y)
    collided_at: float | None = None
    parameters: dict | None = None  # {node: {name: value}} of the run, if recorded

    @property
    def goal(self):
        """Return the last goal as (x, y, yaw), yaw None if it has none; None without goals."""
        return self.goals[-1][1:] if self.goals else None

    @property
    def started(self) -> float:
        """Return the time [s] the run started: its first goal (else the bag's start)."""
        return self.goals[0][0] if self.goals else 0.0

    def trajectory(self) -> np.ndarray:
        """Return the robot's (x, y) [m] from the first goal on, shape (N, 2)."""
        points = [(x, y) for t, x, y, _ in self.odom if t >= self.started]
        return np.asarray(points, dtype=float).reshape(-1, 2)

    @property
    def path_length(self) -> float:
        """Return the distance [m] travelled from the first goal on."""
        return self.travelled(math.inf)

    def travelled(self, t: float) -> float:
        """Return the distance [m] the robot had travelled from the first goal until ``t`` [s]."""
        points = [(x, y) for time, x, y, _ in self.odom if self.started <= time <= t]
        return float(np.hypot(*np.diff(np.asarray(points).reshape(-1, 2), axis=0).T).sum())

    @property
    def reverse_share(self) -> float:
        """
        Return the share of the distance travelled from the first goal on that went backwards.

        A step between two odometry poses counts as backwards when it points against the
        robot's heading (its projection on the heading at its start is negative). 0 with no
        travel.
        """
        poses = np.asarray([(x, y, yaw) for t, x, y, yaw in self.odom if t >= self.started],
                           dtype=float).reshape(-1, 3)
        step = np.diff(poses[:, :2], axis=0)
        length = np.hypot(step[:, 0], step[:, 1])
        along = step[:, 0] * np.cos(poses[:-1, 2]) + step[:, 1] * np.sin(poses[:-1, 2])
        total = float(length.sum())
        return float(length[along < 0.0].sum()) / total if total > 0.0 else 0.0

    @property
    def final_pose(self):
        """Return the robot's last (x, y, yaw), or None."""
        return self.odom[-1][1:] if self.odom else None

    def tolerances(self) -> tuple:
        """Return the goal tolerances [m], [rad] of the run's driver (recorded, else defaults)."""
        driver = (self.parameters or {}).get('scenario_driver', {})
        for old, new in _RENAMED.items():
            if old in driver and new not in driver:  # a bag of the old names: say so
                raise common.BagError(f'the recorded scenario_driver has {old!r}, renamed '
                                      f'{new!r} (issue 13): record the bag again')
        defaults = packaged_params().run_options  # the planner's, the driver's and the runner's
        return (float(driver.get('xy_goal_tolerance', defaults.xy_goal_tolerance)),
                float(driver.get('yaw_goal_tolerance', defaults.yaw_goal_tolerance)))

    def at_goal(self, pose) -> bool:
        """Return True if ``pose`` (x, y, yaw) is within the driver's tolerances of the goal."""
        goal = self.goal
        if goal is None or pose is None:
            return False
        distance, angle = self.tolerances()
        return within_goal(*pose[:3], goal, distance, angle)  # the driver's and planner's rule

    @property
    def reached_at(self):
        """
        Return when [s since the first goal] the run reached its last goal, or None.

        As the scenario driver judges: the planner reports this goal reached, or the robot is
        within the driver's tolerances of it, whichever comes first after the goal was sent.
        """
        if not self.goals:
            return None
        sent, gx, gy, _ = self.goals[-1]
        times = [t for t, x, y in self.reached_reports
                 if t >= sent and same_goal((x, y), (gx, gy))]
        times += [next((t for t, *pose in self.odom if t >= sent and self.at_goal(pose)),
                       math.inf)]
        first = min(times)
        return None if math.isinf(first) else first - self.started

    @property
    def collided(self) -> bool:
        """Return True if the simulator reported a collision during the run."""
        return self.collided_at is not None and self.collided_at >= self.started

    def summary(self) -> dict:
        """Return the run's outcome and measures as a JSON-ready dict."""
        pose, goal = self.final_pose, self.goal
        return {
            'bag': str(self.bag), 'reached': self.reached_at is not None,
            'reached_after_s': None if self.reached_at is None else round(self.reached_at, 3),
            'collided': self.collided,
            'final_pose': None if pose is None else [round(v, 3) for v in pose],
            'goal': None if goal is None else list(goal),
            'goal_distance': None if pose is None or goal is None else round(
                math.hypot(pose[0] - goal[0], pose[1] - goal[1]), 3),
            'path_length': round(self.path_length, 3),
            'reverse_share': round(self.reverse_share, 4),
            'inputs': dict(self.inputs),
        }


def planner_goals(msg) -> list:
    """
    Return ``[((x, y), state), ...]`` of a planner status (diagnostic_msgs/DiagnosticArray).

    One pair per status that names its goal (the planner's ``goal`` value, ``x y yaw``); works
    on rosbags and rclpy messages alike.
    """
    goals = []
    for status in msg.status:
        values = {item.key: item.value for item in status.values}
        try:
            x, y = (float(v) for v in values.get('goal', '').split()[:2])
        except ValueError:
            continue
        goals.append(((x, y), status.message))
    return goals


def same_goal(a, b) -> bool:
    """Return True if goals ``a`` and ``b`` ((x, y, ...) [m]) are the same place."""
    return math.hypot(a[0] - b[0], a[1] - b[1]) <= _SAME_GOAL


def _custom_data(path: pathlib.Path) -> dict:
    metadata = path / 'metadata.yaml' if path.is_dir() else path.parent / 'metadata.yaml'
    try:
        info = yaml.safe_load(metadata.read_text())['rosbag2_bagfile_information']
        return dict(info.get('custom_data') or {})
    except (OSError, KeyError, TypeError, yaml.YAMLError):
        return {}


def read_run(path) -> Run:
    """
    Read the run recorded in the bag at ``path``.

    :raises common.BagError: if the bag is missing, corrupt or empty, or its recorded
        parameters are not valid JSON.
    """
    path = pathlib.Path(path)
    reader = common.open_bag(path)
    try:
        common.require_messages(reader)
        run = Run(bag=path, duration=reader.duration / 1e9)
        store = common.typestore()
        start = reader.start_time
        for connection, stamp, data in common.read_messages(reader):
            name = connection.topic.rsplit('/', 1)[-1]
            expected = common.KNOWN_TOPICS.get(name, (None,))[0]
            if connection.msgtype != expected:
                continue
            t = (stamp - start) / 1e9
            if name in common.INPUT_TOPICS:
                run.inputs[name] = run.inputs.get(name, 0) + 1
                run.first_input = t if run.first_input is None else run.first_input
            if name not in ('goal_pose', 'initialpose', 'odom', 'planner_status', 'collision'):
                continue
            try:
                msg = store.deserialize_cdr(data, connection.msgtype)
            except Exception:  # a message that does not match its type: leave it out
                continue
            if name in ('goal_pose', 'initialpose', 'odom'):
                try:  # the all-zero quaternion: a goal of any heading, else yaw 0
                    pose = _pose(msg.pose) if name == 'goal_pose' else \
                        _pose(msg.pose.pose, any_yaw=0.0)
                except ValueError:  # a non-finite orientation: left out, as the nodes refuse it
                    continue
                {'goal_pose': run.goals, 'initialpose': run.initial_poses,
                 'odom': run.odom}[name].append((t, *pose))
            elif name == 'collision':
                if msg.data and run.collided_at is None:
                    run.collided_at = t
            else:
                run.reached_reports += [(t, *goal) for goal, state in planner_goals(msg)
                                        if state == REACHED]
    finally:
        reader.close()
    text = _custom_data(path).get(common.PARAMETERS_KEY)
    if text:
        try:
            run.parameters = json.loads(text)
        except ValueError as error:
            raise common.BagError(f'{path}: the recorded parameters are not JSON ({error})')
    return run


def path_deviation(points, polyline) -> float:
    """Return the largest distance [m] of a point of ``points`` (N, 2) to ``polyline`` (M, 2)."""
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    line = np.asarray(polyline, dtype=float).reshape(-1, 2)
    if len(line) == 1:
        line = np.vstack([line, line])
    a, d = line[:-1], np.diff(line, axis=0)
    length2 = np.maximum((d ** 2).sum(axis=1), 1e-18)
    worst = 0.0
    for chunk in np.array_split(points, max(1, len(points) // 256)):
        t = np.clip(((chunk[:, None, :] - a) * d).sum(axis=2) / length2, 0.0, 1.0)
        foot = a + t[..., None] * d
        nearest = np.sqrt(((foot - chunk[:, None, :]) ** 2).sum(axis=2)).min(axis=1)
        worst = max(worst, float(nearest.max(initial=0.0)))
    return worst


def trajectory_distance(a, b) -> float:
    """
    Return the largest distance [m] between two trajectories (N, 2) and (M, 2).

    The Hausdorff distance of the two polylines, measured from their points: the farthest any
    point of one lies from the other polyline, both ways. Infinite if either is empty.
    """
    if len(a) == 0 or len(b) == 0:
        return math.inf
    return max(path_deviation(a, b), path_deviation(b, a))


def compare(recorded: Run, reproduced: Run) -> dict:
    """Return both runs' summaries and the distances between them."""
    first, second = recorded.summary(), reproduced.summary()
    pose_a, pose_b = recorded.final_pose, reproduced.final_pose
    return {
        'recorded': first, 'reproduced': second,
        'trajectory_distance': round(trajectory_distance(recorded.trajectory(),
                                                         reproduced.trajectory()), 3),
        'final_pose_distance': None if pose_a is None or pose_b is None else round(
            math.hypot(pose_a[0] - pose_b[0], pose_a[1] - pose_b[1]), 3),
        'path_length_difference': round(second['path_length'] - first['path_length'], 3),
    }


def format_comparison(result: dict) -> str:
    """Return the comparison as a text table, with the distances below it."""
    def pose(value):
        return '-' if value is None else '({:.2f}, {:.2f}, {:.2f})'.format(*value)

    def reached(summary):
        if not summary['reached']:
            return 'no'
        return f'yes, after {summary["reached_after_s"]:.1f} s'

    rows = [(name, fmt(result['recorded']), fmt(result['reproduced'])) for name, fmt in (
        ('reached', reached),
        ('collisions', lambda s: 'yes' if s['collided'] else 'none'),
        ('final pose', lambda s: pose(s['final_pose'])),
        ('goal distance [m]', lambda s: '-' if s['goal_distance'] is None
         else f'{s["goal_distance"]:.2f}'),
        ('path length [m]', lambda s: f'{s["path_length"]:.2f}'),
        ('driven in reverse', lambda s: f'{100 * s["reverse_share"]:.1f} %'),
    )]
    lines = [common.format_table(rows, ('', 'recorded', 'reproduced'))]
    lines.append('largest distance between the trajectories: '
                 f'{result["trajectory_distance"]:.2f} m (final poses '
                 f'{result["final_pose_distance"]} m apart)')
    return '\n'.join(lines)


def plot(recorded: Run, reproduced: Run, out: pathlib.Path, *, title: str = '') -> None:
    """Write both trajectories and the goal to ``out`` (PNG, matplotlib Agg)."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib.figure import Figure

    figure = Figure(figsize=(8, 6), layout='constrained')
    axes = figure.add_subplot()
    for run, label, style in ((recorded, 'recorded', '-'), (reproduced, 'reproduced', '--')):
        points = run.trajectory()
        if len(points):
            axes.plot(points[:, 0], points[:, 1], style, lw=1.8, label=label)
    if recorded.goal is not None:
        axes.plot(*recorded.goal[:2], '*', color='tab:red', ms=16, label='goal')
    axes.set_aspect('equal')
    axes.set_xlabel('x [m]')
    axes.set_ylabel('y [m]')
    axes.grid(True, alpha=0.3)
    axes.legend(loc='best', fontsize=8)
    axes.set_title(title, fontsize=10)
    figure.savefig(out, dpi=100)
