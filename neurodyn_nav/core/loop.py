"""
The rules of a closed-loop run, once, for the headless runner and the ROS nodes.

- :class:`ScenarioEvents`: a scenario's events fired from the robot's pose, and the dynamic
  obstacle layer they build (the one layer the planner, the referee and the obstacles topic see).
- :class:`CellCounter`: the step count of ``after_steps`` triggers and ``max_steps``: the cells
  the robot's reference point has entered since the start.
- :func:`judge`: collided (:meth:`World.in_obstacle`), reached (:func:`within_goal`, or the
  planner's own test), else None; :func:`timed_out`.
- :class:`ProgressChecker`: Nav2's progress checker (``required_movement_radius`` in
  ``movement_time_allowance``), the trigger of the recovery (docs/closed_loop.md).

Nothing here imports rclpy or a message package; the nodes only carry the messages.
"""

from dataclasses import dataclass
import math

from neurodyn_nav.core import planner
from neurodyn_nav.core.planner import within_goal
from neurodyn_nav.core.world import FREE, OCCUPIED
import numpy as np

#: The judge's verdicts.
REACHED = planner.REACHED
COLLIDED = planner.COLLIDED
TIMED_OUT = 'timed out'


class CellCounter:
    """Count the cells the robot's reference point enters (the scenario's steps)."""

    def __init__(self, geometry, x, y):
        """Start at (x, y) [m] with 0 steps."""
        self.geometry = geometry
        self.cell = geometry.cell_of(x, y)
        self.steps = 0

    def update(self, x, y):
        """Move to (x, y) [m]; return the step count (one more for each new cell entered)."""
        cell = self.geometry.cell_of(x, y)
        if cell != self.cell:
            self.cell = cell
            self.steps += 1
        return self.steps


class ScenarioEvents:
    """A scenario's pending events and the dynamic layer they have built."""

    def __init__(self, scenario, geometry):
        """Hold the events of ``scenario`` over the map ``geometry``; the layer starts empty."""
        self.geometry = geometry
        self.layer = np.zeros((geometry.ny, geometry.nx), dtype=bool)
        self._pending = list(enumerate(scenario.events))
        self.fired = []

    @property
    def pending(self):
        """Return the number of events not fired yet."""
        return len(self._pending)

    def layer_data(self):
        """Return the layer as occupancy data int8 ``[iy, ix]`` (OCCUPIED or FREE)."""
        return np.where(self.layer, OCCUPIED, FREE).astype(np.int8)

    def fire(self, x, y, steps, static_mask=None):
        """
        Fire every pending event whose trigger the robot at (x, y) [m] after ``steps`` meets.

        Added boxes set cells of the layer, removed boxes clear them: a removal clears only
        what events added (the ROS obstacles topic cannot clear the static map either); a box
        over ``static_mask`` cells gets a warning in its note. Returns ``[(index, event,
        note)]`` of the events fired now; the caller applies the layer and the new goal.
        """
        out = []
        for index, event in list(self._pending):
            if not event.when.fires(x, y, steps):
                continue
            self._pending.remove((index, event))
            note = {'event': index, 'step': steps, 'at': [round(x, 3), round(y, 3)],
                    'add_obstacles': [list(b) for b in event.add_obstacles],
                    'remove_obstacles': [list(b) for b in event.remove_obstacles]}
            for box in event.add_obstacles:
                cells = self.geometry.box_slices(box)
                if cells is not None:
                    self.layer[cells] = True
            for box in event.remove_obstacles:
                cells = self.geometry.box_slices(box)
                if cells is None:
                    continue
                self.layer[cells] = False
                if static_mask is not None and static_mask[cells].any():
                    note['warning'] = (f'box {list(box)} covers static map cells: only the '
                                       'dynamic layer is cleared')
            if event.goal is not None:
                note['goal'] = [event.goal.x, event.goal.y, event.goal.yaw]
            self.fired.append(note)
            out.append((index, event, note))
        return out


def collides(world, x, y, yaw, footprint=None) -> bool:
    """
    Return whether the car at (x, y, yaw) [m, rad] is in an obstacle of ``world`` or off it.

    The one collision rule: the reference point in an obstacle cell (not inflated), or, with a
    ``footprint`` (:class:`neurodyn_nav.core.footprint.Footprint`), any cell the rectangle
    covers. The headless runner, the simulator node and the scenario driver judge with it.
    """
    if footprint is None:
        return world.in_obstacle(x, y)
    return footprint.collides(world.raw_mask(), world.geometry, x, y, yaw)


def judge(world, x, y, yaw, goal, *, tolerance=0.0, yaw_tolerance=math.pi / 4,
          planner_reached=False, footprint=None):
    """
    Return COLLIDED, REACHED or None for the robot at (x, y, yaw) [m, rad].

    Collided: :func:`collides` (the reference point, or the ``footprint``, in an obstacle cell
    of ``world``, or off the map). Reached: the planner says so (``planner_reached``), or the
    pose is within ``tolerance`` [m] (> 0) and ``yaw_tolerance`` [rad] of ``goal`` (x, y, yaw or
    None).
    """
    if collides(world, x, y, yaw, footprint):
        return COLLIDED
    if planner_reached:
        return REACHED
    if tolerance > 0.0 and within_goal(x, y, yaw, goal, tolerance, yaw_tolerance):
        return REACHED
    return None


def timed_out(steps, max_steps, elapsed, timeout):
    """Return True when ``steps`` exceed ``max_steps`` or ``elapsed`` [s] ``timeout`` [s]."""
    return (max_steps is not None and steps > max_steps) or \
        (timeout is not None and elapsed > timeout)


@dataclass
class ProgressParams:
    """Nav2's SimpleProgressChecker: move this far from the last baseline within this time."""

    required_movement_radius: float = 0.5  # [m]
    movement_time_allowance: float = 10.0  # [s]

    def validate(self):
        """Raise ValueError naming the first value out of range."""
        for name in ('required_movement_radius', 'movement_time_allowance'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
                raise ValueError(f'{name} must be > 0, got {value!r}')
        return self


class ProgressChecker:
    """
    Nav2's progress check: the robot must leave a disc round its baseline within a time.

    :meth:`check` returns False when the robot has stayed within ``required_movement_radius``
    [m] of the baseline pose for more than ``movement_time_allowance`` [s]; leaving the disc
    moves the baseline to the present pose. :meth:`reset` restarts it (after a recovery, a new
    goal, or while the robot legitimately waits).
    """

    def __init__(self, params=None):
        """Create the checker; it starts at the first :meth:`check`."""
        self.params = (params or ProgressParams()).validate()
        self._baseline = None  # (x, y, t)

    def reset(self):
        """Forget the baseline: the next :meth:`check` starts a new one."""
        self._baseline = None

    def check(self, x, y, t):
        """Return True while the robot at (x, y) [m] at time ``t`` [s] makes progress."""
        if self._baseline is None or math.hypot(x - self._baseline[0], y - self._baseline[1]) \
                > self.params.required_movement_radius:
            self._baseline = (x, y, t)
            return True
        return t - self._baseline[2] <= self.params.movement_time_allowance

    def recovery_reason(self, x, y, t, planner):
        """
        Return why the robot at (x, y) [m] at ``t`` [s] must recover now, or '' while it need not.

        The one trigger of the runner and the planner node: the progress check fails, or the
        ``planner`` (:class:`neurodyn_nav.core.planner.Planner`) is hunting (docs/closed_loop.md,
        decisions 4 and 8). The check runs either way, so that its baseline follows the robot.
        """
        progress = self.check(x, y, t)
        if planner.hunting:
            return (f'hunting (the present location came back to a neuron '
                    f'{planner.hunt_visits} times)')
        if not progress:
            return (f'no progress ({self.params.required_movement_radius:g} m in '
                    f'{self.params.movement_time_allowance:g} s)')
        return ''


class BackUp:
    """
    The recovery after a failed progress check: a straight run of ``distance`` [m], then replan.

    Backwards when the inflated cells behind the car are free for the whole distance (and half
    a metre more), else forwards when those ahead are (Nav2's back-up behaviour, with its
    obstacle check); ``direction`` is 0 when neither is free. :meth:`path` is the run as a
    plan for the tracking controller (the same in the headless runner and the planner node);
    :meth:`done` says when the car has driven it.
    """

    def __init__(self, world, state, *, distance=1.0):
        """Choose the back-up of the car at ``state`` (x, y, yaw) in ``world`` (inflated)."""
        x, y, yaw = state
        self.distance = float(distance)  # [m]
        self.start = (float(x), float(y), float(yaw))
        self.direction = 0.0
        for sign in (-1.0, 1.0):
            if all(world.is_free(x + sign * d * math.cos(yaw), y + sign * d * math.sin(yaw))
                   for d in np.linspace(0.25, self.distance + 0.5, 8)):
                self.direction = sign
                break

    def path(self):
        """Return the straight run as poses (N, 3) [x, y, yaw], the heading kept."""
        x, y, yaw = self.start
        d = self.direction * np.linspace(0.0, self.distance, 5)
        return np.column_stack([x + d * math.cos(yaw), y + d * math.sin(yaw),
                                np.full(d.shape, yaw)])

    def done(self, x, y):
        """Return True once the car at (x, y) [m] has driven the run (or there is none)."""
        moved = math.hypot(x - self.start[0], y - self.start[1])
        return self.direction == 0.0 or moved >= self.distance - 0.05
