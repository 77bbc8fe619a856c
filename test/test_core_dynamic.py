"""
The dynamic suite's worlds (core/dynamic_worlds.py) and its command, on a seeded subset.

One world of each kind (seeds 0-4: patrol, crossing, door, target, mixture) in closed loop: the
car never drives into an obstacle, and every walking goal is caught. A box or a door that comes
onto the car (struck) is counted, not failed: the door of seed 2 shuts on the car in it (the
table of docs/dynamic.md has every world, `make suite-dynamic`).
"""

import math

from neurodyn_nav.cli import suite_dynamic
from neurodyn_nav.core.dynamic_worlds import CAR_SPEED, evaluate, generate_dynamic, KINDS
from neurodyn_nav.core.motion import MovingBox
import pytest


@pytest.mark.parametrize('seed', range(len(KINDS)))
def test_a_world_of_each_kind_is_never_driven_into_and_its_target_caught(tmp_path, seed):
    world = generate_dynamic(seed, tmp_path)
    assert world.kind == KINDS[seed] and world.scenario.moves
    for box in world.scenario.moving_obstacles:
        assert isinstance(box, MovingBox) and box.track.speed <= 0.5 * CAR_SPEED
    if world.scenario.moving_goal is not None:
        assert 0.3 <= world.scenario.moving_goal.track.speed / CAR_SPEED <= 0.7
        assert math.isfinite(world.bound) and world.bound > 0.0
    row = evaluate(world, 'neural')
    row.pop('_result')
    print(suite_dynamic._line(row))
    assert not row['driven_into']
    assert row['reached'] or row['struck']
    if world.scenario.moving_goal is not None:
        assert row['reached'] and row['catch_ratio'] is not None


def test_the_worlds_are_the_same_for_a_seed(tmp_path):
    a, b = (generate_dynamic(7, tmp_path / name) for name in 'ab')
    assert a.scenario.periodic_obstacles == b.scenario.periodic_obstacles
    assert a.scenario.moving_obstacles == b.scenario.moving_obstacles
    assert (a.scenario.start, a.scenario.goal) == (b.scenario.start, b.scenario.goal)


def test_the_command_writes_its_table_section_and_figure(tmp_path, capsys):
    doc = tmp_path / 'dynamic.md'
    doc.write_text('# Dynamic\n\nintro\n')
    assert suite_dynamic.main(['--worlds', '2', '--workers', '1', '--tracking', 'neural',
                               '--doc', str(doc), '--plot', str(tmp_path / 'worst.png')]) == 0
    text = doc.read_text()
    assert text.startswith('# Dynamic\n\nintro\n') and suite_dynamic.BEGIN in text
    assert '| all | neural | 2 |' in text and (tmp_path / 'worst.png').stat().st_size > 20_000
    assert suite_dynamic.main(['--workers', '3']) == 2
    assert 'error' in capsys.readouterr().err
