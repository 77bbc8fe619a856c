"""The neural field: eqn (6) dynamics, the log-domain form, eqn (7) ascent, a changing world."""

import math

from neurodyn_nav.core.field import FieldParams, GoalError, NeuralField
from neurodyn_nav.core.world import GridGeometry
import numpy as np
import pytest


def _pair(geometry, obstacles=None, **kwargs):
    return [NeuralField(geometry, FieldParams(log_domain=log, **kwargs), obstacles=obstacles)
            for log in (True, False)]


def test_log_domain_equals_the_plain_form_where_float64_suffices():
    geometry = GridGeometry(30, 20, 1.0, 0.0, 0.0)
    walls = np.zeros((20, 30), dtype=bool)
    walls[5:15, 12] = True
    log, plain = _pair(geometry, walls, dt=0.05)  # a finite step: decay term a = exp(-0.5)
    for field in (log, plain):
        field.set_target(25.0, 10.0, 0.0)
    for step in range(80):
        if step == 40:  # the world changes while running: the target moves, a wall goes
            for field in (log, plain):
                field.set_target(3.0, 3.0)
                field.set_obstacles(np.zeros((20, 30), dtype=bool))
        log.update()
        plain.update()
        a, b = log.activity(), plain.activity()
        assert np.array_equal(a > 0, b > 0) and np.array_equal(a < 0, b < 0)
        both = b != 0
        # 1e-12 nearly everywhere; a neuron near a sign change cancels to 1.3e-12 in ln form
        np.testing.assert_allclose(a[both], b[both], rtol=1e-9)


def test_steady_state_satisfies_eqn_6():
    geometry = GridGeometry(12, 9, 1.0, 0.0, 0.0)
    walls = np.zeros((9, 12), dtype=bool)
    walls[2:7, 5] = True
    field = NeuralField(geometry, FieldParams(log_domain=False), obstacles=walls)
    field.set_target(10.0, 4.0, 0.0)
    field.update(300)
    x = field.activity()
    residual = np.zeros_like(x)
    p = field.params
    for k in range(field.n_theta):
        for iy in range(9):
            for ix in range(12):
                total = -p.A * x[k, iy, ix]
                # an obstacle neuron has no connection (corner rule): every segment touches it
                connected = [] if walls[iy, ix] else field.neighbours((k, iy, ix))
                for slot, (k2, jy, jx) in connected:
                    dk = (k2 - k + 12) % 24 - 12
                    w = 1.0 / math.sqrt((jx - ix) ** 2 + (jy - iy) ** 2 + dk ** 2)
                    if slot >= 3:  # backward motions: w / reverse_penalty (decision 18)
                        w /= p.reverse_penalty
                    total += w * max(x[k2, jy, jx], 0.0)
                if field.at_target((k, iy, ix)):
                    total += p.E
                if walls[iy, ix]:
                    total -= p.E
                residual[k, iy, ix] = total
    assert np.abs(residual).max() < 1e-9 * p.E
    # positive activity propagates, negative stays local: obstacle neurons are negative
    assert np.all(x[:, walls] < 0) and np.all(x[:, ~walls] >= 0)
    assert x.max() == x[0, 4, 10]  # the target neuron is the maximum


def test_log_domain_gives_the_right_direction_where_float64_underflows():
    # a 1-cell wide corridor of 700 cells: ~700 hops, far beyond float64 (~300 hops)
    geometry = GridGeometry(702, 3, 1.0, 0.0, 0.0)
    walls = np.ones((3, 702), dtype=bool)
    walls[1, 1:701] = False
    log, plain = _pair(geometry, walls)
    for field in (log, plain):
        field.set_target(700.5, 1.5, 0.0)
        field.update(720)
    far = (0, 1, 2)  # heading east, near the west end
    assert plain.next_location(far) is None  # the plain form has underflowed to zero
    assert log.next_location(far) == (0, 1, 3)  # one cell east, towards the target
    assert log.log_activity()[0, 1, 2] < -745  # ln(x) below ln(smallest float64 subnormal)


def test_region_skipping_is_exact_when_disabled_and_close_when_enabled():
    geometry = GridGeometry(40, 30, 1.0, 0.0, 0.0)
    walls = np.zeros((30, 40), dtype=bool)
    walls[10:20, 15:17] = True
    exact = NeuralField(geometry, FieldParams(skip_tol=0.0), obstacles=walls)
    skipping = NeuralField(geometry, FieldParams(), obstacles=walls)
    for field in (exact, skipping):
        field.set_target(35.0, 15.0)
        field.update(150)
    a, b = exact.log_activity(), skipping.log_activity()
    assert np.array_equal(np.isfinite(a), np.isfinite(b))
    assert np.abs(a[np.isfinite(a)] - b[np.isfinite(b)]).max() < 1e-9
    assert exact.settled and skipping.settled


def test_ascent_never_enters_obstacles_and_stops_at_the_target():
    geometry = GridGeometry(20, 20, 1.0, 0.0, 0.0)
    walls = np.zeros((20, 20), dtype=bool)
    walls[5:15, 10] = True
    field = NeuralField(geometry, obstacles=walls)
    field.set_target(15.0, 10.0, 0.0)
    field.update(200)
    path = field.rollout(field.neuron_of(4.0, 10.0, 0.0), 200)
    assert field.at_target(path[-1])
    for a, b in zip(path, path[1:]):
        assert b in dict(field.neighbours(a)).values()
        assert not walls[b[1], b[2]]
    assert field.next_location(path[-1]) is not None  # eqn (7) still answers at the target


def test_landscape_follows_a_moving_target_without_reset():
    geometry = GridGeometry(30, 30, 1.0, 0.0, 0.0)
    field = NeuralField(geometry)
    field.set_target(25.0, 25.0)
    field.update(100)
    start = field.neuron_of(15.0, 15.0, 0.0)
    assert field.at_target(field.rollout(start, 100)[-1])
    field.set_target(3.0, 3.0)  # no reset: the old activity drains as the new spreads
    field.update(60)
    end = field.rollout(start, 100)[-1]
    assert field.at_target(end) and field.target_cell == (3, 3)


@pytest.mark.parametrize('x, y, message', [
    (100.0, 5.0, 'off the map'), (5.5, 5.5, 'inside an obstacle'), (float('nan'), 1.0, 'finite'),
])
def test_bad_goals_are_refused_and_the_old_goal_kept(x, y, message):
    geometry = GridGeometry(10, 10, 1.0, 0.0, 0.0)
    walls = np.zeros((10, 10), dtype=bool)
    walls[5, 5] = True
    field = NeuralField(geometry, obstacles=walls)
    field.set_target(1.0, 1.0)
    with pytest.raises(GoalError, match=message):
        field.set_target(x, y)
    assert field.target_cell == (1, 1)
    covering = walls.copy()
    covering[1, 1] = True
    with pytest.raises(GoalError, match='cover the target'):
        field.set_obstacles(covering)


def test_parameters_are_validated():
    with pytest.raises(ValueError, match='A='):
        FieldParams(A=-1.0).validate()
    with pytest.raises(ValueError, match='unknown planner parameter'):
        FieldParams.from_dict({'B': 1.0})
    with pytest.raises(ValueError, match='log_domain'):
        FieldParams(log_domain='yes').validate()


def test_a_new_unreachable_goal_is_found_although_old_activity_lingers():
    geometry = GridGeometry(30, 20, 1.0, 0.0, 0.0)
    walls = np.zeros((20, 30), dtype=bool)
    walls[5:15, 20] = walls[5:15, 28] = True
    walls[5, 20:29] = walls[14, 20:29] = True  # a closed box around (24, 10)
    field = NeuralField(geometry, obstacles=walls)
    robot = field.neuron_of(3.0, 3.0, 0.0)
    field.set_target(10.0, 15.0)  # reachable
    field.update(100)
    assert field.in_reach(robot) and not field.unreachable_from(robot)
    field.set_target(24.0, 10.0)  # inside the box: unreachable
    field.update(60)
    # the old landscape fades but stays positive in the log domain ...
    assert field.next_location(robot) is not None and not field.settled
    # ... yet the reach of the present target has stopped growing without the robot in it
    assert field.unreachable_from(robot)
    field.set_obstacles(np.zeros((20, 30), dtype=bool))  # the box opens: reachable again
    assert not field.unreachable_from(robot)
    field.update(60)
    assert field.in_reach(robot) and not field.unreachable_from(robot)
