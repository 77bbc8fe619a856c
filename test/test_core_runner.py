"""The headless runner on every shipped scenario: reached, legal, collision-free, near-optimal."""

import json
import math
import os
import pathlib
import subprocess
import sys

from neurodyn_nav.core.field import FieldParams
from neurodyn_nav.core.runner import run, RunOptions
from neurodyn_nav.core.scenario import load_scenario
from neurodyn_nav.core.world import GridGeometry, OccupancyMap, save_map
import numpy as np
import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from lattice_dijkstra import shortest_path_length  # noqa: E402, I100

ROOT = pathlib.Path(__file__).resolve().parent.parent
#: The shipped scenarios the map tells the whole truth of and where nothing moves: one with
#: hidden_obstacles needs the scan (RunOptions.sensing) and is the control case without it
#: (test/test_core_sensing.py); the moving ones need time (test/test_core_motion.py).
SCENARIOS = [path for path in sorted((ROOT / 'config' / 'scenarios').glob('*.yaml'))
             if not load_scenario(path).hidden_obstacles and not load_scenario(path).moves]


def _length(poses):
    return sum(math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in zip(poses, poses[1:]))


def _assert_legal(result):
    sim = result['_sim']
    neurons = [tuple(n) for n in result['neurons']]
    for a, b in zip(neurons, neurons[1:]):
        assert b in dict(sim.field.neighbours(a)).values(), f'illegal step {a} -> {b}'
        assert not sim.world.raw_mask()[b[1], b[2]], f'step into an obstacle at {b}'


@pytest.fixture(scope='module')
def results():
    return {path.stem: run(load_scenario(path)) for path in SCENARIOS}


@pytest.mark.parametrize('name', [p.stem for p in SCENARIOS])
def test_every_shipped_scenario_reaches_legally_without_collision(results, name):
    result = results[name]
    assert result['reached'] and not result['collided'] and not result['unreachable']
    _assert_legal(result)
    assert result['path'][0][:2] == pytest.approx([math.floor(result['start'][0]) + 0.5,
                                                   math.floor(result['start'][1]) + 0.5])


@pytest.mark.parametrize('name', [p.stem for p in SCENARIOS])
def test_planned_path_is_within_5_percent_of_the_lattice_optimum(results, name):
    result = results[name]
    sim = result['_sim']
    if not result['events']:
        start = tuple(result['neurons'][0])
        planned = result['path_length']
    else:
        # After a sudden change the robot first follows the stale landscape (the transient is
        # the paper's behaviour); the claim is about the landscape once it has adapted: the
        # rollout from where the change happened, on the settled network.
        start = tuple(result['neurons'][result['events'][-1]['step']])
        sim.field.update(500)
        rollout = sim.field.rollout(start, 5000)
        assert sim.field.at_target(rollout[-1])
        planned = _length([sim.field.pose_of(n) for n in rollout])
    optimum = shortest_path_length(sim.field, start)
    print(f'{name}: planned {planned:.2f} m, lattice optimum {optimum:.2f} m, '
          f'ratio {planned / optimum:.4f}')
    assert planned <= 1.05 * optimum + 1e-9


def test_v_obstacles_make_the_robot_move_away_then_go_around(results):
    free, v = results['study41_free'], results['study41_v']
    assert len(v['events']) == 1 and v['events'][0]['step'] > 5
    goal = v['goal']
    after = v['path'][v['events'][0]['step']:]
    distance = [math.hypot(p[0] - goal[0], p[1] - goal[1]) for p in after]
    # the robot moves away from the target (by more than one cell) before it gets round the V
    low = np.minimum.accumulate(distance)
    assert max(d - m for d, m in zip(distance, low)) >= 1.5
    assert v['path_length'] > free['path_length'] + 5.0


def test_closed_door_gives_a_much_longer_path(results):
    opened, closed = results['house_door_open'], results['house_door_closed']
    assert closed['path_length'] > 1.5 * opened['path_length']


def test_unreachable_goal_is_reported_not_walked(tmp_path):
    data = np.zeros((20, 30), dtype=np.int8)
    data[5:15, 18] = data[5:15, 26] = 100
    data[5, 18:27] = data[14, 18:27] = 100  # a closed box around the goal
    save_map(tmp_path / 'boxed.yaml', OccupancyMap(GridGeometry(30, 20, 1.0, 0.0, 0.0), data))
    (tmp_path / 's.yaml').write_text('map: boxed.yaml\nstart: {x: 3, y: 3, yaw: 0}\n'
                                     'goal: {x: 22, y: 10}\n')
    result = run(load_scenario(tmp_path / 's.yaml'))
    assert result['unreachable'] and not result['reached']
    assert result['steps'] == 0 and result['planner']['iterations'] < 200


def test_large_map_with_a_path_over_1000_hops(tmp_path):
    n = 400
    data = np.zeros((n, n), dtype=np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
    for i, y in enumerate((100, 200, 300)):
        data[y:y + 3, :] = 100
        gap = slice(n - 30, n - 1) if i % 2 == 0 else slice(1, 30)
        data[y:y + 3, gap] = 0
    save_map(tmp_path / 'maze.yaml', OccupancyMap(GridGeometry(n, n, 0.05, -3.0, 2.0), data))
    (tmp_path / 's.yaml').write_text('map: maze.yaml\nstart: {x: -2.5, y: 2.5, yaw: 0}\n'
                                     'goal: {x: -2.5, y: 21.5}\n')
    # on both cores (kernel_threads 0: the threaded kernel, bitwise the serial one)
    result = run(load_scenario(tmp_path / 's.yaml'), field_params=FieldParams(kernel_threads=0),
                 options=RunOptions(updates_per_step=1))
    assert result['neurons'] and result['planner']['neurons'] == 400 * 400 * 24
    assert result['reached'] and not result['collided']
    assert result['steps'] > 1000
    _assert_legal(result)
    print(f"large map: {result['steps']} hops, {result['planner']['iterations']} updates at "
          f"{result['planner']['ms_per_update']:.1f} ms, wall {result['wall_time_s']:.1f} s")


@pytest.fixture(scope='module')
def closed_loops():
    """Every shipped scenario in closed loop with each controller, on both cores."""
    from parallel_runs import closed_loops
    return closed_loops([(path, kind) for kind in ('neural', 'conventional')
                         for path in SCENARIOS])


@pytest.mark.parametrize('kind', ['neural', 'conventional'])
def test_closed_loop_reaches_every_shipped_scenario(closed_loops, kind):
    for path in SCENARIOS:
        result = closed_loops[(str(path), kind)]
        metrics = result['tracking_metrics']
        print(f"{path.stem} {kind}: reached {result['reached']}, {result['time_s']:.1f} s, "
              f"path {result['path_length']:.1f} m, max lateral "
              f"{metrics['max_lateral_error']:.3f} m, max |du2/ds| {metrics['max_du2_ds']:.1f}")
        assert result['reached'] and not result['collided'], path.stem
        assert result['trajectory_length'] == result['commands_length'] + 1
        if kind == 'neural':
            assert metrics['max_du2_ds'] < 100.0
        else:
            assert metrics['max_du2_ds'] > 500.0  # the conventional command steps at corners


def test_cli_writes_json_and_png_and_rejects_bad_input(tmp_path):
    out_json, out_png = tmp_path / 'r.json', tmp_path / 'r.png'
    cmd = [sys.executable, '-m', 'neurodyn_nav', 'run',
           str(ROOT / 'config' / 'scenarios' / 'study41_free.yaml'),
           '--json', str(out_json), '--plot', str(out_png)]
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get('PYTHONPATH', ''))
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path, env=env)
    assert done.returncode == 0, done.stderr
    assert 'reached the goal' in done.stdout
    data = json.loads(out_json.read_text())
    for key in ('reached', 'collided', 'unreachable', 'path', 'steps', 'path_length',
                'wall_time_s', 'planner'):
        assert key in data
    assert set(data['planner']) >= {'iterations', 'ms_per_update'}
    assert out_png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and out_png.stat().st_size > 20000
    bad = tmp_path / 'bad.yaml'
    bad.write_text('map: x.yaml\n')
    done = subprocess.run([sys.executable, '-m', 'neurodyn_nav', 'run', str(bad)],
                          capture_output=True, text=True, env=env)
    assert done.returncode == 2 and 'bad.yaml' in done.stderr and 'Traceback' not in done.stderr


def test_decision_17_no_k_turn_hunting_at_the_nodes_planner_rate():
    """At the planner node's 20 cycles/s, a goal with a heading no longer makes the car hunt."""
    options = RunOptions(tracking='neural', cycle_period=0.05, cycle_updates=1, max_time=300.0)
    for name, bound in (('study41_free', 0.75 + 0.5), ('house_door_open', 0.75)):
        scenario = load_scenario(ROOT / 'config' / 'scenarios' / f'{name}.yaml')
        result = run(scenario, options=options)
        x, y, yaw = result['trajectory'][-1][1:4]
        distance = math.hypot(x - scenario.goal.x, y - scenario.goal.y)
        goal_yaw = yaw if scenario.goal.yaw is None else scenario.goal.yaw
        heading_off = abs(math.remainder(yaw - goal_yaw, 2 * math.pi))
        print(f'{name} at 20 cycles/s: reached {result["reached"]} after {result["time_s"]} s, '
              f'{distance:.3f} m from the goal, heading off by {heading_off:.3f} rad')
        assert result['reached'] and not result['collided'], name
        assert result['time_s'] < 150.0, name  # before decision 17: still hunting at 1080 s
        # the stop is within the tolerance, or within half a cell of a lattice location that is
        assert distance <= bound + 1e-9, name
        assert heading_off <= math.pi / 4 + 1e-9, name


def test_run_figure_uses_the_page(tmp_path, monkeypatch):
    """The map panel of ``--plot`` fills the page's width (no empty band beside the map)."""
    import matplotlib.pyplot as plt
    from neurodyn_nav.figures import draw
    saved = {}
    monkeypatch.setattr(plt, 'close', lambda fig: saved.setdefault('fig', fig))
    result = run(load_scenario(ROOT / 'config' / 'scenarios' / 'house_door_open.yaml'))
    draw.plot_run(result, tmp_path / 'run.png')
    fig = saved['fig']
    ax = fig.axes[0]
    ax.apply_aspect()
    box = ax.get_position()  # figure fraction, after the equal aspect is applied
    colourbar = fig.axes[1].get_position()
    print(f'map panel {box.x0:.3f}..{box.x1:.3f} of the width, colour bar to {colourbar.x1:.3f}')
    assert box.x0 < 0.12 and colourbar.x1 > 0.9
    assert (tmp_path / 'run.png').stat().st_size > 20000


def test_a_footprint_is_judged_as_a_rectangle_and_cleared_by_its_radius():
    """The closed loop with the car's rectangle: reached, no collision; collisions cover it."""
    from neurodyn_nav.core import loop
    from neurodyn_nav.core.footprint import Footprint
    from neurodyn_nav.core.runner import clearance
    from neurodyn_nav.core.world import World
    car = Footprint(length=1.6, width=0.8, rear_overhang=0.3)
    scenario = load_scenario(ROOT / 'config' / 'scenarios' / 'study41_free.yaml')
    options = RunOptions(tracking='neural', footprint=car)
    assert clearance(scenario, options) == pytest.approx(car.circumscribed_radius)
    result = run(scenario, options=options)
    assert result['reached'] and not result['collided']
    # a wall at x >= 10: the rear axle at 9 is free, the rectangle (1.3 m ahead) is not
    data = np.zeros((10, 20), dtype=np.int8)
    data[:, 10:] = 100
    world = World(OccupancyMap(GridGeometry(20, 10, 1.0, 0.0, 0.0), data))
    assert loop.judge(world, 9.0, 5.0, 0.0, None) is None
    assert loop.judge(world, 9.0, 5.0, 0.0, None, footprint=car) == loop.COLLIDED
    assert loop.judge(world, 9.0, 5.0, math.pi, None, footprint=car) is None  # facing away
    with pytest.raises(ValueError, match='footprint'):
        RunOptions(footprint='1.6 x 0.8').validate()


def test_the_parameter_file_footprint_is_the_runner_s(tmp_path):
    """neural_field_planner.footprint in a parameter file: the headless runner's car too."""
    import yaml
    from neurodyn_nav.core.config import load_params
    spec = yaml.safe_load((ROOT / 'config' / 'neurodyn_nav.yaml').read_text())
    spec['neural_field_planner']['ros__parameters']['footprint'] = \
        '[[-0.3, -0.4], [1.3, -0.4], [1.3, 0.4], [-0.3, 0.4]]'
    path = tmp_path / 'car.yaml'
    path.write_text(yaml.safe_dump(spec))
    footprint = load_params(path).run_options.footprint
    assert (footprint.length, footprint.width, footprint.rear_overhang) == \
        pytest.approx((1.6, 0.8, 0.3))
    spec['neural_field_planner']['ros__parameters']['footprint'] = '[[0, 0], [1, 1], [0, 2]]'
    path.write_text(yaml.safe_dump(spec))
    with pytest.raises(ValueError, match='footprint'):
        load_params(path)
