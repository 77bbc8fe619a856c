"""
Quiet logs for inputs that may come as a stream (a goal at 5 Hz, an obstacle layer at 10 Hz).

A goal or a layer by hand is logged at INFO, as before. When they come faster than ``BURST``
per ``PERIOD`` seconds (node clock), the rest go to DEBUG, and one INFO line per ``PERIOD`` says
how many came meanwhile: a stream of 5 Hz for 70 s logs about 38 lines, not 350. A change of
the planner's state is always logged at INFO (its own rule, in the node).
"""

import collections

#: messages of one kind logged at INFO within PERIOD before the rest go to DEBUG
BURST = 3
#: [s] the window of BURST, and the period of the summary line while a stream lasts
PERIOD = 2.0


class StreamLog:
    """INFO for the first few messages of a kind per period, DEBUG for the rest, counted."""

    def __init__(self, logger, now) -> None:
        """Log to ``logger``; ``now()`` [s] is the node clock."""
        self._logger = logger
        self._now = now
        self._recent = collections.deque()  # node times [s] of the INFO lines in the window
        self._quiet = 0  # messages at DEBUG since the last INFO line
        self._last = 0.0  # [s] node time of the last INFO line
        self._previous = 0.0  # [s] node time of the last message
        self._stream = False  # more than BURST came within PERIOD, and they keep coming

    def note(self, text: str) -> None:
        """Log ``text`` at INFO, or at DEBUG while a stream of them lasts (then counted)."""
        now = self._now()
        while self._recent and (now - self._recent[0] > PERIOD or now < self._recent[0]):
            self._recent.popleft()
        if self._stream and not 0.0 <= now - self._previous <= PERIOD:
            self._stream = False  # it paused (or the clock went back)
        self._previous = now
        self._stream = self._stream or len(self._recent) >= BURST
        if self._stream:  # one line per PERIOD
            info = not 0.0 <= now - self._last < PERIOD
        else:
            info = True
        if not info:
            self._quiet += 1
            self._logger.debug(text)
            return
        if self._quiet:
            text += f' ({self._quiet} more like it at DEBUG since the last line)'
            self._quiet = 0
        self._recent.append(now)
        self._last = now
        self._logger.info(text)
