"""
``manager``: the lifecycle manager (``lifecycle_manager``), after Nav2's nav2_lifecycle_manager.

Brings the managed nodes ``node_names`` up in that order (configure each, then activate each)
when ``autostart`` is true or ``~/startup`` is called, and watches them with a heartbeat: every
``heartbeat_period`` seconds it asks each node for its state (``get_state``); a node that has not
answered within ``bond_timeout``, or is no longer active, is reported as down on
``/diagnostics`` (ERROR, with the reason) and, once it answers again (restarted), brought up
again. The robot is safe meanwhile: the nodes still up stop it on their stale inputs (a missing
plan or cmd_vel). Services (std_srvs/Trigger, as Nav2's manage_nodes commands): ``~/startup``,
``~/pause`` (deactivate all, in reverse order), ``~/resume``, ``~/shutdown`` (deactivate and
clean up all) and ``~/is_active``. The heartbeat runs on the steady clock: a process that dies
stops the simulated clock too, and must still be seen to be down.
"""

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
from neurodyn_nav.ros.clock import steady_clock
from neurodyn_nav.ros.convert import RELIABLE
from neurodyn_nav.ros.params import BIG, ParameterSet
from neurodyn_nav.ros.spin import spin_node
from rclpy.node import Node
from std_srvs.srv import Trigger

#: the nodes of this package that the launcher brings up, in order
DEFAULT_NODES = ('robot_simulator', 'tracking_controller', 'neural_field_planner')

_AFTER = {Transition.TRANSITION_CONFIGURE: State.PRIMARY_STATE_INACTIVE,
          Transition.TRANSITION_ACTIVATE: State.PRIMARY_STATE_ACTIVE,
          Transition.TRANSITION_DEACTIVATE: State.PRIMARY_STATE_INACTIVE,
          Transition.TRANSITION_CLEANUP: State.PRIMARY_STATE_UNCONFIGURED}
_NAMES = {Transition.TRANSITION_CONFIGURE: 'configure',
          Transition.TRANSITION_ACTIVATE: 'activate',
          Transition.TRANSITION_DEACTIVATE: 'deactivate',
          Transition.TRANSITION_CLEANUP: 'cleanup'}
_LABELS = {State.PRIMARY_STATE_UNKNOWN: 'unknown', State.PRIMARY_STATE_UNCONFIGURED:
           'unconfigured', State.PRIMARY_STATE_INACTIVE: 'inactive',
           State.PRIMARY_STATE_ACTIVE: 'active', State.PRIMARY_STATE_FINALIZED: 'finalized'}


class Managed:
    """What the manager knows of one node: its clients, its state and the calls under way."""

    def __init__(self, node: Node, name: str) -> None:
        """Create the service clients of node ``name`` (relative to the manager's namespace)."""
        self.name = name
        self.change = node.create_client(ChangeState, f'{name}/change_state')
        self.get = node.create_client(GetState, f'{name}/get_state')
        self.state = State.PRIMARY_STATE_UNKNOWN
        self.seen = False  # it has answered once
        self.query = None  # the get_state call under way
        self.waited = 0  # heartbeats the query has been under way
        self.transition = None  # the change_state call under way
        self.waited_transition = 0  # heartbeats it has been under way
        self.down = ''  # why the node counts as down ('' while it is up)
        self.failed = ''  # why a transition failed ('' if none did)

    @property
    def label(self) -> str:
        """Return the node's lifecycle state as a word."""
        return _LABELS.get(self.state, str(self.state))

    @property
    def usable(self) -> bool:
        """Return whether the node answers and no transition of it failed."""
        return self.seen and not self.down and not self.failed


class LifecycleManager(Node):
    """Bring the managed nodes up in order, watch them, report on /diagnostics."""

    def __init__(self, **kwargs) -> None:
        """Declare the parameters, make the clients and services, start the heartbeat."""
        super().__init__('lifecycle_manager', **kwargs)
        params = ParameterSet(self)
        names = params.declare('node_names', list(DEFAULT_NODES),
                               'the managed nodes, in the order they are brought up')
        self._autostart = params.declare('autostart', True,
                                         'bring the nodes up at start (Nav2: autostart)')
        period = params.declare('heartbeat_period', 0.25, 'how often each node is asked for '
                                'its state [s] (Nav2: bond_heartbeat_period)', low=0.01,
                                high=BIG)
        timeout = params.declare('bond_timeout', 2.0, 'a node that has not answered within '
                                 'this is down [s] (Nav2: bond_timeout)', low=0.01, high=BIG)
        self._misses = max(1, int(round(timeout / period)))
        self._nodes = [Managed(self, name) for name in names]
        self._want = 'up' if self._autostart else 'unconfigured'
        self._announced = False
        self._diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', RELIABLE)
        for name, handler in (('startup', self._startup), ('pause', self._pause),
                              ('resume', self._startup), ('shutdown', self._shutdown),
                              ('is_active', self._is_active)):
            self.create_service(Trigger, f'~/{name}', handler)
        self.create_timer(period, self._heartbeat, clock=steady_clock())
        self.get_logger().info(f'managing {", ".join(names)}; autostart '
                               f'{"on" if self._autostart else "off"}')

    # ------------------------------------------------------------------- services
    def _startup(self, request, response):
        for managed in self._nodes:
            managed.failed = ''
        return self._wish('up', response, 'bringing the nodes up')

    def _pause(self, request, response):
        return self._wish('inactive', response, 'deactivating the nodes')

    def _shutdown(self, request, response):
        return self._wish('unconfigured', response, 'deactivating and cleaning up the nodes')

    def _wish(self, want: str, response, text: str):
        self._want, self._announced = want, False
        response.success, response.message = True, text
        return response

    def _is_active(self, request, response):
        response.success = self.all_active
        response.message = ', '.join(f'{m.name}: {m.down or m.failed or m.label}'
                                     for m in self._nodes)
        return response

    @property
    def all_active(self) -> bool:
        """Return whether every managed node is active."""
        return all(m.usable and m.state == State.PRIMARY_STATE_ACTIVE for m in self._nodes)

    # ------------------------------------------------------------------- the heartbeat
    def _heartbeat(self) -> None:
        for managed in self._nodes:
            self._watch(managed)
        self._advance()
        self._report()

    def _watch(self, managed: Managed) -> None:
        """Ask ``managed`` for its state; a node that does not answer in time is down."""
        if managed.query is not None and not managed.query.done():
            managed.waited += 1
            if managed.waited < self._misses:
                return
            if managed.seen and not managed.down:
                self._lost(managed, 'no answer within bond_timeout')
            managed.query = None  # asked again below: a request can be lost in discovery
        if not managed.get.service_is_ready():
            if managed.seen and not managed.down:
                self._lost(managed, 'its lifecycle services are gone (the process ended?)')
            return
        managed.waited = 0
        managed.query = managed.get.call_async(GetState.Request())
        managed.query.add_done_callback(lambda future, m=managed: self._got_state(m, future))

    def _lost(self, managed: Managed, why: str) -> None:
        managed.down, managed.state, managed.transition = why, State.PRIMARY_STATE_UNKNOWN, None
        self.get_logger().error(f'{managed.name} is down: {why}; the other nodes stop the '
                                'robot on their stale inputs, and it is brought up again '
                                'when it answers')

    def _got_state(self, managed: Managed, future) -> None:
        result = future.result()
        if result is None:
            return
        state = result.current_state.id
        if managed.down:
            self.get_logger().info(f'{managed.name} answers again '
                                   f'({_LABELS.get(state, state)})')
            managed.down = managed.failed = ''
        elif managed.seen and managed.state == State.PRIMARY_STATE_ACTIVE and \
                state != managed.state and managed.transition is None:
            self.get_logger().warning(f'{managed.name} left the active state: now '
                                      f'{_LABELS.get(state, state)}')
        managed.seen = True
        if managed.transition is None:
            managed.state = state

    def _advance(self) -> None:
        """Make the next transition towards what is wanted: one at a time, in order."""
        for managed in self._nodes:
            if managed.transition is not None:
                managed.waited_transition += 1
                if managed.waited_transition < 4 * self._misses:
                    return
                # its answer was lost (discovery) or it hangs: get_state tells where it is
                managed.transition = None
        if self._want == 'up':
            configured = all(m.state in (State.PRIMARY_STATE_INACTIVE,
                                         State.PRIMARY_STATE_ACTIVE)
                             for m in self._nodes if not (m.down or m.failed))
            for managed in self._nodes:
                if managed.usable and managed.state == State.PRIMARY_STATE_UNCONFIGURED:
                    return self._transition(managed, Transition.TRANSITION_CONFIGURE)
            for managed in self._nodes:
                if configured and managed.usable and \
                        managed.state == State.PRIMARY_STATE_INACTIVE:
                    return self._transition(managed, Transition.TRANSITION_ACTIVATE)
            if self.all_active and not self._announced:
                self._announced = True
                self.get_logger().info('all managed nodes are active')
            return
        for managed in reversed(self._nodes):
            if not managed.usable:
                continue
            if managed.state == State.PRIMARY_STATE_ACTIVE:
                return self._transition(managed, Transition.TRANSITION_DEACTIVATE)
            if self._want == 'unconfigured' and managed.state == State.PRIMARY_STATE_INACTIVE:
                return self._transition(managed, Transition.TRANSITION_CLEANUP)

    def _transition(self, managed: Managed, transition: int) -> None:
        if not managed.change.service_is_ready():
            return
        request = ChangeState.Request()
        request.transition.id = transition
        managed.waited_transition = 0
        managed.transition = managed.change.call_async(request)
        managed.transition.add_done_callback(
            lambda future, m=managed, t=transition: self._changed(m, t, future))

    def _changed(self, managed: Managed, transition: int, future) -> None:
        result = future.result()
        managed.transition = None
        if managed.down:
            return
        if result is None or not result.success:
            managed.failed = f'{_NAMES[transition]} failed (see its log)'
            self.get_logger().error(f'{managed.name}: {managed.failed}; startup brings it up '
                                    'again')
            return
        managed.state = _AFTER[transition]
        self.get_logger().info(f'{managed.name}: {managed.label}')

    def _report(self) -> None:
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        name = self.get_fully_qualified_name()
        for managed in self._nodes:
            if managed.down or managed.failed:
                level, text = DiagnosticStatus.ERROR, managed.down or managed.failed
            elif managed.state == State.PRIMARY_STATE_ACTIVE:
                level, text = DiagnosticStatus.OK, 'active'
            else:
                level, text = DiagnosticStatus.WARN, 'not seen yet' if not managed.seen \
                    else managed.label
            msg.status.append(DiagnosticStatus(
                level=level, name=f'{name}: {managed.name}', message=text,
                hardware_id=self.get_namespace().strip('/') or 'robot',
                values=[KeyValue(key='state', value=managed.label)]))
        self._diagnostics.publish(msg)


def main(args=None) -> int:
    """Run the lifecycle manager until Ctrl-C or SIGTERM."""
    return spin_node(LifecycleManager, 'manager', args=args, usage=__doc__)


if __name__ == '__main__':
    raise SystemExit(main())
