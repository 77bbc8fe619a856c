"""
How one navigation goal ends, ROS-free: Nav2's NavigateToPose outcomes from the planner's states.

A goal sent as an action is followed through the planner's states (:mod:`.planner`) until it
ends: reached (success), or an error named as Nav2's error codes (:mod:`.path_query`'s names,
and ``NO_VALID_CONTROL`` of Nav2's FollowPath), or cancelled. The planner node's action server
(:mod:`neurodyn_nav.ros.navigator`) turns the outcome into the action's result and status; the
rules live here so that they are tested headless (docs/ros.md, "Nav2's interfaces").
"""

from dataclasses import dataclass
import math
from typing import Optional, Tuple

from neurodyn_nav.core import path_query
from neurodyn_nav.core import planner as states
from neurodyn_nav.core.field import GoalError

SUCCEEDED = 'SUCCEEDED'
CANCELED = 'CANCELED'
#: Nav2's FollowPath error code for a controller that cannot drive on (here: a collision)
NO_VALID_CONTROL = 'NO_VALID_CONTROL'
#: Outcomes after which the planner gives the goal up (the robot stops), as Nav2 does when a
#: navigation is aborted: a goal that becomes reachable again is not driven to later
GIVE_UP = (path_query.NO_VALID_PATH, path_query.GOAL_OCCUPIED, path_query.START_OCCUPIED,
           path_query.TIMEOUT)


@dataclass
class NavigationParams:
    """The action server's rules (parameters of the planner node)."""

    feedback_period: float = 0.2      # [s] NavigateToPose feedback at most this often
    unreachable_timeout: float = 2.0  # [s] unreachable this long ends the goal (0: at once)
    navigation_timeout: float = 0.0   # [s] a goal not reached within it ends TIMEOUT (0: none)
    path_budget: float = 5.0          # [s] compute time of a ComputePathToPose

    def validate(self) -> 'NavigationParams':
        """Raise ValueError naming a bad field; return self."""
        for name in ('feedback_period', 'unreachable_timeout', 'navigation_timeout',
                     'path_budget'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0.0):
                raise ValueError(f'{name} must be a finite number >= 0, got {value!r}')
        if self.path_budget <= 0.0:
            raise ValueError(f'path_budget must be > 0, got {self.path_budget!r}')
        return self


class NavigationGoal:
    """One goal followed from its start to its end; :meth:`outcome` says when and how it ends."""

    def __init__(self, params: NavigationParams, now: float, recoveries: int = 0) -> None:
        """Start following a goal at ``now`` [s]; ``recoveries`` is the planner's count then."""
        self.params = params
        self.started = float(now)
        self.recoveries = int(recoveries)
        self._unreachable_since = None
        self._last_feedback = -math.inf

    def outcome(self, state: str, reason: str, now: float) -> Optional[Tuple[str, str]]:
        """
        Return ``(outcome, message)`` once the goal has ended, else None.

        ``state`` and ``reason`` are the planner's status of this cycle. Reached: SUCCEEDED.
        A collision: NO_VALID_CONTROL. Cancelled (``cancel_goal``): CANCELED. Unreachable for
        ``unreachable_timeout`` (a door that shuts for a moment is waited out, as Nav2's
        recoveries would): GOAL_OCCUPIED when the obstacles cover the goal, START_OCCUPIED when
        the robot is inside one, NO_VALID_PATH otherwise. Past ``navigation_timeout``: TIMEOUT.
        """
        if state == states.REACHED:
            return SUCCEEDED, 'goal reached'
        if state == states.COLLIDED:
            return NO_VALID_CONTROL, reason or 'collision'
        if state == states.CANCELLED:
            return CANCELED, reason or 'the goal was cancelled'
        if state == states.UNREACHABLE:
            if self._unreachable_since is None:
                self._unreachable_since = now
            if now - self._unreachable_since >= self.params.unreachable_timeout:
                code = {states.GOAL_BLOCKED: path_query.GOAL_OCCUPIED,
                        states.ROBOT_IN_OBSTACLE: path_query.START_OCCUPIED}.get(
                            reason, path_query.NO_VALID_PATH)
                why = reason or ('the activity of the goal stopped spreading without reaching '
                                 'the robot')
                return code, f'goal unreachable: {why}'
        else:
            self._unreachable_since = None
        timeout = self.params.navigation_timeout
        if timeout > 0.0 and now - self.started >= timeout:
            return path_query.TIMEOUT, f'goal not reached within navigation_timeout {timeout:g} s'
        return None

    def feedback_due(self, now: float) -> bool:
        """Return True when feedback is due at ``now`` [s] (and count it as sent)."""
        if now - self._last_feedback < self.params.feedback_period:
            return False
        self._last_feedback = now
        return True


def goal_error(error: GoalError) -> str:
    """Return the Nav2 error name of a refused goal (GOAL_OUTSIDE_MAP, GOAL_OCCUPIED, UNKNOWN)."""
    return {GoalError.OFF_MAP: path_query.GOAL_OUTSIDE_MAP,
            GoalError.IN_OBSTACLE: path_query.GOAL_OCCUPIED}.get(getattr(error, 'kind', ''),
                                                                 path_query.UNKNOWN)
