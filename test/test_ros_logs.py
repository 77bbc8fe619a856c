"""Quiet logs for streamed inputs, and diagnostics that name the node and the robot."""

from builtin_interfaces.msg import Time
from neurodyn_nav.core import planner as core
from neurodyn_nav.ros.convert import status_to_msg
from neurodyn_nav.ros.logs import BURST, PERIOD, StreamLog


class _Logger:
    """Count the lines at each level."""

    def __init__(self) -> None:
        self.lines = []
        self.quiet = 0

    def debug(self, text) -> None:
        self.quiet += 1

    def info(self, text) -> None:
        self.lines.append(text)


def _stream(rate: float, seconds: float) -> _Logger:
    """Note a goal ``rate`` times a second for ``seconds`` (node time)."""
    logger, now = _Logger(), [0.0]
    log = StreamLog(logger, lambda: now[0])
    for k in range(int(round(rate * seconds))):
        now[0] = k / rate
        log.note(f'goal {k}')
    return logger


def test_a_goal_streamed_at_5_hz_logs_one_line_per_period():
    """70 s at 5 Hz: the first BURST lines, then one every PERIOD with the count."""
    logger = _stream(5.0, 70.0)
    assert len(logger.lines) <= BURST + 70.0 / PERIOD + 1
    assert len(logger.lines) + logger.quiet == 350
    assert 'more like it at DEBUG' in logger.lines[BURST]


def test_goals_by_hand_are_all_logged():
    """A goal every 3 s (by hand): every one at INFO."""
    logger = _stream(1.0 / 3.0, 60.0)
    assert len(logger.lines) == 20 and logger.quiet == 0


def test_the_status_names_the_node_and_the_robot():
    """Two robots' planners publish /diagnostics under names an aggregator tells apart."""
    msg = status_to_msg(core.PlanStatus(core.PLANNING), name='/r1/neural_field_planner',
                        hardware_id='r1', stamp=Time())
    entry = msg.status[0]
    assert entry.name == '/r1/neural_field_planner' and entry.hardware_id == 'r1'
