"""
``neurodyn-nav bag-report``: counts, rates, outcome and plot of a bag, without rclpy.

Also holds :func:`write_bag`, which writes a bag the way Jazzy's ``ros2 bag record`` does (used by
the record and replay tests too); this module itself never imports rclpy.
"""

import os
import pathlib
import subprocess
import sys

from neurodyn_nav.bag import common, report
import numpy as np
import pytest
from ros_util import executable
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import StoragePlugin, Writer
import yaml

START_NS = 1_760_000_000 * 10**9
_INFINITE = QosTime(9223372036, 854775807)


def offered_qos(*, latched: bool = False, reliable: bool = True) -> Qos:
    """Return a publisher's offered QoS as Jazzy records it for a remote publisher."""
    return Qos(QosHistory.UNKNOWN, 0,
               QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
               QosDurability.TRANSIENT_LOCAL if latched else QosDurability.VOLATILE,
               _INFINITE, _INFINITE, QosLiveliness.AUTOMATIC, _INFINITE, False)


def write_bag(path, messages, *, storage: str = 'mcap', latched=('/map', '/obstacles'),
              qos_as_string: bool = False, types=None) -> pathlib.Path:
    """
    Write ``messages`` ``[(topic, msgtype, t_seconds, msg), ...]`` as a rosbag2 bag.

    As Jazzy's ``ros2 bag record`` writes it: metadata version 9, ``ros_distro: jazzy``, each
    topic with its publisher's offered QoS (``latched`` topics transient-local). With
    ``qos_as_string`` the metadata holds the QoS as a YAML string (the pre-version-9 form, still
    read by Jazzy). ``types`` adds ``{topic: (msgtype, msgdef)}`` topics of types that need not
    be installed (their messages are given as raw bytes).
    """
    path = pathlib.Path(path)
    store = common.typestore()
    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        connections = {
            topic: writer.add_connection(topic, msgtype, msgdef=msgdef,
                                         rihs01='RIHS01_' + '0' * 64,
                                         offered_qos_profiles=[offered_qos()])
            for topic, (msgtype, msgdef) in (types or {}).items()}
        for topic, msgtype, _, _ in messages:
            if topic not in connections:
                connections[topic] = writer.add_connection(
                    topic, msgtype, typestore=store,
                    offered_qos_profiles=[offered_qos(latched=topic in latched)])
        for topic, msgtype, t, msg in sorted(messages, key=lambda item: item[2]):
            data = msg if isinstance(msg, bytes) else store.serialize_cdr(msg, msgtype)
            writer.write(connections[topic], START_NS + int(round(t * 1e9)), data)
    metadata_path = path / 'metadata.yaml'
    metadata = yaml.safe_load(metadata_path.read_text())
    info = metadata['rosbag2_bagfile_information']
    info['ros_distro'] = 'jazzy'
    info['custom_data'] = {}
    if qos_as_string:
        for entry in info['topics_with_message_count']:
            profiles = entry['topic_metadata']['offered_qos_profiles']
            entry['topic_metadata']['offered_qos_profiles'] = yaml.safe_dump(profiles)
    metadata_path.write_text(yaml.safe_dump(metadata, sort_keys=False))
    return path


def _header(store, t: float, frame: str = 'map'):
    time = store.types['builtin_interfaces/msg/Time']
    seconds = START_NS // 10**9 + int(t)
    return store.types['std_msgs/msg/Header'](
        stamp=time(sec=seconds, nanosec=int((t % 1.0) * 1e9)), frame_id=frame)


def grid_msg(t: float, cells: np.ndarray, *, resolution: float = 0.1, origin=(0.0, 0.0)):
    """Return a nav_msgs/OccupancyGrid of ``cells`` (rows = y), typestore-built."""
    store = common.typestore()
    types = store.types
    height, width = cells.shape
    pose = types['geometry_msgs/msg/Pose'](
        position=types['geometry_msgs/msg/Point'](x=origin[0], y=origin[1], z=0.0),
        orientation=types['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0))
    info = types['nav_msgs/msg/MapMetaData'](
        map_load_time=_header(store, t).stamp, resolution=resolution, width=width,
        height=height, origin=pose)
    return types['nav_msgs/msg/OccupancyGrid'](
        header=_header(store, t), info=info, data=cells.astype(np.int8).ravel())


def odom_msg(t: float, x: float, y: float):
    """Return a nav_msgs/Odometry at ``(x, y)``."""
    store = common.typestore()
    types = store.types
    point = types['geometry_msgs/msg/Point'](x=x, y=y, z=0.0)
    quaternion = types['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0)
    pose = types['geometry_msgs/msg/PoseWithCovariance'](
        pose=types['geometry_msgs/msg/Pose'](position=point, orientation=quaternion),
        covariance=np.zeros(36))
    vector = types['geometry_msgs/msg/Vector3']
    still = types['geometry_msgs/msg/Twist'](linear=vector(x=0.5, y=0.0, z=0.0),
                                             angular=vector(x=0.0, y=0.0, z=0.0))
    twist = types['geometry_msgs/msg/TwistWithCovariance'](twist=still, covariance=np.zeros(36))
    return types['nav_msgs/msg/Odometry'](header=_header(store, t, 'odom'),
                                          child_frame_id='base_link', pose=pose, twist=twist)


def twist_msg(v: float, omega: float):
    """Return a geometry_msgs/Twist."""
    types = common.typestore().types
    vector = types['geometry_msgs/msg/Vector3']
    return types['geometry_msgs/msg/Twist'](linear=vector(x=v, y=0.0, z=0.0),
                                            angular=vector(x=0.0, y=0.0, z=omega))


def status_msg(t: float, text: str):
    """Return a diagnostic_msgs/DiagnosticArray whose one status says ``text``."""
    store = common.typestore()
    types = store.types
    status = types['diagnostic_msgs/msg/DiagnosticStatus'](
        level=0, name='planner', message=text, hardware_id='', values=[])
    return types['diagnostic_msgs/msg/DiagnosticArray'](header=_header(store, t), status=[status])


def bool_msg(value: bool):
    """Return a std_msgs/Bool."""
    return common.typestore().types['std_msgs/msg/Bool'](data=value)


def run_messages(*, collide_at: float | None = None, duration: float = 5.0, goal=(3.5, 2.5)):
    """Return the messages of a small run: map, changing obstacles, goal, odom, cmd_vel, status."""
    cells = np.zeros((30, 40))
    cells[0, :] = cells[-1, :] = cells[:, 0] = cells[:, -1] = 100
    cells[10:20, 20] = 100
    cells[25:, 30:] = -1
    first, second = np.zeros((30, 40)), np.zeros((30, 40))
    first[5:8, 10:13] = 100
    second[5:8, 14:17] = 100
    goal = common.typestore().types['geometry_msgs/msg/PoseStamped'](
        header=_header(common.typestore(), 0.0),
        pose=odom_msg(0.0, *goal).pose.pose)
    messages = [('/map', 'nav_msgs/msg/OccupancyGrid', 0.0, grid_msg(0.0, cells)),
                ('/obstacles', 'nav_msgs/msg/OccupancyGrid', 0.0, grid_msg(0.0, first)),
                ('/obstacles', 'nav_msgs/msg/OccupancyGrid', 1.0, grid_msg(1.0, first)),
                ('/obstacles', 'nav_msgs/msg/OccupancyGrid', 2.0, grid_msg(2.0, second)),
                ('/goal_pose', 'geometry_msgs/msg/PoseStamped', 0.05, goal)]
    steps = int(duration * 20)
    for i in range(steps + 1):
        t = i / 20
        x, y = 0.5 + 3.0 * t / duration, 0.5 + 2.0 * (t / duration) ** 2
        messages.append(('/odom', 'nav_msgs/msg/Odometry', t + 0.01, odom_msg(t, x, y)))
        messages.append(('/cmd_vel', 'geometry_msgs/msg/Twist', t + 0.02,
                         twist_msg(0.6, 0.3 * np.sin(t))))
        if i % 2 == 0:
            hit = collide_at is not None and t >= collide_at
            messages.append(('/collision', 'std_msgs/msg/Bool', t + 0.03, bool_msg(hit)))
            text = 'reached' if t >= duration - 0.5 and collide_at is None else 'planning'
            messages.append(('/planner_status', 'diagnostic_msgs/msg/DiagnosticArray',
                             t + 0.04, status_msg(t, text)))
    return messages


def test_report_prints_counts_outcome_and_writes_png(tmp_path):
    bag = write_bag(tmp_path / 'run', run_messages())
    png = tmp_path / 'plots' / 'run.png'
    command = executable('neurodyn-nav') + ['bag-report', str(bag), '--plot', str(png)]
    done = subprocess.run(command, capture_output=True, text=True, timeout=60)
    print(done.stdout, done.stderr)
    assert done.returncode == 0
    lines = {line.split()[0]: line.split() for line in done.stdout.splitlines() if line.strip()}
    assert lines['/odom'][1:3] == ['nav_msgs/msg/Odometry', '101']
    assert lines['/obstacles'][2] == '3'
    assert lines['/map'][2] == '1'
    assert abs(float(lines['/odom'][3]) - 20.0) < 0.1
    # the bag tools' one rule (bag/compare.py, the driver's): within 0.75 m of the goal at 4.26 s
    assert 'outcome: reached the goal at 4.26 s, no collision reported' in done.stdout
    data = png.read_bytes()
    assert data[:8] == b'\x89PNG\r\n\x1a\n'
    assert len(data) > 30_000
    import matplotlib.image
    image = matplotlib.image.imread(png)
    assert image.shape[:2] == (600, 1300)
    assert image[..., :3].std() > 0.05  # a drawn figure, not a blank page


def test_report_runs_without_rclpy(tmp_path):
    bag = write_bag(tmp_path / 'run', run_messages(collide_at=3.0), storage='sqlite3',
                    qos_as_string=True)
    png = tmp_path / 'run.png'
    script = ('import sys\n'
              'from neurodyn_nav.bag import report\n'
              f'code = report.main([{str(bag)!r}, "--plot", {str(png)!r}])\n'
              'loaded = sorted(m for m in sys.modules if m.split(".")[0] == "rclpy")\n'
              'print("rclpy modules:", loaded)\n'
              'sys.exit(code if not loaded else 99)\n')
    env = dict(os.environ, MPLBACKEND='Agg')
    done = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True,
                          timeout=60, env=env)
    print(done.stdout, done.stderr)
    assert done.returncode == 0, 'bag-report failed or imported rclpy'
    assert 'rclpy modules: []' in done.stdout
    assert 'outcome: collided at 3.03 s' in done.stdout
    assert png.stat().st_size > 30_000


def test_report_is_tolerant_of_missing_status_topics(tmp_path, capsys):
    messages = [m for m in run_messages() if m[0] not in ('/planner_status', '/collision')]
    bag = write_bag(tmp_path / 'run', messages)
    assert report.main([str(bag), '--plot', str(tmp_path / 'run.png')]) == 0
    out = capsys.readouterr().out
    assert 'outcome: reached the goal at 4.26 s, collision topic not recorded' in out  # odom
    far = [m for m in run_messages(goal=(30.5, 20.5))
           if m[0] not in ('/planner_status', '/collision')]
    assert report.main([str(write_bag(tmp_path / 'far', far))]) == 0
    out = capsys.readouterr().out
    assert 'outcome: unknown (neither planner_status nor collision recorded)' in out
    assert (tmp_path / 'run.png').stat().st_size > 10_000


def test_report_goal_not_reached(tmp_path, capsys):
    messages = [m for m in run_messages(goal=(30.5, 20.5)) if m[0] != '/planner_status']
    messages.append(('/planner_status', 'diagnostic_msgs/msg/DiagnosticArray', 5.5,
                     status_msg(5.5, 'unreachable')))
    bag = write_bag(tmp_path / 'run', messages)
    assert report.main([str(bag)]) == 0
    out = capsys.readouterr().out
    assert "goal not reached (planner's last status: 'unreachable'), no collision" in out


@pytest.mark.parametrize('case', ['missing', 'not a bag', 'empty', 'corrupt'])
def test_report_errors(tmp_path, capsys, case):
    bag = tmp_path / 'bag'
    if case == 'not a bag':
        bag.mkdir()
    elif case == 'empty':
        write_bag(bag, [])
    elif case == 'corrupt':
        write_bag(bag, run_messages(duration=1.0))
        (bag / 'metadata.yaml').write_text('rosbag2_bagfile_information: {version: [}\n')
    assert report.main([str(bag)]) == 1
    err = capsys.readouterr().err
    print(err)
    expected = {'missing': 'does not exist', 'not a bag': 'no metadata.yaml',
                'empty': 'has no messages', 'corrupt': 'cannot read the bag'}[case]
    assert err.startswith('bag-report: error:') and expected in err
