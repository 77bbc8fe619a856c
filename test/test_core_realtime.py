"""
Issue 10, points 1 and 4: the cold-start budget of a cycle and the planning resolution.

Behaviour only (how many updates, which cells, where the plan lies); the times are figures of
``neurodyn-nav bench`` (docs/benchmarks.md), never asserted here.
"""

import dataclasses
import math

from neurodyn_nav.core import planner as core
from neurodyn_nav.core.config import load_params, packaged_params, share_path
from neurodyn_nav.core.field import FieldParams
from neurodyn_nav.core.planner import car_planning_resolution, Planner
from neurodyn_nav.core.robot import CarParams
from neurodyn_nav.core.runner import run
from neurodyn_nav.core.scenario import load_scenario
from neurodyn_nav.core.world import (coarse_geometry, downsample, downsample_factor,
                                     GridGeometry, inflate, load_map, MapError, OccupancyMap)
import numpy as np
import pytest


def corridor_map(nx=60, ny=40, *, fine=1):
    """
    Return an L-shaped route: a wall across the middle with a door at the top, 1 m cells.

    ``fine`` > 1 gives the same world on cells ``fine`` times smaller.
    """
    data = np.zeros((ny, nx), dtype=np.int8)
    data[: ny - 7, nx // 2] = 100  # the door: the top 6 rows
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
    data = np.kron(data, np.ones((fine, fine), dtype=np.int8))
    return OccupancyMap(GridGeometry(nx * fine, ny * fine, 1.0 / fine, 0.0, 0.0), data)


def test_downsample_is_conservative():
    rng = np.random.default_rng(3)
    mask = rng.random((23, 31)) < 0.05
    for factor in (1, 2, 3, 5):
        coarse = downsample(mask, factor)
        assert coarse.shape == (-(-23 // factor), -(-31 // factor))
        for cy in range(coarse.shape[0]):
            for cx in range(coarse.shape[1]):
                block = mask[cy * factor:(cy + 1) * factor, cx * factor:(cx + 1) * factor]
                partial = block.shape != (factor, factor)  # beyond the map: an obstacle
                assert coarse[cy, cx] == (bool(block.any()) or partial)


def test_downsample_factor_and_geometry():
    assert downsample_factor(0.05, None) == 1
    assert downsample_factor(0.05, 0.0) == 1       # 0: the map's own resolution (the paper)
    assert downsample_factor(0.05, 0.01) == 1
    assert downsample_factor(0.05, 0.2) == 4
    assert downsample_factor(0.05, 0.22) == 4      # never a coarser cell than asked
    assert downsample_factor(1.0, 1.0) == 1
    with pytest.raises(MapError, match='planning_resolution'):
        downsample_factor(0.05, -1.0)
    g = coarse_geometry(GridGeometry(605, 307, 0.05, -1.0, 2.0), 4)
    assert (g.nx, g.ny, g.resolution, g.origin_x, g.origin_y) == (152, 77, 0.2, -1.0, 2.0)


def test_planning_resolution_from_the_car():
    # decision 15: the car turns 2.6 x tighter than one heading bin per cell; decision 22
    assert car_planning_resolution(CarParams()) == pytest.approx(1.0)
    small = CarParams(wheelbase=0.2, phi_max=CarParams().phi_max)
    assert car_planning_resolution(small) == pytest.approx(0.2)
    # the packaged default is the packaged car's, and the small profile's its car's
    packaged = packaged_params()
    assert packaged.run_options.planning_resolution == pytest.approx(
        car_planning_resolution(packaged.car), abs=1e-9)
    profile = load_params(share_path('config/small_car.yaml'))
    assert profile.run_options.planning_resolution == pytest.approx(
        car_planning_resolution(profile.car), abs=1e-9)


def test_a_fine_map_is_planned_coarse_in_map_coordinates():
    fine = corridor_map(30, 20, fine=4)  # 0.25 m cells
    planner = Planner(FieldParams(), robot_radius=0.3, planning_resolution=1.0, horizon=400)
    planner.set_map(fine)
    assert planner.factor == 4
    g = planner.field.geometry
    assert (g.nx, g.ny, g.resolution) == (30, 20, 1.0)
    # conservative: every fine inflated obstacle lies in a coarse obstacle cell
    occupied = planner.world.occupied()
    coarse = planner.planning_mask()
    iy, ix = np.nonzero(occupied)
    assert coarse[iy // 4, ix // 4].all()
    assert not np.array_equal(inflate(fine.obstacle_mask(), 0.0), occupied)  # inflated first
    planner.set_goal(25.5, 2.5)
    planner.set_pose(2.5, 2.5, 0.0)
    status = planner.cycle(1, budget=60.0)
    assert status.state == core.PLANNING
    rollout = planner.field.rollout(planner.present, 400)
    assert planner.field.at_target(rollout[-1])
    for x, y, _ in (planner.field.pose_of(n) for n in rollout):
        assert 0.0 < x < 30.0 and 0.0 < y < 20.0   # map coordinates [m], not coarse cells
        assert planner.world.is_free(x, y)          # never in a fine inflated obstacle
    # the paper's behaviour one parameter away: the map's own cells
    paper = Planner(FieldParams(), robot_radius=0.3, planning_resolution=0.0)
    paper.set_map(fine)
    assert paper.factor == 1 and paper.field.geometry == fine.geometry


def test_a_goal_in_a_coarse_obstacle_cell_is_refused_or_blocked():
    fine = corridor_map(30, 20, fine=4)
    planner = Planner(FieldParams(), planning_resolution=1.0)
    planner.set_map(fine)
    with pytest.raises(ValueError):
        planner.set_goal(15.1, 10.0)  # the wall's coarse cell, although the fine cell is free
    planner.set_goal(25.5, 2.5)
    layer = np.zeros((80, 120), dtype=np.int8)
    layer[10, 101] = 100  # one fine cell in the goal's coarse cell (25..26, 2..3)
    assert planner.set_obstacles(layer, fine.geometry)
    planner.set_pose(2.5, 2.5, 0.0)
    status = planner.cycle()
    assert status.state == core.UNREACHABLE and status.reason == core.GOAL_BLOCKED


def test_the_budget_spends_updates_only_while_the_activity_spreads():
    planner = Planner(FieldParams(kernel='numpy'))
    planner.set_map(corridor_map())
    planner.set_goal(55.5, 2.5)
    planner.set_pose(2.5, 2.5, 0.0)
    assert planner.spreading()
    status = planner.cycle(1)  # the paper's rate: one update, no activity at the robot yet
    assert status.state == core.WAITING_FOR_ACTIVITY and status.iterations == 1
    status = planner.cycle(1, budget=120.0)  # a generous budget: until the robot is reached
    assert status.state == core.PLANNING
    assert not planner.spreading()
    hops = status.iterations
    assert hops > 40  # the front crossed the map in this one cycle
    rollout = planner.field.rollout(planner.present, 1000)
    assert planner.field.at_target(rollout[-1])
    # in the landscape: the steady rate again, whatever the budget
    assert planner.cycle(1, budget=120.0).iterations == hops + 1
    # an obstacle change restarts the reach but leaves the landscape: the steady rate
    layer = np.zeros((40, 60), dtype=np.int8)
    layer[20, 10] = 100
    planner.set_obstacles(layer, planner.world.geometry)
    assert not planner.spreading()
    status = planner.cycle(1, budget=120.0)
    assert status.iterations == hops + 2 and status.state == core.PLANNING
    # a new goal is a cold start again
    planner.set_goal(55.5, 30.5)
    assert planner.spreading()
    assert planner.cycle(1, budget=120.0).iterations > hops + 10
    assert not planner.spreading()


def test_the_obstacles_settle_before_the_goal_and_then_cost_nothing():
    """Decision 20: the cycles after a map run the obstacles' updates, not the goal's."""
    planner = Planner(FieldParams(kernel='numpy'))
    planner.set_map(corridor_map())
    planner.set_pose(2.5, 2.5, 0.0)
    field = planner.field
    for _ in range(10):
        assert planner.cycle(1).state == core.WAITING_FOR_GOAL
    settled_at = field.iterations  # the updates the cycles ran: only those with work to do
    assert 2 <= settled_at <= 5
    assert field._update_box() is None and not field.inputs_unsettled  # nothing left to do
    activity = field.activity()
    assert (activity[:, field.obstacles] < 0.0).all()
    assert (activity[:, ~field.obstacles] == 0.0).all()
    # the goal's spread starts from the settled obstacles: the same hops, command and route
    # as a field that gets its obstacles and its goal at once, and the same fixed point
    planner.set_goal(55.5, 2.5)
    first = planner.cycle(1, budget=120.0)
    cold = Planner(FieldParams(kernel='numpy'))
    cold.set_map(corridor_map())
    cold.set_pose(2.5, 2.5, 0.0)
    cold.set_goal(55.5, 2.5)
    cold_first = cold.cycle(1, budget=120.0)
    assert first.state == cold_first.state == core.PLANNING
    assert first.iterations - settled_at == cold_first.iterations
    assert first.plan == cold_first.plan
    for each in (planner, cold):
        while not each.field.settled:
            each.field.update()
    assert np.allclose(planner.field.log_activity(), cold.field.log_activity(), rtol=0.0,
                       atol=1e-9, equal_nan=True)
    # a field that has had a target keeps decaying activity: no updates without a goal
    planner.set_map(corridor_map())  # the same geometry: the field stays
    planner.cancel_goal()
    planner.halt = None  # as a map that dropped the goal would leave it
    before = field.iterations
    planner.cycle(1)
    assert not field.inputs_unsettled and field.iterations == before
    # the paper's plain form has no work skipping: no updates without a goal, as before
    plain = Planner(FieldParams(log_domain=False))
    plain.set_map(corridor_map())
    for _ in range(3):
        assert plain.cycle(1).state == core.WAITING_FOR_GOAL
    assert plain.field.iterations == 0


def test_the_spread_runs_on_numba_threads_with_the_same_bits(monkeypatch):
    """``spread_threads`` 0 (the default): the spreading updates ask for numba's threads."""
    from neurodyn_nav.core import kernel
    assert kernel.numba_kernel(wait=True) is not None, kernel.numba_error()
    assert kernel.parallel_ready(wait=True)
    asked = []
    update = kernel.update

    def recording(m, e, box, spec, **kwargs):
        asked.append(spec['threads'])
        return update(m, e, box, spec, **kwargs)

    monkeypatch.setattr(kernel, 'update', recording)
    monkeypatch.setattr(kernel, 'PARALLEL_NEURONS', 1)  # every box on threads, small map too
    planners = {}
    for threads in (0, 1):
        planner = planners[threads] = Planner(FieldParams(
            kernel='numba', spread_threads=threads, cold_start='synchronous'))
        planner.set_map(corridor_map())
        planner.set_goal(55.5, 2.5)
        planner.set_pose(2.5, 2.5, 0.0)
        asked.clear()
        planner.cycle(1, budget=120.0)
        assert not planner.spreading()
        # the cycle's own update (kernel_threads 1), then the spreading ones (spread_threads)
        assert asked[0] == 1 and set(asked[1:]) == {threads} and len(asked) > 40
        planner.cycle(1)
        assert asked[-1] == 1  # in the landscape: kernel_threads again
    a, b = (planners[t].field for t in (0, 1))
    assert a.iterations == b.iterations
    assert np.array_equal(a._state, b._state) and np.array_equal(a._exponent, b._exponent)


def test_the_budget_is_a_time_limit():
    planner = Planner(FieldParams(kernel='numpy'))
    planner.set_map(corridor_map())
    planner.set_goal(55.5, 2.5)
    planner.set_pose(2.5, 2.5, 0.0)
    status = planner.cycle(1, budget=1e-9)  # no time: only the cycle's own update
    assert status.iterations == 1 and planner.spreading()


def test_closed_loop_on_the_nav2_sandbox_with_the_small_car(tmp_path):
    """tb3_sandbox (5 cm cells) planned on 0.2 m cells, driven by the small car's closed loop."""
    params = load_params(share_path('config/small_car.yaml'))
    scenario = tmp_path / 'sandbox.yaml'
    scenario.write_text(
        f'name: sandbox\nmap: {share_path("config/maps/nav2/tb3_sandbox.yaml")}\n'
        'headings: 24\nstart: {x: -1.9, y: 0.0, yaw: 1.5708}\ngoal: {x: 1.9, y: 0.0}\n')
    options = dataclasses.replace(params.run_options, tracking='neural')
    result = run(load_scenario(scenario), field_params=params.field, options=options,
                 tracking_params=params.tracking, car_params=params.car)
    assert result['reached'] and not result['collided'] and not result['unreachable']
    world = result['_sim'].world
    assert world.geometry.resolution == pytest.approx(0.05)   # judged on the map's own cells
    assert result['_sim'].field.geometry.resolution == pytest.approx(0.2)
    for _, x, y, _ in result['trajectory']:
        assert not world.in_obstacle(x, y)
    x, y = result['trajectory'][-1][1:3]
    assert math.hypot(x - 1.9, y) <= params.run_options.xy_goal_tolerance + 0.2
    assert load_map(share_path('config/maps/nav2/tb3_sandbox.yaml')).geometry.nx == 384
