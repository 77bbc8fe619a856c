"""
The ``main()`` shared by the nodes and tools: init, spin, stop cleanly on Ctrl-C and SIGTERM.

Ctrl-C and SIGTERM only *request* a stop: the handler sets a flag that the spin loop reads
between callbacks. Raising ``KeyboardInterrupt`` from the handler (Python's default) is not
safe with rclpy: the signal can arrive while rclpy converts a received message inside its C++
extension, where pybind11 turns the exception into ``RuntimeError: Unable to convert call
argument`` and the node dies with a traceback and exit code 1, skipping its last zero Twist.
"""

import signal
import sys

from neurodyn_nav.ros.clock import NodeTime
from neurodyn_nav.ros.lifecycle import bring_up
from neurodyn_nav.ros.params import ParameterError
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

POLL = 0.1  # [s] longest wait in the executor, so a requested stop is seen within it


class StopRequest:
    """Set by SIGINT or SIGTERM (any number of times); read by the spin loops."""

    def __init__(self) -> None:
        self.signal = None

    def __bool__(self) -> bool:
        return self.signal is not None

    def __call__(self, signum, frame) -> None:
        """Signal handler: only record the request (no exception, no I/O)."""
        self.signal = signum


stop_requested = StopRequest()


def init(args=None) -> None:
    """
    Initialise rclpy with Ctrl-C and SIGTERM setting :data:`stop_requested`.

    rclpy's own handlers are off (they would shut the context down before the controller's last
    zero Twist), and both signals get our handler, also in a node started with SIGINT ignored
    (in the background, under CI).
    """
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, stop_requested)


def spin_until_stopped(node, *, until=None, timeout: float = None) -> bool:
    """
    Spin ``node`` until a stop is requested, ``until()`` is true or ``timeout`` [s] passes.

    The timeout is counted on the node's clock (simulated time with ``use_sim_time``).

    :returns: whether ``until()`` became true.
    :raises ExternalShutdownException: when the context is shut down from elsewhere.
    """
    clock = NodeTime(node)
    deadline = None if timeout is None else clock.now() + timeout
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    try:
        while not stop_requested:
            if until is not None and until():
                return True
            wait = POLL if deadline is None else min(POLL, deadline - clock.now())
            if wait <= 0.0:
                break
            executor.spin_once(timeout_sec=wait)
    finally:
        executor.remove_node(node)
        executor.shutdown(timeout_sec=0.0)
    return False


def run_main(name: str, make_node, run=None, *, args=None, errors=(ParameterError,),
             error_code: int = 2, stopped_code: int = 0) -> int:
    """
    Run the one ``main()`` of every executable: init, create, run, stop cleanly; exit code.

    :func:`init` with ``args``; ``make_node()`` creates the node; ``run(node)`` does the work and
    returns the exit code (by default: spin until Ctrl-C or SIGTERM, then 0). A shutdown of the
    context from elsewhere gives ``stopped_code``. One of ``errors`` (a user error: a parameter
    out of range, a bad bag) stops it with ``NAME: error: REASON`` on stderr and ``error_code``.
    A managed node with ``autostart`` is configured and activated first (a failed configure is
    such a user error). Last, a node that has a ``shutdown()`` method (the controller: a last
    zero Twist) gets it called, the node is destroyed (the recorder closes its bag) and rclpy
    is shut down.
    """
    init(args)
    node = None
    try:
        node = make_node()
        bring_up(node)  # a managed node with autostart: configured and active now
        if run is None:
            spin_until_stopped(node)
            return 0
        return run(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        return stopped_code
    except errors as error:
        print(f'{name}: error: {error}', file=sys.stderr, flush=True)
        return error_code
    finally:
        if node is not None:
            if hasattr(node, 'shutdown'):
                node.shutdown()
            node.destroy_node()
        rclpy.try_shutdown()


def help_requested(argv) -> bool:
    """Return True when ``-h`` or ``--help`` comes before any ``--ros-args`` in ``argv``."""
    own = []
    for arg in list(argv)[1:]:
        if arg == '--ros-args':
            break
        own.append(arg)
    return '-h' in own or '--help' in own


def node_usage(name: str, doc: str) -> str:
    """Return the ``--help`` text of node executable ``name`` from its module ``doc``."""
    return (f'usage: ros2 run neurodyn_nav {name} [--ros-args -p NAME:=VALUE ... '
            '--params-file FILE]\n\n' + (doc or '').strip() + '\n\nThe parameters, with '
            'their ranges: ros2 param describe /NODE NAME, or config/neurodyn_nav.yaml.\n')


def spin_node(make_node, name, *, args=None, usage: str = None) -> int:
    """
    Create a node with ``make_node()`` and spin it until Ctrl-C or SIGTERM; return the exit code.

    ``-h`` / ``--help`` prints ``usage`` (the module docstring of the node) and returns 0 without
    initialising rclpy: the node never joins the graph. A parameter out of range stops the node
    at start with the reason and exit code 2. A node that has a ``shutdown()`` method (the
    controller: a last zero Twist) gets it called first.
    """
    if help_requested(sys.argv if args is None else args):
        print(node_usage(name, usage), end='', flush=True)
        return 0
    return run_main(name, make_node, args=args)
