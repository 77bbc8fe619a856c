"""Forward by default (decision 18): backward motions weigh less, the ascent prefers forward."""

import math
import pathlib
import sys

from neurodyn_nav.core.field import FieldParams, NeuralField
from neurodyn_nav.core.lattice import build_lattice
from neurodyn_nav.core.lattice_optimum import reverse_share, shortest_path
from neurodyn_nav.core.runner import run, RunOptions
from neurodyn_nav.core.scenario import load_scenario
from neurodyn_nav.core.world import GridGeometry
import numpy as np
import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from generated_worlds import random_problem, settle  # noqa: E402, I100

ROOT = pathlib.Path(__file__).resolve().parent.parent


def _length(field, neurons):
    return field.geometry.resolution * sum(math.hypot(b[2] - a[2], b[1] - a[1])
                                           for a, b in zip(neurons, neurons[1:]))


def test_backward_weights_and_preference():
    paper, penalised = build_lattice(24), build_lattice(24, reverse_penalty=2.0)
    np.testing.assert_allclose(penalised.weights[:, :3], paper.weights[:, :3])
    np.testing.assert_allclose(penalised.weights[:, 3:], paper.weights[:, 3:] / 2.0)
    assert np.all(penalised.preference[:, :3] == 1.0)
    assert np.all(penalised.preference[:, 3:] == 0.5)
    # w_ij = w_ji no longer holds: the reverse of a forward motion is a backward one
    for k in range(24):
        for slot, dx, dy, k2, w in penalised.motions(k):
            back = [m for m in penalised.motions(k2) if m[1:4] == (-dx, -dy, k)]
            assert len(back) == 1
            assert back[0][4] == pytest.approx(w / 2.0 if slot < 3 else w * 2.0)
    with pytest.raises(ValueError, match='reverse_penalty'):
        FieldParams(reverse_penalty=0.5).validate()
    assert FieldParams().reverse_penalty == 20.0


def _away_from_the_goal(params, x=50):
    geometry = GridGeometry(120, 40, 1.0, 0.0, 0.0)
    field = NeuralField(geometry, params)
    field.set_target(110.5, 20.5)
    settle(field)
    return field, field.rollout((12, 20, x), 500)  # at (x, 20) heading west, the goal east


def test_a_car_facing_away_turns_round_and_penalty_1_is_the_paper():
    field, path = _away_from_the_goal(FieldParams())
    assert field.at_target(path[-1])
    assert reverse_share(field, path) <= 0.15  # 60 cells: a few back, then turn round
    near = field.rollout((12, 20, 100), 500)
    assert field.at_target(near[-1]) and reverse_share(field, near) == 1.0  # 10 cells: back up
    paper, backing = _away_from_the_goal(FieldParams(reverse_penalty=1.0))
    assert paper.at_target(backing[-1])
    assert reverse_share(paper, backing) > 0.9  # the symmetric field backs the whole way
    # penalty 1 is exactly the paper's field: w = mu/d for all six motions, ascent argmax x_j
    np.testing.assert_array_equal(paper.lattice.weights, 1.0 / paper.lattice.distances)
    assert np.all(np.asarray(paper._log_preference) == 0.0)
    log_x = paper.log_activity()
    assert log_x[backing[1]] == max(log_x[n] for _, n in paper.neighbours(backing[0]))


def test_generated_worlds_forward_where_the_optimum_needs_no_reverse():
    checked = 0
    for seed in range(16):
        field, start = random_problem(seed)
        settle(field)
        optimum, _ = shortest_path(field, start, reverse_factor=1.0)  # plain length
        if math.isinf(optimum):
            continue
        path = field.rollout(start, 2000)
        assert field.at_target(path[-1]), seed
        forward, _ = shortest_path(field, start, forward_only=True)
        if forward <= optimum + 1e-9:  # the optimum needs no reverse
            checked += 1
            assert _length(field, path) <= 1.05 * optimum + 1e-9, seed
            assert reverse_share(field, path) <= 0.05, seed
    assert checked >= 4


def test_the_demo_drives_forward_in_closed_loop():
    scenario = load_scenario(ROOT / 'config' / 'scenarios' / 'house_door_closes.yaml')
    result = run(scenario, options=RunOptions(tracking='neural'))
    assert result['reached'] and not result['collided']
    trajectory = np.asarray(result['trajectory'])
    step = np.diff(trajectory[:, 1:3], axis=0)
    along = step[:, 0] * np.cos(trajectory[:-1, 3]) + step[:, 1] * np.sin(trajectory[:-1, 3])
    distance = np.hypot(step[:, 0], step[:, 1])
    share = distance[along < 0].sum() / distance.sum()
    print(f'house_door_closes: {distance.sum():.1f} m, {100 * share:.1f} % in reverse')
    assert share <= 0.15
