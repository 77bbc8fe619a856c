"""
Managed nodes (rclpy.lifecycle), as Nav2's servers are: configure, activate, deactivate, cleanup.

- **configure** reads the parameters, builds the core objects, the publishers and the
  subscriptions (inputs such as the latched map are taken from then on);
- **activate** starts the timers and enables the publishers: only an active node publishes;
- **deactivate** stops the robot (the controller's last zero Twist goes out first) and the timers;
- **cleanup** drops what configure made, so that a new configure reads the parameters again.

``autostart`` (true by default) brings a node started alone with ``ros2 run`` straight to
active; the lifecycle manager (:mod:`neurodyn_nav.ros.manager`) starts them with
``autostart: false`` and brings them up in order. docs/ros.md, "Managed nodes".
"""

from neurodyn_nav.ros.params import ParameterError, ParameterSet
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn

SUCCESS = TransitionCallbackReturn.SUCCESS
FAILURE = TransitionCallbackReturn.FAILURE


class ManagedNode(LifecycleNode):
    """A lifecycle node of this package: subclasses implement :meth:`configure`."""

    def __init__(self, name: str, **kwargs) -> None:
        """Create the node (unconfigured) and declare ``autostart``."""
        super().__init__(name, **kwargs)
        self.params = ParameterSet(self)
        self.autostart = self.params.declare(
            'autostart', True, 'configure and activate at start (false: wait for the '
            'lifecycle manager, or ros2 lifecycle set)')
        self.active = False
        self.configure_error = ''
        self._made = None  # (publishers, subscriptions, timers) made by configure
        self._timers = []
        if not self.autostart:
            self.get_logger().info('unconfigured: waiting for the lifecycle manager (or ros2 '
                                   'lifecycle set) to configure and activate it')

    # ------------------------------------------------------------------- for the subclasses
    def configure(self) -> None:
        """Read the parameters and make the core, publishers and subscriptions (override)."""

    def activate(self) -> None:
        """Start what runs while active, beyond the timers (override if needed)."""

    def deactivate(self) -> None:
        """Stop the robot, while the publishers still publish (override if needed)."""

    def timer(self, period: float, callback, **kwargs):
        """Create a timer that runs only while the node is active."""
        timer = self.create_timer(period, callback, autostart=self.active, **kwargs)
        self._timers.append(timer)
        return timer

    def publisher(self, *args, **kwargs):
        """Create a publisher that publishes only while the node is active."""
        return self.create_lifecycle_publisher(*args, **kwargs)

    # ------------------------------------------------------------------- the transitions
    def on_configure(self, state) -> TransitionCallbackReturn:
        """Configure: parameters, core, publishers, subscriptions; FAILURE with the reason."""
        before = (set(self.publishers), set(self.subscriptions), set(self.timers))
        self._timers = []
        try:
            self.configure()
        except (ParameterError, ValueError) as error:
            self.configure_error = str(error)
            self.get_logger().error(f'configure failed: {error}')
            self._drop(before)
            return FAILURE
        self.configure_error = ''
        self._made = before
        return super().on_configure(state)

    def on_activate(self, state) -> TransitionCallbackReturn:
        """Activate: enable the publishers, start the timers."""
        result = super().on_activate(state)
        self.active = True
        for timer in self._timers:
            timer.reset()
        self.activate()
        return result

    def on_deactivate(self, state) -> TransitionCallbackReturn:
        """Deactivate: stop the robot, the timers, then the publishers."""
        self.deactivate()
        self.active = False
        for timer in self._timers:
            timer.cancel()
        return super().on_deactivate(state)

    def on_cleanup(self, state) -> TransitionCallbackReturn:
        """Cleanup: drop what configure made."""
        if self._made is not None:
            self._drop(self._made)
            self._made = None
        return super().on_cleanup(state)

    def on_shutdown(self, state) -> TransitionCallbackReturn:
        """Shutdown: as deactivate, from any state."""
        if self.active:
            self.on_deactivate(state)
        return super().on_shutdown(state)

    def _drop(self, before) -> None:
        publishers, subscriptions, timers = before
        for timer in set(self.timers) - timers:
            self.destroy_timer(timer)
        self._timers = []
        for subscription in set(self.subscriptions) - subscriptions:
            self.destroy_subscription(subscription)
        for publisher in set(self.publishers) - publishers:
            if publisher in self._managed_entities:
                self._managed_entities.discard(publisher)
            self.destroy_publisher(publisher)


def bring_up(node) -> None:
    """
    Configure and activate a managed node that has ``autostart`` (a node alone, ``ros2 run``).

    :raises ParameterError: with configure's reason when it fails (the node exits with it).
    """
    if not isinstance(node, ManagedNode) or not node.autostart:
        return
    if node.trigger_configure() != SUCCESS:
        raise ParameterError(node.configure_error or 'configure failed')
    node.trigger_activate()
