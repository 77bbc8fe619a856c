"""
``neurodyn-nav reproduce BAG``: run a recorded run again from its bag, and compare the two.

Reads the bag's inputs (``map``, ``obstacles``, ``goal_pose``, ``initialpose``) and the run's
parameters (metadata ``custom_data``, written by the launcher; else ``--params`` at ``--speed``),
starts fresh ``record``, ``simulator``, ``controller`` and ``planner`` processes
(:class:`neurodyn_nav.launcher.System`), replays only the inputs into them, and records the
new run. The inputs of the start (map, layer, initial pose, goal) go out with their recorded
timing, from the first input on; those recorded after the robot had started moving (the
driver's events: a closing door, a new goal) go out when the new robot has travelled as far as
the recorded one had (``--sync distance``, the default), or at their recorded time (``--sync
time``). The reproduction ends, as the
scenario driver judges, when the planner reports the last goal reached or the robot is within
the driver's tolerances of it, when the simulator reports a collision, or after ``--timeout``.
It then prints both runs side by side (reached, collisions, final pose, path length) and the
largest distance between the recorded and the reproduced trajectories, and writes
``comparison.json`` and ``comparison.png`` into ``--out``. Exit code 0 when the reproduced run
reached the goal without a collision, 1 when not, 2 on a user error (no such bag, a bag without
an initial pose or a goal, bad options). Ctrl-C stops every process cleanly (exit 130).
"""

import argparse
import datetime
import json
import math
import pathlib
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from neurodyn_nav.bag import common, compare
from neurodyn_nav.core.config import PACKAGED
from neurodyn_nav.core.planner import REACHED
from neurodyn_nav.launcher import share_dir, System
from neurodyn_nav.ros import convert, spin
from neurodyn_nav.ros import params as ros_params
from neurodyn_nav.ros.convert import LATCHED, RELIABLE
import rclpy
from rclpy.node import Node
from std_msgs.msg import Bool
import yaml

_NEEDED = ('map', 'goal_pose', 'initialpose')  # inputs without which a run cannot be replayed
_MOVED = 0.1  # [m] inputs recorded after the robot had travelled this far are sent by distance
_JUMP = 2.0  # [m] an odometry step longer than this is a reset, not travel (as the driver)


class UsageError(ValueError):
    """A bag or an option that ``reproduce`` cannot work with; the message says why."""


def _parse(argv):
    parser = argparse.ArgumentParser(prog='neurodyn-nav reproduce',
                                     description=__doc__.split('\n')[1])
    parser.add_argument('bag', type=pathlib.Path, metavar='BAG', help='the recorded run')
    parser.add_argument('--out', type=pathlib.Path, default=None,
                        help='folder for the new bag, the logs and the comparison (must not '
                             'exist; default: BAG_reproduced_YYYYmmdd-HHMMSS beside BAG)')
    parser.add_argument('--params', type=pathlib.Path, default=None,
                        help='parameter file for a bag without recorded parameters (default: '
                             "the package's config/neurodyn_nav.yaml)")
    parser.add_argument('--speed', type=float, default=1.0,
                        help='speed factor for a bag without recorded parameters (as the '
                             "demo's --speed; default: %(default)s)")
    parser.add_argument('--timeout', type=float, default=None, metavar='S',
                        help='give up after S seconds (default: twice the recorded run + 30)')
    parser.add_argument('--sync', choices=('distance', 'time'), default='distance',
                        help='replay the inputs recorded after the robot started moving (the '
                             "driver's events) when the new robot has travelled as far as the "
                             'recorded one had (distance, default), or at their recorded time')
    parser.add_argument('--json', action='store_true',
                        help='print the comparison as one JSON line at the end')
    return parser.parse_args(argv)


def _inputs(run: compare.Run) -> None:
    missing = [name for name in _NEEDED if not run.inputs.get(name)]
    if missing:
        raise UsageError(
            f'the bag {run.bag} has no {" and no ".join(missing)} message: it cannot put fresh '
            'nodes where the recorded run began (record from before the driver starts: see '
            'docs/bags.md, "A bag that can be replayed")')


def _parameters(run: compare.Run, options) -> dict:
    """Return the fresh nodes' parameters: the recorded ones, else the file at the speed."""
    if run.parameters is not None:
        return run.parameters
    path = options.params or share_dir() / PACKAGED
    try:
        base = ros_params.read_params_file(path)
        speed = ros_params.speed_overrides(options.speed, base)
    except (OSError, ValueError) as error:
        raise UsageError(str(error)) from None
    _, x, y, yaw = run.initial_poses[0]  # the simulator starts where the run began
    start = {'robot_simulator': {'start_x': x, 'start_y': y, 'start_yaw': yaw}}
    print(f'reproduce: the bag has no recorded parameters: {path} at speed {options.speed:g}',
          flush=True)
    return ros_params.merge(base, speed, start)


def _write_params(parameters: dict, path: pathlib.Path) -> None:
    path.write_text(yaml.safe_dump({node: {'ros__parameters': values}
                                    for node, values in parameters.items()}))


def _later_inputs(run: compare.Run) -> list:
    """
    Return the inputs recorded after the robot had started moving, as the reproducer sends them.

    ``[(distance [m] travelled when it was recorded, t [s], topic, msgtype, offered QoS, raw)]``
    in time order: the scenario driver's events (an obstacle layer, a new goal), which fired on
    the robot's position.
    """
    reader = common.open_bag(run.bag)
    try:
        connections = [c for c in reader.connections
                       if c.topic.rsplit('/', 1)[-1] in common.INPUT_TOPICS]
        later = []
        for connection, stamp, data in common.read_messages(reader, connections):
            t = (stamp - reader.start_time) / 1e9
            travelled = run.travelled(t) if t > run.started else 0.0
            if travelled >= _MOVED:
                later.append((travelled, t, connection.topic, connection.msgtype,
                              list(connection.ext.offered_qos_profiles), bytes(data)))
        return later
    finally:
        reader.close()


class Reproducer(Node):
    """
    Send the later inputs at the recorded distances; say when the run is over (as the driver).

    With ``later`` empty (``--sync time``) it only watches.
    """

    def __init__(self, run: compare.Run, later: list) -> None:
        """Create the later inputs' publishers; subscribe to goals, odometry, status, collision."""
        super().__init__('reproducer')
        self._run = run
        self._pending = list(later)
        self._outputs = {}
        for _, _, topic, msgtype, offered, _ in later:
            if topic not in self._outputs:
                self._outputs[topic] = self.create_publisher(
                    common.message_class(msgtype), topic, common.replay_profile(offered))
        self._travelled = None  # [m] since the first goal (None: no goal yet)
        self._pose = None
        self._has_goal = False  # the planner has the run's last goal
        self.outcome = None  # why the run is over
        self.sent = 0
        self.create_subscription(PoseStamped, 'goal_pose', self._on_goal, RELIABLE)
        self.create_subscription(PoseWithCovarianceStamped, 'initialpose', lambda msg: None,
                                 RELIABLE)  # so that the replay waits for this node too
        self.create_subscription(Odometry, 'odom', self._on_odom, RELIABLE)
        self.create_subscription(DiagnosticArray, 'planner_status', self._on_status, RELIABLE)
        self.create_subscription(Bool, 'collision', self._on_collision, LATCHED)

    def _on_goal(self, msg: PoseStamped) -> None:
        if self._travelled is None:
            self._travelled = 0.0

    def _on_odom(self, msg: Odometry) -> None:
        try:
            pose = convert.odom_from_msg(msg)[:3]
        except ValueError:
            return
        previous, self._pose = self._pose, pose
        if self._travelled is not None and previous is not None:
            hop = math.hypot(pose[0] - previous[0], pose[1] - previous[1])
            self._travelled += hop if hop <= _JUMP else 0.0
            while self._pending and self._pending[0][0] <= self._travelled:
                distance, t, topic, _, _, data = self._pending.pop(0)
                self._outputs[topic].publish(data)
                self.sent += 1
                self.get_logger().info(f'{topic} of {t:.2f} s sent after {self._travelled:.2f} m '
                                       f'(recorded after {distance:.2f} m)')
        if self._has_goal and self.outcome is None and self._run.at_goal(pose):
            self.outcome = 'the robot is at the goal'

    def _on_status(self, msg: DiagnosticArray) -> None:
        for goal, state in compare.planner_goals(msg):
            if not compare.same_goal(goal, self._run.goal):
                continue
            self._has_goal = not self._pending
            if state == REACHED and self._has_goal and self.outcome is None:
                self.outcome = 'the planner reports the goal reached'

    def _on_collision(self, msg: Bool) -> None:
        if msg.data and self.outcome is None:
            self.outcome = 'the simulator reports a collision'


def _reproduce(run: compare.Run, options, out: pathlib.Path) -> tuple:
    """Run the fresh system on the bag's inputs; return (new bag, why it ended, codes)."""
    params_file = out / 'parameters.yaml'
    _write_params(_parameters(run, options), params_file)
    bag = out / 'bag'
    later = _later_inputs(run) if options.sync == 'distance' else []
    offset = max(0.0, run.first_input - 1e-3)  # [s] the recorded start-up is not replayed
    topics = [name for name in common.INPUT_TOPICS if run.inputs.get(name)]
    replay = [run.bag, '--topics', *topics, '--start-offset', f'{offset:.6f}',
              '--wait-for', 'goal_pose', 'initialpose', '--subscribers', '3',  # node, recorder,
              '--hold', 'inf']                                                # reproducer
    if later:
        replay += ['--until', f'{later[0][1] - 1e-6:.6f}']
    span = run.duration - run.first_input  # [s] of the recorded run, from its first input
    timeout = options.timeout or 2.0 * span + 30.0
    system = System(scenario=None, params_file=params_file, overrides={}, log_dir=out / 'logs',
                    bag=bag, replay=replay)
    spin.init(['neurodyn-nav'])
    reproducer = None
    why = None
    try:
        reproducer = Reproducer(run, later)
        system.start()
        began = time.monotonic()
        print(f'reproduce: replaying {", ".join(topics)} from {offset:.2f} s of {run.bag} into '
              f'fresh nodes, {len(later)} of them at the distance travelled; recording into '
              f'{bag}', flush=True)
        while not spin.stop_requested and reproducer.outcome is None:
            system.check()
            if time.monotonic() - began > timeout:
                why = f'timed out after {timeout:.0f} s'
                break
            spin.spin_until_stopped(reproducer, until=lambda: reproducer.outcome is not None,
                                    timeout=0.5)
        if reproducer.outcome is not None:
            why = reproducer.outcome
            spin.spin_until_stopped(reproducer, timeout=0.5)  # the last messages into the bag
        elif spin.stop_requested:
            why = 'interrupted'
    except RuntimeError as error:
        why = f'error: {error}'
    finally:
        codes = system.stop()
        if reproducer is not None:
            reproducer.destroy_node()
        rclpy.try_shutdown()
    return bag, why, codes


def main(argv=None) -> int:
    """Reproduce a recorded run and print the comparison; return the exit code."""
    options = _parse(sys.argv[1:] if argv is None else argv)
    try:
        recorded = compare.read_run(options.bag)
        _inputs(recorded)
        recorded.tolerances()  # a bag of the old tolerance names is refused here, with the new
        stamp = datetime.datetime.now().strftime('%Y%m%d-%H%M%S')
        bag_path = options.bag.resolve()
        out = options.out or bag_path.parent / f'{bag_path.name}_reproduced_{stamp}'
        if out.exists():
            raise UsageError(f'{out} already exists: pass another --out DIR')
        out.mkdir(parents=True)
        bag, why, codes = _reproduce(recorded, options, out.resolve())
    except (common.BagError, UsageError) as error:
        print(f'neurodyn-nav reproduce: error: {error}', file=sys.stderr)
        return 2
    print(f'reproduce: run ended: {why}', flush=True)
    if why == 'interrupted':
        return 130
    if codes.get('record') != 0:
        print(f'reproduce: the recorder exited with code {codes.get("record")}; see '
              f'{out / "logs" / "record.log"}', file=sys.stderr)
        return 1
    try:
        reproduced = compare.read_run(bag)
    except common.BagError as error:
        print(f'reproduce: error: {error}', file=sys.stderr)
        return 1
    result = compare.compare(recorded, reproduced)
    result['ended'] = why
    print(compare.format_comparison(result), flush=True)
    (out / 'comparison.json').write_text(json.dumps(result, indent=1))
    compare.plot(recorded, reproduced, out / 'comparison.png', title=(
        f'{recorded.bag.name}: largest distance {result["trajectory_distance"]:.2f} m'))
    print(f'reproduce: new bag {bag}; comparison {out / "comparison.json"}, '
          f'{out / "comparison.png"}', flush=True)
    if options.json:
        print(json.dumps(result), flush=True)
    ok = result['reproduced']['reached'] and not result['reproduced']['collided']
    return 0 if ok else 1
