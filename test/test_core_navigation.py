"""Nav2's outcomes and path queries, headless: core/navigation.py and core/path_query.py."""

import math

from generated_worlds import random_world
from lattice_dijkstra import shortest_path_length
from neurodyn_nav.core import navigation, path_query
from neurodyn_nav.core import planner as states
from neurodyn_nav.core.field import FieldParams, GoalError
from neurodyn_nav.core.navigation import NavigationGoal, NavigationParams
from neurodyn_nav.core.path_query import PathQuery
from neurodyn_nav.core.planner import Planner
from neurodyn_nav.core.world import GridGeometry, OccupancyMap
import numpy as np
import pytest


def planner_on(mask, **kwargs):
    ny, nx = mask.shape
    planner = Planner(FieldParams(), **kwargs)
    planner.set_map(OccupancyMap(GridGeometry(nx, ny, 1.0, 0.0, 0.0),
                                 np.where(mask, 100, 0).astype(np.int8)))
    return planner


@pytest.mark.parametrize('seed', range(8))
def test_a_path_query_is_near_the_lattice_optimum_on_generated_worlds(seed):
    mask, rng = random_world(seed, clutter=0.1)
    planner = planner_on(mask)
    free = np.argwhere(~mask)
    query = PathQuery(planner)
    for _ in range(3):
        (sy, sx), (gy, gx) = free[rng.integers(len(free))], free[rng.integers(len(free))]
        start, goal = (sx + 0.5, sy + 0.5, 0.0), (gx + 0.5, gy + 0.5, None)
        found = query.compute(start, goal)
        field = query._field
        neuron = field.neuron_of(*start)
        optimum = shortest_path_length(field, neuron)
        if math.isinf(optimum):
            assert found.error == path_query.NO_VALID_PATH, found.reason
            continue
        assert found.ok, found.reason
        assert found.poses[0][:2] == pytest.approx(start[:2])
        assert found.poses[-1][:2] == pytest.approx(goal[:2])
        for a, b in zip(found.poses, found.poses[1:]):  # lattice steps, never in an obstacle
            assert 0.0 < math.dist(a[:2], b[:2]) <= math.sqrt(2.0) + 1e-9
            assert not mask[int(b[1]), int(b[0])]
        assert found.length <= 1.15 * optimum + 1e-9, (found.length, optimum)
        assert found.updates > 0 and found.seconds > 0.0


def test_a_path_query_leaves_the_driving_planner_as_it_was():
    mask = np.zeros((20, 30), dtype=bool)
    planner = planner_on(mask)
    planner.set_goal(25.5, 10.5)
    planner.set_pose(2.5, 10.5, 0.0)
    planner.cycle(5)
    before = (planner.goal, planner.present, planner.field.iterations,
              planner.field.target_cell)
    found = PathQuery(planner).compute((2.5, 2.5, 0.0), (10.5, 17.5, math.pi / 2))
    assert found.ok and found.poses[-1][2] == pytest.approx(math.pi / 2)
    assert (planner.goal, planner.present, planner.field.iterations,
            planner.field.target_cell) == before


def test_path_query_errors_name_nav2s_codes():
    mask = np.zeros((20, 30), dtype=bool)
    mask[5:15, 10] = mask[5:15, 20] = mask[5, 10:21] = mask[14, 10:21] = True  # a closed ring
    planner = planner_on(mask)
    query = PathQuery(planner)
    start = (2.5, 2.5, 0.0)
    cases = {
        path_query.GOAL_OUTSIDE_MAP: (start, (40.0, 2.0, None)),
        path_query.START_OUTSIDE_MAP: ((-1.0, 2.0, 0.0), (2.5, 4.5, None)),
        path_query.GOAL_OCCUPIED: (start, (10.5, 8.5, None)),
        path_query.START_OCCUPIED: ((20.5, 8.5, 0.0), (2.5, 4.5, None)),
        path_query.NO_VALID_PATH: (start, (15.5, 9.5, None)),
        path_query.UNKNOWN: (start, (float('nan'), 2.0, None)),
    }
    for code, (a, b) in cases.items():
        found = query.compute(a, b)
        expected = path_query.GOAL_OUTSIDE_MAP if code == path_query.UNKNOWN else code
        assert found.error == expected, (code, found.reason)
        assert found.reason and not found.poses
    assert query.compute(start, (28.5, 18.5, None), budget=1e-9).error == path_query.TIMEOUT
    # after a goal no path reaches (its activity in the ring decays, never settles), a query
    # still settles: each runs on a field from rest (found by the navigate command's test)
    assert query.compute(start, (15.5, 9.5, None)).error == path_query.NO_VALID_PATH
    assert query.compute(start, (28.5, 18.5, None), budget=5.0).ok
    assert PathQuery(Planner()).compute(start, start).error == path_query.UNKNOWN


def test_remaining_length_follows_the_driving_landscape():
    planner = planner_on(np.zeros((10, 30), dtype=bool))
    assert path_query.remaining_length(planner) is None
    planner.set_goal(25.5, 5.5)
    planner.set_pose(2.5, 5.5, 0.0)
    for _ in range(200):
        planner.cycle(1)
    assert path_query.remaining_length(planner) == pytest.approx(23.0, abs=0.5)


def test_navigation_outcomes():
    params = NavigationParams(unreachable_timeout=2.0, navigation_timeout=30.0)
    goal = NavigationGoal(params, now=10.0)
    assert goal.outcome(states.PLANNING, '', 11.0) is None
    assert goal.outcome(states.UNREACHABLE, '', 12.0) is None  # waited out ...
    assert goal.outcome(states.PLANNING, '', 13.0) is None     # ... a door open again
    assert goal.outcome(states.UNREACHABLE, '', 14.0) is None
    assert goal.outcome(states.UNREACHABLE, '', 16.0)[0] == path_query.NO_VALID_PATH
    blocked = NavigationGoal(params, now=0.0)
    blocked.outcome(states.UNREACHABLE, states.GOAL_BLOCKED, 0.0)
    assert blocked.outcome(states.UNREACHABLE, states.GOAL_BLOCKED, 2.0)[0] == \
        path_query.GOAL_OCCUPIED
    inside = NavigationGoal(NavigationParams(unreachable_timeout=0.0), now=0.0)
    assert inside.outcome(states.UNREACHABLE, states.ROBOT_IN_OBSTACLE, 0.0)[0] == \
        path_query.START_OCCUPIED
    assert goal.outcome(states.REACHED, '', 17.0)[0] == navigation.SUCCEEDED
    assert goal.outcome(states.COLLIDED, 'hit', 17.0) == (navigation.NO_VALID_CONTROL, 'hit')
    assert goal.outcome(states.CANCELLED, '', 17.0)[0] == navigation.CANCELED
    assert goal.outcome(states.PLANNING, '', 40.0)[0] == path_query.TIMEOUT
    assert NavigationGoal(NavigationParams(), now=0.0).outcome(
        states.WAITING_FOR_POSE, '', 1e6) is None  # no navigation_timeout by default


def test_feedback_period_and_params():
    goal = NavigationGoal(NavigationParams(feedback_period=0.5), now=0.0)
    assert [goal.feedback_due(t) for t in (0.0, 0.2, 0.5, 0.6, 1.1)] == \
        [True, False, True, False, True]
    for bad in ({'feedback_period': -1.0}, {'path_budget': 0.0},
                {'navigation_timeout': math.inf}):
        with pytest.raises(ValueError):
            NavigationParams(**bad).validate()


def test_refused_goals_are_named_by_their_kind():
    planner = planner_on(np.pad(np.zeros((8, 8), dtype=bool), 1, constant_values=True))
    for goal, code in (((20.0, 5.0), path_query.GOAL_OUTSIDE_MAP),
                       ((0.5, 0.5), path_query.GOAL_OCCUPIED)):
        with pytest.raises(GoalError) as error:
            planner.set_goal(*goal)
        assert navigation.goal_error(error.value) == code
    assert navigation.goal_error(GoalError('other')) == path_query.UNKNOWN


def test_a_refused_goal_stops_the_planner_until_the_next():
    planner = planner_on(np.pad(np.zeros((8, 18), dtype=bool), 1, constant_values=True))
    planner.set_goal(15.5, 5.5)
    planner.set_pose(2.5, 5.5, 0.0)
    assert planner.cycle(50).state == states.PLANNING
    planner.refuse_goal('goal refused: goal (0.500, 0.500) is inside an obstacle')
    status = planner.cycle(1)
    assert status.state == states.REFUSED and 'inside an obstacle' in status.reason
    assert status.command is None and planner.goal is None
    assert planner.field.target_cell is None  # the old goal is given up
    planner.set_goal(15.5, 5.5)
    assert planner.cycle(50).state == states.PLANNING


def test_a_refused_goal_says_what_blocks_it():
    """The map's obstacle, the inflation or the planning grid, with the clearances (issue 22)."""
    mask = np.zeros((40, 60), dtype=bool)
    mask[:, 30] = True  # a wall at x = 15.0-15.25 on a 0.25 m map
    ny, nx = mask.shape
    planner = Planner(FieldParams(), robot_radius=1.0, planning_resolution=1.0)
    planner.set_map(OccupancyMap(GridGeometry(nx, ny, 0.25, 0.0, 0.0),
                                 np.where(mask, 100, 0).astype(np.int8)))
    cases = ((7.6, 5.0, "the map's obstacle"),
             (8.125, 5.0, 'the inflation: 0.50 m from the nearest obstacle'),
             (6.125, 5.0, 'the planning grid: its 1 m cell'))
    for x, y, expected in cases:
        with pytest.raises(GoalError) as error:
            planner.set_goal(x, y)
        assert expected in str(error.value) and 'inside an obstacle' in str(error.value), \
            str(error.value)
        assert error.value.kind == GoalError.IN_OBSTACLE
    planner.set_goal(4.5, 5.0)  # a cell whose map cells all have the clearance: taken
