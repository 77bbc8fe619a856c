"""
Declared ROS parameters: one descriptor helper for every node, and the speed-up overrides.

Every parameter is declared once, with a description and a range, through
:class:`ParameterSet`; rclpy then rejects an out-of-range value with its reason both when the node
starts (``--params-file``, ``-p``: the declaration raises and the node exits with the reason) and
when a client sets it later (the set-parameters service returns ``successful: false`` and the
reason). Parameters that the node cannot change while it runs are ``read_only``; string
parameters with a fixed set of values are checked by an on-set callback.
"""

from dataclasses import fields
import math

from neurodyn_nav.core.config import RENAMED
from neurodyn_nav.core.robot import CarParams
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.exceptions import ParameterException

#: rclpy's ranges must be finite: this stands for "no upper bound" of a float parameter.
BIG = 1e9


class ParameterError(ValueError):
    """A parameter value that the node cannot start with; the message gives the reason."""


class ParameterSet:
    """Declare a node's parameters with descriptors, and check choices on every set."""

    def __init__(self, node) -> None:
        """Attach to ``node``: registers the on-set callback that checks string choices."""
        self._node = node
        self._choices = {}
        self._runtime = {}  # name -> callable(value) applied after a successful set
        node.add_on_set_parameters_callback(self._check)
        node.add_post_set_parameters_callback(self._apply)
        # rclpy ignores a given parameter the node never declares: a renamed one would be lost
        overrides = getattr(node, '_parameter_overrides', None) or {}
        renamed = sorted(set(overrides) & set(RENAMED))
        if renamed:
            raise ParameterError(f'parameter {renamed[0]} was renamed: use {RENAMED[renamed[0]]}')

    def declare(self, name: str, default, description: str, *, low=None, high=None,
                choices=None, read_only: bool = True, on_change=None):
        """
        Declare ``name`` with ``default`` and return its value (override or default).

        ``low``/``high`` give the inclusive range of a number, ``choices`` the allowed strings.
        ``read_only=False`` lets clients change it while the node runs; ``on_change(value)`` is
        then called after each accepted change.

        :raises ParameterError: if the given value is of the wrong type or out of range.
        """
        text = description
        if isinstance(default, bool):
            descriptor = ParameterDescriptor(description=text, read_only=read_only)
        elif isinstance(default, int):
            descriptor = ParameterDescriptor(
                description=text, read_only=read_only,
                integer_range=[IntegerRange(from_value=int(low), to_value=int(high), step=1)])
        elif isinstance(default, float):
            descriptor = ParameterDescriptor(
                description=text, read_only=read_only,
                floating_point_range=[FloatingPointRange(from_value=float(low),
                                                         to_value=float(high), step=0.0)])
        else:
            descriptor = ParameterDescriptor(description=text, read_only=read_only)
            if choices:
                descriptor.additional_constraints = 'one of: ' + ', '.join(choices)
        if choices:
            self._choices[name] = tuple(choices)
        if self._node.has_parameter(name):  # configured again after a cleanup: keep its value
            if on_change is not None:
                self._runtime[name] = on_change
            return self._node.get_parameter(name).value
        try:
            self._node.declare_parameter(name, default, descriptor)
        except ParameterException as error:
            raise ParameterError(f'parameter {name}: {error}') from None
        if on_change is not None:  # after the declaration: its own value is not a change
            self._runtime[name] = on_change
        return self._node.get_parameter(name).value

    def _check(self, parameters) -> SetParametersResult:
        for parameter in parameters:
            allowed = self._choices.get(parameter.name)
            if allowed and parameter.value not in allowed:
                return SetParametersResult(
                    successful=False,
                    reason=f'{parameter.name} must be one of {", ".join(allowed)}, '
                           f'got {parameter.value!r}')
        return SetParametersResult(successful=True)

    def _apply(self, parameters) -> None:
        for parameter in parameters:
            callback = self._runtime.get(parameter.name)
            if callback is not None:
                callback(parameter.value)


def declare_car(params: ParameterSet) -> dict:
    """
    Declare the car's geometry and limits (``CarParams``) and return them as a dict.

    The controller and the simulator both declare these; config/neurodyn_nav.yaml gives them
    the same values in both sections.
    """
    wheelbase = params.declare('wheelbase', 1.0, 'l: distance rear axle to front axle [m]',
                               low=0.01, high=100.0)
    return {
        'wheelbase': wheelbase,
        'v_max': params.declare('v_max', 1.0, 'largest linear velocity |u1| [m/s]',
                                low=0.01, high=100.0),
        'phi_max': params.declare(
            'phi_max', CarParams(wheelbase=wheelbase).phi_max,
            'largest steering angle |phi| [rad]; default atan(2.6 l K_lattice), 2.6 times the '
            'lattice turn of one 15 deg heading bin per 1 m cell (docs/planner.md, decision 15)',
            low=0.001, high=1.5),
        'phi_rate_max': params.declare('phi_rate_max', 2.0,
                                       'largest steering rate |u2| [rad/s]',
                                       low=0.001, high=1000.0),
    }


def declare_footprint(params: ParameterSet):
    """
    Declare ``footprint`` (Nav2's string ``[[x, y], ...]``) and ``footprint_padding`` [m].

    :returns: the padded :class:`~neurodyn_nav.core.footprint.Footprint`, or None for ``''``
        (the robot is its reference point, with ``robot_radius``).
    :raises ParameterError: for a footprint that is not a valid rectangle about the rear axle.
    """
    from neurodyn_nav.core.footprint import Footprint

    text = params.declare(
        'footprint', '', "the car's rectangle in base_link, Nav2's [[x, y], ...] (x forward "
        "from the rear axle): collisions and clearance use it; '' for a round robot of "
        'robot_radius')
    padding = params.declare('footprint_padding', 0.0, 'the footprint grown by this on every '
                             'side [m]', low=0.0, high=BIG)
    if not text.strip():
        return None
    try:
        return Footprint.from_string(text).padded(padding)
    except ValueError as error:
        raise ParameterError(f'footprint {text!r}: {error}') from None


#: Descriptions of the planner's model parameters (FieldParams fields by their ROS name); a
#: field with none here is declared with a generic one (docs/planner.md describes them all).
FIELD_DESCRIPTIONS = {
    'headings': 'heading bins of the network (24: 15 deg)',
    'A': 'passive decay rate A of eqn (6)',
    'mu': 'lateral weight scale, w = mu / d',
    'r0': 'connection radius r0 [cells]',
    'E': 'external input E at the target (-E at obstacles)',
    'dt': 'model time per network update (1 = one hop)',
    'step_cells': 'arc length of one motion [cells]',
    'heading_scale': 'length of one heading bin in state space [cells]',
    'log_domain': 'store ln(activity) (false: the plain float64 form, which underflows about '
                  '300 hops from the target)',
    'settle_tol': 'largest change of ln(activity) that counts as settled',
    'skip_tol': 'a change of ln(activity) below this does not wake neighbours',
    'kernel_threads': 'numba kernel threads: 1 one thread, 0 numba threads on big updates',
    'spread_threads': 'numba kernel threads while the activity spreads to the waiting robot '
                      '(after a goal or a map): 0 numba threads on big updates, 1 one thread',
    'cold_start': 'how the landscape is built while the robot waits after a goal or a map: '
                  'sweep (Gauss-Seidel sweeps to the same fixed point, decision 23) or '
                  'synchronous (the paper: one hop per update)',
}


def declare_field(params: ParameterSet) -> dict:
    """
    Declare every FieldParams field (read-only) and return ``{attribute: value}``.

    Generated from the dataclass (:func:`neurodyn_nav.core.config.field_parameters`): its
    defaults and ranges are the only ones, and a new field needs no edit here.
    """
    from neurodyn_nav.core.config import field_parameters

    out = {}
    for name, attribute, default, bounds in field_parameters():
        description = FIELD_DESCRIPTIONS.get(name, f'planner model parameter FieldParams.'
                                             f'{attribute} (docs/planner.md)')
        low, high = bounds if bounds is not None else (-BIG, BIG)
        if isinstance(default, float) and isinstance(low, int):
            low, high = float(low), float(high)
        out[attribute] = params.declare(name, default, description, low=low, high=high)
    return out


def declare_dataclass(params: ParameterSet, cls, descriptions: dict, *, prefix: str = '') -> dict:
    """
    Declare one read-only parameter per field of dataclass ``cls``; return ``{field: value}``.

    Generated from the dataclass: its defaults are the only ones, ``descriptions`` gives each
    field's text (with its unit), the ranges are wide and the dataclass's ``validate()`` is the
    check (the caller turns its ValueError into a ParameterError). ``prefix`` is put before
    each name (``scan_`` for ScanParams' ``rate``: ``scan_rate``).
    """
    out = {}
    for item in fields(cls):
        default = item.default
        low, high = (0, 1_000_000) if isinstance(default, int) else (-BIG, BIG)
        if isinstance(default, float):
            low, high = float(low), float(high)
        name = item.name if item.name.startswith(prefix) else prefix + item.name
        out[item.name] = params.declare(name, default, descriptions[item.name], low=low,
                                        high=high)
    return out


#: The simulated lidar's parameters (ScanParams fields; declared with the prefix ``scan_``).
SCAN_DESCRIPTIONS = {
    'range_min': 'closer returns read -inf (REP 117) [m]',
    'range_max': 'no return within it reads +inf [m]',
    'angle_min': 'first beam, from the heading, counter-clockwise [rad]',
    'angle_max': 'last beam [rad]',
    'beams': 'readings per scan',
    'noise_std': 'Gaussian range noise [m]',
    'rate': 'scans per second [Hz]',
}
#: Streamed goals (core.motion.GoalStream fields; declared with the prefix ``goal_stream_``).
GOAL_STREAM_DESCRIPTIONS = {
    'window': 'a goal_pose this soon after the last one [s] ...',
    'distance': '... and this close to it [m] moves the goal (a target that walks: the '
                'landscape is kept, no cold start); 0: every goal_pose is a new goal',
}
#: The action servers (core.navigation.NavigationParams fields; ros/navigator.py).
NAVIGATION_DESCRIPTIONS = {
    'feedback_period': 'NavigateToPose feedback at most this often [s]',
    'unreachable_timeout': 'a NavigateToPose goal unreachable this long is aborted '
                           '(NO_VALID_PATH, GOAL_OCCUPIED, START_OCCUPIED) [s] (0: at once)',
    'navigation_timeout': 'a NavigateToPose goal not reached within this is aborted (TIMEOUT) '
                          '[s] (0: never)',
    'path_budget': 'compute time of a ComputePathToPose, then TIMEOUT [s]',
}
#: The obstacle layer of the laser scan (ObstacleLayerParams fields: Nav2's names).
LAYER_DESCRIPTIONS = {
    'obstacle_max_range': 'readings up to this mark the cell they end in [m]',
    'obstacle_min_range': 'readings below this do not mark [m]',
    'raytrace_max_range': 'rays clear the cells they pass through up to this [m]',
    'raytrace_min_range': 'cells entered closer than this are not cleared [m]',
    'marking': 'readings mark obstacles',
    'clearing': 'rays clear obstacles they pass through (never a map or obstacles-layer cell)',
    'inf_is_valid': '+inf (no return) clears up to raytrace_max_range',
    'known_tolerance': 'a reading that ends this close to a map or obstacles-layer cell is that '
                       'cell and marks nothing (0: mark every reading, as Nav2) [m]',
}


#: Executable of each node, and the node's name (its section in the parameter file).
NODES = {'planner': 'neural_field_planner', 'controller': 'tracking_controller',
         'simulator': 'robot_simulator', 'scenario': 'scenario_driver',
         'manager': 'lifecycle_manager', 'obstacle_server': 'obstacle_server'}

#: Parameters multiplied by the speed factor (rates) and divided by it (timeouts), per node.
_FASTER = {
    'tracking_controller': ('v_d', 'v_max', 'phi_rate_max', 'A1', 'A2', 'steer_taper'),
    'robot_simulator': ('v_max', 'phi_rate_max'),
}
_SOONER = {
    'neural_field_planner': ('odom_timeout', 'movement_time_allowance'),
    'tracking_controller': ('odom_timeout', 'plan_timeout'),
    'robot_simulator': ('cmd_vel_timeout',),
}


def read_params_file(path) -> dict:
    """Return ``{node: {name: value}}`` of a ROS 2 parameter file."""
    import yaml

    with open(path) as stream:
        spec = yaml.safe_load(stream) or {}
    return {node: dict((block or {}).get('ros__parameters', {}) or {})
            for node, block in spec.items()}


def speed_overrides(speed: float, base: dict) -> dict:
    """
    Return per-node overrides that run the robot ``speed`` times faster than ``base`` says.

    ``base`` is :func:`read_params_file`'s result. Speeds, the steering rate and the rates of the
    controller's additive states and taper are multiplied by ``speed``, the timeouts divided by
    it, and the planner's network runs ``round(speed)`` times as many updates per cycle: per
    metre travelled the run is that of ``base``. The controller and the simulator keep their
    rates (their steps per metre shrink by ``speed``).
    """
    if not (math.isfinite(speed) and 0.1 <= speed <= 10.0):
        raise ValueError(f'speed must lie in [0.1, 10], got {speed!r}')
    out = {node: {} for node in NODES.values()}
    if speed == 1.0:
        return out
    for node, names in _FASTER.items():
        for name in names:
            out[node][name] = float(base[node][name]) * speed
    for node, names in _SOONER.items():
        for name in names:
            if name in base.get(node, {}):  # a user's file may leave a timeout at its default
                out[node][name] = float(base[node][name]) / speed
    planner = base['neural_field_planner']
    out['neural_field_planner']['updates_per_cycle'] = max(
        1, int(round(planner['updates_per_cycle'] * speed)))
    return out


def sim_time_overrides(real_time_factor: float) -> dict:
    """
    Return per-node overrides that run a system on simulated time, ``real_time_factor`` x.

    The simulator makes the time and publishes ``/clock`` (``publish_clock``); every other node
    takes it (``use_sim_time``), so each timeout and rate is in simulated seconds and the run
    per simulated second is the one on the wall clock (docs/ros.md, "Time").
    """
    if not (math.isfinite(real_time_factor) and 0.01 <= real_time_factor <= 100.0):
        raise ValueError(f'real_time_factor must lie in [0.01, 100], got {real_time_factor!r}')
    out = {node: {'use_sim_time': True} for node in NODES.values()}
    out['robot_simulator'] = {'publish_clock': True,
                              'real_time_factor': float(real_time_factor)}
    return out


def scenario_overrides(scenario) -> dict:
    """
    Return per-node overrides for a scenario: its headings, its radius and its start pose.

    The planner gets the scenario's ``headings``, and its ``robot_radius`` when it gives one
    (it overrides the file's, as in the headless runner: docs/closed_loop.md, decision 2); the
    simulator starts at the scenario's start.
    """
    planner = {'headings': int(scenario.headings)}
    if scenario.robot_radius is not None:
        planner['robot_radius'] = float(scenario.robot_radius)
    start = scenario.start
    return {'neural_field_planner': planner,
            'robot_simulator': {'start_x': float(start.x), 'start_y': float(start.y),
                                'start_yaw': float(start.yaw)}}


def merge(*dicts) -> dict:
    """Merge per-node override dicts (later ones win)."""
    out = {}
    for spec in dicts:
        for node, values in spec.items():
            out.setdefault(node, {}).update(values)
    return out


def node_arguments(node: str, params_file, overrides: dict) -> list:
    """Return the ``--ros-args --params-file FILE -p name:=value ...`` of one node."""
    return ['--ros-args', '--params-file', str(params_file)] + ros_args(overrides.get(node, {}))


def ros_args(overrides: dict) -> list:
    """Return ``-p name:=value`` arguments for a dict of overrides (floats written as floats)."""
    args = []
    for name, value in overrides.items():
        if isinstance(value, (list, tuple)):
            text = '[' + ', '.join(str(v) for v in value) + ']'
        elif isinstance(value, bool):
            text = 'true' if value else 'false'
        elif isinstance(value, float):
            text = repr(value)
        else:
            text = str(value)
        args += ['-p', f'{name}:={text}']
    return args
