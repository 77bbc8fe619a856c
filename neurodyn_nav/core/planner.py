"""
The planner as the nodes and the runner use it: world + neural field + present location.

One object holds the static map, the dynamic obstacle layer, the goal and the robot's present
location, runs the network in cycles, and reads out the command location (eqn 7) and the rollout
ahead. The ROS planner node and the headless runner both drive this class; neither re-implements
any of it. Bad input raises ValueError (MapError, GoalError) and leaves the planner as it was.
"""

import collections
from dataclasses import dataclass
import math
import time

from neurodyn_nav.core.field import (FieldParams, GoalError, NeuralField, prepare_kernel,
                                     SWEEP_ORDERS)
from neurodyn_nav.core.lattice import MOTION_NAMES
from neurodyn_nav.core.robot import CURVATURE_MARGIN
from neurodyn_nav.core.world import (coarse_geometry, downsample, downsample_changed,
                                     downsample_factor, MapError, OccupancyMap, World)
import numpy as np

WAITING_FOR_MAP = 'waiting for map'
WAITING_FOR_GOAL = 'waiting for goal'
WAITING_FOR_POSE = 'waiting for odometry'
WAITING_FOR_ACTIVITY = 'waiting for activity'
PLANNING = 'planning'
REACHED = 'reached'
UNREACHABLE = 'unreachable'
COLLIDED = 'collided'
CANCELLED = 'cancelled'
REFUSED = 'refused'
#: Every state a :class:`PlanStatus` can be in (the status message of ``planner_status``).
STATES = (WAITING_FOR_MAP, WAITING_FOR_GOAL, WAITING_FOR_POSE, WAITING_FOR_ACTIVITY, PLANNING,
          REACHED, UNREACHABLE, COLLIDED, CANCELLED, REFUSED)
#: States in which the planner has no goal (a scenario driver sends it again).
NO_GOAL_STATES = (WAITING_FOR_MAP, WAITING_FOR_GOAL)
#: The reason of an UNREACHABLE status while the obstacle layer covers the goal.
GOAL_BLOCKED = 'the obstacles cover the goal'
#: The reason of an UNREACHABLE status while the robot stands in an (inflated) obstacle cell.
ROBOT_IN_OBSTACLE = 'the robot is inside an obstacle (or within robot_radius of one)'
#: Largest field (cells x headings) a map may give: about 20 bytes a neuron while it plans, so
#: about 1 GiB (docs/robustness.md); a larger map is refused with a MapError.
MAX_NEURONS = 50_000_000
#: the most sweeps a cold start runs (decision 23; about 40 settle a 100 m map at 0.2 m)
SETTLE_SWEEPS = 200
#: a field of at most this many neurons is swept until it settles after the first command; a
#: larger one four sweeps (every order), then the synchronous update: a sweep of 1 M neurons
#: takes about 25 ms here, half of a 20 Hz cycle (decision 23)
SETTLE_NEURONS = 1_000_000
#: a caught moving goal (:meth:`Planner.move_goal`) is followed again once it is this many
#: xy_goal_tolerances from the robot
FOLLOW_AGAIN = 2.0


def car_planning_resolution(car, n_theta=24, *, step_cells=1.0, margin=CURVATURE_MARGIN):
    """
    Return the planning resolution [m] on which one lattice motion is a feasible arc of ``car``.

    A lattice turn changes the heading by one bin (2 pi / ``n_theta``) over ``step_cells``
    cells, a curvature of ``(2 pi / n_theta) / (step_cells * resolution)``; the car (a
    :class:`neurodyn_nav.core.robot.CarParams`) turns ``margin`` times tighter than the lattice
    (docs/planner.md, decision 15), so the cell is ``margin (2 pi / n_theta) / (step_cells
    k_max)``: 1.0 m for the default car (l = 1 m, phi_max 0.60 rad) at 24 headings, 0.2 m for a
    car of l = 0.2 m with the same steering angle (docs/planner.md, decision 22).
    """
    return margin * (2.0 * math.pi / n_theta) / (step_cells * car.k_max)


def within_goal(x, y, yaw, goal, tolerance, yaw_tolerance):
    """
    Return True when pose (x, y, yaw) [m, rad] is within the tolerances of ``goal``.

    ``goal`` is (x, y, yaw or None); None means any heading. The one goal test of the closed
    loop: the planner's reached test and the scenario driver's judge both use it.
    """
    gx, gy, gyaw = goal
    if math.hypot(x - gx, y - gy) > tolerance:
        return False
    return gyaw is None or abs(math.remainder(yaw - gyaw, 2 * math.pi)) <= yaw_tolerance


@dataclass
class PlanStatus:
    """The outcome of one planner cycle."""

    state: str
    command: tuple = None     # (x, y, yaw) [m, rad] of the next command location, or None
    plan: tuple = ()          # rollout poses ((x, y, yaw), ...), starting at the present location
    present: tuple = None     # (x, y, yaw) of the present neuron
    ms_per_update: float = 0.0
    iterations: int = 0
    reason: str = ''          # why the goal is unreachable (e.g. GOAL_BLOCKED), or ''


class Planner:
    """World, field, goal and present location; :meth:`cycle` runs the network and reads it out."""

    def __init__(self, field_params=None, *, robot_radius=0.0, unknown_is_obstacle=True,
                 horizon=12, xy_goal_tolerance=0.0, yaw_goal_tolerance=math.pi / 4,
                 planning_resolution=None):
        """
        Create an empty planner (no map yet).

        ``planning_resolution`` [m]: the field's cell (Nav2 Smac's ``downsample_costmap``); a
        map of finer cells is reduced by the largest integer factor that keeps the coarse cell
        no larger, conservatively (a coarse cell is an obstacle if any fine cell is, after
        inflation: :func:`neurodyn_nav.core.world.downsample`). Goals, poses, commands and plans
        stay in map coordinates. None (or a value at or below the map's resolution): the map's
        own resolution, the paper (docs/planner.md, decision 22).

        ``robot_radius`` [m] inflates obstacles; ``horizon`` [steps] is the rollout length.
        ``xy_goal_tolerance`` [m] > 0 also counts a tracked pose (:meth:`track_pose`) within
        that distance of the goal, and within ``yaw_goal_tolerance`` [rad] of its heading when the
        goal has one, as reached; 0 keeps the lattice rule (present neuron = target neuron).
        """
        self.field_params = (field_params or FieldParams()).validate()
        prepare_kernel(self.field_params)  # in the background, ready by the first map
        if not (math.isfinite(robot_radius) and robot_radius >= 0.0):
            raise ValueError(f'robot_radius must be >= 0, got {robot_radius!r}')
        if not isinstance(horizon, int) or horizon < 1:
            raise ValueError(f'horizon must be an integer >= 1, got {horizon!r}')
        self.robot_radius = float(robot_radius)
        self.unknown_is_obstacle = bool(unknown_is_obstacle)
        self.horizon = horizon
        if not (math.isfinite(xy_goal_tolerance) and xy_goal_tolerance >= 0.0):
            raise ValueError(f'xy_goal_tolerance must be >= 0, got {xy_goal_tolerance!r}')
        self.xy_goal_tolerance = float(xy_goal_tolerance)
        self.yaw_goal_tolerance = float(yaw_goal_tolerance)
        downsample_factor(1.0, planning_resolution)  # a bad value raises here
        self.planning_resolution = planning_resolution
        self.factor = 1           # fine cells per planning cell along x and y
        self._pose = None       # last tracked pose (x, y, yaw)
        self.world = None
        self.field = None
        self.goal = None        # (x, y, yaw or None)
        self.present = None     # neuron (k, iy, ix)
        self._dynamic = None    # (data int8 [iy, ix], GridGeometry) as last given
        self._sensed = None     # bool [iy, ix] of the map's shape as last given (set_sensed)
        self.goal_blocked = False  # the obstacles cover the goal: the field has no target
        self._cold = False  # a new goal or field whose activity has not reached the robot yet
        self._sweeping = None  # this cold start runs sweeps (True), updates (False), undecided
        self._swept_out = False  # its sweeps have ended: the synchronous update is the rule
        self._last_planning = None  # (world's occupied, its reduction) of planning_mask
        #: [cells] at a cusp the present location advances once the robot is this close to it
        #: along the motion (docs/closed_loop.md, decision 5); None: the paper-era reach rule
        self.cusp_reach = 0.1
        #: [rad] the car takes the target as its present location (and drives the last metres
        #: straight) only while the goal point lies within this angle of its axis, ahead or
        #: behind, or within the goal tolerances (decision 7, docs/closed_loop.md); None: as
        #: soon as it reaches the target's cell (issue 13)
        self.approach_angle = math.pi / 4
        #: the present location's visit to one neuron that counts as hunting (:attr:`hunting`,
        #: decision 8, docs/closed_loop.md); None: never (the paper)
        self.hunt_visits = 3
        self._visits = collections.Counter()  # present neurons since the last change
        #: (state, reason) that holds the robot until a new goal (docs/ros.md, goals): REACHED
        #: (a reached goal is done), COLLIDED (also released by :meth:`placed`) or CANCELLED
        self.halt = None

    # ----------------------------------------------------------------------------- inputs
    def set_map(self, occupancy_map):
        """
        Set the static map; rebuild the field when the geometry changes, else keep it.

        Returns True when the goal had to be dropped (off the new map or inside a static
        obstacle; a goal under the dynamic layer is kept, blocked).
        """
        if not isinstance(occupancy_map, OccupancyMap):
            raise MapError(f'expected an OccupancyMap, got {type(occupancy_map).__name__}')
        factor = downsample_factor(occupancy_map.geometry.resolution, self.planning_resolution)
        g = coarse_geometry(occupancy_map.geometry, factor)
        headings = int(self.field_params.n_theta)
        if g.nx * g.ny * headings > MAX_NEURONS:
            raise MapError(f'map of {g.nx} x {g.ny} cells x {headings} headings = '
                           f'{g.nx * g.ny * headings:,} neurons is more than the planner takes '
                           f'({MAX_NEURONS:,}, about 1 GiB): use a coarser resolution or a '
                           'smaller map')
        world = World(occupancy_map, robot_radius=self.robot_radius,
                      unknown_is_obstacle=self.unknown_is_obstacle)
        same = self.field is not None and self.field.geometry == g
        field = self.field if same else NeuralField(g, self.field_params)
        goal = self.goal
        static = downsample(world.occupied(), factor)  # the static map only
        cell = None if goal is None else g.cell_of(goal[0], goal[1])
        if goal is not None and (cell is None or static[cell[1], cell[0]]):
            field.clear_target()  # keep the map, drop a goal now off it or inside an obstacle
            goal = None
        if self._dynamic is not None:
            world.set_layer(*self._dynamic)
        if self._sensed is not None and self._sensed.shape == world.static_mask.shape and (
                self.world is None or self.world.geometry == world.geometry):
            world.set_sensed(self._sensed)
        else:
            self._sensed = None  # sensed over another geometry: gone with it
        dropped = self.goal is not None and goal is None
        self.world, self.field, self.goal, self.factor = world, field, goal, factor
        if not same:
            self.present = None
            self._cold = True
            self._sweeping = None
            self._swept_out = False
            self.goal_blocked = False
        self._visits.clear()
        self._apply_obstacles(retarget=not same)
        return dropped

    def _apply_obstacles(self, *, retarget=False):
        """
        Give the field the world's obstacles; the goal is blocked while they cover it.

        Obstacles are never refused for covering the goal (docs/closed_loop.md, decision 1):
        the field's target is cleared while the goal cell is covered (the planner reports
        UNREACHABLE with reason GOAL_BLOCKED and the robot stops) and set again once the cell
        is free. The world and the field therefore always hold the same obstacles.
        """
        occupied = self.planning_mask()
        goal = self.goal
        covered = goal is not None and not self._free_cell(occupied, goal[0], goal[1])
        if covered and self.field.target_cell is not None:
            self.field.clear_target()
        if self.field.set_obstacles(occupied):
            # a new landscape: the ascent may come back the way it went (a layer sent again
            # unchanged is not one, or a layer republished at 5 Hz would hide any hunting)
            self._visits.clear()
        if goal is not None and not covered and (self.goal_blocked or retarget):
            self.field.set_target(*goal)
        self.goal_blocked = covered

    def planning_mask(self):
        """Return the field's obstacles: the world's, inflated, reduced by :attr:`factor`."""
        occupied = self.world.occupied()
        last = self._last_planning
        if last is not None and last[0] is occupied:
            return last[1]
        coarse = (downsample(occupied, self.factor) if last is None or
                  last[1].shape != self.field.obstacles.shape or last[0].shape != occupied.shape
                  else downsample_changed(occupied, last[0], last[1], self.factor))
        coarse.flags.writeable = False  # kept for the next change: read-only
        self._last_planning = (occupied, coarse)
        return coarse

    def _free_cell(self, mask, x, y):
        cell = self.field.geometry.cell_of(x, y)
        return cell is not None and not mask[cell[1], cell[0]]

    def set_obstacles(self, data, geometry):
        """
        Replace the dynamic layer with grid ``data`` [iy, ix] in ``geometry``.

        Cells of ``OCCUPIED_THRESHOLD`` (50) or more are obstacles; an empty grid (no occupied
        cell) clears the layer. A layer that covers the goal is taken: the goal is then blocked
        (:attr:`goal_blocked`, status UNREACHABLE with reason GOAL_BLOCKED) until the layer
        clears or a new goal comes. Returns True when the goal is blocked.
        """
        data = np.asarray(data)
        if data.shape != (geometry.ny, geometry.nx):
            raise MapError(f'obstacle grid data has shape {data.shape}, expected '
                           f'{(geometry.ny, geometry.nx)}')
        self._dynamic = (data.copy(), geometry)
        if self.world is None:
            return False
        self.world.set_layer(data, geometry)
        self._apply_obstacles()
        return self.goal_blocked

    def set_sensed(self, mask) -> bool:
        """
        Replace the sensed layer (a laser scan's: :class:`neurodyn_nav.core.sensing.ScanLayer`).

        ``mask``: bool ``[iy, ix]`` of the map's shape; None or empty clears it. The layer is
        ORed into the world's obstacles, independent of the map and of :meth:`set_obstacles`;
        the field is given the new obstacles only when they changed. Returns True when the goal
        is blocked, as :meth:`set_obstacles`.
        """
        if mask is not None and np.size(mask) == 0:
            mask = None
        if mask is not None:
            mask = np.array(mask, dtype=bool)
        if self.world is None:
            self._sensed = mask
            return False
        if self.world.set_sensed(mask):  # raises MapError on a wrong shape, before any change
            self._apply_obstacles()
        self._sensed = mask
        return self.goal_blocked

    def set_goal(self, x, y, yaw=None):
        """Set the goal (yaw None: any heading); raises GoalError and keeps the old goal."""
        if self.field is None:
            raise GoalError('no map yet: a goal needs a map first')
        try:
            self.field.set_target(x, y, yaw)
        except GoalError as error:
            if error.kind != GoalError.IN_OBSTACLE:
                raise
            raise GoalError(f'{error}: {self.what_blocks(x, y)}', kind=error.kind) from None
        self.goal = (float(x), float(y), None if yaw is None else float(yaw))
        self._cold = True
        self._sweeping = None
        self._swept_out = False
        self.goal_blocked = False
        self.halt = None
        self._visits.clear()

    def what_blocks(self, x: float, y: float) -> str:
        """
        Return what blocks the point (x, y) [m]: an obstacle, the inflation or the planning grid.

        With the clearance found (between map cell centres, the inflation's rule) and the one
        needed (``robot_radius``), so that a refused goal says why (issue 22).
        """
        world = self.world
        g = world.geometry
        cell = g.cell_of(x, y)
        if cell is None:
            return 'off the map'
        ix, iy = cell
        raw = world.raw_mask()
        if raw[iy, ix]:
            if world.added_mask[iy, ix]:
                return "an obstacle of the layer on 'obstacles'"
            return "the map's obstacle" if world.known_mask[iy, ix] else 'an obstacle the scan saw'
        reach = int(math.ceil((self.robot_radius + 2.0 * self.factor * g.resolution)
                              / g.resolution))
        y0, x0 = max(0, iy - reach), max(0, ix - reach)
        rows, cols = np.nonzero(raw[y0:iy + reach + 1, x0:ix + reach + 1])
        clearance = float(np.hypot(rows + y0 - iy, cols + x0 - ix).min() * g.resolution) \
            if len(rows) else math.inf
        found = f'{clearance:.2f} m' if math.isfinite(clearance) else \
            f'more than {reach * g.resolution:.2f} m'
        if world.occupied()[iy, ix]:
            return (f'the inflation: {found} from the nearest obstacle (between cell centres), '
                    f'more than robot_radius {self.robot_radius:g} m needed')
        return (f'the planning grid: its {self.factor * g.resolution:g} m cell holds a map cell '
                f'within robot_radius {self.robot_radius:g} m of an obstacle (the coarse '
                f'reduction), though the goal itself is {found} from the nearest one')

    def move_goal(self, x, y, yaw=None):
        """
        Move the goal to (x, y, yaw) as one goal that walks (a target that moves, the paper's).

        The target input moves and the landscape is kept: no cold start, and the hunting count
        stays. A caught (reached) goal holds until it is :data:`FOLLOW_AGAIN` tolerances from the
        robot, then the robot follows it again. A goal in the same cell, of the same heading bin,
        only updates the point the last metres and the tolerances aim at. Raises GoalError (off
        the map, in an obstacle: the goal stays where it was); with no goal yet it is
        :meth:`set_goal`.
        """
        if self.goal is None or self.field is None:
            return self.set_goal(x, y, yaw)
        g, old = self.field.geometry, self.goal[2]
        same_heading = (yaw is None) == (old is None) and (
            yaw is None or self.field.heading_bin(yaw) == self.field.heading_bin(old))
        if g.cell_of(x, y) != g.cell_of(self.goal[0], self.goal[1]) or not same_heading:
            self.field.set_target(x, y, yaw)
        self.goal = (float(x), float(y), None if yaw is None else float(yaw))
        if self.halt is not None and self.halt[0] == REACHED and self._pose is not None and \
                math.hypot(self._pose[0] - x, self._pose[1] - y) > \
                FOLLOW_AGAIN * self.xy_goal_tolerance:
            # caught, and the target has walked on: follow it (the hysteresis keeps the state
            # from flipping between reached and planning at each message)
            self.halt = None

    def cancel_goal(self, reason: str = 'the goal was cancelled'):
        """Drop the goal: status CANCELLED (``reason``), the robot stops, until a new goal."""
        if self.field is not None:
            self.field.clear_target()
        self.goal = None
        self.goal_blocked = False
        self.halt = (CANCELLED, f'{reason}: the robot stops until a new goal')

    def refuse_goal(self, reason: str) -> None:
        """
        Refuse a goal (off the map, inside an obstacle): status REFUSED until a new goal.

        As in Nav2, a new goal replaces the old one even when it fails: the old goal is given up
        and the robot stops, and the status says why (``reason``, with the refused goal), so
        that its sender sees it (docs/ros.md, "Goals").
        """
        if self.field is not None:
            self.field.clear_target()
        self.goal = None
        self.goal_blocked = False
        self.halt = (REFUSED, reason)

    def collided(self, reason='the robot entered an obstacle cell'):
        """Stop for a collision: status COLLIDED until the robot is placed anew or a new goal."""
        self.halt = (COLLIDED, f'{reason}: nothing drives until a new initial pose or goal')

    def placed(self):
        """Take a new placement (an initial pose): a collision is over, a done goal stays done."""
        if self.halt is not None and self.halt[0] == COLLIDED:
            self.halt = None

    def set_pose(self, x, y, yaw):
        """Set the robot's present location to the neuron nearest to (x, y, yaw) [m, rad]."""
        self.present = self._nearest(x, y, yaw)
        self._visits.clear()

    def _nearest(self, x, y, yaw):
        """Return the neuron nearest to a pose; raise ValueError on a bad or off-map pose."""
        for name, value in (('x', x), ('y', y), ('yaw', yaw)):
            if not math.isfinite(value):
                raise ValueError(f'pose {name} must be finite, got {value!r}')
        if self.field is None:
            raise MapError('no map yet: cannot place the robot')
        neuron = self.field.neuron_of(x, y, yaw)
        if neuron is None:
            raise ValueError(f'pose ({x:.3f}, {y:.3f}) is off the map')
        return neuron

    def _direction(self, a, b):
        """Return 'forward' or 'backward': the direction of the motion from neuron a to b."""
        slot = next((slot for slot, n in self.field.neighbours(a) if n == b), None)
        return None if slot is None else MOTION_NAMES[slot].split('-')[0]

    def _is_cusp(self, present, nxt):
        """Return True when the ascent reverses its direction at ``nxt``."""
        after = self.field.next_location(nxt)
        if after is None or self.field.at_target(nxt):
            return False
        return self._direction(present, nxt) != self._direction(nxt, after)

    def track_pose(self, x, y, yaw, *, reach=1.0, resync=1.5, resync_heading=math.pi / 4):
        """
        Follow the robot's pose along the lattice: the closed loop's present location.

        The paper's rule: once the robot reaches its command location, that location becomes
        the new present location. The present neuron (with its lattice heading) therefore
        advances along the ascent while the robot has reached the next command location (within
        ``reach`` cells, or past it along the motion); only when the robot is more than
        ``resync`` cells or ``resync_heading`` [rad] away from the present neuron is the present
        location re-synchronised to the neuron nearest to the pose. Rounding the pose every
        cycle instead would lose the lattice heading of a turn whose end point lies in the same
        row of cells, and the robot would never turn.
        """
        nearest = self._nearest(x, y, yaw)
        self._pose = (float(x), float(y), float(yaw))
        before = self.present
        if self.present is None:
            self.present = nearest
            self._visits[nearest] += 1
            return self.present
        res = self.field.geometry.resolution
        for _ in range(8):
            if self.field.at_target(self.present):
                break
            nxt = self.field.next_location(self.present)
            if nxt is None:
                break
            px, py, _ = self.field.pose_of(self.present)
            qx, qy, _ = self.field.pose_of(nxt)
            seg = (qx - px) ** 2 + (qy - py) ** 2
            along = (x - px) * (qx - px) + (y - py) * (qy - py)
            if self.cusp_reach is not None and self._is_cusp(self.present, nxt):
                # decision 5 (docs/closed_loop.md): at a cusp the car must get there along
                # the motion (where the controller ends its run), not merely within a cell
                arrived = along >= seg - self.cusp_reach * res * math.sqrt(seg) and \
                    math.hypot(x - qx, y - qy) <= resync * res
            else:
                arrived = math.hypot(x - qx, y - qy) <= reach * res or along >= seg
            if arrived and self.field.at_target(nxt) and not self._may_finish(x, y, yaw):
                arrived = False  # decision 7 (docs/closed_loop.md): not beside the goal
            if arrived:
                self.present = nxt
            else:
                break
        px, py, pyaw = self.field.pose_of(self.present)
        heading_off = abs(math.remainder(yaw - pyaw, 2.0 * math.pi))
        if math.hypot(x - px, y - py) > resync * res or heading_off > resync_heading:
            self.present = nearest
        if self.present != before:
            self._visits[self.present] += 1
        return self.present

    @property
    def hunting(self):
        """
        Return True when the present location came back to one neuron :attr:`hunt_visits` times.

        Counted since the last goal, map, recovery, :meth:`set_pose` or obstacle layer that
        changed the obstacles. In a landscape that does not change, the ascent never comes back
        to a neuron; a car that does is cycling through re-synchronisations (it reaches each
        command location only within the reach, a cell off, and is put back on a neuron it held
        before), and the progress check never sees it: it keeps moving. The runner and the
        planner node treat it as a failed progress check (docs/closed_loop.md, decision 8).
        """
        return self.hunt_visits is not None and bool(self._visits) and \
            max(self._visits.values()) >= self.hunt_visits

    def recover(self, x, y, yaw):
        """
        Replan from where the robot stands: the present location is the neuron nearest the pose.

        The recovery of the closed loop's progress check (docs/closed_loop.md, decision 4).
        """
        self.set_pose(x, y, yaw)
        self._pose = (float(x), float(y), float(yaw))
        return self.present

    def _within_goal(self, x, y, yaw):
        """Return True when pose (x, y, yaw) is within the goal tolerances."""
        return within_goal(x, y, yaw, self.goal, self.xy_goal_tolerance,
                           self.yaw_goal_tolerance)

    def pose_at_goal(self):
        """Return True when the last tracked pose is within the goal tolerances."""
        if self.goal is None or self._pose is None or self.xy_goal_tolerance <= 0.0:
            return False
        return self._within_goal(*self._pose)

    def _settles_short(self, neurons, *, near=0.5):
        """
        Return True when the robot may stop at the present lattice location (decision 17).

        The present location is within the goal tolerances, the tracked pose is within ``near``
        cells of it, and the lattice path on from it has a cusp (it changes between forward and
        backward motions): a car would need a K-turn of several cusps to shift by a cell that
        the tolerance already accepts, and it may never finish one.
        """
        if self.xy_goal_tolerance <= 0.0 or self._pose is None or len(neurons) < 2:
            return False
        px, py, pyaw = self.field.pose_of(neurons[0])
        x, y, _ = self._pose
        if math.hypot(x - px, y - py) > near * self.field.geometry.resolution or \
                not self._within_goal(px, py, pyaw):
            return False
        directions = set()
        for a, b in zip(neurons, neurons[1:]):
            slot = next(slot for slot, n in self.field.neighbours(a) if n == b)
            directions.add(MOTION_NAMES[slot].split('-')[0])
        return len(directions) > 1

    def _arrive(self, present, stats, neurons=()):
        """
        Return REACHED at the target (or settled short of it), or a plan for the last metres.

        With ``xy_goal_tolerance`` > 0 and a tracked pose, "reached" means the pose is within
        both tolerances (issue 13: the lattice target alone once said reached 0.945 m from the goal
        and 45 degrees off); until it is, the plan is the straight segment from the robot to the
        goal point at the goal's heading (or the robot's, for any heading), which the controller
        drives forward or in reverse. Without a tolerance the lattice rule stands (the paper).
        """
        if self.xy_goal_tolerance <= 0.0 or self._pose is None:
            self.halt = (REACHED, '')  # a reached goal is done
            return PlanStatus(REACHED, command=present, plan=(present,), present=present, **stats)
        x, y, yaw = self._pose
        gx, gy, gyaw = self.goal
        if gyaw is not None and len(neurons) > 1 and abs(math.remainder(
                yaw - gyaw, 2 * math.pi)) > self.yaw_goal_tolerance:
            # a straight segment cannot turn the car: the lattice's K-turn goes on
            # (docs/closed_loop.md, decision 5; rooms seed 6 sat at the goal point 0.95 rad off)
            plan = tuple(self.field.pose_of(n) for n in neurons)
            return PlanStatus(PLANNING, command=plan[1], plan=plan, present=present, **stats)
        heading = yaw if gyaw is None else gyaw
        plan = ((x, y, heading), (gx, gy, heading))
        return PlanStatus(PLANNING, command=plan[1], plan=plan, present=present, **stats)

    def _may_finish(self, x, y, yaw):
        """
        Return True when a car at pose (x, y, yaw) may take the target as its present location.

        It may when it is within the goal tolerances, or when the goal point lies within
        :attr:`approach_angle` of its axis (ahead or behind), so that the last metres (a straight
        segment, :meth:`_arrive`) can be driven, and the car's heading is within the goal's
        tolerance before and after it has turned onto the segment (suite seed 52: the segment
        turned it out, and K-turns round the goal followed). A goal point beside the car: after a
        K-turn that ended 0.8 m abeam of the goal, within the 1-cell reach of the target, the
        controller went back and forth over 0.05 m for 10 s, until the progress check (suite
        seeds 20, 36 and 98). The present location then stays short of the target, and once the
        car is more than ``resync`` from it, it is put on the neuron nearest to the car: the
        lattice drives the car round to the target (decision 7, docs/closed_loop.md).
        """
        if self.xy_goal_tolerance <= 0.0 or self.approach_angle is None or \
                self._within_goal(x, y, yaw):
            return True
        gx, gy, gyaw = self.goal
        dx, dy = gx - x, gy - y
        if math.hypot(dx, dy) < 0.05 * self.field.geometry.resolution:
            return True
        turn = math.remainder(math.atan2(dy, dx) - yaw, math.pi)  # axis to segment, +-pi/2
        if abs(turn) > self.approach_angle:
            return False
        # the controller turns the car onto the segment: its heading now and at the end must
        # both be within the goal's heading tolerance (a straight segment cannot turn it back)
        return gyaw is None or all(
            abs(math.remainder(heading - gyaw, 2 * math.pi)) <= self.yaw_goal_tolerance
            for heading in (yaw, yaw + turn))

    # ----------------------------------------------------------------------------- cycle
    def spreading(self):
        """
        Return True while the present target's activity has not reached the present location.

        After a goal or a new field (a map of another geometry), until the robot is in the
        landscape; False once it is, or once the activity has stopped spreading short of it
        (unreachable), and with no goal, no field or no present location. An obstacle change
        restarts the reach too (decision 7) but leaves the landscape around the robot: the
        robot follows it at the steady rate, and a callback is not kept waiting by the spreading
        (docs/planner.md, decision 20).
        """
        if not self._cold or self.field is None or self.goal is None or \
                self.present is None or self.goal_blocked:
            return False
        if self.field.in_reach(self.present):
            self._cold = False
            return False
        return not self.field.unreachable_from(self.present)

    def spread(self, budget, *, cost=0.0):
        """
        Run updates while :meth:`spreading`, until another would overrun ``budget`` [s].

        ``cost`` [s]: the expected cost of the first update (0: at least one update runs while
        spreading). Returns :meth:`spreading` afterwards.
        """
        deadline = time.perf_counter() + budget
        threads = self.field_params.spread_threads  # the robot waits: both cores (decision 20)
        while self.spreading() and time.perf_counter() + cost <= deadline:
            start = time.perf_counter()
            if self._sweeps_cold():
                self.field.sweep(1)
            else:
                self.field.update(1, threads=threads)
            cost = time.perf_counter() - start
        return self.spreading()

    def _sweeps_cold(self) -> bool:
        """Return True when this cold start runs by sweeps (decision 23; decided once)."""
        if self._sweeping is None:
            self._sweeping = (self.field_params.cold_start == 'sweep' and self.field.can_sweep)
            if self._sweeping:
                self.field.begin_sweeps(toward=self.present)
        return self._sweeping

    def cycle(self, updates=1, *, budget=0.0):
        """
        Run ``updates`` network updates and read out the command location and the plan.

        ``budget`` [s] > 0: while the activity has not reached the present location
        (:meth:`spreading`: the cold start after a goal, a map or a cut front), keep updating
        until it has, or until another update would overrun ``budget`` seconds of this call
        (docs/planner.md, decision 20). Once the robot is in the landscape, ``updates`` a cycle
        again. 0 keeps the paper's fixed rate.
        """
        if self.field is None:
            return PlanStatus(WAITING_FOR_MAP)
        if self.halt is not None:  # done, collided or cancelled: no updates, no plan
            present = None if self.present is None else self.field.pose_of(self.present)
            state, reason = self.halt
            return PlanStatus(state, command=present if state == REACHED else None,
                              plan=(present,) if present is not None else (), present=present,
                              reason=reason)
        if self.goal is None:
            if self.field.inputs_unsettled:
                # the obstacles' input settles before a goal comes, not in its cold start
                # (docs/planner.md, decision 20): a few updates, then none (work skipping)
                self.field.update(updates)
            return PlanStatus(WAITING_FOR_GOAL)
        began = time.perf_counter()
        if self.spreading() and self._sweeps_cold():
            self.field.sweep(1)  # a sweep is this cycle's pass (decision 23)
        elif self._sweeping and not self._swept_out and self.field.swept_from_zero and \
                self.field.sweeps < SETTLE_SWEEPS and (
                    self.field.sweeps < len(SWEEP_ORDERS) or
                    (self.field.size <= SETTLE_NEURONS and not self.field.settled)):
            # the robot is in the landscape: the sweeps go on, one a cycle, until every order
            # has run and, on a field of at most SETTLE_NEURONS, until the landscape has
            # settled, unless the obstacles or the target change first; the synchronous update
            # then follows (decision 23)
            self.field.sweep(1)
        else:
            self._swept_out = bool(self._sweeping)  # handed over: the synchronous rule stays
            self.field.update(updates)
        if budget > 0.0:
            spent = time.perf_counter() - began
            self.spread(budget - spent, cost=spent / max(1, updates))
        stats = {'ms_per_update': self.field.ms_per_update, 'iterations': self.field.iterations}
        if self.present is None:
            return PlanStatus(WAITING_FOR_POSE, **stats)
        present = self.field.pose_of(self.present)
        if self.goal_blocked:
            return PlanStatus(UNREACHABLE, present=present, plan=(present,), reason=GOAL_BLOCKED,
                              **stats)
        if self.pose_at_goal():
            self.halt = (REACHED, '')  # a reached goal is done
            return PlanStatus(REACHED, command=present, plan=(present,), present=present, **stats)
        if self.field.at_target(self.present):
            return self._arrive(present, stats)
        if self.field.unreachable_from(self.present):
            inside = not self._free_cell(self.planning_mask(), present[0], present[1])
            return PlanStatus(UNREACHABLE, present=present, plan=(present,),
                              reason=ROBOT_IN_OBSTACLE if inside else '', **stats)
        neurons = self.field.rollout(self.present, self.horizon)
        if len(neurons) < 2:
            return PlanStatus(WAITING_FOR_ACTIVITY, present=present, plan=(present,), **stats)
        if self._settles_short(neurons):
            return self._arrive(present, stats, neurons)
        plan = tuple(self.field.pose_of(n) for n in neurons)
        return PlanStatus(PLANNING, command=plan[1], plan=plan, present=present, **stats)
