"""
Parameter files: one YAML for the nodes and the headless runner (ROS 2 params-file format).

The file is keyed by node name, ``node_name: ros__parameters: {...}``, as ``--params-file``
expects. The runner reads the same file: the planner's model constants from
``neural_field_planner``, the gains from ``tracking_controller``, the car from ``robot_simulator``
and its own options from ``headless_runner``. Names that belong to the nodes only (rates, topics,
timeouts) are accepted and ignored here; any other unknown name is an error that names it.
"""

from dataclasses import dataclass, field as dc_field, fields
import pathlib

from neurodyn_nav.core.field import FieldParams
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
    installed = _SOURCE.parents[2] / 'share' / 'neurodyn_nav'
    for base in (_SOURCE, installed):
        if (base / relative).exists():
            return base / relative
    try:
        from ament_index_python.packages import get_package_share_directory
        return pathlib.Path(get_package_share_directory('neurodyn_nav')) / relative
    except (ImportError, LookupError):
        return _SOURCE / relative


#: ROS parameter name -> FieldParams attribute (the ROS name says what it is to a user).
FIELD_NAMES = {'headings': 'n_theta', 'A': 'A', 'mu': 'mu', 'r0': 'r0', 'E': 'E', 'dt': 'dt',
               'step_cells': 'step_cells', 'heading_scale': 'heading_scale',
               'log_domain': 'log_domain', 'settle_tol': 'settle_tol', 'skip_tol': 'skip_tol'}

#: Parameters of the nodes that the headless runner does not use (what the nodes declare
#: besides FIELD_NAMES, the TrackingParams fields and the CarParams fields; kept in sync with
#: neurodyn_nav/ros/*_node.py by test/test_ros_static.py).
NODE_ONLY = {
    'neural_field_planner': {'update_rate', 'updates_per_cycle', 'horizon', 'robot_radius',
                             'unknown_is_obstacle', 'goal_heading', 'frame_id', 'odom_timeout',
                             'goal_tolerance', 'goal_yaw_tolerance', 'publish_activity_every',
                             'status_period', 'use_sim_time'},
    'tracking_controller': {'rate', 'frame_id', 'odom_timeout', 'plan_timeout', 'stop_hold',
                            'use_sim_time'},
    'robot_simulator': {'rate', 'cmd_vel_timeout', 'frame_id', 'child_frame_id',
                        'start_x', 'start_y', 'start_yaw', 'stop_on_collision', 'use_sim_time'},
    'scenario_driver': {'scenario_file', 'timeout', 'goal_tolerance', 'goal_yaw_tolerance',
                        'start_tolerance', 'resend_period', 'start_delay', 'frame_id',
                        'use_sim_time'},
}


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


def load_params(path=None):
    """Read a parameter file (None: the defaults, which are the paper's); raise ValueError."""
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
    known_nodes = set(NODE_ONLY) | {'headless_runner'}
    unknown = sorted(set(spec) - known_nodes - {'/**'})
    if unknown:
        raise ValueError(f'{path}: unknown node section(s) {unknown}; known: '
                         f'{sorted(known_nodes)}')
    planner = _section(spec, 'neural_field_planner', path)
    values = {}
    for name, value in planner.items():
        if name in FIELD_NAMES:
            values[FIELD_NAMES[name]] = value
        elif name not in NODE_ONLY['neural_field_planner']:
            raise ValueError(f'{path}: neural_field_planner: unknown parameter {name!r}')
    params.field = FieldParams.from_dict(values, source=f'{path}: neural_field_planner')
    tracking_names = {f.name for f in fields(TrackingParams)}
    car_names = {f.name for f in fields(CarParams)}
    controller = _section(spec, 'tracking_controller', path)
    gains, car = {}, {}
    for name, value in controller.items():
        if name in tracking_names:
            gains[name] = value
        elif name in car_names:
            car[name] = value
        elif name not in NODE_ONLY['tracking_controller']:
            raise ValueError(f'{path}: tracking_controller: unknown parameter {name!r}')
    for name, value in _section(spec, 'robot_simulator', path).items():
        if name in car_names:
            car.setdefault(name, value)
        elif name not in NODE_ONLY['robot_simulator']:
            raise ValueError(f'{path}: robot_simulator: unknown parameter {name!r}')
    try:
        params.tracking = TrackingParams(**gains)
        params.car = CarParams(**car)
    except (TypeError, ValueError) as error:
        raise ValueError(f'{path}: {error}') from None
    runner = _section(spec, 'headless_runner', path)
    option_names = {f.name for f in fields(RunOptions)}
    for name, value in runner.items():
        if name not in option_names:
            raise ValueError(f'{path}: headless_runner: unknown parameter {name!r}; known: '
                             f'{sorted(option_names)}')
        setattr(params.run_options, name, value)
    params.run_options.validate()
    return params
