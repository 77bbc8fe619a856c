"""
The whole system on simulated time: the simulator publishes /clock, every node takes it.

Every number here is in simulated seconds, so the checks hold however loaded the machine is:
the run's time (the scenario driver's, on the clock) is the one the car's speed gives, not the
wall time it took; and the house at 4x real time drives the path it drives at 1x.
"""

import json
import time

from neurodyn_nav.bag import compare
from neurodyn_nav.core.scenario import load_scenario
from neurodyn_nav.launcher import System
from neurodyn_nav.ros import params as ros_params
import numpy as np
import pytest
from ros_nav import PARAMS, SCENARIOS

#: [m] largest distance between the house's trajectories at 1x and at 4x real time (measured
#: 0.17 m: the same lattice path, the car's tracking differing by the timing of the cycles)
SAME_PATH = 0.5


def _run(tmp_path, name: str, factor: float, *, bag=None) -> dict:
    """Run scenario ``name`` (the packaged 1 m/s car) on a clock ``factor`` x real time."""
    path = SCENARIOS / f'{name}.yaml'
    spec = ros_params.merge(ros_params.scenario_overrides(load_scenario(path)),
                            ros_params.sim_time_overrides(factor),
                            {'scenario_driver': {'timeout': 300.0}})
    began = time.monotonic()
    with System(scenario=path, params_file=PARAMS, overrides=spec, log_dir=tmp_path / 'logs',
                bag=bag) as system:
        code = system.wait(timeout=300.0 / factor + 120.0)
    result = dict(system.result or {}, code=code, wall_s=time.monotonic() - began)
    print(json.dumps(result))
    return result


def test_a_run_on_simulated_time_counts_simulated_seconds(tmp_path):
    """Study 4.1 at 4x: reached; its time is at least its length at 1 m/s, on the clock."""
    result = _run(tmp_path, 'study41_free', 4.0)
    assert result['code'] == 0 and result['reached'] and not result['collided']
    # the car drives at most v_max = 1 m/s of simulated time: a run timed on the wall clock at
    # 4x would have taken a quarter of its length in seconds
    assert result['time_s'] >= result['path_length'] / 1.0 > 30.0


@pytest.mark.long
def test_the_house_at_4x_real_time_drives_the_path_of_1x(tmp_path):
    """The house (Door L open) recorded at 1x and at 4x: the same path within SAME_PATH."""
    runs = {}
    for factor in (1.0, 4.0):
        bag = tmp_path / f'house_{factor:g}x'
        result = _run(tmp_path / f'{factor:g}', 'house_door_open', factor, bag=bag)
        assert result['code'] == 0 and result['reached'] and not result['collided']
        runs[factor] = compare.read_run(bag)
    a, b = (np.asarray([o[1:3] for o in runs[f].odom]) for f in (1.0, 4.0))
    assert compare.trajectory_distance(a, b) <= SAME_PATH
