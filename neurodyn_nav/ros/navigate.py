"""
``navigate``: send a NavigateToPose goal (or ask a ComputePathToPose) from the shell.

::

    ros2 run neurodyn_nav navigate X Y [YAW]            # drive there; feedback once a second
    ros2 run neurodyn_nav navigate X Y [YAW] --path     # a path only (ComputePathToPose)
    ros2 run neurodyn_nav navigate X Y --path --start SX SY SYAW

What ``ros2 action send_goal navigate_to_pose nav2_msgs/action/NavigateToPose ...`` does on a
Jazzy install, for machines without ros2cli, as a BasicNavigator script would: it waits for the
server (``--wait``), sends the goal in ``--frame-id`` (``map``) and prints the feedback and the
result. Ctrl-C cancels the goal, and the robot stops. Exit codes: 0 succeeded, 3 aborted or
refused (with Nav2's error code and message), 4 cancelled, 1 no server. The goal's YAW is in
radians; without it, any heading.
"""

import argparse
import math
import sys

from action_msgs.msg import GoalStatus
from neurodyn_nav.ros import convert, navigator, spin
from rclpy.action import ActionClient
from rclpy.node import Node
from rclpy.utilities import remove_ros_args

PRINT_PERIOD = 1.0  # [s] feedback printed at most this often


def _seconds(duration) -> float:
    return duration.sec + 1e-9 * duration.nanosec


class NavigateClient(Node):
    """The client node: one action client of each kind."""

    def __init__(self, **kwargs) -> None:
        """Create the node and its action clients."""
        super().__init__('navigate_client', **kwargs)
        self.navigate = ActionClient(self, navigator.NavigateToPose, 'navigate_to_pose')
        self.compute = ActionClient(self, navigator.ComputePathToPose, 'compute_path_to_pose')
        self.last_print = -math.inf


def _parse(argv):
    parser = argparse.ArgumentParser(prog='navigate', description='Send a NavigateToPose goal '
                                     '(or a ComputePathToPose request) and print the outcome.')
    parser.add_argument('pose', nargs='+', type=float, metavar='X Y [YAW]',
                        help='the goal [m, m, rad]')
    parser.add_argument('--path', action='store_true',
                        help='ComputePathToPose: a path only, the robot does not move')
    parser.add_argument('--start', nargs=3, type=float, metavar=('X', 'Y', 'YAW'),
                        help='with --path: start here (default: the robot pose)')
    parser.add_argument('--frame-id', default='map', help='frame of the poses')
    parser.add_argument('--wait', type=float, default=10.0, metavar='S',
                        help='wait up to S seconds for the server (default: %(default)s)')
    options = parser.parse_args(argv)
    if len(options.pose) not in (2, 3) or not all(math.isfinite(v) for v in options.pose):
        parser.error('give X Y or X Y YAW, finite numbers')
    if options.start is not None and not options.path:
        parser.error('--start goes with --path')
    return options


def _finish(node, handle, options) -> int:
    """Wait for the result; Ctrl-C cancels the goal. Return the exit code."""
    future = handle.get_result_async()
    spin.spin_until_stopped(node, until=future.done)
    if not future.done():  # Ctrl-C: cancel, so that the robot stops
        spin.stop_requested.signal = None  # the cancel needs the executor a little longer
        cancel = handle.cancel_goal_async()
        spin.spin_until_stopped(node, until=cancel.done, timeout=5.0)
        spin.spin_until_stopped(node, until=future.done, timeout=5.0)
        print('navigate: cancelled', flush=True)
        return 4
    got = future.result()
    result = got.result
    if got.status == GoalStatus.STATUS_SUCCEEDED:
        if options.path:
            path = result.path.poses
            length = sum(math.hypot(b.pose.position.x - a.pose.position.x,
                                    b.pose.position.y - a.pose.position.y)
                         for a, b in zip(path, path[1:]))
            print(f'navigate: path of {len(path)} poses, {length:.2f} m, planning_time '
                  f'{_seconds(result.planning_time) * 1000:.1f} ms', flush=True)
        else:
            print(f'navigate: succeeded ({result.error_msg})', flush=True)
        return 0
    if got.status == GoalStatus.STATUS_CANCELED:
        print(f'navigate: cancelled ({result.error_msg})', flush=True)
        return 4
    print(f'navigate: aborted, error_code {result.error_code}: {result.error_msg}', flush=True)
    return 3


def _run(node: NavigateClient, options) -> int:
    client = node.compute if options.path else node.navigate
    name = 'compute_path_to_pose' if options.path else 'navigate_to_pose'
    if not spin.spin_until_stopped(node, until=lambda: client.server_is_ready(),
                                   timeout=options.wait):
        if spin.stop_requested:
            return 0
        print(f'navigate: error: no {name} server within {options.wait:g} s '
              '(is the planner running, and active?)', file=sys.stderr, flush=True)
        return 1
    stamp = node.get_clock().now().to_msg()
    pose = convert.pose_stamped(*options.pose[:2], options.pose[2] if len(options.pose) > 2
                                else None, frame_id=options.frame_id, stamp=stamp)
    if options.path:
        goal = navigator.ComputePathToPose.Goal()
        goal.goal = pose
        if options.start is not None:
            goal.start = convert.pose_stamped(*options.start, frame_id=options.frame_id,
                                              stamp=stamp)
            goal.use_start = True
        sent = client.send_goal_async(goal)
    else:
        goal = navigator.NavigateToPose.Goal()
        goal.pose = pose

        def feedback(msg):
            now = node.get_clock().now().nanoseconds * 1e-9
            if now - node.last_print < PRINT_PERIOD:
                return
            node.last_print = now
            f = msg.feedback
            p = f.current_pose.pose.position
            print(f'navigate: at ({p.x:.2f}, {p.y:.2f}), {f.distance_remaining:.2f} m to go, '
                  f'{_seconds(f.navigation_time):.1f} s, about '
                  f'{_seconds(f.estimated_time_remaining):.1f} s left, '
                  f'{f.number_of_recoveries} recoveries', flush=True)

        sent = client.send_goal_async(goal, feedback_callback=feedback)
    spin.spin_until_stopped(node, until=sent.done, timeout=options.wait)
    if not sent.done() or not sent.result().accepted:
        print('navigate: the goal was not accepted (the planner is not active?)', flush=True)
        return 3
    return _finish(node, sent.result(), options)


def main(args=None) -> int:
    """Send one goal and exit with its outcome."""
    argv = sys.argv if args is None else args
    options = _parse(remove_ros_args(argv)[1:])
    if not navigator.available():
        print('navigate: error: nav2_msgs is not installed (interfaces/README.md)',
              file=sys.stderr)
        return 1
    return spin.run_main('navigate', NavigateClient, lambda node: _run(node, options),
                         args=argv)


if __name__ == '__main__':
    raise SystemExit(main())
