"""Scenario files: the shipped ones parse; broken ones name the file, the field and the fault."""

import pathlib

from neurodyn_nav.core.scenario import load_scenario, ScenarioError
import pytest

SCENARIOS = pathlib.Path(__file__).resolve().parent.parent / 'config' / 'scenarios'
GOOD = """name: t
map: {map}
start: {{x: 1.0, y: 1.0, yaw: 0.0}}
goal: {{x: 5.0, y: 5.0}}
"""


def test_shipped_scenarios_parse():
    names = sorted(p.stem for p in SCENARIOS.glob('*.yaml'))
    assert {'study41_free', 'study41_v', 'house_door_open', 'house_door_closed',
            'house_door_closes'} <= set(names)
    v = load_scenario(SCENARIOS / 'study41_v.yaml')
    assert v.goal.yaw == pytest.approx(1.5707963, abs=1e-6) and v.start.yaw == 0.0
    assert len(v.events) == 1 and len(v.events[0].add_obstacles) == 13
    assert v.events[0].when.fires(18.5, 15.5, 0) and not v.events[0].when.fires(5, 5, 0)
    assert load_scenario(SCENARIOS / 'house_door_open.yaml').goal.yaw is None
    hidden = load_scenario(SCENARIOS / 'hidden_boxes.yaml')
    assert len(hidden.hidden_obstacles) == 3 and hidden.hidden_obstacles[0] == (14, 11, 15.5, 17.5)
    assert v.hidden_obstacles == () and not hidden.events


@pytest.mark.parametrize('extra, message', [
    ('events:\n  - when: {after_steps: -1}\n    goal: {x: 1, y: 1}\n', 'after_steps'),
    ('events:\n  - when: {near: {x: 1, y: 1}}\n', 'needs add_obstacles'),
    ('events:\n  - when: {near: {x: 1}}\n    goal: {x: 1, y: 1}\n', "near: missing field 'y'"),
    ('events:\n  - when: {after_steps: 3, near: {x: 1, y: 1}}\n    goal: {x: 1, y: 1}\n',
     'exactly one'),
    ('events:\n  - when: {after_steps: 3}\n    add_obstacles: [[1, 2, 3]]\n', 'a box is'),
    ('headings: 2\n', 'headings'),
    ('robot_radius: -1\n', 'robot_radius'),
    ('colour: red\n', 'unknown field'),
    ('hidden_obstacles: [[1, 2, 3]]\n', r'hidden_obstacles\[0\]: a box is'),
    ('hidden_obstacles: {x: 1}\n', 'hidden_obstacles: must be a list'),
    ('hidden_obstacles: [[1, 2, 3, .inf]]\n', r'hidden_obstacles\[0\]: must be finite'),
])
def test_broken_scenarios_name_file_field_and_fault(tmp_path, extra, message):
    path = tmp_path / 'broken.yaml'
    path.write_text(GOOD.format(map=SCENARIOS.parent / 'maps' / 'open_50x30.yaml') + extra)
    with pytest.raises(ScenarioError, match=message) as info:
        load_scenario(path)
    assert str(path) in str(info.value)


def test_missing_fields_and_files(tmp_path):
    path = tmp_path / 's.yaml'
    path.write_text('name: x\nmap: nowhere.yaml\nstart: {x: 1, y: 1, yaw: 0}\n'
                    'goal: {x: 1, y: 2}\n')
    with pytest.raises(ScenarioError, match='nowhere.yaml'):
        load_scenario(path)
    path.write_text(GOOD.format(map=SCENARIOS.parent / 'maps' / 'open_50x30.yaml')
                    .replace('yaw: 0.0', 'yaw: .nan'))
    with pytest.raises(ScenarioError, match='start.yaw: must be finite'):
        load_scenario(path)
    with pytest.raises(ScenarioError, match='not found'):
        load_scenario(tmp_path / 'absent.yaml')
