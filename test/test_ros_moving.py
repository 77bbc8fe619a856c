"""
Moving things over ROS: the scenario driver streams the boxes and the goal (core/motion.py).

The whole system on simulated time at 4x (the packaged 1 m/s car; every number in simulated
seconds): two boxes patrol across the route, published on ``obstacles`` at 10 Hz, and are
never driven into; a goal that walks, streamed on ``goal_pose`` at 10 Hz, is caught within 1.5 x
the pursuit bound, the planner taking the stream as one goal (core.motion.GoalStream), and the
robot never stands before the catch. After it, the run ends (the driver's rule); a caught goal
that walks on is followed again at 2 tolerances (test_core_motion.py).
"""

import json
import time

from neurodyn_nav.bag import compare
from neurodyn_nav.core.scenario import load_scenario
from neurodyn_nav.launcher import System
from neurodyn_nav.ros import params as ros_params
import numpy as np
from ros_nav import PARAMS, SCENARIOS


def _run(tmp_path, name: str, *, factor: float = 4.0, timeout: float = 200.0) -> dict:
    """Run scenario ``name`` recorded, on a clock ``factor`` x real time; return its summary."""
    path = SCENARIOS / f'{name}.yaml'
    spec = ros_params.merge(ros_params.scenario_overrides(load_scenario(path)),
                            ros_params.sim_time_overrides(factor),
                            {'scenario_driver': {'timeout': timeout}})
    bag = tmp_path / 'bag'
    began = time.monotonic()
    with System(scenario=path, params_file=PARAMS, overrides=spec, log_dir=tmp_path / 'logs',
                bag=bag) as system:
        code = system.wait(timeout=timeout / factor + 120.0)
    result = dict(system.result or {}, code=code, wall_s=round(time.monotonic() - began, 1))
    print(json.dumps(result))
    return result, compare.read_run(bag)


def test_patrolling_boxes_streamed_at_10_hz_are_never_driven_into(tmp_path):
    """
    Reached, or struck by a box that came onto the car as it stood; never driven into.

    Measured: reached after 55.2 s with no collision; once, on a loaded machine, the car waited
    on a box's line for the activity and the box came on (the limit in docs/dynamic.md).
    """
    result, run = _run(tmp_path, 'moving_box')
    assert result['reached'] != result['collided']
    assert result['code'] == (0 if result['reached'] else 1)
    assert not result['collided'] or result['struck'], 'the car drove into a box'
    assert run.inputs.get('obstacles', 0) > 100  # the layer came at 10 Hz through the run


def test_a_goal_streamed_at_10_hz_is_caught_as_one_goal(tmp_path):
    result, run = _run(tmp_path, 'moving_target')
    assert result['code'] == 0 and result['reached'] and not result['collided']
    scenario = load_scenario(SCENARIOS / 'moving_target.yaml')
    bound = 10.0 / (1.0 - scenario.moving_goal.track.speed)  # [s] pursuit bound, open space
    print(f"caught after {result['time_s']} s (headless 14.05 s), bound {bound:.1f} s")
    assert result['time_s'] <= 1.5 * bound
    assert run.inputs.get('goal_pose', 0) > 50
    # one goal that walks: from the start-up to the catch the robot never stands (bag times
    # are the recorder's, on the wall clock: windows of 0.25 s, a standing one moves < 5 cm)
    odom = np.asarray([(t, x, y) for t, x, y, _ in run.odom])
    caught = run.started + run.reached_at
    edges = np.arange(run.started + 0.5, caught - 0.25, 0.25)
    moved = [np.hypot(*np.subtract(odom[odom[:, 0] <= e + 0.25][-1, 1:],
                                   odom[odom[:, 0] <= e][-1, 1:])) for e in edges]
    print(f'{len(edges)} windows of 0.25 s before the catch, standing in '
          f'{sum(m < 0.05 for m in moved)}')
    assert len(edges) >= 8 and min(moved) >= 0.05
