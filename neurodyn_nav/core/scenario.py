"""
Scenario files: a map, a start, a goal and events, as typed objects.

The format (a contract other tools rely on; docs/scenarios.md)::

    name: house-door-closed
    map: house.yaml                       # map_server YAML, relative to this file
    headings: 24                          # optional, default 24
    robot_radius: 1.0                     # optional [m], obstacle inflation (default:
                                          # the parameter file's, docs/closed_loop.md)
    start: {x: 5.0, y: 5.0, yaw: 1.5708}  # map frame: metres, radians (REP 103)
    goal: {x: 40.0, y: 25.0, yaw: 0.0}    # yaw may be left out: any heading will do
    max_steps: 2000                       # optional
    hidden_obstacles: [[x0, y0, x1, y1]]  # optional: boxes [m] in the true world, not on the
                                          # map (they count for collisions; a scan finds them)
    events:                               # optional
      - when: {near: {x: 15.0, y: 22.0}, within: 1.0}   # or {after_steps: 40}
        add_obstacles: [[x0, y0, x1, y1]]              # boxes, metres, cells inclusive
        remove_obstacles: [[x0, y0, x1, y1]]
        goal: {x: 60.0, y: 10.0}
    moving_obstacles:                     # optional: boxes on polylines (core/motion.py)
      - size: [2.0, 2.0]                  # [m] width (x), height (y), centred on the path
        path: [[20.0, 5.0], [20.0, 25.0]] # [m] waypoints, from the first at t = 0
        speed: 0.5                        # [m/s]
        mode: back_and_forth              # or once, loop (default back_and_forth)
        appear: 0.0                       # optional [s]: there from, and gone from
        disappear: 60.0
    periodic_obstacles:                   # optional: doors that close and open
      - box: [44.0, 62.0, 45.9, 68.9]     # [m]
        period: 20.0                      # [s]
        closed_for: 8.0                   # [s] of each period, from phase (default 0)
    moving_goal:                          # optional: the goal walks (goal may be left out:
      path: [[15.0, 22.0], [40.0, 22.0]]  # it starts at the first waypoint)
      speed: 0.3
      mode: once
"""

from dataclasses import dataclass, field
import math
import pathlib

from neurodyn_nav.core.motion import MODES, MovingBox, MovingGoal, PeriodicBox, Track
import yaml


class ScenarioError(ValueError):
    """A scenario file that cannot be used; the message names the file, the field and the fault."""


@dataclass(frozen=True)
class Pose:
    """A pose in the map frame: x, y [m], yaw [rad] from +x CCW, or None for any heading."""

    x: float
    y: float
    yaw: float = None


@dataclass(frozen=True)
class Trigger:
    """When an event fires: near a point (within a radius [m]) or after a number of steps."""

    near: tuple = None       # (x, y) [m]
    within: float = 1.0      # [m]
    after_steps: int = None  # cells the robot has entered since the start

    def fires(self, x, y, steps):
        """Return True when the robot at (x, y) [m] after ``steps`` steps meets the trigger."""
        if self.after_steps is not None:
            return steps >= self.after_steps
        return math.hypot(x - self.near[0], y - self.near[1]) <= self.within


@dataclass(frozen=True)
class Event:
    """A change of the world: obstacles added and removed, a new goal."""

    when: Trigger
    add_obstacles: tuple = ()     # boxes (x0, y0, x1, y1) [m]
    remove_obstacles: tuple = ()  # boxes (x0, y0, x1, y1) [m]
    goal: Pose = None


@dataclass(frozen=True)
class Scenario:
    """A parsed scenario file."""

    name: str
    path: pathlib.Path
    map_path: pathlib.Path
    start: Pose
    goal: Pose
    headings: int = 24
    robot_radius: float = None  # [m] None: not given (the parameter file's clearance)
    max_steps: int = None
    events: tuple = field(default_factory=tuple)
    hidden_obstacles: tuple = ()  # boxes (x0, y0, x1, y1) [m] of the true world, not on the map
    moving_obstacles: tuple = ()  # core.motion.MovingBox
    periodic_obstacles: tuple = ()  # core.motion.PeriodicBox
    moving_goal: MovingGoal = None

    @property
    def moves(self) -> bool:
        """Return True when the scenario has boxes, doors or a goal that move."""
        return bool(self.moving_obstacles or self.periodic_obstacles or self.moving_goal)


def _number(value, where):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(f'{where}: must be a number, got {value!r}')
    if not math.isfinite(value):
        raise ScenarioError(f'{where}: must be finite, got {value!r}')
    return float(value)


def _mapping(value, where, allowed):
    if not isinstance(value, dict):
        raise ScenarioError(f'{where}: must be a mapping, got {value!r}')
    unknown = sorted(set(value) - set(allowed))
    if unknown:
        raise ScenarioError(f'{where}: unknown field(s) {unknown}; allowed: {sorted(allowed)}')
    return value


def _pose(value, where, *, yaw_required=False):
    value = _mapping(value, where, ('x', 'y', 'yaw'))
    for key in ('x', 'y') + (('yaw',) if yaw_required else ()):
        if key not in value:
            raise ScenarioError(f'{where}: missing field {key!r}')
    yaw = value.get('yaw')
    return Pose(_number(value['x'], f'{where}.x'), _number(value['y'], f'{where}.y'),
                None if yaw is None else _number(yaw, f'{where}.yaw'))


def _boxes(value, where):
    if not isinstance(value, list):
        raise ScenarioError(f'{where}: must be a list of boxes [x0, y0, x1, y1], got {value!r}')
    boxes = []
    for i, box in enumerate(value):
        if not (isinstance(box, list) and len(box) == 4):
            raise ScenarioError(f'{where}[{i}]: a box is [x0, y0, x1, y1], got {box!r}')
        boxes.append(tuple(_number(v, f'{where}[{i}]') for v in box))
    return tuple(boxes)


def _trigger(value, where):
    value = _mapping(value, where, ('near', 'within', 'after_steps'))
    if ('near' in value) == ('after_steps' in value):
        raise ScenarioError(f'{where}: give exactly one of near (with within) or after_steps')
    if 'after_steps' in value:
        steps = value['after_steps']
        if isinstance(steps, bool) or not isinstance(steps, int) or steps < 0:
            raise ScenarioError(f'{where}.after_steps: must be an integer >= 0, got {steps!r}')
        return Trigger(after_steps=steps)
    near = _pose(value['near'], f'{where}.near')
    within = _number(value.get('within', 1.0), f'{where}.within')
    if within <= 0.0:
        raise ScenarioError(f'{where}.within: must be > 0, got {within}')
    return Trigger(near=(near.x, near.y), within=within)


def _event(value, where):
    value = _mapping(value, where, ('when', 'add_obstacles', 'remove_obstacles', 'goal'))
    if 'when' not in value:
        raise ScenarioError(f"{where}: missing field 'when'")
    if not any(key in value for key in ('add_obstacles', 'remove_obstacles', 'goal')):
        raise ScenarioError(f'{where}: an event needs add_obstacles, remove_obstacles or goal')
    return Event(when=_trigger(value['when'], f'{where}.when'),
                 add_obstacles=_boxes(value.get('add_obstacles', []), f'{where}.add_obstacles'),
                 remove_obstacles=_boxes(value.get('remove_obstacles', []),
                                         f'{where}.remove_obstacles'),
                 goal=_pose(value['goal'], f'{where}.goal') if 'goal' in value else None)


def _track(value, where):
    value = _mapping(value, where, ('path', 'speed', 'mode', 'size', 'appear', 'disappear',
                                    'yaw'))
    for key in ('path', 'speed'):
        if key not in value:
            raise ScenarioError(f'{where}: missing field {key!r}')
    points = value['path']
    if not isinstance(points, list) or len(points) < 2 or not all(
            isinstance(p, list) and len(p) == 2 for p in points):
        raise ScenarioError(f'{where}.path: must be a list of 2 or more waypoints [x, y], got '
                            f'{points!r}')
    points = tuple((_number(p[0], f'{where}.path[{i}]'), _number(p[1], f'{where}.path[{i}]'))
                   for i, p in enumerate(points))
    speed = _number(value['speed'], f'{where}.speed')
    mode = value.get('mode', 'back_and_forth')
    if mode not in MODES:
        raise ScenarioError(f'{where}.mode: must be one of {list(MODES)}, got {mode!r}')
    try:
        return Track(points, speed, mode)
    except ValueError as error:
        raise ScenarioError(f'{where}: {error}') from None


def _moving_box(value, where):
    value = _mapping(value, where, ('size', 'path', 'speed', 'mode', 'appear', 'disappear'))
    if 'size' not in value:
        raise ScenarioError(f"{where}: missing field 'size'")
    size = value['size']
    if not (isinstance(size, list) and len(size) == 2):
        raise ScenarioError(f'{where}.size: must be [width, height] [m], got {size!r}')
    size = tuple(_number(v, f'{where}.size') for v in size)
    appear = _number(value.get('appear', 0.0), f'{where}.appear')
    disappear = value.get('disappear')
    disappear = math.inf if disappear is None else _number(disappear, f'{where}.disappear')
    try:
        return MovingBox(size, _track(value, where), appear, disappear)
    except ValueError as error:
        raise ScenarioError(f'{where}: {error}') from None


def _periodic_box(value, where):
    value = _mapping(value, where, ('box', 'period', 'closed_for', 'phase'))
    for key in ('box', 'period', 'closed_for'):
        if key not in value:
            raise ScenarioError(f'{where}: missing field {key!r}')
    box = _boxes([value['box']], f'{where}.box')[0]
    try:
        return PeriodicBox(box, _number(value['period'], f'{where}.period'),
                           _number(value['closed_for'], f'{where}.closed_for'),
                           _number(value.get('phase', 0.0), f'{where}.phase'))
    except ValueError as error:
        raise ScenarioError(f'{where}: {error}') from None


def _moving_goal(value, where):
    value = _mapping(value, where, ('path', 'speed', 'mode', 'yaw'))
    yaw = value.get('yaw')
    return MovingGoal(_track(value, where),
                      None if yaw is None else _number(yaw, f'{where}.yaw'))


def _list(spec, key):
    value = spec.get(key, []) or []
    if not isinstance(value, list):
        raise ScenarioError(f'{key}: must be a list, got {value!r}')
    return value


def load_scenario(path):
    """Parse a scenario file; raise ScenarioError naming the file, the field and the fault."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise ScenarioError(f'{path}: scenario file not found')
    try:
        spec = yaml.safe_load(path.read_text())
    except yaml.YAMLError as error:
        raise ScenarioError(f'{path}: not valid YAML: {error}') from None
    allowed = ('name', 'map', 'headings', 'robot_radius', 'start', 'goal', 'max_steps', 'events',
               'hidden_obstacles', 'moving_obstacles', 'periodic_obstacles', 'moving_goal')
    try:
        spec = _mapping(spec, 'scenario', allowed)
        for key in ('map', 'start') + (() if spec.get('moving_goal') else ('goal',)):
            if key not in spec:
                raise ScenarioError(f'missing field {key!r}')
        moving_goal = _moving_goal(spec['moving_goal'], 'moving_goal') \
            if spec.get('moving_goal') is not None else None
        if moving_goal is not None and 'goal' in spec:
            raise ScenarioError('give goal or moving_goal, not both (a moving goal starts at its '
                                'first waypoint)')
        goal = _pose(spec['goal'], 'goal') if moving_goal is None else \
            Pose(*moving_goal.at(0.0))
        if not isinstance(spec['map'], str) or not spec['map']:
            raise ScenarioError(f"map: must be a path to a map_server YAML, got {spec['map']!r}")
        map_path = (path.parent / spec['map']).resolve()
        if not map_path.is_file():
            raise ScenarioError(f'map: file {map_path} not found')
        headings = spec.get('headings', 24)
        if isinstance(headings, bool) or not isinstance(headings, int) or not 4 <= headings <= 360:
            raise ScenarioError(f'headings: must be an integer in [4, 360], got {headings!r}')
        radius = spec.get('robot_radius')
        if radius is not None:
            radius = _number(radius, 'robot_radius')
        if radius is not None and radius < 0.0:
            raise ScenarioError(f'robot_radius: must be >= 0, got {radius}')
        max_steps = spec.get('max_steps')
        if max_steps is not None and (isinstance(max_steps, bool) or not isinstance(max_steps, int)
                                      or max_steps < 1):
            raise ScenarioError(f'max_steps: must be an integer >= 1, got {max_steps!r}')
        events = spec.get('events', []) or []
        if not isinstance(events, list):
            raise ScenarioError(f'events: must be a list, got {events!r}')
        hidden = spec.get('hidden_obstacles', [])
        hidden = _boxes([] if hidden is None else hidden, 'hidden_obstacles')
        return Scenario(
            name=str(spec.get('name', path.stem)), path=path, map_path=map_path,
            start=_pose(spec['start'], 'start', yaw_required=True),
            goal=goal, headings=headings, robot_radius=radius, max_steps=max_steps,
            events=tuple(_event(e, f'events[{i}]') for i, e in enumerate(events)),
            hidden_obstacles=hidden,
            moving_obstacles=tuple(_moving_box(v, f'moving_obstacles[{i}]')
                                   for i, v in enumerate(_list(spec, 'moving_obstacles'))),
            periodic_obstacles=tuple(_periodic_box(v, f'periodic_obstacles[{i}]')
                                     for i, v in enumerate(_list(spec, 'periodic_obstacles'))),
            moving_goal=moving_goal)
    except ScenarioError as error:
        raise ScenarioError(f'{path}: {error}') from None
