"""
Things that move in a scenario: boxes on polylines, doors that close and open, a goal that walks.

Every position is a function of the run's time ``t`` [s] (simulated seconds from the start of the
run), so the headless runner and the ROS scenario driver move them alike (:class:`Motion`).
Positions are in the map frame [m] (REP 103); ROS-free (numpy only).
"""

from dataclasses import dataclass
import math
from typing import Optional, Sequence, Tuple

import numpy as np

#: How a track is driven past its last waypoint.
MODES = ('once', 'back_and_forth', 'loop')
#: [m] a goal this close to the last one is the same goal sent again (GoalStream)
SAME_PLACE = 1e-3
#: [Hz] how often the runner moves the boxes and the goal (the scenario driver's default rate)
RATE = 10.0
#: [s] the planner may be given each moving box over where it will be within this time
#: (RunOptions.motion_lookahead, the driver's motion_lookahead). 0, the paper's (obstacles where
#: they are, inflated by robot_radius): 0.5 s and 1 s helped no generated world
#: (docs/scenarios.md, "Moving things")
LOOKAHEAD = 0.0

Box = Tuple[float, float, float, float]


@dataclass(frozen=True)
class Track:
    """
    A point that follows a polyline of ``points`` at ``speed``, from the first waypoint at t = 0.

    ``once``: it stops at the last waypoint; ``back_and_forth``: it turns there and comes back,
    and so on; ``loop``: it goes on from the last waypoint to the first, round and round.
    """

    points: Tuple[Tuple[float, float], ...]  # [m] at least two distinct waypoints
    speed: float                             # [m/s] > 0
    mode: str = 'back_and_forth'

    def __post_init__(self) -> None:
        """Raise ValueError naming the fault."""
        if len(self.points) < 2:
            raise ValueError(f'a track needs at least 2 waypoints, got {len(self.points)}')
        if not (math.isfinite(self.speed) and self.speed > 0.0):
            raise ValueError(f'speed must be a finite number > 0, got {self.speed!r}')
        if self.mode not in MODES:
            raise ValueError(f'mode must be one of {list(MODES)}, got {self.mode!r}')
        if self.length <= 0.0:
            raise ValueError('the waypoints of a track must not all be the same point')

    @property
    def _vertices(self) -> np.ndarray:
        points = np.asarray(self.points, dtype=float)
        return np.vstack([points, points[:1]]) if self.mode == 'loop' else points

    @property
    def length(self) -> float:
        """Return the length [m] of one pass (with the closing leg for ``loop``)."""
        return float(np.hypot(*np.diff(self._vertices, axis=0).T).sum())

    def distance(self, t: float) -> float:
        """Return the distance [m] along one pass at time ``t`` [s] (folded by the mode)."""
        s, length = self.speed * max(0.0, t), self.length
        if self.mode == 'once':
            return min(s, length)
        if self.mode == 'loop':
            return s % length
        s %= 2.0 * length
        return s if s <= length else 2.0 * length - s

    def at(self, t: float) -> Tuple[float, float]:
        """Return the point (x, y) [m] at time ``t`` [s]."""
        vertices = self._vertices
        legs = np.hypot(*np.diff(vertices, axis=0).T)
        s = self.distance(t)
        ends = np.cumsum(legs)
        i = min(int(np.searchsorted(ends, s, side='left')), len(legs) - 1)
        into = s - (ends[i] - legs[i])
        f = 0.0 if legs[i] == 0.0 else min(1.0, max(0.0, into / legs[i]))
        a, b = vertices[i], vertices[i + 1]
        return float(a[0] + f * (b[0] - a[0])), float(a[1] + f * (b[1] - a[1]))

    def moving(self, t: float) -> bool:
        """Return True while the point moves (always, but for ``once`` past its end)."""
        return self.mode != 'once' or self.speed * t < self.length


@dataclass(frozen=True)
class MovingBox:
    """A box of ``size`` (width along x, height along y) [m] centred on a :class:`Track`."""

    size: Tuple[float, float]  # [m] > 0 each
    track: Track
    appear: float = 0.0            # [s] it is there from this time on
    disappear: float = math.inf    # [s] and gone from this time on

    def __post_init__(self) -> None:
        """Raise ValueError naming the fault."""
        if len(self.size) != 2 or not all(math.isfinite(v) and v > 0.0 for v in self.size):
            raise ValueError(f'size must be [width, height] > 0, got {list(self.size)!r}')
        if not (math.isfinite(self.appear) and self.appear >= 0.0):
            raise ValueError(f'appear must be a time >= 0 [s], got {self.appear!r}')
        if not self.disappear > self.appear:
            raise ValueError(f'disappear ({self.disappear}) must come after appear '
                             f'({self.appear})')

    def box_at(self, t: float) -> Optional[Box]:
        """Return the box (x0, y0, x1, y1) [m] at time ``t`` [s], or None while it is away."""
        if not self.appear <= t < self.disappear:
            return None
        x, y = self.track.at(t)
        w, h = self.size
        return (x - w / 2.0, y - h / 2.0, x + w / 2.0, y + h / 2.0)


@dataclass(frozen=True)
class PeriodicBox:
    """A box there for ``closed_for`` seconds of every ``period`` (a door), from ``phase``."""

    box: Box               # (x0, y0, x1, y1) [m]
    period: float          # [s] > 0
    closed_for: float      # [s] in (0, period)
    phase: float = 0.0     # [s] the first closing starts at t = phase (mod period)

    def __post_init__(self) -> None:
        """Raise ValueError naming the fault."""
        if not (math.isfinite(self.period) and self.period > 0.0):
            raise ValueError(f'period must be a time > 0 [s], got {self.period!r}')
        if not (math.isfinite(self.closed_for) and 0.0 < self.closed_for < self.period):
            raise ValueError(f'closed_for must lie in (0, period = {self.period}) [s], got '
                             f'{self.closed_for!r}')
        if not math.isfinite(self.phase):
            raise ValueError(f'phase must be a finite time [s], got {self.phase!r}')

    def box_at(self, t: float) -> Optional[Box]:
        """Return the box while it is closed at time ``t`` [s], else None."""
        return self.box if (t - self.phase) % self.period < self.closed_for else None


@dataclass(frozen=True)
class MovingGoal:
    """A goal that follows a :class:`Track` (a person to follow, a vehicle to meet)."""

    track: Track
    yaw: Optional[float] = None  # [rad] the goal's heading; None: any

    def at(self, t: float) -> Tuple[float, float, Optional[float]]:
        """Return the goal (x, y, yaw) at time ``t`` [s]."""
        x, y = self.track.at(t)
        return x, y, self.yaw


@dataclass
class GoalStream:
    """
    Goals that come as a stream are one goal that moves (a target streamed by a tracker).

    A goal that comes within ``window`` [s] of the last one and within ``distance`` [m] of it,
    but not at its very place, moves the goal (:meth:`neurodyn_nav.core.planner.Planner.
    move_goal`); any other is a new goal (docs/scenarios.md, "Moving things"). The same goal
    sent again is a new goal, as in Nav2 (a robot placed back at its start and sent the goal it
    had reached drives again). The planner node applies it to ``goal_pose``.
    """

    window: float = 1.0    # [s]
    distance: float = 2.0  # [m]

    def __post_init__(self) -> None:
        """Raise ValueError naming the fault; start with no goal."""
        for name in ('window', 'distance'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f'{name} must be a finite number >= 0, got {value!r}')
        self._last = None  # (x, y, t)

    def moves(self, x: float, y: float, t: float) -> bool:
        """Take a goal at (x, y) [m] that came at ``t`` [s]; return True when it moves the last."""
        last, self._last = self._last, (float(x), float(y), float(t))
        return last is not None and 0.0 <= t - last[2] <= self.window and \
            SAME_PLACE < math.hypot(x - last[0], y - last[1]) <= self.distance

    def forget(self) -> None:
        """Forget the last goal (cancelled, or a clock that jumped back)."""
        self._last = None


class Motion:
    """
    A scenario's moving obstacles and goal over a grid: the layer and the goal at a time.

    :meth:`layer` is what moves at ``t`` as obstacle cells (bool ``[iy, ix]``); with a
    ``lookahead`` [s] the boxes also cover where they will be within it (docs/scenarios.md,
    "Moving things"). :meth:`goal` is the moving goal at ``t``, or None.
    """

    def __init__(self, boxes: Sequence, goal: Optional[MovingGoal], geometry) -> None:
        """Hold ``boxes`` (MovingBox, PeriodicBox) and ``goal`` over ``geometry``."""
        self.boxes = tuple(boxes)
        self.moving_goal = goal
        self.geometry = geometry

    @classmethod
    def of(cls, scenario, geometry) -> 'Motion':
        """Return the motion of a :class:`neurodyn_nav.core.scenario.Scenario`."""
        return cls(tuple(scenario.moving_obstacles) + tuple(scenario.periodic_obstacles),
                   scenario.moving_goal, geometry)

    @property
    def active(self) -> bool:
        """Return True when anything moves (boxes or the goal)."""
        return bool(self.boxes) or self.moving_goal is not None

    def boxes_at(self, t: float, *, lookahead: float = 0.0) -> list:
        """Return the boxes (x0, y0, x1, y1) [m] there at ``t`` [s] and within ``lookahead``."""
        if not (math.isfinite(lookahead) and lookahead >= 0.0):
            raise ValueError(f'lookahead must be a time >= 0 [s], got {lookahead!r}')
        out = []
        for item in self.boxes:
            times = [t]
            if lookahead > 0.0 and isinstance(item, MovingBox):
                # samples half a cell apart along the way the box will go
                step = 0.5 * self.geometry.resolution / item.track.speed
                count = int(math.ceil(lookahead / step))
                times = list(t + np.linspace(0.0, lookahead, count + 1))
            elif lookahead > 0.0:
                times = [t, t + lookahead]  # a door is shut from lookahead before it shuts
            for when in times:
                box = item.box_at(when)
                if box is not None:
                    out.append(box)
        return out

    def layer(self, t: float, *, lookahead: float = 0.0) -> np.ndarray:
        """Return the cells [iy, ix] the boxes cover at ``t`` [s] (and within ``lookahead``)."""
        g = self.geometry
        mask = np.zeros((g.ny, g.nx), dtype=bool)
        for box in self.boxes_at(t, lookahead=lookahead):
            cells = g.box_slices(box)
            if cells is not None:
                mask[cells] = True
        return mask

    def goal(self, t: float):
        """Return where the moving goal is at ``t`` [s], (x, y, yaw); None when it stands."""
        return None if self.moving_goal is None else self.moving_goal.at(t)
