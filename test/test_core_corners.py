"""The corner rule (decision 9): no connection of the field touches an obstacle cell."""

import math
import pathlib
import sys

from neurodyn_nav.core.field import FieldParams, NeuralField
from neurodyn_nav.core.lattice import build_lattice, distinct_offsets, motion_masks
from neurodyn_nav.core.lattice import segment_cells
from neurodyn_nav.core.lattice_optimum import shortest_path
from neurodyn_nav.core.planner import Planner
from neurodyn_nav.core.scenario import load_scenario
from neurodyn_nav.core.world import GridGeometry, load_map
import numpy as np
import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from generated_worlds import (  # noqa: E402, I100
    random_problem, random_world, segment_touches_obstacle as _touches, settle)

ROOT = pathlib.Path(__file__).resolve().parent.parent
SCENARIOS = sorted((ROOT / 'config' / 'scenarios').glob('*.yaml'))


def _length(field, neurons):
    return field.geometry.resolution * sum(math.hypot(b[2] - a[2], b[1] - a[1])
                                           for a, b in zip(neurons, neurons[1:]))


def scenario_field(path):
    """Return ``(field, start neuron)`` of a shipped scenario: its map, inflation and goal."""
    scenario = load_scenario(path)
    planner = Planner(FieldParams(n_theta=scenario.headings),
                      robot_radius=scenario.robot_radius or 0.0)
    planner.set_map(load_map(scenario.map_path))
    goal = scenario.goal
    planner.set_goal(goal.x, goal.y, goal.yaw)
    field = planner.field
    return field, field.neuron_of(scenario.start.x, scenario.start.y, scenario.start.yaw)


def test_segment_cells_include_corners_and_are_the_same_from_both_ends():
    assert set(segment_cells(1, 0)) == {(0, 0), (1, 0)}
    assert set(segment_cells(1, 1)) == {(0, 0), (1, 0), (0, 1), (1, 1)}  # the shared corner
    assert set(segment_cells(2, 1)) == {(0, 0), (1, 0), (1, 1), (2, 1)}
    assert (1, 0) in segment_cells(3, 1) and (2, 1) in segment_cells(3, 1)  # corner (2, 1)
    for dx in range(-3, 4):
        for dy in range(-3, 4):
            if (dx, dy) == (0, 0):
                continue
            back = {(cx + dx, cy + dy) for cx, cy in segment_cells(-dx, -dy)}
            assert back == set(segment_cells(dx, dy))


@pytest.mark.parametrize('step_cells', [1.0, 2.5])
def test_masks_are_symmetric_and_updated_in_the_changed_region_only(step_cells):
    mask, _ = random_world(3)
    lattice = build_lattice(24, step_cells=step_cells)
    offsets, _ = distinct_offsets(lattice)
    free = motion_masks(mask, offsets)
    ny, nx = mask.shape
    for i, (dx, dy) in enumerate(offsets):
        j = offsets.index((-dx, -dy))
        for iy in range(ny):
            for ix in range(nx):
                if free[i, iy, ix]:  # w_ij = w_ji: the reverse motion is free from the end
                    assert free[j, iy + dy, ix + dx]
    changed = mask.copy()
    changed[10:13, 20:24] = ~changed[10:13, 20:24]
    pad = lattice.pad
    partial = motion_masks(changed, offsets, out=free.copy(),
                           region=(10 - pad, 13 + pad, 20 - pad, 24 + pad))
    assert np.array_equal(partial, motion_masks(changed, offsets))


def test_no_diagonal_between_two_obstacles_touching_at_a_corner():
    geometry = GridGeometry(10, 10, 1.0, 0.0, 0.0)
    walls = np.zeros((10, 10), dtype=bool)
    walls[5, 4] = walls[4, 5] = True  # cells (4, 5) and (5, 4) share the corner (5, 5)
    for corner_safe, crossed in ((True, False), (False, True)):
        field = NeuralField(geometry, FieldParams(corner_safe=corner_safe), obstacles=walls)
        neighbours = dict(field.neighbours((3, 4, 4))).values()  # heading 45 deg at (4, 4)
        assert ((3, 5, 5) in neighbours) is crossed


def test_the_field_and_the_ascent_use_the_rule_on_generated_worlds():
    for seed in range(10):
        field, start = random_problem(seed, FieldParams(reverse_penalty=1.0))
        settle(field)
        obstacles = field.obstacles
        # every connection of every free neuron is free of obstacles and symmetric
        for k in range(0, field.n_theta, 5):
            for iy in range(field.geometry.ny):
                for ix in range(field.geometry.nx):
                    if obstacles[iy, ix]:
                        continue
                    for _, b in field.neighbours((k, iy, ix)):
                        assert not _touches(obstacles, (k, iy, ix), b)
                        assert (k, iy, ix) in dict(field.neighbours(b)).values()
        path = field.rollout(start, 2000)
        optimum, _ = shortest_path(field, start)
        if math.isinf(optimum):
            assert field.unreachable_from(start)
            continue
        assert field.at_target(path[-1]), seed
        for a, b in zip(path, path[1:]):
            assert not _touches(obstacles, a, b), (seed, a, b)
        assert _length(field, path) <= 1.05 * optimum + 1e-9, seed


def test_reach_respects_the_rule():
    # a target behind a diagonal of cells touching at corners: reachable only round the end
    geometry = GridGeometry(12, 12, 1.0, 0.0, 0.0)
    walls = np.zeros((12, 12), dtype=bool)
    for i in range(12):
        walls[i, 11 - i] = True  # an anti-diagonal staircase that closes the map
    field = NeuralField(geometry, obstacles=walls)
    field.set_target(10.5, 10.5)
    field.update(60)
    assert field.unreachable_from((0, 1, 1))
    paper = NeuralField(geometry, FieldParams(corner_safe=False), obstacles=walls)
    paper.set_target(10.5, 10.5)
    paper.update(60)
    assert not paper.unreachable_from((0, 1, 1))  # the paper's lattice slips through corners


@pytest.mark.parametrize('path', SCENARIOS, ids=[p.stem for p in SCENARIOS])
def test_the_planner_alone_on_shipped_maps_is_legal_and_near_the_optimum(path):
    field, start = scenario_field(path)
    settle(field)
    rollout = field.rollout(start, 5000)
    assert field.at_target(rollout[-1])
    for a, b in zip(rollout, rollout[1:]):
        assert not _touches(field.obstacles, a, b), (a, b)
    optimum, _ = shortest_path(field, start)  # backward lengths weighed as the field does
    assert _length(field, rollout) <= 1.05 * optimum + 1e-9
