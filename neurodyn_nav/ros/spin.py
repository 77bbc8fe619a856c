"""The ``main()`` shared by the nodes: init, spin, stop cleanly on Ctrl-C and SIGTERM."""

import signal
import sys

from neurodyn_nav.ros.params import ParameterError
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.signals import SignalHandlerOptions


def init(args=None):
    """
    Initialise rclpy with Ctrl-C and SIGTERM raising KeyboardInterrupt.

    rclpy's own handlers are off, and both signals get Python's default handler back, so that a
    node started with SIGINT ignored (in the background, under CI) still stops on it, and the
    ``finally`` of the caller runs (zero Twist, bag closed).
    """
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, signal.default_int_handler)


def spin_node(make_node, name, *, args=None):
    """
    Create a node with ``make_node()`` and spin it until Ctrl-C or SIGTERM; return the exit code.

    A parameter out of range stops the node at start with the reason and exit code 2. A node
    that has a ``shutdown()`` method (the controller: a last zero Twist) gets it called first.
    """
    init(args)
    node = None
    code = 0
    try:
        node = make_node()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ParameterError as error:
        print(f'{name}: error: {error}', file=sys.stderr, flush=True)
        code = 2
    finally:
        if node is not None:
            if hasattr(node, 'shutdown'):
                node.shutdown()
            node.destroy_node()
        rclpy.try_shutdown()
    return code
