"""
The headless closed loop shared by the CLI, the benchmarks, the figures and the tests.

``tracking='none'``: the robot moves exactly to each command location (eqn 7), one lattice motion
per step, after ``updates_per_step`` network updates. While no neighbour has positive activity yet
(the activity front has not reached the robot) the robot waits; once the activity of the present
target has stopped spreading without reaching the robot, the target is reported unreachable.

``tracking='neural'|'conventional'``: see :func:`_run_tracking`; the planner's rollout is the
controller's desired path, the controller drives the car model, and the car's pose is the
planner's present location (paper section 1, last paragraph).

The rules of a run (events, step counting, the judge, the progress check) are those of
:mod:`neurodyn_nav.core.loop`, which the ROS scenario driver uses too; docs/closed_loop.md.

A scenario's ``hidden_obstacles`` are in the true world (collisions are judged on it: the map,
the events' boxes and the hidden boxes) but not on the planner's map. With
``RunOptions.sensing`` the closed loop scans the true world (:mod:`neurodyn_nav.core.sensing`)
and the scan's layer becomes the planner's sensed layer (docs/closed_loop.md, decision 10).
"""

from dataclasses import dataclass
import math
import time
from typing import Optional

from neurodyn_nav.core import loop
from neurodyn_nav.core import planner as plan_states
from neurodyn_nav.core.field import FieldParams, GoalError
from neurodyn_nav.core.footprint import Footprint
from neurodyn_nav.core.motion import LOOKAHEAD, Motion, RATE
from neurodyn_nav.core.planner import Planner
from neurodyn_nav.core.robot import CarParams, CarState, step
from neurodyn_nav.core.sensing import ObstacleLayerParams, ScanLayer, ScanParams, simulate_scan
from neurodyn_nav.core.tracking import tracking_metrics, TrackingController, TrackingParams
from neurodyn_nav.core.world import FREE, load_map, OCCUPIED, World
import numpy as np


@dataclass
class RunOptions:
    """Options of a headless run."""

    tracking: str = 'none'       # none | neural | conventional
    updates_per_step: int = 4    # network updates per command step (as the closed loop at 1 m/s)
    max_steps: int = 5000        # command steps before giving up
    max_updates: int = 0         # network updates before giving up (0: 20 * (nx + ny) + steps)
    horizon: int = 12            # rollout length handed to the controller [steps]
    control_dt: float = 0.01     # controller and car integration step [s]
    cycle_updates: int = 1       # network updates per planner cycle (closed loop; the planner
    #                              node's updates_per_cycle)
    cycle_period: float = 0.05   # planner cycle [s] (closed loop): the planner node's, 1 /
    #                              update_rate (20 Hz in config/neurodyn_nav.yaml)
    max_time: float = 0.0        # simulated time limit [s] (closed loop; 0: from max_updates)
    xy_goal_tolerance: float = 0.75  # [m] closed loop: the car within this of the goal position
    yaw_goal_tolerance: float = math.pi / 4  # [rad] and within this of its heading (if it has one)
    #                                  has reached (Nav2's names; the planner's and driver's too)
    robot_radius: float = None   # [m] inflation when the scenario gives none (None: closed loop
    #                              the parameter file's neural_field_planner.robot_radius, else 0)
    motion_lookahead: float = LOOKAHEAD  # [s] moving boxes over where they go (core/motion.py)
    required_movement_radius: float = loop.ProgressParams.required_movement_radius  # [m]
    movement_time_allowance: float = loop.ProgressParams.movement_time_allowance  # [s]
    planning_resolution: float = None  # [m] the field's cell (0: the map's own, the paper;
    #                                    None: closed loop the parameter file's, 1.0 = its car's
    #                                    (docs/planner.md, decision 22), else 0)
    footprint: Optional[Footprint] = None  # closed loop: the car's rectangle: collisions cover
    #                              it, and obstacles are inflated by its circumscribed radius
    #                              when the scenario gives no robot_radius (docs/ros.md)
    sensing: bool = False        # closed loop: a simulated lidar scans the true world and its
    #                              layer is the planner's sensed layer (decision 10)
    scan: ScanParams = None      # the simulated lidar (None: ScanParams())
    obstacle_layer: ObstacleLayerParams = None  # the scan's marking and clearing rules (None:
    #                                             ObstacleLayerParams())

    def validate(self):
        """Raise ValueError naming the first option out of range."""
        if self.tracking not in ('none', 'neural', 'conventional'):
            raise ValueError(f'tracking must be none, neural or conventional, got '
                             f'{self.tracking!r}')
        for name in ('updates_per_step', 'max_steps', 'horizon', 'cycle_updates'):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ValueError(f'{name} must be an integer >= 1, got {value!r}')
        if not isinstance(self.max_updates, int) or self.max_updates < 0:
            raise ValueError(f'max_updates must be an integer >= 0, got {self.max_updates!r}')
        if not (math.isfinite(self.max_time) and self.max_time >= 0.0):
            raise ValueError(f'max_time must be >= 0, got {self.max_time!r}')
        if not (math.isfinite(self.motion_lookahead) and self.motion_lookahead >= 0.0):
            raise ValueError(f'motion_lookahead must be >= 0, got {self.motion_lookahead!r}')
        for name in ('control_dt', 'cycle_period'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'{name} must be > 0, got {value!r}')
        if not (math.isfinite(self.xy_goal_tolerance) and self.xy_goal_tolerance >= 0.0):
            raise ValueError(f'xy_goal_tolerance must be >= 0, got {self.xy_goal_tolerance!r}')
        if not (math.isfinite(self.yaw_goal_tolerance)
                and 0.0 <= self.yaw_goal_tolerance <= math.pi):
            raise ValueError(f'yaw_goal_tolerance must be in [0, pi], got '
                             f'{self.yaw_goal_tolerance!r}')
        if self.robot_radius is not None and not (
                math.isfinite(self.robot_radius) and self.robot_radius >= 0.0):
            raise ValueError(f'robot_radius must be >= 0, got {self.robot_radius!r}')
        if self.planning_resolution is not None and not (
                math.isfinite(self.planning_resolution) and self.planning_resolution >= 0.0):
            raise ValueError(f'planning_resolution must be >= 0, got '
                             f'{self.planning_resolution!r}')
        loop.ProgressParams(self.required_movement_radius, self.movement_time_allowance)\
            .validate()
        if self.footprint is not None:
            if not isinstance(self.footprint, Footprint):
                raise ValueError(f'footprint must be a Footprint, got {self.footprint!r}')
            self.footprint.validate()
        if not isinstance(self.sensing, bool):
            raise ValueError(f'sensing must be true or false, got {self.sensing!r}')
        if self.sensing and self.tracking == 'none':
            raise ValueError('sensing needs a closed loop (tracking neural or conventional): '
                             'the lattice run has no simulated time to scan at')
        for name, kind in (('scan', ScanParams), ('obstacle_layer', ObstacleLayerParams)):
            value = getattr(self, name)
            if value is not None and not isinstance(value, kind):
                raise ValueError(f'{name} must be a {kind.__name__} or None, got {value!r}')
            if value is not None:
                value.validate()
        return self


def clearance(scenario, options):
    """
    Return the obstacle inflation [m] of a run: the scenario's, else the options', else default.

    The options' are the footprint's circumscribed radius when there is a footprint (as the
    planner node's), else ``robot_radius``. The default is the packaged parameter file's
    ``neural_field_planner.robot_radius`` in closed loop (the nodes' value:
    docs/closed_loop.md, decision 2) and 0 with ``tracking='none'`` (the robot sits exactly on
    the lattice).
    """
    if scenario.robot_radius is not None:
        return float(scenario.robot_radius)
    if options.footprint is not None:
        return float(options.footprint.circumscribed_radius)
    if options.robot_radius is not None:
        return float(options.robot_radius)
    if options.tracking == 'none':
        return 0.0
    from neurodyn_nav.core.config import packaged_params
    return float(packaged_params().run_options.robot_radius)


class Simulation:
    """A scenario's planner (world + field) and its pending events, shared by every mode."""

    def __init__(self, scenario, field_params=None, *, horizon=12, xy_goal_tolerance=0.0,
                 yaw_goal_tolerance=math.pi / 4, robot_radius=None, planning_resolution=None,
                 scan=None, obstacle_layer=None):
        """
        Load the scenario's map and set start and goal; raise ValueError on bad input.

        ``scan`` (ScanParams) turns the simulated lidar on (:meth:`sense`), with the layer rules
        ``obstacle_layer`` (ObstacleLayerParams, None: the defaults).
        """
        self.scenario = scenario
        params = field_params or FieldParams()
        params = FieldParams(**{**params.__dict__, 'n_theta': scenario.headings})
        if robot_radius is None:
            robot_radius = scenario.robot_radius or 0.0
        self.planner = Planner(params, robot_radius=robot_radius, horizon=horizon,
                               xy_goal_tolerance=xy_goal_tolerance,
                               yaw_goal_tolerance=yaw_goal_tolerance,
                               planning_resolution=planning_resolution)
        self.planner.set_map(load_map(scenario.map_path))
        self.world, self.field = self.planner.world, self.planner.field
        geometry = self.world.geometry
        self.hidden = np.zeros((geometry.ny, geometry.nx), dtype=bool)
        for box in scenario.hidden_obstacles:
            cells = geometry.box_slices(box)
            if cells is not None:
                self.hidden[cells] = True
        #: the true world, in which collisions are judged and the lidar scans: the planner's
        #: world itself unless there are hidden obstacles or a sensed layer
        self.truth = self.world
        if scenario.hidden_obstacles or scan is not None or scenario.moving_obstacles or \
                scenario.periodic_obstacles:
            self.truth = World(self.world.static_map, robot_radius=0.0,
                               unknown_is_obstacle=self.planner.unknown_is_obstacle)
            self.truth.set_dynamic(self.hidden)
        self.scan_params = None if scan is None else scan.validate()
        self.layer = None if scan is None else ScanLayer(geometry, obstacle_layer)
        self.rng = np.random.default_rng(0)  # the lidar's noise: a run is reproducible
        self.sensing = {'scans': 0, 'layer_changes': 0, 'obstacle_changes': 0, 'skipped': 0}
        start = scenario.start
        if not self.world.geometry.cell_of(start.x, start.y):
            raise GoalError(f'{scenario.path}: start ({start.x}, {start.y}) is off the map')
        if not self.world.is_free(start.x, start.y):
            raise GoalError(f'{scenario.path}: start ({start.x}, {start.y}) is inside an '
                            'obstacle (after inflation by robot_radius)')
        if self.truth.in_obstacle(start.x, start.y):
            raise GoalError(f'{scenario.path}: start ({start.x}, {start.y}) is inside a '
                            'hidden obstacle')
        goal = scenario.goal
        try:
            self.planner.set_goal(goal.x, goal.y, goal.yaw)
        except GoalError as error:
            raise GoalError(f'{scenario.path}: {error}') from None
        self.goal = goal
        self.events = loop.ScenarioEvents(scenario, self.world.geometry)
        self.counter = loop.CellCounter(self.world.geometry, start.x, start.y)
        self.fired = self.events.fired
        #: the scenario's moving boxes and goal (core/motion.py): where they are (the truth) and
        #: what the planner is given (the boxes swept over ``lookahead`` [s])
        self.motion = Motion.of(scenario, geometry)
        self.lookahead = LOOKAHEAD  # [s] RunOptions.motion_lookahead
        self.moving_true = self.moving_seen = np.zeros((geometry.ny, geometry.nx), dtype=bool)
        self.moving_clearance = math.inf  # [m] the car's nearest approach to a moving box

    def _layers(self):
        """Give the planner the events' and the moving layer, the truth the boxes as they are."""
        data = np.where(self.events.layer | self.moving_seen, OCCUPIED, FREE).astype(np.int8)
        blocked = self.planner.set_obstacles(data, self.world.geometry)
        if self.truth is not self.world:
            self.truth.set_dynamic(self.events.layer | self.hidden | self.moving_true)
        return blocked

    def move(self, t):
        """
        Move the scenario's boxes, doors and goal to time ``t`` [s] (:class:`Motion`).

        The planner gets the boxes swept over :attr:`lookahead` (as the obstacles topic does in
        the nodes) and the goal by :meth:`Planner.move_goal`; a goal the obstacles cover is kept
        where it was. Returns the notes of what could not be applied.
        """
        notes = []
        if self.motion.boxes:
            self.moving_true = self.motion.layer(t)
            self.moving_seen = self.motion.layer(t, lookahead=self.lookahead)
            self._layers()
        goal = self.motion.goal(t)
        if goal is not None:
            try:
                self.planner.move_goal(*goal)
                self.goal = type(self.goal)(*goal)
            except GoalError as error:
                notes.append(str(error))
        return notes

    def clearance(self, x, y, t):
        """Return the distance [m] from (x, y) to the nearest moving box at ``t`` (inf: none)."""
        best = math.inf
        for x0, y0, x1, y1 in self.motion.boxes_at(t):
            best = min(best, math.hypot(max(x0 - x, 0.0, x - x1), max(y0 - y, 0.0, y - y1)))
        return best

    def fire_events(self, x, y, steps):
        """
        Apply every pending event whose trigger the robot at (x, y) meets; return their notes.

        The events' layer goes to :meth:`Planner.set_obstacles`, as the obstacles topic does in
        the nodes: the world and the field get the same cells, and a layer that covers the goal
        blocks it (the run then ends unreachable; nothing is undone).
        """
        fired = self.events.fire(x, y, steps, static_mask=self.world.static_mask)
        for _, event, note in fired:
            if event.add_obstacles or event.remove_obstacles:
                if self._layers():
                    note['error'] = plan_states.GOAL_BLOCKED
            if event.goal is not None:
                try:
                    self.planner.set_goal(event.goal.x, event.goal.y, event.goal.yaw)
                    self.goal = event.goal
                except GoalError as error:
                    note['error'] = str(error)
        return [note for _, _, note in fired]

    def in_obstacle(self, x, y):
        """Return True when (x, y) [m] is in a true obstacle cell (not inflated) or off the map."""
        return self.truth.in_obstacle(x, y)

    def sense(self, x, y, yaw):
        """
        Scan the true world from the robot's pose (x, y, yaw) [m, rad]; return the ScanSummary.

        The scan goes through the :class:`~neurodyn_nav.core.sensing.ScanLayer` (clear, then
        mark) and, when the layer changed, to :meth:`Planner.set_sensed`, as a scan topic would
        in a node. A sensed layer that covers the goal blocks it (the run then ends unreachable).
        """
        scan = self.scan_params
        ranges = simulate_scan(self.truth.raw_mask(), self.world.geometry, (x, y, yaw), scan,
                               rng=self.rng)
        summary = self.layer.update(ranges, scan.angle_min, scan.angle_increment,
                                    scan.range_min, scan.range_max, (x, y, yaw),
                                    known=self.world.known_mask)
        self.sensing['scans'] += 1
        self.sensing['skipped'] += summary.skipped
        if summary.changed:
            self.sensing['layer_changes'] += 1
            before = self.world.raw_mask()
            self.planner.set_sensed(self.layer.mask)
            self.sensing['obstacle_changes'] += int(
                not np.array_equal(before, self.world.raw_mask()))
        return summary


def run(scenario, *, field_params=None, options=None, tracking_params=None, car_params=None,
        observer=None):
    """
    Run a scenario headless; return the result mapping (README.md, "Headless runner").

    ``observer(t, sim, state)``, closed loop only: called after every planner cycle with the
    simulated time [s], the :class:`Simulation` and the car's CarState (an animation's frames).

    Keys: reached, collided, unreachable, path, steps, path_length, wall_time_s, planner, and
    in closed loop trajectory, commands, tracking_metrics, recoveries.
    """
    options = (options or RunOptions()).validate()
    wall_start = time.perf_counter()
    tolerance = options.xy_goal_tolerance if options.tracking != 'none' else 0.0
    resolution = options.planning_resolution
    if resolution is None:  # as clearance(): the lattice run is the paper's, the loop the file's
        from neurodyn_nav.core.config import packaged_params
        resolution = 0.0 if options.tracking == 'none' else \
            packaged_params().run_options.planning_resolution
    scan = (options.scan or ScanParams()) if options.sensing else None
    sim = Simulation(scenario, field_params, horizon=options.horizon, xy_goal_tolerance=tolerance,
                     yaw_goal_tolerance=options.yaw_goal_tolerance,
                     robot_radius=clearance(scenario, options), planning_resolution=resolution,
                     scan=scan, obstacle_layer=options.obstacle_layer)
    sim.lookahead = options.motion_lookahead
    if options.tracking == 'none':
        if scenario.moves:
            raise ValueError(f'{scenario.path}: moving obstacles or a moving goal need the closed '
                             "loop (tracking 'neural' or 'conventional'): the lattice run has no "
                             'time')
        result = _run_lattice(sim, options)
    else:
        result = _run_tracking(sim, options, tracking_params, car_params, observer)
    field = sim.field
    result.update({
        'scenario': scenario.name,
        'tracking': options.tracking,
        'start': [scenario.start.x, scenario.start.y, scenario.start.yaw],
        'goal': [sim.goal.x, sim.goal.y, sim.goal.yaw],
        'events': sim.fired,
        'robot_radius': sim.planner.robot_radius,
        'wall_time_s': round(time.perf_counter() - wall_start, 4),
        'planner': {'iterations': field.iterations,
                    'ms_per_update': round(field.ms_per_update, 4),
                    'neurons': int(field.shape[0] * field.shape[1] * field.shape[2]),
                    'log_domain': field.params.log_domain},
    })
    if scenario.hidden_obstacles:
        result['hidden_obstacles'] = [list(box) for box in scenario.hidden_obstacles]
    if sim.layer is not None:
        found = sim.hidden & sim.layer.mask
        result['sensing'] = dict(sim.sensing, sensed_cells=int(sim.layer.mask.sum()),
                                 hidden_cells=int(sim.hidden.sum()),
                                 hidden_cells_sensed=int(found.sum()))
    result['_sim'] = sim
    return result


def _max_updates(sim, options):
    g = sim.world.geometry
    steps = options.max_steps * options.updates_per_step
    return options.max_updates or (20 * (g.nx + g.ny) + steps)


def _path_length(poses):
    return sum(math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in zip(poses, poses[1:]))


def _run_lattice(sim, options):
    field = sim.field
    start = sim.scenario.start
    present = field.neuron_of(start.x, start.y, start.yaw)
    poses = [field.pose_of(present)]
    neurons = [present]
    collided = reached = unreachable = False
    steps = waits = 0
    limit = _max_updates(sim, options)
    scenario_limit = sim.scenario.max_steps or options.max_steps
    while steps < scenario_limit and field.iterations < limit:
        x, y, _ = poses[-1]
        sim.fire_events(x, y, sim.counter.steps)
        if field.at_target(present):
            reached = True
            break
        field.update(options.updates_per_step)
        if field.unreachable_from(present):
            unreachable = True
            break
        nxt = field.next_location(present)
        if nxt is None:
            waits += 1
            continue
        present = nxt
        neurons.append(present)
        poses.append(field.pose_of(present))
        steps += 1
        sim.counter.update(poses[-1][0], poses[-1][1])
        collided |= sim.in_obstacle(poses[-1][0], poses[-1][1])
    reached = reached or field.at_target(present)
    return {
        'reached': reached, 'collided': collided, 'unreachable': unreachable,
        'path': [[round(v, 6) for v in pose] for pose in poses],
        'neurons': [list(n) for n in neurons],
        'steps': steps, 'waits': waits,
        'path_length': round(_path_length(poses), 6),
    }


def _run_tracking(sim, options, tracking_params, car_params, observer=None):
    """
    Close the loop: planner cycles, the controller follows the rollout, the car moves.

    Every ``cycle_period`` [s] of simulated time the planner's present location follows the
    car's pose (:meth:`Planner.track_pose`), the network runs ``cycle_updates`` updates and the
    rollout of ``horizon`` steps becomes the controller's path. Between cycles the controller
    and the car are integrated with ``control_dt``; events fire and the judge
    (:func:`neurodyn_nav.core.loop.judge`) rules after every car step. The run ends when the
    planner reports the goal reached, when the target is unreachable, on a collision, or after
    ``max_time`` simulated seconds. While the planner plans, the progress check
    (:class:`neurodyn_nav.core.loop.ProgressChecker`) watches the car; when it fails (or the
    planner is :attr:`~neurodyn_nav.core.planner.Planner.hunting`, decision 8), the
    recovery backs the car up by 1 m (:class:`neurodyn_nav.core.loop.BackUp`, a straight plan
    the controller drives) and replans from where it stands (docs/closed_loop.md, decision 4).
    With sensing, every ``1 / scan.rate`` [s] of simulated time, before the planner's cycle, the
    lidar scans the true world from the car's pose (:meth:`Simulation.sense`); the judge rules
    on the true world.
    """
    car = car_params or CarParams()
    params = tracking_params or TrackingParams()
    params = TrackingParams(**{**params.__dict__, 'kind': options.tracking})
    controller = TrackingController(params, car)
    planner, field = sim.planner, sim.field
    progress = loop.ProgressChecker(loop.ProgressParams(options.required_movement_radius,
                                                        options.movement_time_allowance))
    start = sim.scenario.start
    state = CarState(start.x, start.y, start.yaw, 0.0)
    poses, trajectory, commands, errors = [], [[0.0, state.x, state.y, state.yaw]], [], []
    collided = reached = unreachable = False
    t, next_cycle, travelled, cycles, recoveries = 0.0, 0.0, 0.0, 0, 0
    next_scan = 0.0  # [s] with sensing
    next_move = 0.0  # [s] with moving things
    struck = False  # a moving box or a door came onto the car (it did not drive into it)
    backup = None  # loop.BackUp while recovering
    limit = _max_updates(sim, options)
    max_time = options.max_time or (limit * options.cycle_period / options.cycle_updates)
    scenario_limit = sim.scenario.max_steps or options.max_steps
    while t < max_time and field.iterations < limit and \
            not loop.timed_out(sim.counter.steps, scenario_limit, t, None):
        if sim.motion.active and t >= next_move - 1e-9:
            next_move += 1.0 / RATE
            sim.move(t)
        if sim.layer is not None and t >= next_scan - 1e-9:
            next_scan += 1.0 / sim.scan_params.rate
            sim.sense(state.x, state.y, state.yaw)
        if t >= next_cycle - 1e-9:
            next_cycle += options.cycle_period
            cycles += 1
            planner.track_pose(state.x, state.y, state.yaw)
            status = planner.cycle(options.cycle_updates)
            if observer is not None:
                observer(t, sim, state)
            if status.state == plan_states.REACHED:
                reached = True
                break
            if status.state == plan_states.UNREACHABLE and not sim.motion.boxes:
                unreachable = True  # with boxes that move, the car waits: they may open the way
                break
            if backup is not None:
                pass  # recovering: the controller drives the back-up until it is done
            elif status.state == plan_states.PLANNING:
                if progress.recovery_reason(state.x, state.y, t, planner):
                    recoveries += 1
                    progress.reset()
                    backup = loop.BackUp(sim.world, (state.x, state.y, state.yaw))
                    controller.reset()
                    controller.set_path(backup.path())
                else:
                    if not poses or poses[-1] != status.command:
                        poses.append(status.command)
                    controller.set_path(np.asarray(status.plan, dtype=float))
            else:
                progress.reset()  # waiting is not a lack of progress
                controller.set_path(np.zeros((0, 3)))
        command = controller.command(state, options.control_dt)
        if backup is not None and (command.done or backup.done(state.x, state.y)):
            backup = None  # backed up: replan from where it stands
            planner.recover(state.x, state.y, state.yaw)
            controller.reset()
            next_cycle = t
        previous = state
        state = step(state, command.u1, command.u2, options.control_dt, car)
        t += options.control_dt
        travelled += math.hypot(state.x - previous.x, state.y - previous.y)
        trajectory.append([round(t, 4), state.x, state.y, state.yaw])
        commands.append([travelled, command.u1, command.u2_raw, command.u2])
        errors.append([t, command.u1, command.u2_raw, command.lateral_error])
        sim.fire_events(state.x, state.y, sim.counter.update(state.x, state.y))
        if sim.motion.boxes:
            sim.moving_clearance = min(sim.moving_clearance, sim.clearance(state.x, state.y, t))
        if loop.judge(sim.truth, state.x, state.y, state.yaw, None,
                      footprint=options.footprint) == loop.COLLIDED:
            collided = True
            # a box or door that came onto the car is counted apart (issue 21, point 4): the
            # car's pose before its step is inside it too, so the car did not drive in
            struck = bool(sim.moving_true.any()) and loop.collides(
                sim.truth, previous.x, previous.y, previous.yaw, options.footprint)
            break
    if poses:
        poses.insert(0, field.pose_of(field.neuron_of(start.x, start.y, start.yaw)))
    metrics = {}
    if errors:
        e = np.asarray(errors)
        metrics = tracking_metrics(e[:, 0], e[:, 1], e[:, 2], e[:, 3])
    return {
        'reached': reached, 'collided': collided, 'unreachable': unreachable,
        'path': [[round(v, 6) for v in pose] for pose in poses],
        'steps': max(0, len(poses) - 1), 'cycles': cycles, 'time_s': round(t, 4),
        'cells_entered': sim.counter.steps, 'recoveries': recoveries,
        'path_length': round(travelled, 6),
        'command_path_length': round(_path_length(poses), 6),
        'trajectory': [[round(v, 5) for v in row] for row in trajectory],
        'commands': [[round(v, 6) for v in row[:3]] for row in commands],
        'tracking_metrics': {k: round(v, 6) for k, v in metrics.items()},
        **_motion_result(sim, reached, collided and struck, t),
    }


def _motion_result(sim, reached, struck, t):
    """Return what a run with moving things adds to its result (nothing without them)."""
    out = {}
    if sim.motion.moving_goal is not None:
        out['caught'] = reached
        out['time_to_catch_s'] = round(t, 4) if reached else None
    if sim.motion.boxes:
        out['struck'] = struck
        out['moving_clearance'] = round(sim.moving_clearance, 4)
    return out
