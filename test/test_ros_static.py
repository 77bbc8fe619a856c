"""
The files for Jazzy users, checked statically (launch_ros and RViz are not installable here).

Every executable the launch file starts is a console script of the package and installed; every
node name it gives has a section in the parameter file; every file it names is installed. Every
topic the RViz config displays is published by a node of the package, every topic its tools
publish is subscribed by one, and its fixed frame is the nodes' frame.
"""

import ast
import pathlib
import re

import pytest
import rclpy
from rclpy.parameter import Parameter
from ros_nav import PARAMS, SCENARIOS
from ros_util import executable, share_dir
import yaml

SOURCE = share_dir()


def launch_file():
    return SOURCE / 'launch' / 'neurodyn_nav.launch.py'


def console_scripts():
    """Return the console scripts setup.py declares."""
    text = (pathlib.Path(__file__).resolve().parent.parent / 'setup.py').read_text()
    return set(re.findall(r"'([\w-]+) = neurodyn_nav\.[\w.]+:main'", text))


@pytest.fixture(scope='module')
def graph():
    """Return ``{node name: (published topics, subscribed topics)}`` of the package's nodes."""
    from neurodyn_nav.ros.controller_node import ControllerNode
    from neurodyn_nav.ros.lifecycle import bring_up
    from neurodyn_nav.ros.planner_node import PlannerNode
    from neurodyn_nav.ros.scenario_node import ScenarioDriver
    from neurodyn_nav.ros.simulator_node import SimulatorNode
    rclpy.init()
    nodes = [PlannerNode(), ControllerNode(), SimulatorNode(), ScenarioDriver(
        parameter_overrides=[Parameter('scenario_file',
                                       value=str(SCENARIOS / 'house_door_closes.yaml'))])]
    for node in nodes:
        bring_up(node)  # managed nodes: their publishers and subscriptions come with configure
    out = {node.get_name(): ({p.topic_name for p in node.publishers},
                             {s.topic_name for s in node.subscriptions}) for node in nodes}
    for node in nodes:
        node.destroy_node()
    rclpy.try_shutdown()
    return out


def test_launch_file_names_existing_executables_nodes_and_files():
    tree = ast.parse(launch_file().read_text())
    scripts = console_scripts()
    sections = yaml.safe_load(PARAMS.read_text())
    started = []
    for call in ast.walk(tree):
        if not (isinstance(call, ast.Call) and getattr(call.func, 'id', '') == 'Node'):
            continue
        args = {k.arg: k.value.value for k in call.keywords if isinstance(k.value, ast.Constant)}
        if args.get('package') != 'neurodyn_nav':
            continue
        started.append(args['executable'])
        assert args['executable'] in scripts, args
        assert executable(args['executable'])[0].endswith('/' + args['executable']), \
            'not installed in lib/neurodyn_nav'
        assert args['name'] in sections, f"{args['name']} has no section in {PARAMS}"
    assert sorted(started) == ['controller', 'manager', 'obstacle_server', 'planner',
                               'scenario', 'simulator']
    strings = [n.value for n in ast.walk(tree) if isinstance(n, ast.Constant)
               and isinstance(n.value, str)]
    for parts in (('config', 'neurodyn_nav.yaml'), ('config', 'neurodyn_nav.rviz'),
                  ('config', 'scenarios', 'house_door_closes.yaml')):
        assert all(part in strings for part in parts), parts
        assert SOURCE.joinpath(*parts).is_file(), parts


def _topics(node, found):
    if isinstance(node, dict):
        topic = node.get('Topic')
        if isinstance(topic, dict) and 'Value' in topic:
            found.append((node.get('Class', ''), topic['Value']))
        for value in node.values():
            _topics(value, found)
    elif isinstance(node, list):
        for value in node:
            _topics(value, found)
    return found


def test_rviz_config_shows_topics_that_exist(graph):
    config = yaml.safe_load((SOURCE / 'config' / 'neurodyn_nav.rviz').read_text())
    published = set().union(*(pub for pub, _ in graph.values()))
    subscribed = set().union(*(sub for _, sub in graph.values()))
    manager = config['Visualization Manager']
    displays = _topics(manager['Displays'], [])
    tools = _topics(manager['Tools'], [])
    assert {topic for _, topic in displays} == {'/map', '/obstacles', '/activity', '/plan',
                                                '/command_pose', '/odom', '/goal_pose'}
    for cls, topic in displays:
        assert topic in published, f'{cls} shows {topic}, which no node publishes'
    assert {topic for _, topic in tools} == {'/initialpose', '/goal_pose'}
    for cls, topic in tools:
        assert topic in subscribed, f'{cls} publishes {topic}, which no node subscribes'
    assert manager['Global Options']['Fixed Frame'] == 'map'


def test_every_planner_state_has_a_diagnostic_level():
    """The state names are the core's constants (core/planner.py), not typed again."""
    from neurodyn_nav.core import planner
    from neurodyn_nav.ros import convert
    assert set(convert._LEVELS) == set(planner.STATES)
    assert set(planner.NO_GOAL_STATES) <= set(planner.STATES)
