"""
Time in the nodes: the node's clock (ROS time, or simulated time with ``use_sim_time``) only.

Every timeout, rate and staleness check of a node reads :class:`NodeTime`: ``now()`` is the
node clock in seconds, ``of(header)`` is a message's time (its ``header.stamp`` when it has a
plausible one, else its arrival by the node clock), and ``jumped_back()`` tells once when the
clock went back (a simulator reset), so that the node drops what belongs to the old timeline.
Compute budgets (how long the planner's updates took) are not time of the system and are
measured with ``time.perf_counter``. docs/ros.md, "Time".
"""

import math

from builtin_interfaces.msg import Time as TimeMsg
from rclpy.clock import Clock, ClockType

#: [s] a stamp this far ahead of the node clock comes from another clock (use_sim_time set on
#: one node and not on the other): the arrival time counts instead, with a warning
FUTURE_TOLERANCE = 1.0
#: [s] the clock going back by more than this is a jump (a simulator reset), not jitter
JUMP_TOLERANCE = 1e-3


def stamp_seconds(stamp) -> float:
    """Return a builtin_interfaces/Time as seconds (0.0 for an unset stamp)."""
    return int(stamp.sec) + int(stamp.nanosec) * 1e-9


def stamp_ns(stamp) -> int:
    """Return a builtin_interfaces/Time as integer nanoseconds (0 for an unset stamp)."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def time_msg(nanoseconds: int) -> TimeMsg:
    """Return integer ``nanoseconds`` as a builtin_interfaces/Time."""
    sec, nanosec = divmod(int(nanoseconds), 1_000_000_000)
    return TimeMsg(sec=sec, nanosec=nanosec)


def steady_clock() -> Clock:
    """Return a steady (wall) clock: for a node that makes the simulated time itself."""
    return Clock(clock_type=ClockType.STEADY_TIME)


class NodeTime:
    """The node clock in seconds, message times, and backward jumps of the clock."""

    def __init__(self, node, *, source=None) -> None:
        """Read ``node``'s clock, or ``source()`` [s] (a simulator's own simulated time)."""
        self._node = node
        self._source = source
        self._last = -math.inf
        self._warned = set()

    def now(self) -> float:
        """Return the node's time [s]."""
        if self._source is not None:
            return self._source()
        return self._node.get_clock().now().nanoseconds * 1e-9

    def of(self, header, what: str) -> float:
        """
        Return the time [s] of a message: its stamp, or its arrival when it has none.

        A stamp more than ``FUTURE_TOLERANCE`` ahead of the node clock is from another clock:
        the arrival counts, and a warning (once per ``what``) names the likely cause. A stamp
        in the past counts as it is, so an old message is stale.
        """
        now = self.now()
        stamp = stamp_seconds(header.stamp)
        if stamp <= 0.0:
            return now
        if stamp > now + FUTURE_TOLERANCE:
            if what not in self._warned:
                self._warned.add(what)
                self._node.get_logger().warning(
                    f"{what} is stamped {stamp - now:.3f} s ahead of this node's clock: is "
                    'use_sim_time set alike on every node? Its arrival time counts instead')
            return now
        return stamp

    def jumped_back(self) -> float:
        """Return how far [s] the clock went back since the last call (0.0 if it did not)."""
        now = self.now()
        last, self._last = self._last, now
        if now < last - JUMP_TOLERANCE:
            return last - now
        return 0.0


def age_reason(what: str, age: float, limit: float, parameter: str) -> str:
    """Return why a message of ``age`` [s] is stale, with a hint for a clock mismatch."""
    text = f'{what} is stale ({age:.3f} s old, {parameter} {limit:g} s)'
    if age > 1e6:
        text += ': its stamps are from another clock (use_sim_time set alike on every node?)'
    return text
