"""
Parameter files: one YAML for the nodes and the headless runner (ROS 2 params-file format).

The file is keyed by node name, ``node_name: ros__parameters: {...}``, as ``--params-file``
expects. The runner reads the same file: the planner's model constants (every FieldParams
field) and its ``robot_radius``, ``xy_goal_tolerance``, ``yaw_goal_tolerance`` and ``horizon``
from ``neural_field_planner``, the gains from ``tracking_controller``, the car from
``robot_simulator`` and its own options from ``headless_runner``. Names that belong to the
nodes only (rates, topics, timeouts: the packaged file's names that no core dataclass holds)
are accepted and ignored here; a renamed one (:data:`RENAMED`) is an error naming its new name,
and so is any other unknown name. The packaged file (:func:`packaged_params`) is the product's
one set of defaults; test/test_ros_params.py checks it against the dataclasses and the nodes.
"""

import copy
from dataclasses import dataclass, field as dc_field, fields
import pathlib

from neurodyn_nav.core.field import FieldParams
from neurodyn_nav.core.footprint import Footprint
from neurodyn_nav.core.robot import CarParams
from neurodyn_nav.core.runner import RunOptions
from neurodyn_nav.core.tracking import TrackingParams
import yaml

_SOURCE = pathlib.Path(__file__).resolve().parents[2]


def share_path(relative):
    """
    Return the path of a shipped file (``config/...``): source tree, install share, or ament.

    The source tree is this package's checkout; the install tree keeps the same files under
    ``share/neurodyn_nav/``.
    """
    bases = [_SOURCE]
    if len(_SOURCE.parents) > 2:  # site-packages -> lib/pythonX.Y -> the install prefix
        bases.append(_SOURCE.parents[2] / 'share' / 'neurodyn_nav')
    for base in bases:
        if (base / relative).exists():
            return base / relative
    try:
        from ament_index_python.packages import get_package_share_directory
        return pathlib.Path(get_package_share_directory('neurodyn_nav')) / relative
    except (ImportError, LookupError):
        return _SOURCE / relative


#: ROS parameter names that differ from the FieldParams attribute they set.
_FIELD_RENAMES = {'n_theta': 'headings'}

#: ROS parameter name -> FieldParams attribute, generated from the dataclass (a new FieldParams
#: field is a new planner parameter with no list to keep).
FIELD_NAMES = {_FIELD_RENAMES.get(f.name, f.name): f.name for f in fields(FieldParams)}

#: Parameters of the planner's section that the headless runner takes into its RunOptions.
RUNNER_FROM_PLANNER = ('robot_radius', 'xy_goal_tolerance', 'yaw_goal_tolerance', 'horizon',
                       'required_movement_radius', 'movement_time_allowance',
                       'planning_resolution', 'update_rate', 'updates_per_cycle')
#: Of those, the ones the runner names differently: its cycle is the node's (issue 9).
_RUNNER_RENAMES = {'update_rate': 'cycle_period', 'updates_per_cycle': 'cycle_updates'}

#: Renamed parameters (issue 13: Nav2's names, one meaning each): an old name in any section is
#: an error that names the new one, never silently accepted or ignored.
RENAMED = {
    'goal_tolerance': 'xy_goal_tolerance [m] (tracking_controller: end_lateral_tolerance [m], '
                      'the largest |e1| at the end of the plan)',
    'goal_yaw_tolerance': 'yaw_goal_tolerance [rad]',
}


def _check_renamed(spec, path):
    """Raise ValueError when a section of ``spec`` uses a renamed parameter (:data:`RENAMED`)."""
    for node, block in spec.items():
        block = (block or {}).get('ros__parameters', {}) if isinstance(block, dict) else None
        if not isinstance(block, dict):
            continue
        for name in block:
            if name in RENAMED:
                raise ValueError(f'{path}: {node}: {name!r} was renamed: use {RENAMED[name]}')


#: The packaged parameter file: the product's defaults, for the nodes and the headless runner.
PACKAGED = 'config/neurodyn_nav.yaml'


def field_parameters():
    """
    Return ``[(ros_name, attribute, default, (low, high) or None)]`` of every FieldParams field.

    What the planner node declares (ros/params.py) and what the parameter file is checked
    against (test/test_ros_params.py): one source, the dataclass and its ranges.
    """
    ranges = getattr(FieldParams, '_RANGES', {})
    return [(_FIELD_RENAMES.get(f.name, f.name), f.name, f.default, ranges.get(f.name))
            for f in fields(FieldParams)]


def _node_only():
    """Return ``{node: names}`` of the packaged file that no core dataclass holds."""
    core = {'neural_field_planner': set(FIELD_NAMES),
            'tracking_controller': {f.name for f in fields(TrackingParams)}
            | {f.name for f in fields(CarParams)},
            'robot_simulator': {f.name for f in fields(CarParams)},
            'scenario_driver': set(), 'lifecycle_manager': set(), 'obstacle_server': set()}
    spec = yaml.safe_load(share_path(PACKAGED).read_text()) or {}
    out = {}
    for node, names in core.items():
        block = ((spec.get(node) or {}).get('ros__parameters') or {})
        out[node] = (set(block) - names) | {'use_sim_time'}
    return out


#: Parameters of the nodes that are no core dataclass field (rates, topics, timeouts): read
#: from the packaged parameter file, whose names test/test_ros_params.py checks against what
#: the nodes declare.
NODE_ONLY = _node_only()


@dataclass
class Params:
    """Everything a headless run needs."""

    field: FieldParams = dc_field(default_factory=FieldParams)
    run_options: RunOptions = dc_field(default_factory=RunOptions)
    tracking: object = None
    car: object = None


def _section(spec, node, path):
    block = spec.get(node, {}) or {}
    if not isinstance(block, dict):
        raise ValueError(f'{path}: {node} must be a mapping')
    block = block.get('ros__parameters', {}) or {}
    if not isinstance(block, dict):
        raise ValueError(f'{path}: {node}.ros__parameters must be a mapping')
    return block


def packaged_params():
    """Return the packaged parameter file's :class:`Params` (read once): the product defaults."""
    global _PACKAGED_PARAMS
    if _PACKAGED_PARAMS is None:
        _PACKAGED_PARAMS = load_params(share_path(PACKAGED))
    return copy.deepcopy(_PACKAGED_PARAMS)


_PACKAGED_PARAMS = None


def load_params(path=None):
    """
    Read a parameter file; raise ValueError naming the file and the fault.

    ``path`` None gives the core dataclasses' defaults (the paper's), with no clearance set;
    :func:`packaged_params` gives the packaged file's (what the nodes run with).
    """
    params = Params()
    if path is None:
        return params
    path = pathlib.Path(path)
    if not path.is_file():
        raise ValueError(f'{path}: parameter file not found')
    try:
        spec = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as error:
        raise ValueError(f'{path}: not valid YAML: {error}') from None
    if not isinstance(spec, dict):
        raise ValueError(f'{path}: expected a mapping keyed by node name')
    node_only = _node_only()  # the packaged file as it is now
    known_nodes = set(node_only) | {'headless_runner'}
    unknown = sorted(set(spec) - known_nodes - {'/**'})
    if unknown:
        raise ValueError(f'{path}: unknown node section(s) {unknown}; known: '
                         f'{sorted(known_nodes)}')
    _check_renamed(spec, path)
    planner = _section(spec, 'neural_field_planner', path)
    values = {}
    runner_values = {}
    for name, value in planner.items():
        if name in FIELD_NAMES:
            values[FIELD_NAMES[name]] = value
        elif name in RUNNER_FROM_PLANNER:
            runner_values[name] = value
        elif name not in node_only['neural_field_planner']:
            raise ValueError(f'{path}: neural_field_planner: unknown parameter {name!r}')
    try:
        params.field = FieldParams.from_dict(values, source=f'{path}: neural_field_planner')
    except ValueError as error:  # the ranges' messages name no file: name it
        text = str(error)
        raise ValueError(text if text.startswith(str(path)) else f'{path}: {text}') from None
    tracking_names = {f.name for f in fields(TrackingParams)}
    car_names = {f.name for f in fields(CarParams)}
    controller = _section(spec, 'tracking_controller', path)
    gains, car = {}, {}
    for name, value in controller.items():
        if name in tracking_names:
            gains[name] = value
        elif name in car_names:
            car[name] = value
        elif name not in node_only['tracking_controller']:
            raise ValueError(f'{path}: tracking_controller: unknown parameter {name!r}')
    for name, value in _section(spec, 'robot_simulator', path).items():
        if name in car_names:
            car.setdefault(name, value)
        elif name not in node_only['robot_simulator']:
            raise ValueError(f'{path}: robot_simulator: unknown parameter {name!r}')
    try:
        params.tracking = TrackingParams(**gains)
        params.car = CarParams(**car)
    except (TypeError, ValueError) as error:
        raise ValueError(f'{path}: {error}') from None
    for name, value in runner_values.items():
        if name == 'update_rate':  # [Hz] -> the runner's cycle [s]
            if isinstance(value, bool) or not isinstance(value, (int, float)) or value <= 0:
                raise ValueError(f'{path}: neural_field_planner: update_rate must be > 0 [Hz], '
                                 f'got {value!r}')
            value = 1.0 / float(value)
        elif name not in ('horizon', 'updates_per_cycle'):
            value = float(value)
        setattr(params.run_options, _RUNNER_RENAMES.get(name, name), value)
    footprint = str(planner.get('footprint', '') or '')
    if footprint.strip():  # the planner's footprint: the runner's car is the same rectangle
        try:
            params.run_options.footprint = Footprint.from_string(footprint).padded(
                float(planner.get('footprint_padding', 0.0)))
        except ValueError as error:
            raise ValueError(f'{path}: neural_field_planner: footprint {footprint!r}: '
                             f'{error}') from None
    runner = _section(spec, 'headless_runner', path)
    option_names = {f.name for f in fields(RunOptions)}
    for name, value in runner.items():
        if name not in option_names:
            raise ValueError(f'{path}: headless_runner: unknown parameter {name!r}; known: '
                             f'{sorted(option_names)}')
        setattr(params.run_options, name, value)
    params.run_options.validate()
    return params
