"""
Parameters: the shipped file loads into every node; out-of-range values are refused.

At start-up (``-p``) a bad value stops the node with the reason; at run time the set-parameters
service refuses it with the reason, and refuses to change a read-only parameter. The names each
node declares are exactly those of its section in config/neurodyn_nav.yaml, and the headless
runner's ``load_params`` accepts the file (``NODE_ONLY`` in sync).
"""

from dataclasses import fields
import math
import time

from neurodyn_nav.core.config import (
    FIELD_NAMES,
    field_parameters,
    load_params,
    NODE_ONLY,
    packaged_params,
    RUNNER_FROM_PLANNER,
)
from neurodyn_nav.core.robot import CarParams
from neurodyn_nav.core.runner import RunOptions
from neurodyn_nav.core.tracking import TrackingParams
from neurodyn_nav.ros.params import read_params_file
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
import rclpy
from rclpy.parameter import Parameter as RclpyParameter
from ros_nav import PARAMS, SCENARIOS, spin_until, start_node
from ros_util import start, stop

#: Parameters every rclpy node of Jazzy declares itself.
BUILT_IN = {'use_sim_time', 'start_type_description_service'}


@pytest.fixture(scope='module')
def node():
    rclpy.init()
    client_node = rclpy.create_node('params_test')
    yield client_node
    client_node.destroy_node()
    rclpy.try_shutdown()


def call(node, service_type, name, request, timeout=20.0, resend=2.0):
    """
    Call a service; send the request again every ``resend`` [s] until it is answered.

    A node just started lists its service before its reply writer has matched this client, and
    a reply sent then is lost (seen once in make test, with no answer in 20 s); the parameter
    requests here are idempotent, so sending one again is safe.
    """
    client = node.create_client(service_type, name)
    assert client.wait_for_service(timeout_sec=timeout), f'no service {name}'
    deadline = time.monotonic() + timeout
    while True:
        future = client.call_async(request)
        if spin_until(node, future.done, resend):
            break
        client.remove_pending_request(future)
        assert time.monotonic() < deadline, f'no answer from {name} within {timeout:g} s'
    node.destroy_client(client)
    return future.result()


def get(node, target, names):
    request = GetParameters.Request(names=list(names))
    response = call(node, GetParameters, f'/{target}/get_parameters', request)
    return [RclpyParameter.from_parameter_msg(Parameter(name=n, value=v)).value
            for n, v in zip(names, response.values)]


def set_one(node, target, name, value):
    if isinstance(value, bool):
        msg = ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=value)
    elif isinstance(value, int):
        msg = ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=value)
    else:
        msg = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
    request = SetParameters.Request(parameters=[Parameter(name=name, value=msg)])
    return call(node, SetParameters, f'/{target}/set_parameters', request).results[0]


def test_the_parameter_file_loads_into_every_node(node):
    spec = read_params_file(PARAMS)
    load_params(PARAMS)  # the headless runner accepts the same file
    processes = {name: start_node(name, {}) for name in ('planner', 'controller', 'simulator')}
    processes['scenario'] = start('scenario', SCENARIOS / 'study41_free.yaml', '--ros-args',
                                  '--params-file', PARAMS, '-p', 'timeout:=60.0')
    try:
        for exe, target in (('planner', 'neural_field_planner'),
                            ('controller', 'tracking_controller'),
                            ('simulator', 'robot_simulator'), ('scenario', 'scenario_driver')):
            names = sorted(spec[target])
            values = get(node, target, names)
            for name, value in zip(names, values):
                expected = spec[target][name]
                if name == 'timeout':
                    expected = 60.0
                if name == 'scenario_file':
                    assert value.endswith('study41_free.yaml')
                elif isinstance(expected, float):
                    assert math.isclose(value, expected, rel_tol=1e-12), (target, name, value)
                else:
                    assert value == expected, (target, name, value)
    finally:
        for process in processes.values():
            stop(process)


def test_out_of_range_values_stop_a_node_at_start_with_the_reason():
    cases = [
        ('planner', {'A': -1.0}, 'Parameter A out of range'),
        ('planner', {'headings': 2}, 'Parameter headings out of range'),
        ('controller', {'kind': 'fuzzy'}, 'kind must be one of neural, conventional'),
        ('controller', {'v_d': 0.0}, 'Parameter v_d out of range'),
        ('simulator', {'rate': -5.0}, 'Parameter rate out of range'),
        ('planner', {'goal_tolerance': 0.75}, 'goal_tolerance was renamed: use xy_goal_'),
        ('controller', {'goal_tolerance': 0.5}, 'end_lateral_tolerance'),
    ]
    for exe, values, reason in cases:
        process = start_node(exe, {
            {'planner': 'neural_field_planner', 'controller': 'tracking_controller',
             'simulator': 'robot_simulator'}[exe]: values})
        code = process.wait(timeout=30.0)
        output = process.stdout.read()
        assert code == 2, (exe, values, output)
        assert reason in output, output


def test_out_of_range_and_read_only_values_are_refused_at_run_time(node):
    process = start_node('planner', {})
    try:
        result = set_one(node, 'neural_field_planner', 'updates_per_cycle', 0)
        assert not result.successful
        assert 'Parameter updates_per_cycle out of range' in result.reason
        result = set_one(node, 'neural_field_planner', 'A', 5.0)
        assert not result.successful and 'read-only' in result.reason
        result = set_one(node, 'neural_field_planner', 'xy_goal_tolerance', math.nan)
        assert not result.successful and 'out of range' in result.reason
        result = set_one(node, 'neural_field_planner', 'horizon', 20)
        assert result.successful, result.reason
        assert get(node, 'neural_field_planner', ['horizon', 'A']) == [20, 10.0]
    finally:
        stop(process)


def test_declared_names_match_the_file_and_node_only(node):
    """
    One source for each default: the nodes declare the core dataclasses' defaults, and the file.

    Every name in the file is declared with the value the file gives as its default (so a node
    started without the file behaves as with it); the planner's model parameters are generated
    from FieldParams, so a FieldParams field the file does not list yet is declared all the
    same, with the dataclass default.
    """
    from neurodyn_nav.ros.controller_node import ControllerNode
    from neurodyn_nav.ros.lifecycle import bring_up
    from neurodyn_nav.ros.planner_node import PlannerNode
    from neurodyn_nav.ros.scenario_node import ScenarioDriver
    from neurodyn_nav.ros.simulator_node import SimulatorNode
    spec = read_params_file(PARAMS)
    tracking = {f.name for f in fields(TrackingParams)}
    car = {f.name for f in fields(CarParams)}
    core = {'neural_field_planner': set(FIELD_NAMES), 'tracking_controller': tracking | car,
            'robot_simulator': car, 'scenario_driver': set()}
    overrides = [RclpyParameter('scenario_file', value=str(SCENARIOS / 'study41_free.yaml'))]
    for cls, kwargs in ((PlannerNode, {}), (ControllerNode, {}), (SimulatorNode, {}),
                        (ScenarioDriver, {'parameter_overrides': overrides})):
        instance = cls(**kwargs)
        bring_up(instance)  # a managed node declares its parameters in configure
        try:
            name = instance.get_name()
            declared = set(instance._parameters) - BUILT_IN
            assert set(spec[name]) <= declared, (name, set(spec[name]) - declared)
            assert declared - set(spec[name]) <= set(FIELD_NAMES), name
            assert declared - core[name] == NODE_ONLY[name] - {'use_sim_time'}, name
            for parameter in declared:
                assert instance.describe_parameter(parameter).description, parameter
                if parameter in spec[name] and parameter != 'scenario_file':
                    value, given = instance.get_parameter(parameter).value, spec[name][parameter]
                    if isinstance(given, float):
                        value, given = pytest.approx(value, rel=1e-12), given
                    assert value == given, (name, parameter, value, given)
        finally:
            instance.destroy_node()


def test_the_file_holds_the_core_defaults():
    """The packaged file's core values are the dataclasses' defaults (the paper's)."""
    spec = read_params_file(PARAMS)
    for ros_name, attribute, default, _ in field_parameters():
        if ros_name in spec['neural_field_planner']:
            assert spec['neural_field_planner'][ros_name] == default, ros_name
    for section in ('tracking_controller', 'robot_simulator'):
        for cls in (TrackingParams, CarParams):
            reference = cls()
            for f in fields(cls):
                if f.name in spec[section]:
                    assert spec[section][f.name] == pytest.approx(getattr(reference, f.name)), \
                        (section, f.name)
    params = packaged_params()
    planner = spec['neural_field_planner']
    assert params.run_options.robot_radius == planner['robot_radius']
    for name in RUNNER_FROM_PLANNER:  # the runner's own defaults agree with the file
        if name in ('robot_radius', 'planning_resolution'):  # None in RunOptions: the file's
            continue
        if name == 'update_rate':  # the runner's cycle is the node's: 1 / update_rate [s]
            assert RunOptions().cycle_period == pytest.approx(1.0 / planner[name])
            assert params.run_options.cycle_period == pytest.approx(1.0 / planner[name])
        elif name == 'updates_per_cycle':
            assert RunOptions().cycle_updates == params.run_options.cycle_updates == planner[name]
        else:
            assert getattr(RunOptions(), name) == planner[name], name
            assert getattr(params.run_options, name) == planner[name], name


@pytest.mark.parametrize('extra', [None, 'small_car.yaml'])
def test_one_goal_tolerance_for_the_planner_the_driver_and_the_runner(extra):
    """Nav2's names, one value each: the planner's and the driver's sections agree (issue 13)."""
    spec = read_params_file(PARAMS)
    if extra is not None:  # a file given after the packaged one overrides its names
        for node_name, block in read_params_file(PARAMS.parent / extra).items():
            spec.setdefault(node_name, {}).update(block)
    planner, driver = spec['neural_field_planner'], spec['scenario_driver']
    for name in ('xy_goal_tolerance', 'yaw_goal_tolerance'):
        assert planner[name] == driver[name], (extra, name)
    options = load_params(PARAMS.parent / extra).run_options if extra else \
        packaged_params().run_options  # the headless runner reads the planner's section
    assert (options.xy_goal_tolerance, options.yaw_goal_tolerance) == (
        planner['xy_goal_tolerance'], planner['yaw_goal_tolerance'])
    assert 'goal_tolerance' not in spec['tracking_controller']  # its own concept, its own name


@pytest.mark.parametrize('section, old, new', [
    ('neural_field_planner', 'goal_tolerance', 'xy_goal_tolerance'),
    ('neural_field_planner', 'goal_yaw_tolerance', 'yaw_goal_tolerance'),
    ('scenario_driver', 'goal_tolerance', 'xy_goal_tolerance'),
    ('tracking_controller', 'goal_tolerance', 'end_lateral_tolerance'),
])
def test_an_old_tolerance_name_is_an_error_naming_the_new_one(tmp_path, section, old, new):
    path = tmp_path / 'old.yaml'
    path.write_text(f'{section}:\n  ros__parameters:\n    {old}: 0.5\n')
    with pytest.raises(ValueError, match=f"{section}: '{old}' was renamed: use .*{new}"):
        load_params(path)
