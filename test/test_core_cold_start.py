"""
The cold start by sweeps (docs/planner.md, decision 23) against the paper's synchronous update.

The same fixed point: the same positive support, ln(activity) within LN_TOLERANCE, and the same
ascent (eqn 7) from every neuron but near-ties; on the house, generated worlds, a Nav2-like
random map, after a sudden change and for an unreachable goal. And the planner's cold start:
fewer updates to the first command, a rollout to the target, the paper one parameter away.
"""

import math

from neurodyn_nav.core import kernel
from neurodyn_nav.core.config import share_path
from neurodyn_nav.core.field import FieldParams, NeuralField
from neurodyn_nav.core.planner import Planner, PLANNING, UNREACHABLE
from neurodyn_nav.core.world import inflate, load_map
from neurodyn_nav.core.worlds import generate, nav2_benchmark_map
import numpy as np
import pytest

#: ln(activity) of the two fixed points may differ by this: both are iterations stopped at
#: settle_tol (1e-6) per update or sweep, a geometric tail of a few times that
LN_TOLERANCE = 1e-5


@pytest.fixture(scope='module', autouse=True)
def compiled():
    assert kernel.numba_kernel(wait=True) is not None, kernel.numba_error()


def synchronous_fixed_point(field, *, limit=5000):
    """Update until settled, then as many updates again as a margin; return them."""
    count = 0
    while count < limit and not (field.settled and count > 5):
        field.update(1)
        count += 1
    field.update(count // 4 + 20)
    return count


def swept_fixed_point(field, *, limit=400):
    """Sweep from zero until four sweeps in a row moved nothing beyond 1e-9; return them."""
    field.begin_sweeps()
    quiet = 0
    while field.iterations < limit and quiet < 4:
        field.sweep(1)
        quiet = quiet + 1 if field.last_new_positive == 0 and field.last_delta < 1e-9 else 0
    return field.iterations


def ascent_differences(a, b):
    """Return the free positive neurons whose ascent differs in ``a`` and ``b`` but near-ties."""
    la = a.log_activity()
    differ = []
    for k, iy, ix in zip(*np.nonzero(np.isfinite(la))):
        neuron = (int(k), int(iy), int(ix))
        if a.obstacles[iy, ix] or a.at_target(neuron):
            continue
        if a.next_location(neuron) == b.next_location(neuron):
            continue
        values = sorted((a._value(*n) + a._log_preference[k][slot]
                         for slot, n in a.neighbours(neuron)
                         if not a.obstacles[n[1], n[2]]), reverse=True)
        if len(values) < 2 or values[0] - values[1] > 4 * LN_TOLERANCE:
            differ.append(neuron)
    return differ


def reach(field):
    """Return the neurons the present target's activity reaches (decision 7), ``[k, iy, ix]``."""
    p, g = field._pad, field.geometry
    return field._reach[:, p:p + g.ny, p:p + g.nx]


def assert_same_landscape(swept, synchronous):
    """
    Assert the same fixed point over the present target's reach, the same reach.

    The synchronous field may keep an old landscape's decaying activity where the target's no
    longer reaches (cut off by a change): never zero in the log domain, and never followed.
    """
    ls, lr = swept.log_activity(), synchronous.log_activity()
    assert np.array_equal(np.isfinite(ls), reach(synchronous)), 'the supports differ'
    assert np.array_equal(reach(swept), reach(synchronous))
    both = reach(synchronous)
    assert both.any()
    worst = float(np.abs(ls[both] - lr[both]).max())
    assert worst < LN_TOLERANCE, worst
    assert ascent_differences(swept, synchronous) == []


def pair(geometry, obstacles, params=None):
    params = params or FieldParams(kernel='numba')
    return (NeuralField(geometry, params, obstacles=obstacles),
            NeuralField(geometry, params, obstacles=obstacles))


def house():
    occupancy = load_map(share_path('config/maps/house_door_open.yaml'))
    return occupancy.geometry, inflate(occupancy.obstacle_mask(), 1.0)


def test_the_house_has_the_synchronous_fixed_point():
    geometry, mask = house()
    swept, synchronous = pair(geometry, mask)
    for field in (swept, synchronous):
        field.set_target(80.5, 80.5)
    updates = synchronous_fixed_point(synchronous)
    sweeps = swept_fixed_point(swept)
    assert sweeps < updates / 3, (sweeps, updates)
    assert_same_landscape(swept, synchronous)


@pytest.mark.parametrize('seed', [3, 7, 11])
def test_generated_worlds_have_the_synchronous_fixed_point(seed):
    world = generate(seed, size=(40, 70))
    occupancy = world.occupancy
    mask = inflate(occupancy.obstacle_mask(), world.robot_radius / occupancy.geometry.resolution)
    swept, synchronous = pair(occupancy.geometry, mask)
    for field in (swept, synchronous):
        field.set_target(world.goal.x, world.goal.y, world.goal.yaw)  # one target heading
    synchronous_fixed_point(synchronous)
    swept_fixed_point(swept)
    assert_same_landscape(swept, synchronous)


def test_a_nav2_like_random_map_has_the_synchronous_fixed_point():
    occupancy = nav2_benchmark_map(5, size=30.0, resolution=0.5, density=0.15)
    mask = occupancy.obstacle_mask()
    assert 0.15 <= mask.mean() < 0.25
    swept, synchronous = pair(occupancy.geometry, mask)
    free = np.argwhere(~inflate(mask, 2.0))
    iy, ix = free[len(free) // 2]
    for field in (swept, synchronous):
        field.set_target(*occupancy.geometry.center(int(ix), int(iy)))
    synchronous_fixed_point(synchronous)
    swept_fixed_point(swept)
    assert_same_landscape(swept, synchronous)


def test_after_a_sudden_change_both_reach_the_new_fixed_point():
    """A box across the route: the synchronous transient from the old landscape, sweeps anew."""
    geometry, mask = house()
    swept, synchronous = pair(geometry, mask)
    for field in (swept, synchronous):
        field.set_target(80.5, 80.5)
    synchronous_fixed_point(synchronous)
    swept_fixed_point(swept)
    changed = mask.copy()
    changed[40:50, 30:60] = True
    for field in (swept, synchronous):
        field.set_obstacles(changed)
    synchronous_fixed_point(synchronous)
    swept_fixed_point(swept)
    assert_same_landscape(swept, synchronous)


def test_an_unreachable_goal_stops_the_reach_of_both():
    geometry, mask = house()
    closed = mask.copy()
    closed[70:90, 70] = closed[70, 70:90] = True  # a closed room round the goal
    swept, synchronous = pair(geometry, closed)
    for field in (swept, synchronous):
        field.set_target(80.5, 80.5)
    synchronous_fixed_point(synchronous)
    swept_fixed_point(swept)
    assert_same_landscape(swept, synchronous)
    robot = swept.neuron_of(10.5, 10.5, 0.0)
    assert swept.unreachable_from(robot) and synchronous.unreachable_from(robot)


def cold_start(method, *, yaw):
    occupancy = load_map(share_path('config/maps/house_door_open.yaml'))
    planner = Planner(FieldParams(kernel='numba', cold_start=method), robot_radius=1.0,
                      horizon=100000)
    planner.set_map(occupancy)
    for _ in range(10):  # the obstacles' input settles before the goal (decision 20)
        planner.cycle(1)
    planner.set_pose(10.5, 10.5, yaw)
    planner.set_goal(80.5, 80.5)
    began = planner.field.iterations
    status = planner.cycle(1, budget=60.0)
    return planner, status, planner.field.iterations - began


@pytest.mark.parametrize('yaw', [0.0, math.pi])  # towards the goal, and a U-turn first
def test_the_planner_drives_off_after_a_few_sweeps(yaw):
    planner, status, sweeps = cold_start('sweep', yaw=yaw)
    assert status.state == PLANNING and planner._sweeping
    rollout = planner.field.rollout(planner.present, 100000)
    assert planner.field.at_target(rollout[-1])
    _, paper, updates = cold_start('synchronous', yaw=yaw)
    assert paper.state == PLANNING
    assert sweeps <= 8 and updates > 10 * sweeps, (sweeps, updates)


def test_the_planner_says_unreachable_after_the_sweeps():
    occupancy = load_map(share_path('config/maps/house_door_open.yaml'))
    data = occupancy.data.copy()
    data[68:92, 68] = data[68, 68:92] = 100
    occupancy.data = data
    planner = Planner(FieldParams(kernel='numba'), robot_radius=1.0)
    planner.set_map(occupancy)
    planner.set_pose(10.5, 10.5, 0.0)
    planner.set_goal(80.5, 80.5)
    status = planner.cycle(1, budget=60.0)
    assert status.state == UNREACHABLE and planner._sweeping


def test_the_paper_is_one_parameter_away():
    assert FieldParams().cold_start == 'sweep'
    with pytest.raises(ValueError, match='cold_start'):
        FieldParams(cold_start='fast').validate()
    planner, status, updates = cold_start('synchronous', yaw=0.0)
    assert status.state == PLANNING and planner._sweeping is False
    # one hop per update: the front needed as many updates as the route has hops, or more
    assert updates >= len(planner.field.rollout(planner.present, 100000)) - 1


def test_the_sweeps_go_on_until_settled_then_the_synchronous_rule():
    """One sweep put the robot in the landscape; the next cycles sweep on to the fixed point."""
    planner, status, sweeps = cold_start('sweep', yaw=0.0)
    field = planner.field
    assert status.state == PLANNING and sweeps < 4
    while field.sweeps < 4 or not field.settled:
        before = field.iterations
        assert planner.cycle(1).state == PLANNING
        assert field.iterations == before + 1
        assert field.sweeps < 100
    done = field.sweeps
    assert planner.cycle(1).state == PLANNING and field.sweeps == done  # synchronous again
    synchronous, _, _ = cold_start('synchronous', yaw=0.0)
    synchronous_fixed_point(synchronous.field)
    within = reach(field)
    assert np.abs(field.log_activity()[within] -
                  synchronous.field.log_activity()[within]).max() < LN_TOLERANCE


def test_a_change_ends_the_sweeps_and_the_robot_has_other_ways():
    """After the first sweeps a box on the route: the synchronous rule, and a way round."""
    planner, status, sweeps = cold_start('sweep', yaw=0.0)
    field = planner.field
    for _ in range(4 - sweeps):
        assert planner.cycle(1).state == PLANNING
    assert field.sweeps == 4
    x, y, _ = field.pose_of(field.rollout(planner.present, 3)[-1])
    g = field.geometry
    data = np.zeros((g.ny, g.nx), dtype=np.int8)
    ix, iy = g.cell_of(x, y)
    data[iy - 1:iy + 2, ix - 1:ix + 2] = 100
    planner.set_obstacles(data, g)
    assert not field.swept_from_zero
    status = planner.cycle(1)
    assert field.sweeps == 4  # the synchronous transient (study 4.1), not a sweep
    assert status.state == PLANNING
    assert all(not planner.planning_mask()[g.cell_of(*p[:2])[::-1]] for p in status.plan)
