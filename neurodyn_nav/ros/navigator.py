"""
Nav2's actions on the planner node: ``navigate_to_pose`` and ``compute_path_to_pose``.

``nav2_msgs/action/NavigateToPose``: the goal's pose becomes the planner's goal, as one on
``goal_pose``; feedback comes at ``feedback_period`` (``current_pose``, ``navigation_time``,
``estimated_time_remaining``, ``distance_remaining`` along the landscape's ascent,
``number_of_recoveries``); the result is success or one of Nav2's error codes with
``error_msg``, by the rules of :mod:`neurodyn_nav.core.navigation`. A new goal preempts the one
before (it is aborted, ``error_msg`` says so), a goal or a cancel on the topics too; cancel
stops the robot. ``behavior_tree`` is ignored. ``nav2_msgs/action/ComputePathToPose``: a whole
path on a landscape of its own (:mod:`neurodyn_nav.core.path_query`), the robot not moved.
docs/ros.md, "Nav2's interfaces".
"""

import time

from builtin_interfaces.msg import Duration
from neurodyn_nav.core import navigation, path_query
from neurodyn_nav.core.field import GoalError
from neurodyn_nav.core.navigation import NavigationGoal, NavigationParams
from neurodyn_nav.ros import convert
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.task import Future

try:  # from apt on a Jazzy install; built from interfaces/ by `make build` elsewhere
    from nav2_msgs.action import ComputePathToPose, NavigateToPose
except ImportError:  # pragma: no cover - the topics keep working without them
    ComputePathToPose = NavigateToPose = None

#: Nav2's FollowPath error code (nav2_msgs/action/FollowPath, jazzy)
NO_VALID_CONTROL = 106
#: the NavigateToPose error code of a goal that was preempted or cancelled on the topics
NONE = 0


def available() -> bool:
    """Return True when nav2_msgs is installed (apt, or built from interfaces/)."""
    return NavigateToPose is not None


def error_code(name: str) -> int:
    """Return Nav2's error code of outcome ``name`` (ComputePathToPose's, or FollowPath's)."""
    if name == navigation.NO_VALID_CONTROL:
        return NO_VALID_CONTROL
    return int(getattr(ComputePathToPose.Result, name, ComputePathToPose.Result.UNKNOWN))


def _duration(seconds: float) -> Duration:
    msg = Duration()
    seconds = max(0.0, float(seconds))
    msg.sec = int(seconds)
    msg.nanosec = int(round((seconds - int(seconds)) * 1e9)) % 1_000_000_000
    return msg


class Navigator:
    """The action servers of the planner node; the node calls :meth:`on_cycle` every cycle."""

    def __init__(self, node, params: NavigationParams, *, frame: str) -> None:
        """
        Serve the actions on ``node`` (the PlannerNode).

        The node provides ``apply_goal(msg) -> GoalError or None``, ``stop_goal()``,
        ``robot_pose()`` ((x, y, yaw) or None), ``speed()`` [m/s], ``recoveries``,
        ``planner`` (the core Planner), ``clock_now()`` [s] and ``active``.
        """
        self._node = node
        self.params = params.validate()
        self._frame = frame
        self._current = None  # (goal handle, Future of the outcome, NavigationGoal)
        self._paths = None    # core PathQuery, made at the first request
        self._navigate = ActionServer(
            node, NavigateToPose, 'navigate_to_pose', execute_callback=self._execute,
            goal_callback=self._on_request, handle_accepted_callback=self._accepted,
            cancel_callback=self._on_cancel)
        self._compute = ActionServer(
            node, ComputePathToPose, 'compute_path_to_pose', execute_callback=self._path,
            goal_callback=self._on_request)

    def destroy(self) -> None:
        """Abort a goal in progress and remove the servers."""
        self.end('the planner is shutting down')
        self._navigate.destroy()
        self._compute.destroy()

    # ------------------------------------------------------------------------------ goals
    def _on_request(self, request) -> GoalResponse:
        return GoalResponse.ACCEPT if self._node.active else GoalResponse.REJECT

    def _accepted(self, handle) -> None:
        self.end('preempted by a newer NavigateToPose goal')
        handle.execute()

    def end(self, why: str) -> None:
        """End the goal in progress, if any (aborted, code NONE, ``error_msg`` ``why``)."""
        if self._current is not None and not self._current[1].done():
            self._current[1].set_result(('ABORTED', why))
        self._current = None

    def _on_cancel(self, handle) -> CancelResponse:
        current = self._current
        if current is not None and current[0] is handle and not current[1].done():
            current[1].set_result((navigation.CANCELED, 'cancelled by the client'))
            self._current = None
            self._node.stop_goal()
        return CancelResponse.ACCEPT

    async def _execute(self, handle):
        node = self._node
        result = NavigateToPose.Result()
        done = Future()
        goal = NavigationGoal(self.params, node.clock_now(), node.recoveries)
        self._current = (handle, done, goal)
        error = node.apply_goal(handle.request.pose)
        if error is not None:
            self._current = None
            result.error_code = error_code(navigation.goal_error(error))
            result.error_msg = f'goal refused: {error}'
            handle.abort()
            return result
        outcome, why = await done
        result.error_msg = why
        if outcome == navigation.SUCCEEDED:
            result.error_code = NONE
            handle.succeed()
        elif outcome == navigation.CANCELED and handle.is_cancel_requested:
            handle.canceled()
        else:
            result.error_code = NONE if outcome in ('ABORTED', navigation.CANCELED) else \
                error_code(outcome)
            handle.abort()
        return result

    def on_cycle(self, status, pose, now: float) -> None:
        """End the goal in progress when the planner's ``status`` ends it; else feed back."""
        current = self._current
        if current is None or current[1].done():
            return
        handle, done, goal = current
        outcome = goal.outcome(status.state, status.reason, now)
        if outcome is not None:
            self._current = None
            done.set_result(outcome)
            if outcome[0] in navigation.GIVE_UP:  # as Nav2: an aborted goal stops the robot
                self._node.stop_goal(f'NavigateToPose aborted ({outcome[0]})')
            return
        if pose is None or not goal.feedback_due(now):
            return
        feedback = NavigateToPose.Feedback()
        stamp = self._node.get_clock().now().to_msg()
        feedback.current_pose = convert.pose_stamped(*pose[:3], frame_id=self._frame,
                                                     stamp=stamp)
        feedback.navigation_time = _duration(now - goal.started)
        remaining = path_query.remaining_length(self._node.planner)
        planner_goal = self._node.planner.goal
        if remaining is None and planner_goal is not None:
            remaining = ((pose[0] - planner_goal[0]) ** 2 + (pose[1] - planner_goal[1]) ** 2) \
                ** 0.5
        feedback.distance_remaining = float(remaining or 0.0)
        speed = abs(self._node.speed())
        # as Nav2's navigator: the remaining distance at the present speed (0 while standing)
        feedback.estimated_time_remaining = _duration(
            feedback.distance_remaining / speed if speed > 0.01 else 0.0)
        feedback.number_of_recoveries = max(0, self._node.recoveries - goal.recoveries)
        handle.publish_feedback(feedback)

    # ------------------------------------------------------------------------------ paths
    def _path(self, handle):
        node = self._node
        request = handle.request
        result = ComputePathToPose.Result()
        began = time.perf_counter()
        stamp = node.get_clock().now().to_msg()
        try:
            convert.check_frame(request.goal.header, self._frame, 'goal')
            goal = convert.pose_from_msg(request.goal.pose)
            if request.use_start:
                convert.check_frame(request.start.header, self._frame, 'start')
                start = convert.pose_from_msg(request.start.pose)
            else:
                start = node.robot_pose()
                if start is None:
                    result.error_code = ComputePathToPose.Result.TF_ERROR
                    result.error_msg = 'no robot pose to start from (use_start is false)'
                    handle.abort()
                    return result
        except (ValueError, GoalError) as error:
            result.error_code = ComputePathToPose.Result.UNKNOWN
            result.error_msg = str(error)
            handle.abort()
            return result
        if self._paths is None:
            self._paths = path_query.PathQuery(node.planner)
        found = self._paths.compute(start, goal, budget=self.params.path_budget)
        result.planning_time = _duration(time.perf_counter() - began)
        result.error_msg = found.reason
        if not found.ok:
            result.error_code = error_code(found.error)
            handle.abort()
            node.get_logger().warning(f'compute_path_to_pose: {found.error}: {found.reason}')
            return result
        result.path = convert.path_to_msg(found.poses, frame_id=self._frame, stamp=stamp)
        handle.succeed()
        return result
