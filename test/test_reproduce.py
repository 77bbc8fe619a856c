"""
``neurodyn-nav reproduce``: a run that the demo launcher records is run again from its bag.

The launcher records study 4.1 (open map, no obstacles) at 4 times the paper's speed; the bag
holds every input of the run (map, obstacle layer, goals, the driver's one initial pose) and the
run's parameters. ``reproduce`` replays only the inputs into fresh nodes and records the new run:
both runs reach the goal without a collision, and their trajectories lie within
``DISTANCE_BOUND`` of each other (docs/bags.md). The comparison's reading of a bag is checked on
a written bag too.
"""

import json
import math
import subprocess

from neurodyn_nav.bag import common, compare
import numpy as np
import pytest
from ros_nav import SCENARIOS
from ros_util import executable
from test_bag_report import grid_msg, odom_msg, status_msg, write_bag

# Real processes in real time on a 2-core machine: a run that misses a deadline once is run again
# once (pytest-rerunfailures); a second miss fails.
pytestmark = pytest.mark.flaky(reruns=1, reruns_delay=2)

#: [m] largest distance between the recorded and the reproduced trajectories of study 4.1 at
#: speed 4 (measured 0.1 to 0.2 m: docs/bags.md). The timing of the processes is not replayed:
#: where the robot is, between two planner cycles, when the activity reaches it differs a little.
DISTANCE_BOUND = 0.5
SPEED = 4.0


def _json_line(output: str) -> dict:
    return json.loads([line for line in output.splitlines() if line.startswith('{')][-1])


@pytest.fixture(scope='module')
def demo_bag(tmp_path_factory):
    """Record study 4.1 with the demo launcher; return the bag."""
    out = tmp_path_factory.mktemp('demo')
    done = subprocess.run(
        executable('neurodyn-nav') + ['demo', '--out', str(out), '--speed', str(SPEED),
                                      '--scenario', str(SCENARIOS / 'study41_free.yaml')],
        capture_output=True, text=True, timeout=180)
    print(done.stdout[-3000:], done.stderr[-3000:])
    assert done.returncode == 0, 'the demo run did not reach its goal'
    bags = [path for path in out.iterdir() if (path / 'metadata.yaml').is_file()]
    assert len(bags) == 1, list(out.iterdir())
    return bags[0]


def test_the_demo_bag_holds_every_input(demo_bag):
    run = compare.read_run(demo_bag)
    assert run.inputs.get('map') == 1 and run.inputs.get('obstacles', 0) >= 1
    assert run.inputs.get('initialpose', 0) >= 1, 'the one-shot initial pose is not in the bag'
    assert run.inputs.get('goal_pose', 0) >= 1
    assert run.parameters['robot_simulator']['v_max'] == pytest.approx(SPEED)
    x, y, yaw = run.initial_poses[0][1:]
    assert (x, y, yaw) == pytest.approx((5.0, 5.0, 0.0), abs=1e-6)
    # the recorder's known types and QoS (subscribed before any publisher) are the nodes' own
    reader = common.open_bag(demo_bag)
    try:
        recorded = {c.topic: c for c in reader.connections}
    finally:
        reader.close()
    assert sorted(recorded) == sorted('/' + name for name in common.KNOWN_TOPICS)
    for name, (msgtype, qos) in common.KNOWN_TOPICS.items():
        connection = recorded['/' + name]
        offers = connection.ext.offered_qos_profiles
        assert connection.msgtype == msgtype, name
        assert offers and all((offer.reliability, offer.durability)
                              == (qos.reliability, qos.durability) for offer in offers), name


@pytest.mark.long  # make faults: make test reproduces the house (test_ros_closed_loop.py)
def test_reproduce_the_demo_run(demo_bag, tmp_path):
    out = tmp_path / 'reproduced'
    done = subprocess.run(executable('neurodyn-nav') + ['reproduce', str(demo_bag), '--out',
                                                        str(out), '--json'],
                          capture_output=True, text=True, timeout=180)
    print(done.stdout[-4000:], done.stderr[-3000:])
    assert done.returncode == 0
    result = _json_line(done.stdout)
    for name in ('recorded', 'reproduced'):
        assert result[name]['reached'] and not result[name]['collided'], result[name]
        assert result[name]['goal_distance'] <= 1.0
    assert result['trajectory_distance'] <= DISTANCE_BOUND
    assert abs(result['path_length_difference']) <= 2.0 * DISTANCE_BOUND
    assert result['reproduced']['inputs'] == result['recorded']['inputs']
    for line in ('reached', 'collisions', 'final pose', 'path length [m]',
                 'largest distance between the trajectories'):
        assert line in done.stdout
    assert (out / 'comparison.png').is_file() and (out / 'bag' / 'metadata.yaml').is_file()


def test_reproduce_refuses_a_bag_without_an_initial_pose(tmp_path):
    bag = write_bag(tmp_path / 'no_start', [
        ('/odom', 'nav_msgs/msg/Odometry', 0.1 * i, odom_msg(0.1 * i, float(i), 0.0))
        for i in range(3)])
    done = subprocess.run(executable('neurodyn-nav') + ['reproduce', str(bag)],
                          capture_output=True, text=True, timeout=60)
    print(done.stdout, done.stderr)
    assert done.returncode == 2
    assert 'no map and no goal_pose and no initialpose message' in done.stderr
    assert 'docs/bags.md' in done.stderr and 'Traceback' not in done.stderr


def test_trajectory_distance():
    line = np.array([[0.0, 0.0], [10.0, 0.0]])
    shifted = line + [0.0, 0.3]
    longer = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 4.0]])
    assert compare.trajectory_distance(line, shifted) == pytest.approx(0.3)
    assert compare.trajectory_distance(line, longer) == pytest.approx(4.0)  # both ways
    assert compare.path_deviation(line, longer) == pytest.approx(0.0)
    assert compare.trajectory_distance(line, line[:0]) == math.inf


def _status(t, message, goal):
    """Return a planner status ``message`` about ``goal`` ('x y yaw')."""
    msg = status_msg(t, message)
    msg.status[0].values = [common.typestore().types['diagnostic_msgs/msg/KeyValue'](
        key='goal', value=goal)]
    return msg


def _goal(t, x, y):
    """Return a goal_pose at (x, y) without a heading (a zero quaternion)."""
    types = common.typestore().types
    pose = types['geometry_msgs/msg/Pose'](
        position=types['geometry_msgs/msg/Point'](x=x, y=y, z=0.0),
        orientation=types['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=0.0))
    return types['geometry_msgs/msg/PoseStamped'](header=odom_msg(t, x, y).header, pose=pose)


def test_read_run_judges_the_last_goal(tmp_path):
    """A planner 'reached' for the first goal does not count; the run counts from the goal."""
    messages = [('/odom', 'nav_msgs/msg/Odometry', 0.1 * i, odom_msg(0.1 * i, float(i), 0.0))
                for i in range(30)]  # x = 10 t [m]
    messages += [
        ('/goal_pose', 'geometry_msgs/msg/PoseStamped', 0.5, _goal(0.5, 10.0, 0.0)),
        ('/planner_status', 'diagnostic_msgs/msg/DiagnosticArray', 1.2,
         _status(1.2, 'reached', '10.000 0.000 any')),
        ('/goal_pose', 'geometry_msgs/msg/PoseStamped', 1.5, _goal(1.5, 25.0, 0.0)),
        ('/planner_status', 'diagnostic_msgs/msg/DiagnosticArray', 2.2,
         _status(2.2, 'reached', '25.000 0.000 any')),
    ]
    run = compare.read_run(write_bag(tmp_path / 'two_goals', messages))
    assert run.goal == (25.0, 0.0, None)
    assert run.inputs == {'goal_pose': 2}
    # the planner reports the last goal reached at 2.2 s, before the robot is within 1 m of it
    # (x = 24 m at 2.4 s): 1.7 s after the run began with the first goal
    assert run.reached_at == pytest.approx(1.7)
    assert not run.collided
    assert run.path_length == pytest.approx(24.0)  # from x = 5 m (0.5 s) to x = 29 m
    assert run.trajectory()[0] == pytest.approx([5.0, 0.0])


def test_the_reverse_share_counts_steps_against_the_heading(tmp_path):
    """10 m forward, then 5 m back with the same heading: a third of the distance in reverse."""
    xs = [float(i) for i in range(11)] + [10.0 - j for j in range(1, 6)]
    messages = [('/odom', 'nav_msgs/msg/Odometry', 0.1 * i, odom_msg(0.1 * i, x, 0.0))
                for i, x in enumerate(xs)]
    run = compare.read_run(write_bag(tmp_path / 'back', messages))
    assert run.path_length == pytest.approx(15.0)
    assert run.reverse_share == pytest.approx(5.0 / 15.0)
    assert run.summary()['reverse_share'] == pytest.approx(0.3333)


def test_driver_arguments():
    from neurodyn_nav.ros.scenario_node import _parse_main
    assert _parse_main(['run.yaml']) == ('run.yaml', [])
    assert _parse_main(['run.yaml', '--wait-for', 'recorder']) == ('run.yaml', ['recorder'])
    assert _parse_main(['--wait-for', 'a', 'b']) == (None, ['a', 'b'])
    for bad in (['a.yaml', 'b.yaml'], ['-h'], ['run.yaml', '--wait-for'], ['--speed', '2']):
        assert _parse_main(bad) is None, bad


def test_inputs_after_the_start_go_by_distance(tmp_path):
    """The driver's events are sent at the distance travelled; the start's inputs by time."""
    from neurodyn_nav.cli.reproduce import _later_inputs
    cells = np.zeros((10, 12))
    messages = [('/odom', 'nav_msgs/msg/Odometry', 0.1 * i, odom_msg(0.1 * i, float(i), 0.0))
                for i in range(30)]  # x = 10 t [m]
    messages += [
        ('/obstacles', 'nav_msgs/msg/OccupancyGrid', 0.2, grid_msg(0.2, cells)),
        ('/goal_pose', 'geometry_msgs/msg/PoseStamped', 0.5, _goal(0.5, 25.0, 0.0)),
        ('/obstacles', 'nav_msgs/msg/OccupancyGrid', 1.55, grid_msg(1.55, cells + 100)),
    ]
    run = compare.read_run(write_bag(tmp_path / 'event', messages))
    later = _later_inputs(run)
    assert [(topic, t) for _, t, topic, *_ in later] == [('/obstacles', pytest.approx(1.55))]
    assert later[0][0] == pytest.approx(10.0)  # x = 5 m at the goal, 15 m at the last odometry
    assert later[0][4][0].durability.name == 'TRANSIENT_LOCAL'  # replayed latched, as recorded


def test_the_driver_tolerances_are_the_planners_and_old_names_are_refused(tmp_path):
    """Nav2's names, the planner's rule and value (issue 13); a bag of the old names says so."""
    run = compare.Run(bag=tmp_path, goals=[(0.0, 5.0, 0.0, 0.0)])
    assert run.tolerances() == (0.75, pytest.approx(math.pi / 4))
    assert run.at_goal((4.3, 0.0, 0.7)) and not run.at_goal((4.2, 0.0, 0.0))
    assert not run.at_goal((4.5, 0.0, 0.8))  # near enough, 46 degrees off
    run.parameters = {'scenario_driver': {'xy_goal_tolerance': 1.0}}
    assert run.at_goal((4.1, 0.0, 0.0))
    run.parameters = {'scenario_driver': {'goal_tolerance': 1.0}}
    with pytest.raises(common.BagError, match="'goal_tolerance', renamed 'xy_goal_tolerance'"):
        run.at_goal((4.1, 0.0, 0.0))
