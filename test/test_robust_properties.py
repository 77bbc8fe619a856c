"""
Properties of the core, fuzzed with hypothesis (issue 12, part 2).

Over random maps, starts, goals, parameters and obstacle events:

- every step of the ascent is a legal lattice motion (one of the six of its heading) whose
  straight segment between the cell centres touches no obstacle cell (decision 9, the corner
  rule), checked here independently of :func:`neurodyn_nav.core.lattice.segment_cells`;
- the activity stays finite and within ``|x| <= E / (A - W)``, ``W`` the largest sum of one
  neuron's lateral weights (the paper's bound, section 3.2);
- a goal that the lattice optimum reaches is reached, and one it cannot reach is reported
  unreachable;
- the closed loop (core/runner.py, tracking 'neural') never puts the car inside an obstacle.

The examples are bounded and derandomized (the same examples every run), so that the file runs
in about a minute.
"""

import math

from hypothesis import assume, event, given, HealthCheck, settings, strategies as st
from neurodyn_nav.core.field import FieldParams, NeuralField
from neurodyn_nav.core.lattice_optimum import shortest_path
from neurodyn_nav.core.planner import GOAL_BLOCKED, Planner, PLANNING, STATES, UNREACHABLE
from neurodyn_nav.core.runner import run, RunOptions
from neurodyn_nav.core.scenario import Event, Pose, Scenario, Trigger
from neurodyn_nav.core.world import GridGeometry, inflate, OccupancyMap, save_map
import numpy as np

from generated_worlds import segment_touches_obstacle as _touches  # noqa: I100

# a loaded machine (make test on 2 cores) must not turn slow data generation into a failure
CALM = [HealthCheck.too_slow, HealthCheck.filter_too_much, HealthCheck.data_too_large,
        HealthCheck.function_scoped_fixture]
FAST = settings(max_examples=25, deadline=None, derandomize=True, suppress_health_check=CALM)


@st.composite
def worlds(draw, *, low=6, high=18):
    """Draw ``(obstacles [iy, ix], start (ix, iy, k), goal (ix, iy), n_theta)``."""
    nx = draw(st.integers(low, high))
    ny = draw(st.integers(low, high))
    density = draw(st.sampled_from([0.0, 0.05, 0.15, 0.3]))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    mask = rng.random((ny, nx)) < density
    if draw(st.booleans()):  # a wall with a door, or without one
        x = int(rng.integers(1, nx - 1))
        mask[:, x] = True
        if draw(st.booleans()):
            mask[int(rng.integers(0, ny)), x] = False
    free = np.argwhere(~mask)
    assume(len(free) >= 2)
    i = draw(st.integers(0, len(free) - 1))
    j = draw(st.integers(0, len(free) - 1))
    assume(i != j)
    n_theta = draw(st.sampled_from([8, 16, 24]))
    (sy, sx), (gy, gx) = free[i], free[j]
    k = draw(st.integers(0, n_theta - 1))
    return mask, (int(sx), int(sy), k), (int(gx), int(gy)), n_theta


def _legal(field, a, b):
    """Return True when b is one of the six lattice motions of a's heading from a."""
    k, iy, ix = a
    for dx, dy, dk in field.lattice.offsets[k]:
        if (int(ix + dx), int(iy + dy), int((k + dk) % field.n_theta)) == (b[2], b[1], b[0]):
            return True
    return False


def _field(mask, goal, n_theta, **params):
    ny, nx = mask.shape
    field = NeuralField(GridGeometry(nx, ny, 1.0, 0.0, 0.0),
                        FieldParams(n_theta=n_theta, **params), obstacles=mask)
    field.set_target(goal[0] + 0.5, goal[1] + 0.5)
    return field


def _walk(field, present, steps, *, updates=4, events=(), rng=None):
    """
    Climb the ascent as the headless runner does; check every step; return the neurons visited.

    ``events``: step numbers at which random boxes are added to the obstacles (never over the
    robot's cell or the goal's, as the scenario events of the shipped worlds).
    """
    visited = [present]
    for step in range(steps):
        if field.at_target(present):
            break
        if step in events:
            mask = field.obstacles.copy()
            ny, nx = mask.shape
            x0, y0 = int(rng.integers(0, nx)), int(rng.integers(0, ny))
            mask[y0:y0 + int(rng.integers(1, 4)), x0:x0 + int(rng.integers(1, 4))] = True
            mask[present[1], present[2]] = False
            tx, ty = field.target_cell
            mask[ty, tx] = False
            field.set_obstacles(mask)
        field.update(updates)
        nxt = field.next_location(present)
        if nxt is None:
            continue
        obstacles = field.obstacles
        assert _legal(field, present, nxt), (present, nxt)
        assert not obstacles[nxt[1], nxt[2]], f'step {present} -> {nxt} into an obstacle'
        assert not _touches(obstacles, present, nxt), f'step {present} -> {nxt} cuts a corner'
        present = nxt
        visited.append(present)
    return visited


@FAST
@given(worlds(), st.integers(0, 2**31 - 1), st.booleans())
def test_every_step_is_a_legal_motion_that_touches_no_obstacle_cell(world, seed, changes):
    mask, start, goal, n_theta = world
    field = _field(mask, goal, n_theta)
    rng = np.random.default_rng(seed)
    events = set(rng.integers(0, 30, size=3).tolist()) if changes else set()
    _walk(field, (start[2], start[1], start[0]), 60, events=events, rng=rng)


def _bound(field):
    """Return E / (A - W), W the largest sum of one neuron's positive lateral weights."""
    p = field.params
    w = float(np.max(np.sum(np.where(field.lattice.weights > 0.0, field.lattice.weights, 0.0),
                            axis=1)))
    return p.E / (p.A - w), w


@settings(max_examples=20, deadline=None, derandomize=True, suppress_health_check=CALM)
@given(worlds(high=14), st.floats(3.0, 60.0), st.floats(1.0, 1000.0), st.floats(0.01, 1.0),
       st.sampled_from([1.0, 10.0]), st.booleans())
def test_activity_stays_finite_and_within_its_bound(world, A, E, dt, penalty, log_domain):
    mask, start, goal, n_theta = world
    field = _field(mask, goal, n_theta, A=A, E=E, dt=dt, reverse_penalty=penalty,
                   log_domain=log_domain)
    bound, w = _bound(field)
    assume(A > w + 0.1)
    for _ in range(6):
        field.update(10)
        x = field.activity()
        assert np.all(np.isfinite(x))
        assert np.max(np.abs(x)) <= bound * (1.0 + 1e-9), (np.max(np.abs(x)), bound)
        log_x = field.log_activity()
        assert not np.any(np.isnan(log_x)) and not np.any(log_x == np.inf)
    # obstacles are inhibited: never positive
    if mask.any():
        assert np.all(x[:, mask] <= 0.0)


@settings(max_examples=40, deadline=None, derandomize=True, suppress_health_check=CALM)
@given(worlds(high=14))
def test_a_reachable_goal_is_reached_and_an_unreachable_one_is_reported(world):
    mask, start, goal, n_theta = world
    field = _field(mask, goal, n_theta)
    present = (start[2], start[1], start[0])
    cost, optimum = shortest_path(field, present)
    event('unreachable' if math.isinf(cost) else 'reachable')
    if math.isinf(cost):
        for _ in range(200):
            field.update(4)
            if field.unreachable_from(present):
                break
        assert field.unreachable_from(present), 'an unreachable goal was not reported'
        return
    visited = _walk(field, present, 6 * len(optimum) + 40)
    assert field.at_target(visited[-1]), (
        f'reachable in {len(optimum) - 1} steps, not reached after {len(visited) - 1}')
    assert not field.unreachable_from(present)


@st.composite
def closed_loop_worlds(draw):
    """Draw a small scenario (map, start, goal, a near-trigger event) for the closed loop."""
    nx = draw(st.integers(14, 24))
    ny = draw(st.integers(10, 18))
    rng = np.random.default_rng(draw(st.integers(0, 2**31 - 1)))
    mask = np.zeros((ny, nx), dtype=bool)
    mask[0, :] = mask[-1, :] = mask[:, 0] = mask[:, -1] = True
    mask |= rng.random((ny, nx)) < draw(st.sampled_from([0.0, 0.03, 0.06]))
    free = np.argwhere(~inflate(mask, 1.0))
    assume(len(free) >= 2)
    (sy, sx), (gy, gx) = free[draw(st.integers(0, len(free) - 1))], \
        free[draw(st.integers(0, len(free) - 1))]
    assume(math.hypot(gx - sx, gy - sy) >= 4.0)
    yaw = draw(st.sampled_from([0.0, math.pi / 2, math.pi, -math.pi / 2]))
    # an event fires when the car is within 1 m of a point on its way (0.3 of the way to the
    # goal); its box lies 3.5 m on towards the goal (>= 3 m from the point: never on the car)
    px, py = sx + 0.5 + 0.3 * (gx - sx), sy + 0.5 + 0.3 * (gy - sy)
    length = math.hypot(gx - sx, gy - sy)
    ux, uy = (gx - sx) / length, (gy - sy) / length
    side = draw(st.floats(-1.5, 1.5))
    cx, cy = px + 4.0 * ux - side * uy, py + 4.0 * uy + side * ux
    half = draw(st.floats(0.4, 1.0))
    box = (cx - half, cy - half, cx + half, cy + half)
    far = math.hypot(max(box[0] - px, 0, px - box[2]), max(box[1] - py, 0, py - box[3])) >= 3.0
    events = (Event(when=Trigger(near=(px, py), within=1.0), add_obstacles=(box,)),) \
        if far and draw(st.booleans()) else ()
    return mask, Pose(sx + 0.5, sy + 0.5, yaw), Pose(gx + 0.5, gy + 0.5), events


@settings(max_examples=16, deadline=None, derandomize=True, suppress_health_check=CALM)
@given(closed_loop_worlds())
def test_the_closed_loop_never_puts_the_car_inside_an_obstacle(tmp_path, world):
    mask, start, goal, events = world
    ny, nx = mask.shape
    data = np.where(mask, 100, 0).astype(np.int8)
    map_path = tmp_path / 'world.yaml'
    save_map(map_path, OccupancyMap(GridGeometry(nx, ny, 1.0, 0.0, 0.0), data))
    scenario = Scenario(name='fuzzed', path=tmp_path / 'fuzzed.yaml', map_path=map_path,
                        start=start, goal=goal, headings=24, robot_radius=1.0, max_steps=400,
                        events=events)
    result = run(scenario, options=RunOptions(tracking='neural', max_time=120.0))
    world = result['_sim'].world
    event('reached' if result['reached'] else 'unreachable' if result['unreachable'] else
          'not reached')
    event(f"events fired: {len(result['events'])}")
    assert not result['collided']
    for _, x, y, _ in result['trajectory']:
        assert not world.in_obstacle(x, y), (x, y)


@settings(max_examples=30, deadline=None, derandomize=True, suppress_health_check=CALM)
@given(worlds(high=14), st.lists(st.tuples(st.integers(0, 13), st.integers(0, 13),
                                           st.integers(1, 4), st.integers(1, 4)), max_size=4),
       st.integers(0, 2**31 - 1), st.booleans())
def test_the_planner_api_under_obstacle_layers_that_may_cover_the_goal(world, boxes, seed, cover):
    """Planner.set_obstacles with any layer (the goal covered too): a state, a legal command."""
    mask, start, goal, n_theta = world
    ny, nx = mask.shape
    planner = Planner(FieldParams(n_theta=n_theta), xy_goal_tolerance=0.0)
    data = np.where(mask, 100, 0).astype(np.int8)
    planner.set_map(OccupancyMap(GridGeometry(nx, ny, 1.0, 0.0, 0.0), data))
    planner.set_goal(goal[0] + 0.5, goal[1] + 0.5)
    yaw = 2.0 * math.pi * start[2] / n_theta
    planner.set_pose(start[0] + 0.5, start[1] + 0.5, yaw)
    rng = np.random.default_rng(seed)
    layer = np.zeros((ny, nx), dtype=np.int8)
    for step in range(50):
        if step in (5, 15, 25, 35) and (boxes or cover):
            layer[:] = 0
            if boxes and step in (5, 15):
                x0, y0, w, h = boxes[int(rng.integers(len(boxes)))]
                layer[y0:y0 + h, x0:x0 + w] = 100
            if cover and step == 25:  # a box over the goal: blocked, until step 35 clears it
                layer[max(0, goal[1] - 1):goal[1] + 2, max(0, goal[0] - 1):goal[0] + 2] = 100
            layer[planner.present[1], planner.present[2]] = 0
            planner.set_obstacles(layer, planner.world.geometry)
        status = planner.cycle(4)
        assert status.state in STATES
        obstacles = planner.field.obstacles
        gx, gy = goal
        covered = bool(obstacles[gy, gx])
        assert planner.goal_blocked == covered
        if covered:
            event('the layer covered the goal')
            assert status.state == UNREACHABLE and status.reason == GOAL_BLOCKED
        if status.state != PLANNING:
            continue
        here, there = planner.present, planner.field.neuron_of(*status.command)
        assert _legal(planner.field, here, there)
        assert not _touches(obstacles, here, there)
        planner.set_pose(*status.command)
        if planner.field.obstacles[planner.present[1], planner.present[2]]:
            break  # a layer dropped onto the robot: not the planner's doing
