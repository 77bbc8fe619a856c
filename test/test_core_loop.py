"""The rules of the closed loop (core/loop.py), shared by the headless runner and the nodes."""

import math

from neurodyn_nav.core import loop
from neurodyn_nav.core import planner as states
from neurodyn_nav.core.planner import Planner
from neurodyn_nav.core.runner import run, RunOptions
from neurodyn_nav.core.scenario import load_scenario
from neurodyn_nav.core.world import GridGeometry, OccupancyMap, save_map, World
import numpy as np


def _walled(tmp_path, events):
    """Write a 30 x 20 map, a wall at x = 15 (y 0..11), and a scenario with ``events``."""
    data = np.zeros((20, 30), dtype=np.int8)
    data[0:12, 15] = 100
    save_map(tmp_path / 'm.yaml', OccupancyMap(GridGeometry(30, 20, 1.0, 0.0, 0.0), data))
    (tmp_path / 's.yaml').write_text('map: m.yaml\nrobot_radius: 0.0\n'
                                     'start: {x: 3.5, y: 3.5, yaw: 0}\n'
                                     'goal: {x: 25.5, y: 3.5}\n' + events)
    return load_scenario(tmp_path / 's.yaml')


def test_a_static_wall_under_an_events_box_stays_a_wall_in_world_and_field(tmp_path):
    """Issue 14's bug: the runner's undo of a goal-covering box used to clear the wall."""
    # the box covers wall cells (x 15, y 2..4) and the goal cell: it is taken, the goal blocked
    scenario = _walled(tmp_path, 'events:\n  - when: {after_steps: 2}\n'
                                 '    add_obstacles: [[14.0, 2.0, 26.0, 4.0]]\n')
    result = run(scenario)
    sim = result['_sim']
    assert result['unreachable'] and not result['reached'] and not result['collided']
    assert result['events'][0]['error'] == states.GOAL_BLOCKED
    wall = np.zeros((20, 30), dtype=bool)
    wall[0:12, 15] = True
    assert sim.world.raw_mask()[wall].all()
    assert sim.field.obstacles[wall].all()
    assert np.array_equal(sim.world.occupied(), sim.field.obstacles)


def test_removing_a_box_over_the_static_map_clears_only_the_layer(tmp_path):
    scenario = _walled(tmp_path, 'events:\n  - when: {after_steps: 1}\n'
                                 '    add_obstacles: [[10.0, 14.0, 12.0, 16.0]]\n'
                                 '  - when: {after_steps: 3}\n'
                                 '    remove_obstacles: [[9.0, 0.0, 16.0, 16.0]]\n')
    result = run(scenario)
    sim = result['_sim']
    assert result['reached'] and not result['collided']
    assert 'static map cells' in result['events'][1]['warning']
    assert sim.world.static_mask[0:12, 15].all() and sim.world.raw_mask()[0:12, 15].all()
    assert not sim.world.added_mask.any()
    assert np.array_equal(sim.world.occupied(), sim.field.obstacles)


def test_a_layer_over_the_goal_blocks_it_until_it_clears():
    data = np.zeros((20, 30), dtype=np.int8)
    geometry = GridGeometry(30, 20, 1.0, 0.0, 0.0)
    planner = Planner(robot_radius=0.0)
    planner.set_map(OccupancyMap(geometry, data))
    planner.set_goal(25.5, 10.5)
    planner.set_pose(3.5, 10.5, 0.0)
    layer = np.zeros((20, 30), dtype=np.int8)
    layer[9:12, 24:27] = 100
    assert planner.set_obstacles(layer, geometry)  # taken, never refused
    status = planner.cycle(50)
    assert status.state == states.UNREACHABLE and status.reason == states.GOAL_BLOCKED
    assert planner.world.added_mask[10, 25] and planner.field.obstacles[10, 25]
    assert not planner.set_obstacles(np.zeros_like(layer), geometry)  # cleared: resumes
    status = planner.cycle(80)
    assert status.state == states.PLANNING and planner.goal == (25.5, 10.5, None)
    planner.set_obstacles(layer, geometry)
    planner.set_goal(15.5, 15.5)  # a new goal resumes as well
    assert planner.cycle(40).state == states.PLANNING


def test_events_count_cells_entered_and_fire_once():
    geometry = GridGeometry(10, 10, 1.0, 0.0, 0.0)
    counter = loop.CellCounter(geometry, 0.5, 0.5)
    assert [counter.update(x, 0.5) for x in (0.7, 1.2, 1.9, 2.1, 2.2)] == [0, 1, 1, 2, 2]

    class _S:
        from neurodyn_nav.core.scenario import Event, Trigger
        events = (Event(Trigger(after_steps=2), add_obstacles=((3.0, 3.0, 4.0, 4.0),)),)

    events = loop.ScenarioEvents(_S, geometry)
    assert events.fire(0.5, 0.5, 1) == []
    fired = events.fire(0.5, 0.5, 2)
    assert len(fired) == 1 and events.pending == 0 and events.layer[3:5, 3:5].all()
    assert events.fire(0.5, 0.5, 9) == []
    assert (events.layer_data() == 100).sum() == 4


def test_the_judge_and_the_progress_checker():
    data = np.zeros((10, 10), dtype=np.int8)
    data[5, 5] = 100
    world = World(OccupancyMap(GridGeometry(10, 10, 1.0, 0.0, 0.0), data), robot_radius=2.0)
    goal = (8.5, 8.5, 0.0)
    assert loop.judge(world, 5.5, 5.5, 0.0, goal) == loop.COLLIDED
    assert loop.judge(world, -0.1, 5.5, 0.0, goal) == loop.COLLIDED  # off the map
    assert loop.judge(world, 4.4, 5.5, 0.0, goal) is None  # inflated cells are no collision
    assert loop.judge(world, 8.0, 8.5, 0.5, goal, tolerance=1.0) == loop.REACHED
    assert loop.judge(world, 8.0, 8.5, math.pi, goal, tolerance=1.0) is None  # heading off
    assert loop.judge(world, 1.0, 1.0, 0.0, goal, planner_reached=True) == loop.REACHED
    assert loop.timed_out(11, 10, 0.0, None) and not loop.timed_out(10, 10, 5.0, 6.0)
    checker = loop.ProgressChecker()
    assert all(checker.check(0.1 * math.sin(t), 0.0, t) for t in np.arange(0.0, 10.0, 0.1))
    assert not checker.check(0.0, 0.0, 10.5)  # +-0.1 m for 10 s: no progress
    checker.reset()
    assert all(checker.check(0.2 * t, 0.0, t) for t in np.arange(0.0, 30.0, 0.5))
    assert loop.ProgressParams(required_movement_radius=0.5).validate()


def test_run_options_reject_a_bad_progress_check():
    import pytest
    with pytest.raises(ValueError, match='movement_time_allowance'):
        RunOptions(movement_time_allowance=0.0).validate()


def test_the_back_up_goes_where_the_inflated_world_is_free():
    data = np.zeros((10, 20), dtype=np.int8)
    data[:, 3] = 100  # a wall 1.5 m behind a car at x = 5.5 facing +x (0.5 m once inflated)
    world = World(OccupancyMap(GridGeometry(20, 10, 1.0, 0.0, 0.0), data), robot_radius=1.0)
    backup = loop.BackUp(world, (5.5, 5.5, 0.0), distance=1.0)
    assert backup.direction == 1.0  # behind is blocked once inflated: forward
    path = backup.path()
    assert path[0].tolist() == [5.5, 5.5, 0.0] and path[-1].tolist() == [6.5, 5.5, 0.0]
    assert not backup.done(6.0, 5.5) and backup.done(6.5, 5.5)
    free = loop.BackUp(world, (12.5, 5.5, 0.0))
    assert free.direction == -1.0 and free.path()[-1][0] == 11.5  # backwards by default
    small = World(OccupancyMap(GridGeometry(3, 3, 1.0, 0.0, 0.0), np.zeros((3, 3), np.int8)))
    boxed = loop.BackUp(small, (1.5, 1.5, 0.0), distance=2.0)
    assert boxed.direction == 0.0 and boxed.done(1.5, 1.5)  # no room: replan at once
