"""
A whole path from start to goal without driving: Nav2's ComputePathToPose, ROS-free.

The planner that drives keeps one landscape, its goal's. A path query gets a field of its own
over the same world (the map, the layer, the scan, inflated and reduced as the planner's), runs
the network until the ascent from the start ends at the target, and reads the ascent out
(docs/ros.md, "Nav2's interfaces"). The driving planner is not touched. Outcomes are named as
Nav2's ``ComputePathToPose`` error codes, so the node maps them one to one.
"""

from dataclasses import dataclass
import math
import time
from typing import Optional, Tuple

from neurodyn_nav.core.field import GoalError, NeuralField
from neurodyn_nav.core.planner import Planner

Pose = Tuple[float, float, Optional[float]]  # (x [m], y [m], yaw [rad] or None)

NONE = 'NONE'
START_OUTSIDE_MAP = 'START_OUTSIDE_MAP'
GOAL_OUTSIDE_MAP = 'GOAL_OUTSIDE_MAP'
START_OCCUPIED = 'START_OCCUPIED'
GOAL_OCCUPIED = 'GOAL_OCCUPIED'
TIMEOUT = 'TIMEOUT'
NO_VALID_PATH = 'NO_VALID_PATH'
UNKNOWN = 'UNKNOWN'
#: the most lattice steps a path is read out over
MAX_STEPS = 1_000_000


@dataclass
class PathResult:
    """A path query's outcome: the poses from start to goal, or an error and its reason."""

    error: str = NONE               # NONE or one of the names above
    reason: str = ''
    poses: tuple = ()               # ((x, y, yaw), ...) [m, rad], start to goal
    length: float = 0.0             # [m] along the poses
    updates: int = 0                # network updates run
    seconds: float = 0.0            # [s] compute time

    @property
    def ok(self) -> bool:
        """Return True when the query found a path."""
        return self.error == NONE


class PathQuery:
    """Path queries over a :class:`Planner`'s world, each on a field of its own."""

    def __init__(self, planner: Planner) -> None:
        """Serve queries over ``planner``'s world (read, never changed)."""
        self._planner = planner
        self._field = None  # the last query's field (tests read it)

    def compute(self, start: Pose, goal: Pose, *, budget: float = 5.0) -> PathResult:
        """
        Return the path from ``start`` to ``goal`` on the landscape of ``goal``.

        ``budget`` [s]: compute time allowed (TIMEOUT past it). A start yaw of None counts as
        0. The start is the neuron nearest to it (the lattice's); the path ends at the target
        neuron, and at the goal's own point when that lies in the target cell.
        """
        began = time.perf_counter()
        planner = self._planner
        if planner.world is None or planner.field is None:
            return PathResult(UNKNOWN, 'no map yet: a path needs a map first')
        g = planner.field.geometry
        for name, pose, off, occupied in (('start', start, START_OUTSIDE_MAP, START_OCCUPIED),
                                          ('goal', goal, GOAL_OUTSIDE_MAP, GOAL_OCCUPIED)):
            x, y = pose[0], pose[1]
            if not (math.isfinite(x) and math.isfinite(y)) or g.cell_of(x, y) is None:
                return PathResult(off, f'{name} ({x:.3f}, {y:.3f}) is off the map')
        mask = planner.planning_mask()
        for name, pose, code in (('start', start, START_OCCUPIED), ('goal', goal, GOAL_OCCUPIED)):
            ix, iy = g.cell_of(pose[0], pose[1])
            if mask[iy, ix]:
                return PathResult(code, f'{name} ({pose[0]:.3f}, {pose[1]:.3f}) is inside an '
                                  f'obstacle or within robot_radius of one (cell {ix}, {iy})')
        # a field from rest for each query: activity left by an earlier query's target decays
        # for ever in the log domain and would keep the field from settling
        field = self._field = NeuralField(g, planner.field_params)
        field.set_obstacles(mask)
        try:
            field.set_target(goal[0], goal[1], goal[2])
        except GoalError as error:
            return PathResult(GOAL_OCCUPIED, str(error))
        start_neuron = field.neuron_of(start[0], start[1],
                                       0.0 if start[2] is None else start[2])
        first = field.iterations
        threads = planner.field_params.spread_threads
        sweeping = planner.field_params.cold_start == 'sweep' and field.can_sweep
        if sweeping:  # to the same fixed point in far fewer passes (decision 23)
            field.begin_sweeps(toward=start_neuron)
        while True:
            # the ascent of the settled landscape: the first ascent to reach the target is the
            # transient's, which can be much longer (1.5 x the optimum on a generated world)
            if field.settled and field.in_reach(start_neuron):
                neurons = field.rollout(start_neuron, MAX_STEPS)
                if field.at_target(neurons[-1]):
                    break
            if field.unreachable_from(start_neuron):
                return PathResult(NO_VALID_PATH, 'the activity of the goal stopped spreading '
                                  'without reaching the start: no path on the lattice',
                                  updates=field.iterations - first,
                                  seconds=time.perf_counter() - began)
            if time.perf_counter() - began > budget:
                return PathResult(TIMEOUT, f'no whole path within {budget:g} s of compute',
                                  updates=field.iterations - first,
                                  seconds=time.perf_counter() - began)
            if sweeping:
                field.sweep(1)
            else:
                field.update(1, threads=threads)
        poses = [field.pose_of(n) for n in neurons]
        if g.cell_of(goal[0], goal[1]) == g.cell_of(*poses[-1][:2]):
            poses[-1] = (float(goal[0]), float(goal[1]),
                         poses[-1][2] if goal[2] is None else float(goal[2]))
        length = sum(math.dist(a[:2], b[:2]) for a, b in zip(poses, poses[1:]))
        return PathResult(poses=tuple(poses), length=length, updates=field.iterations - first,
                          seconds=time.perf_counter() - began)


def remaining_length(planner: Planner) -> Optional[float]:
    """
    Return the length [m] of the ascent from the planner's present location to its goal.

    The driving planner's own landscape, read out to the target (Nav2's ``distance_remaining``
    along the plan); None while there is no goal, no present location, or the ascent does not
    reach the target yet.
    """
    field, present, goal = planner.field, planner.present, planner.goal
    if field is None or present is None or goal is None or field.target_cell is None:
        return None
    neurons = field.rollout(present, MAX_STEPS)
    if not field.at_target(neurons[-1]):
        return None
    poses = [field.pose_of(n) for n in neurons] + [goal]
    return sum(math.dist(a[:2], b[:2]) for a, b in zip(poses, poses[1:]))
