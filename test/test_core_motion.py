"""
Moving things (core/motion.py), from the track to the closed loop.

Tracks, boxes, doors and goals that move; scenario files with them; the closed loop among them,
on shipped and generated worlds (docs/scenarios.md, "Moving things").
"""

import math
import pathlib

from neurodyn_nav.core.motion import GoalStream, Motion, MovingBox, MovingGoal, PeriodicBox, Track
from neurodyn_nav.core.runner import run, RunOptions
from neurodyn_nav.core.scenario import load_scenario, ScenarioError
from neurodyn_nav.core.world import GridGeometry
import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
SCENARIOS = ROOT / 'config' / 'scenarios'
MAP = ROOT / 'config' / 'maps' / 'open_50x30.yaml'


# ----------------------------------------------------------------------------- tracks
def test_a_track_is_driven_once_back_and_forth_or_in_a_loop():
    points = ((0.0, 0.0), (3.0, 0.0), (3.0, 4.0))  # 7 m, closing leg 5 m
    once = Track(points, 1.0, 'once')
    assert once.at(0.0) == (0.0, 0.0) and once.at(2.0) == (2.0, 0.0)
    assert once.at(5.0) == (3.0, 2.0) and once.at(100.0) == (3.0, 4.0)
    assert once.moving(6.9) and not once.moving(7.1)
    back = Track(points, 2.0, 'back_and_forth')
    assert back.at(3.5) == (3.0, 4.0)            # 7 m at 2 m/s: the far end
    assert back.at(5.0) == (3.0, 1.0)            # 3 m back
    assert back.at(7.0) == (0.0, 0.0)            # home, and out again
    assert back.at(8.0) == (2.0, 0.0)
    loop = Track(points, 1.0, 'loop')
    assert loop.length == 12.0
    assert loop.at(9.5) == pytest.approx((1.5, 2.0))  # half way along the closing leg
    assert loop.at(12.0) == (0.0, 0.0)
    assert once.at(-1.0) == (0.0, 0.0)           # before the start: at the first waypoint


@pytest.mark.parametrize('kwargs, message', [
    ({'points': ((0.0, 0.0),)}, 'at least 2 waypoints'),
    ({'speed': 0.0}, 'speed must be'),
    ({'speed': math.nan}, 'speed must be'),
    ({'mode': 'bounce'}, 'mode must be one of'),
    ({'points': ((1.0, 1.0), (1.0, 1.0))}, 'must not all be the same point'),
])
def test_bad_tracks_are_refused_with_the_reason(kwargs, message):
    args = {'points': ((0.0, 0.0), (1.0, 0.0)), 'speed': 1.0, 'mode': 'once', **kwargs}
    with pytest.raises(ValueError, match=message):
        Track(**args)


def test_boxes_doors_and_goals_at_a_time():
    track = Track(((10.0, 5.0), (20.0, 5.0)), 1.0, 'once')
    box = MovingBox((2.0, 4.0), track, appear=1.0, disappear=8.0)
    assert box.box_at(0.5) is None and box.box_at(8.0) is None
    assert box.box_at(3.0) == (12.0, 3.0, 14.0, 7.0)
    door = PeriodicBox((1.0, 1.0, 2.0, 3.0), period=10.0, closed_for=4.0, phase=2.0)
    assert [door.box_at(t) is not None for t in (0.0, 2.0, 5.9, 6.0, 12.5, 16.5)] == [
        False, True, True, False, True, False]
    assert MovingGoal(track, yaw=0.5).at(4.0) == (14.0, 5.0, 0.5)
    for bad in ({'size': (0.0, 1.0)}, {'appear': -1.0}, {'appear': 5.0, 'disappear': 5.0}):
        with pytest.raises(ValueError):
            MovingBox(**{'size': (1.0, 1.0), 'track': track, **bad})
    for bad in ({'period': 0.0}, {'closed_for': 10.0}, {'closed_for': 0.0}):
        with pytest.raises(ValueError):
            PeriodicBox(**{'box': (0, 0, 1, 1), 'period': 10.0, 'closed_for': 4.0, **bad})


def test_the_layer_covers_the_cells_of_the_boxes_and_their_way_ahead():
    geometry = GridGeometry(30, 10, 1.0, 0.0, 0.0)
    box = MovingBox((1.0, 0.5), Track(((2.5, 5.5), (27.5, 5.5)), 2.0, 'once'))
    motion = Motion([box], None, geometry)
    now = motion.layer(1.0)  # x in [4, 5], y in [5.25, 5.75]: cells 4-5 (edges inclusive), row 5
    assert np.argwhere(now).tolist() == [[5, 4], [5, 5]]
    ahead = motion.layer(1.0, lookahead=1.0)  # and where it is until t = 2 s: x up to 7
    assert np.argwhere(ahead).tolist() == [[5, 4], [5, 5], [5, 6], [5, 7]]
    assert not motion.layer(1.0, lookahead=1.0)[:, :4].any()
    with pytest.raises(ValueError, match='lookahead'):
        motion.layer(0.0, lookahead=-1.0)
    assert motion.goal(3.0) is None and motion.active


# ----------------------------------------------------------------------------- scenario files
def _write(tmp_path, text):
    path = tmp_path / 'moving.yaml'
    path.write_text(f'map: {MAP}\nstart: {{x: 5.0, y: 15.0, yaw: 0.0}}\n{text}')
    return path


def test_a_scenario_file_with_moving_things_is_parsed(tmp_path):
    scenario = load_scenario(_write(tmp_path, """
moving_goal: {path: [[15.0, 15.0], [30.0, 15.0]], speed: 0.3, mode: once}
moving_obstacles:
  - {size: [2.0, 1.0], path: [[20.0, 3.0], [20.0, 27.0]], speed: 0.5, disappear: 30.0}
periodic_obstacles:
  - {box: [25.0, 0.0, 26.0, 30.0], period: 20.0, closed_for: 5.0, phase: 3.0}
"""))
    assert scenario.moves and (scenario.goal.x, scenario.goal.y) == (15.0, 15.0)
    assert scenario.moving_goal.track.mode == 'once'
    assert scenario.moving_obstacles[0].disappear == 30.0
    assert scenario.moving_obstacles[0].track.mode == 'back_and_forth'  # the default
    assert scenario.periodic_obstacles[0].phase == 3.0
    assert not load_scenario(SCENARIOS / 'house_door_closes.yaml').moves


@pytest.mark.parametrize('text, message', [
    ('goal: {x: 40.0, y: 15.0}\nmoving_goal: {path: [[1, 1], [2, 2]], speed: 0.3}',
     'goal or moving_goal, not both'),
    ('moving_goal: {path: [[1, 1]], speed: 0.3}', r'moving_goal.path: must be a list of 2'),
    ('moving_goal: {path: [[1, 1], [2, 2]]}', "moving_goal: missing field 'speed'"),
    ('moving_goal: {path: [[1, 1], [2, 2]], speed: -1}', 'moving_goal: speed must be'),
    ('moving_goal: {path: [[1, 1], [2, 2]], speed: 1, mode: zigzag}', 'moving_goal.mode'),
    ('goal: {x: 40.0, y: 15.0}\nmoving_obstacles: [{path: [[1, 1], [2, 2]], speed: 1}]',
     r"moving_obstacles\[0\]: missing field 'size'"),
    ('goal: {x: 40.0, y: 15.0}\nmoving_obstacles: [{size: [1, 1], path: [[1, 1], [2, 2]], '
     'speed: 1, colour: red}]', r'moving_obstacles\[0\]: unknown field'),
    ('goal: {x: 40.0, y: 15.0}\nperiodic_obstacles: [{box: [1, 1, 2, 2], period: 5, '
     'closed_for: 6}]', r'periodic_obstacles\[0\]: closed_for must lie in'),
    ('goal: {x: 40.0, y: 15.0}\nperiodic_obstacles: {box: [1, 1, 2, 2]}',
     'periodic_obstacles: must be a list'),
])
def test_bad_moving_things_are_refused_naming_the_file_and_field(tmp_path, text, message):
    with pytest.raises(ScenarioError, match=message) as error:
        load_scenario(_write(tmp_path, text))
    assert 'moving.yaml' in str(error.value)


def test_the_lattice_run_refuses_a_moving_scenario():
    with pytest.raises(ValueError, match='need the closed loop'):
        run(load_scenario(SCENARIOS / 'moving_box.yaml'), options=RunOptions(tracking='none'))


# ----------------------------------------------------------------------------- closed loop
def _first_collision_free(result):
    return result['reached'] and not result['collided'] and len(result['trajectory']) > 10


@pytest.mark.parametrize('tracking', ['neural', 'conventional'])
def test_two_patrolling_boxes_are_avoided_and_the_goal_reached(tracking):
    result = run(load_scenario(SCENARIOS / 'moving_box.yaml'),
                 options=RunOptions(tracking=tracking, max_time=200.0))
    print({k: result[k] for k in ('time_s', 'path_length', 'recoveries', 'moving_clearance')})
    assert _first_collision_free(result), result['time_s']
    assert result['moving_clearance'] > 0.5 and not result['struck']


def test_a_walking_target_is_caught_within_the_pursuit_bound():
    scenario = load_scenario(SCENARIOS / 'moving_target.yaml')
    result = run(scenario, options=RunOptions(tracking='neural', max_time=120.0))
    start, goal = scenario.start, scenario.goal
    bound = math.hypot(goal.x - start.x, goal.y - start.y) / (1.0 - 0.3)  # [s] open space
    print(f"caught after {result['time_to_catch_s']} s, pursuit bound {bound:.1f} s")
    assert result['caught'] and not result['collided']
    assert result['time_to_catch_s'] <= 1.5 * bound  # measured 0.81-1.21 x
    assert result['time_to_catch_s'] <= 1.2 * bound


def test_a_door_that_closes_and_opens_is_never_driven_through_shut(tmp_path):
    """
    A wall across the open map with one 4 m door, shut for 6 s of every 20 s.

    The car waits before it while it is shut (the way is unreachable then; with moving things
    that is no end of the run) and goes through when it opens: reached after 52.6 s, 39.5 m. A
    door open 6 s of every 12 s is too short for it (docs/scenarios.md, "Moving things").
    """
    scenario = load_scenario(_write(tmp_path, """
goal: {x: 45.0, y: 15.0}
events:
  - when: {after_steps: 0}
    add_obstacles: [[24.0, 0.0, 25.9, 12.9], [24.0, 17.0, 25.9, 30.0]]
periodic_obstacles:
  - {box: [24.0, 13.0, 25.9, 16.9], period: 20.0, closed_for: 6.0}
"""))
    result = run(scenario, options=RunOptions(tracking='neural', max_time=200.0))
    print({k: result[k] for k in ('time_s', 'path_length', 'recoveries')})
    assert result['reached'] and not result['collided'], result['time_s']
    door = scenario.periodic_obstacles[0]
    inside = [t for t, x, _, _ in result['trajectory'] if 24.0 <= x < 26.0]
    assert inside and all(door.box_at(t) is None for t in inside), 'through the shut door'


# ----------------------------------------------------------------------------- generated worlds
def _generated(tmp_path, seed, *, target):
    """Return a seeded open-map world: boxes patrolling across the route, or a walking target."""
    rng = np.random.default_rng(seed)
    lines = [f'map: {MAP}', 'start: {x: 4.0, y: 15.0, yaw: 0.0}']
    if target:
        speed = float(rng.uniform(0.3, 0.7))
        points = [[float(rng.uniform(12, 20)), float(rng.uniform(8, 22))]]
        for _ in range(3):
            points.append([float(np.clip(points[-1][0] + rng.uniform(4, 10), 3, 47)),
                           float(np.clip(points[-1][1] + rng.uniform(-8, 8), 3, 27))])
        lines.append(f'moving_goal: {{path: {points}, speed: {speed:.3f}, mode: once}}')
    else:
        lines.append('goal: {x: 46.0, y: %.1f}' % rng.uniform(5, 25))
        lines.append('moving_obstacles:')
        for x in sorted(rng.choice(np.arange(12, 40, 4), 3, replace=False)):
            y0, y1 = (3.0, 27.0) if rng.random() < 0.5 else (27.0, 3.0)
            lines.append(f'  - {{size: [2.0, 2.0], path: [[{x}.0, {y0}], [{x}.0, {y1}]], '
                         f'speed: {rng.uniform(0.2, 0.5):.3f}}}')
    path = tmp_path / f'world{seed}.yaml'
    path.write_text('\n'.join(lines) + '\n')
    return load_scenario(path)


@pytest.mark.parametrize('seed', range(6))
def test_generated_worlds_of_patrolling_boxes(tmp_path, seed):
    result = run(_generated(tmp_path, seed, target=False),
                 options=RunOptions(tracking='neural', max_time=300.0))
    print(seed, {k: result[k] for k in ('reached', 'collided', 'struck', 'time_s', 'path_length',
                                        'recoveries', 'moving_clearance')})
    assert not (result['collided'] and not result['struck']), 'the car drove into a box'
    assert result['reached'] or result['struck']


@pytest.mark.parametrize('seed', range(6))
def test_generated_walking_targets_are_caught(tmp_path, seed):
    scenario = _generated(tmp_path, seed, target=True)
    result = run(scenario, options=RunOptions(tracking='neural', max_time=300.0))
    track = scenario.moving_goal.track
    bound = math.hypot(scenario.goal.x - 4.0, scenario.goal.y - 15.0) / (1.0 - track.speed)
    print(seed, f'speed {track.speed:.2f}: caught after {result["time_to_catch_s"]} s, pursuit '
          f'bound {bound:.1f} s, {result["path_length"]:.1f} m')
    assert result['caught'] and not result['collided']
    assert result['time_to_catch_s'] <= 1.5 * bound  # measured 0.81-1.21 x


# ----------------------------------------------------------------------------- streamed goals
def test_a_goal_stream_is_one_goal_and_a_jump_or_a_pause_a_new_one():
    stream = GoalStream(window=1.0, distance=2.0)
    assert not stream.moves(10.0, 10.0, 0.0)          # the first goal
    assert stream.moves(10.1, 10.0, 0.1)              # 10 Hz, 0.1 m: it walks
    assert not stream.moves(10.1, 10.0, 0.15)         # the same goal again: a new goal (Nav2)
    assert not stream.moves(20.0, 10.0, 0.2)          # a jump: a new goal
    assert not stream.moves(20.1, 10.0, 1.5)          # after a pause: a new goal
    assert stream.moves(20.2, 10.0, 1.6)
    stream.forget()
    assert not stream.moves(20.3, 10.0, 1.7)
    with pytest.raises(ValueError, match='window'):
        GoalStream(window=-1.0)


def _follow(move):
    """Return the states of a planner whose robot stands as its goal walks off (0.3 m/s)."""
    from neurodyn_nav.core.planner import Planner
    from neurodyn_nav.core.world import load_map
    planner = Planner(robot_radius=1.0, xy_goal_tolerance=0.75)
    planner.set_map(load_map(MAP))
    planner.set_goal(20.5, 15.0)
    for _ in range(400):
        planner.cycle(4)
    states = []
    for i in range(60):
        goal = (20.5 + 0.03 * i, 15.0)
        if i:
            (planner.move_goal if move else planner.set_goal)(*goal)
        planner.track_pose(20.0, 15.0, 0.0)
        states.append(planner.cycle(1).state)
    return states


def test_a_caught_goal_that_walks_on_is_followed_again_without_flipping():
    """move_goal: reached until the goal is 2 tolerances (1.5 m) away, then planning, once."""
    from neurodyn_nav.core.planner import PLANNING, REACHED
    states = _follow(move=True)
    changes = sum(a != b for a, b in zip(states, states[1:]))
    assert states[0] == REACHED and states[-1] == PLANNING and changes == 1
    assert states.index(PLANNING) == 34  # 0.5 + 0.03 i > 1.5 m from the robot at i = 34
    # a new goal at every message (set_goal) plans again as soon as the goal leaves the
    # tolerance (0.75 m, i = 9), where a car that drives on is within it at once again: the
    # flipping between reached and planning that issue 21 saw over ROS
    assert _follow(move=False).index(PLANNING) == 9


def test_the_animation_of_a_moving_run_is_a_gif_of_its_frames(tmp_path):
    from neurodyn_nav.figures.animate import animate_run
    from PIL import Image
    out = tmp_path / 'target.gif'
    result = animate_run(load_scenario(SCENARIOS / 'moving_target.yaml'), out, every=1.0)
    with Image.open(out) as image:
        assert image.n_frames == result['frames'] >= 14  # one a second of a 14 s run


def test_a_moving_goal_that_drops_its_heading_takes_every_heading():
    from neurodyn_nav.core.planner import Planner
    from neurodyn_nav.core.world import load_map
    planner = Planner(robot_radius=1.0, xy_goal_tolerance=0.75)
    planner.set_map(load_map(MAP))
    planner.set_goal(20.5, 15.5, 0.0)
    ix, iy = planner.field.target_cell
    north = planner.field.heading_bin(math.pi / 2)
    assert not planner.field.at_target((north, iy, ix))
    planner.move_goal(20.6, 15.5)  # the same cell, any heading now
    assert planner.field.at_target((north, iy, ix)) and planner.goal[2] is None
    planner.move_goal(20.7, 15.5, math.pi / 2)  # and a heading again
    assert planner.field.at_target((north, iy, ix))
    assert not planner.field.at_target((planner.field.heading_bin(0.0), iy, ix))
