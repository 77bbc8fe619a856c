"""
Managed nodes and the lifecycle manager, as real processes.

Bring-up in order, a node killed and restarted, pause and resume; and ``autostart`` for a node
started alone.
"""

import signal

from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.msg import State
from lifecycle_msgs.srv import GetState
from neurodyn_nav.ros.convert import RELIABLE
import pytest
import rclpy
from ros_nav import spin_until, start_node, stop_all
from ros_util import start, stop
from std_srvs.srv import Trigger

NAMES = {'simulator': 'robot_simulator', 'controller': 'tracking_controller',
         'planner': 'neural_field_planner'}


class Watcher:
    """The test's node: the nodes' lifecycle states and the manager's diagnostics."""

    def __init__(self) -> None:
        """Create the node, its clients and its /diagnostics subscription."""
        self.node = rclpy.create_node('manager_watcher')
        self.get = {name: self.node.create_client(GetState, f'{name}/get_state')
                    for name in NAMES.values()}
        self.diagnostics = {}  # status name -> (level, message)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics,
                                      RELIABLE)

    def _on_diagnostics(self, msg) -> None:
        for status in msg.status:
            level = status.level  # a byte
            self.diagnostics[status.name] = (ord(level) if isinstance(level, bytes) else level,
                                             status.message)

    def state(self, name: str):
        """Return the lifecycle state id of node ``name``, or None if it does not answer."""
        client = self.get[name]
        if not client.wait_for_service(timeout_sec=2.0):
            return None
        future = client.call_async(GetState.Request())
        rclpy.spin_until_future_complete(self.node, future, timeout_sec=3.0)
        result = future.result()
        return None if result is None else result.current_state.id

    def all_in(self, state: int) -> bool:
        """Return whether every node is in ``state``."""
        return all(self.state(name) == state for name in NAMES.values())

    def trigger(self, service: str) -> bool:
        """Call the manager's std_srvs/Trigger ``service``; return its success."""
        client = self.node.create_client(Trigger, f'lifecycle_manager/{service}')
        assert client.wait_for_service(timeout_sec=10.0)
        future = client.call_async(Trigger.Request())
        rclpy.spin_until_future_complete(self.node, future, timeout_sec=5.0)
        return future.result().success

    def report(self, name: str):
        """Return the manager's (level, message) of node ``name``, or None."""
        return self.diagnostics.get(f'/lifecycle_manager: {name}')


@pytest.fixture
def watcher():
    """Yield a watcher in an initialised rclpy."""
    rclpy.init()
    w = Watcher()
    try:
        yield w
    finally:
        w.node.destroy_node()
        rclpy.try_shutdown()


def _managed(name: str):
    return start_node(name, {NAMES[name]: {'autostart': False}})


def test_the_manager_brings_the_nodes_up_in_order_and_brings_a_killed_one_back(watcher):
    """Unconfigured until the manager starts; then active; a killed node is reported, and back."""
    processes = {name: _managed(name) for name in NAMES}
    manager = None
    try:
        assert spin_until(watcher.node, lambda: watcher.all_in(
            State.PRIMARY_STATE_UNCONFIGURED), 30.0)
        manager = start('manager', '--ros-args', '-p', 'heartbeat_period:=0.2',
                        '-p', 'bond_timeout:=1.0')
        assert spin_until(watcher.node, lambda: watcher.all_in(State.PRIMARY_STATE_ACTIVE),
                          60.0)
        assert spin_until(watcher.node, lambda: watcher.report('tracking_controller') ==
                          (0, 'active'), 10.0)
        # a node dies: reported as down (ERROR), the others stay up
        processes['controller'].send_signal(signal.SIGKILL)
        processes['controller'].wait()
        assert spin_until(watcher.node, lambda: (watcher.report('tracking_controller') or
                                                 (0,))[0] == 2, 15.0)
        assert watcher.state('neural_field_planner') == State.PRIMARY_STATE_ACTIVE
        # restarted, it is brought up again
        processes['controller'] = _managed('controller')
        assert spin_until(watcher.node, lambda: watcher.state('tracking_controller') ==
                          State.PRIMARY_STATE_ACTIVE, 60.0)
        assert spin_until(watcher.node, lambda: watcher.report('tracking_controller') ==
                          (0, 'active'), 10.0)
        # pause deactivates all, resume activates them again
        assert watcher.trigger('pause')
        assert spin_until(watcher.node, lambda: watcher.all_in(State.PRIMARY_STATE_INACTIVE),
                          30.0)
        assert watcher.trigger('resume')
        assert spin_until(watcher.node, lambda: watcher.all_in(State.PRIMARY_STATE_ACTIVE),
                          30.0)
    finally:
        if manager is not None:
            code, output = stop(manager)
            print(output)
        outputs = stop_all(processes)
    assert 'tracking_controller is down' in output
    assert outputs['planner'][0] == 0


def test_a_node_started_alone_is_active_at_once(watcher):
    """``ros2 run`` of one node: autostart configures and activates it."""
    process = start_node('planner', {})
    try:
        assert spin_until(watcher.node, lambda: watcher.state('neural_field_planner') ==
                          State.PRIMARY_STATE_ACTIVE, 30.0)
    finally:
        code, _ = stop(process)
    assert code == 0
