"""
Closed loop (neural) on generated worlds with doors of 3-4 cells and U-turns round wall ends.

Issue 9, points 3 and 4 (docs/closed_loop.md): with the default parameters (the packaged
parameter file) and scenario files that give no ``robot_radius``, the car reaches the goal, its
reference point never enters an obstacle cell, the progress check never has to recover it, and
it drives at most 1.15 x the lattice optimum. The worlds are the suite's
(:mod:`neurodyn_nav.core.worlds`, seeded); a few seconds each.
"""

import math

from generated_worlds import first_entered
from neurodyn_nav.cli import suite
from neurodyn_nav.core.config import packaged_params
from neurodyn_nav.core.runner import run
from neurodyn_nav.core.scenario import load_scenario
import numpy as np
import pytest

SIZE = (40, 70)
#: rooms with 5 doors of 3-4 cells, and serpentines with 2 and 3 U-turns round wall ends
SEEDS = (6, 21, 19, 22)


def _scenario_without_radius(world, folder):
    """Write ``world`` as a scenario file with no robot_radius (the default clearance)."""
    path = world.write(folder)
    text = '\n'.join(line for line in path.read_text().splitlines()
                     if not line.startswith('robot_radius:'))
    path.write_text(text + '\n')
    scenario = load_scenario(path)
    assert scenario.robot_radius is None
    return scenario


def _entered_obstacle(world, trajectory):
    """Return the first (x, y) of the trajectory inside an obstacle cell or off the map."""
    return first_entered(trajectory, world.obstacle_mask(), world.occupancy.geometry)


def _drive(world, optima, scenario):
    """Run ``scenario`` of ``world`` with the packaged defaults; return (result, ratio)."""
    params = packaged_params()
    options = params.run_options
    options.tracking = 'neural'
    options.max_time = 3.0 * optima['start'] + 60.0  # [s] at 1 m/s
    result = run(scenario, field_params=params.field, options=options,
                 tracking_params=params.tracking, car_params=params.car)
    ratio = result['path_length'] / optima['start']
    print(f'seed {world.seed} ({world.variant}): reached {result["reached"]}, driven '
          f'{result["path_length"]:.1f} m, optimum {optima["start"]:.1f} m, ratio {ratio:.3f}, '
          f'recoveries {result["recoveries"]}, max |du2/ds| '
          f'{result["tracking_metrics"]["max_du2_ds"]:.0f}')
    return result, ratio


@pytest.mark.parametrize('seed', SEEDS)
def test_doors_and_u_turns_are_driven_through(seed, tmp_path):
    world, optima = suite.make_world(seed, size=SIZE, field_params=packaged_params().field)
    assert not world.events
    result, ratio = _drive(world, optima, _scenario_without_radius(world, tmp_path))
    assert result['robot_radius'] == packaged_params().run_options.robot_radius == 1.0
    assert result['reached'] and not result['collided'] and not result['unreachable']
    assert _entered_obstacle(world, result['trajectory']) is None
    assert result['recoveries'] == 0  # no livelock: the progress check never fired
    assert ratio <= 1.15
    assert math.isfinite(optima['start'])


def test_the_back_up_recovery_ends_a_k_turn_livelock(monkeypatch, tmp_path):
    """
    Without the cusp rule (decision 5) the car hunts a K-turn near the goal of rooms seed 6.

    The progress check (0.5 m in 10 s) fires, the car backs up 1 m and replans from where it
    stands (decision 4), and it reaches the goal. Run at the planner cycle of 4 Hz, where the
    old rule's hunt was found (at the default 20 Hz the old rule fails otherwise).
    """
    from neurodyn_nav.core import planner as core_planner
    original = core_planner.Planner.__init__

    def old_rule(self, *args, **kwargs):
        original(self, *args, **kwargs)
        self.cusp_reach = None  # the reach rule of before decision 5

    monkeypatch.setattr(core_planner.Planner, '__init__', old_rule)
    params = packaged_params()
    world, optima = suite.make_world(6, size=SIZE, field_params=params.field)
    options = params.run_options
    options.tracking = 'neural'
    options.cycle_period = 0.25  # [s]
    options.max_time = 3.0 * optima['start'] + 60.0
    result = run(_scenario_without_radius(world, tmp_path), field_params=params.field,
                 options=options, tracking_params=params.tracking, car_params=params.car)
    print(f'old cusp rule: reached {result["reached"]} after {result["time_s"]} s with '
          f'{result["recoveries"]} recoveries')
    assert result['reached'] and not result['collided']
    assert result['recoveries'] >= 1
    assert _entered_obstacle(world, result['trajectory']) is None


def test_the_target_is_taken_only_where_the_last_metres_can_be_driven():
    """Decision 7: beside the goal point, or off its heading, the car is not at the target."""
    from neurodyn_nav.core.planner import Planner
    from neurodyn_nav.core.world import GridGeometry, OccupancyMap
    planner = Planner(robot_radius=0.0, xy_goal_tolerance=0.75, yaw_goal_tolerance=math.pi / 4)
    planner.set_map(OccupancyMap(GridGeometry(20, 20, 1.0, 0.0, 0.0),
                                 np.zeros((20, 20), dtype=np.int8)))
    planner.set_goal(10.5, 10.5, 0.0)
    assert planner._may_finish(10.5, 10.6, 0.3)  # within both tolerances
    assert planner._may_finish(9.5, 10.5, 0.0)  # 1 m behind, on the line: straight on
    assert planner._may_finish(11.5, 10.6, 0.1)  # ahead: straight back, in reverse
    assert not planner._may_finish(10.5, 11.3, 0.0)  # 0.8 m abeam: no straight way
    assert not planner._may_finish(9.5, 10.5, 1.0)  # off the goal's heading by 57 degrees
    # the segment would turn the car 40 degrees, from 10 to 50 degrees off the goal's heading
    assert not planner._may_finish(9.8, 9.9, 0.17 + math.radians(40))
    planner.approach_angle = None  # issue 13's rule: the target as soon as its cell is reached
    assert planner._may_finish(10.5, 11.3, 0.0)


@pytest.mark.parametrize('seed', (98, 52))
def test_a_k_turn_that_ends_beside_the_goal_is_driven_round(seed, tmp_path):
    """
    Suite seed 98 (clutter): the K-turn ended 0.8 m abeam of the goal; seed 52 (maze): 0.99 m.

    Before decision 7 the car then went back and forth over 0.05 m for 10 s until the progress
    check fired (98: 1.278 x the optimum), or hunted K-turns round the goal (52: 1.155 x).
    """
    world, optima = suite.make_world(seed, size=suite.DEFAULT_SIZE,
                                     field_params=packaged_params().field)
    result, ratio = _drive(world, optima, world.scenario(tmp_path))
    assert result['reached'] and not result['collided']
    assert _entered_obstacle(world, result['trajectory']) is None
    assert result['recoveries'] == 0
    assert ratio <= 1.10


def test_hunting_is_the_present_location_back_on_a_neuron_three_times():
    """Decision 8: the third visit to one neuron is hunting; a new goal, layer or pose resets."""
    from neurodyn_nav.core.planner import Planner
    from neurodyn_nav.core.world import GridGeometry, OccupancyMap
    planner = Planner(robot_radius=0.0)
    geometry = GridGeometry(30, 12, 1.0, 0.0, 0.0)
    planner.set_map(OccupancyMap(geometry, np.zeros((12, 30), dtype=np.int8)))
    planner.set_goal(27.5, 9.5, 0.0)
    planner.set_pose(3.5, 3.5, 0.0)
    for _ in range(planner.hunt_visits - 1):  # put back on two neurons by the resync rule
        for x in (12.5, 3.5):
            planner.track_pose(x, 3.5, 0.0)
            assert not planner.hunting
    planner.track_pose(12.5, 3.5, 0.0)
    planner.track_pose(3.5, 3.5, 0.0)
    assert planner.hunting
    planner.set_obstacles(np.zeros((12, 30), dtype=np.int8), geometry)  # the same layer again
    assert planner.hunting
    layer = np.zeros((12, 30), dtype=np.int8)
    layer[10, 5] = 100
    planner.set_obstacles(layer, geometry)  # a new landscape
    assert not planner.hunting
    planner.track_pose(12.5, 3.5, 0.0)
    planner.track_pose(3.5, 3.5, 0.0)
    assert not planner.hunting
    planner.hunt_visits = None  # the paper: no such rule
    for _ in range(5):
        planner.track_pose(12.5, 3.5, 0.0)
        planner.track_pose(3.5, 3.5, 0.0)
    assert not planner.hunting


def test_a_car_that_hunts_beside_the_goal_backs_up_and_reaches_it(monkeypatch, tmp_path):
    """
    Suite seed 1016 (clutter, a world beyond the suite's 102): the car hunted round the goal.

    With the cusp reach of 0.25 cell (decision 5 before decision 9), a K-turn of three commands
    beside the goal cell (a cell forward, a cell back) came back round every 3 s: the car
    reached each command only within the 1-cell reach, 1 m off, and was put back on the neuron
    it had left. It kept moving, so the progress check never fired: 436 m and 440 s without
    reaching (4.6 x the optimum). Decision 8 sees the present location back on a neuron for the
    third time and backs the car up; then it reaches the goal.
    """
    from neurodyn_nav.core import planner as core_planner
    original = core_planner.Planner.__init__

    def wider_cusp_reach(self, *args, **kwargs):
        original(self, *args, **kwargs)
        self.cusp_reach = 0.25  # [cells] decision 5 before decision 9: this world hunts

    monkeypatch.setattr(core_planner.Planner, '__init__', wider_cusp_reach)
    world, optima = suite.make_world(1016, size=suite.DEFAULT_SIZE,
                                     field_params=packaged_params().field)
    result, ratio = _drive(world, optima, world.scenario(tmp_path))
    assert result['reached'] and not result['collided']
    assert _entered_obstacle(world, result['trajectory']) is None
    assert 1 <= result['recoveries'] <= 2
    assert ratio <= 1.25


@pytest.mark.parametrize('seed', (1005, 1016, 1020))
def test_k_turns_beside_the_goal_are_driven_to_each_cusp(seed, tmp_path):
    """
    Decision 9: the goal 2-3 m beside the car's line and 90 degrees off its heading.

    The lattice turns the car with a K-turn of 1 m legs at the goal. With the cusp reach of
    0.25 cell the present location advanced once the car was within 0.25 m of a cusp, so each
    leg could begin up to 0.25 m short of it; the car fell behind the lattice heading (30
    degrees in the trace of 1005) and hunted: 1.32, 1.18 and 1.24 x the optimum, with decision
    8's recoveries. With 0.1 cell: 1.15, 1.08 and 1.03 x.
    """
    world, optima = suite.make_world(seed, size=suite.DEFAULT_SIZE,
                                     field_params=packaged_params().field)
    result, ratio = _drive(world, optima, world.scenario(tmp_path))
    assert result['reached'] and not result['collided']
    assert _entered_obstacle(world, result['trajectory']) is None
    assert ratio <= 1.20
