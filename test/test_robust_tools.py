"""
Bad command lines of the ROS executables (issue 12, part 1): obstacles, record, replay, scenario.

Each case starts the installed executable (``ros2 run neurodyn_nav NAME`` runs the same file)
with bad arguments: it exits with its documented code (2 for usage and input errors; replay 1,
docs/bags.md) and the message, and prints no traceback. Each row is in docs/robustness.md.
"""

import pytest
from ros_util import start

# id: (argv, exit code, message)
CASES = {
    'obstacles-three-numbers': (['obstacles', 'add', '1', '2', '3'], 2,
                                'obstacles: error: give boxes as X0 Y0 X1 Y1 (four numbers per '
                                'box)'),
    'obstacles-text': (['obstacles', 'add', 'a', 'b', 'c', 'd'], 2,
                       'obstacles: error: box coordinates must be numbers, got a b c d'),
    'obstacles-nan': (['obstacles', 'add', 'nan', '0', '1', '1'], 2,
                      'obstacles: error: box coordinates must be finite'),
    'obstacles-clear-with-boxes': (['obstacles', 'clear', '1', '2', '3', '4'], 2,
                                   'obstacles: error: clear takes no boxes'),
    'obstacles-unknown-action': (['obstacles', 'fly'], 2,
                                 "obstacles: error: argument action: invalid choice: 'fly'"),
    'replay-missing-bag': (['replay', '{tmp}/nobag'], 1, 'replay: error: no bag at '),
    'replay-rate-zero': (['replay', '{tmp}', '--rate', '0'], 1,
                         'replay: error: --rate must be > 0, not 0.0'),
    'record-unknown-option': (['record', '--bogus'], 2,
                              'record: error: unrecognized arguments: --bogus'),
    'scenario-missing-file': (['scenario', '{tmp}/none.yaml'], 2,
                              'scenario: error: {tmp}/none.yaml: scenario file not found'),
    'scenario-no-file': (['scenario'], 2, 'scenario: error: no scenario: pass FILE.yaml or -p '
                         'scenario_file:=FILE.yaml'),
}


@pytest.mark.parametrize('case', sorted(CASES))
def test_bad_arguments_of_the_ros_tools(case, tmp_path):
    argv, expected, message = CASES[case]
    argv = [a.format(tmp=tmp_path) for a in argv]
    process = start(argv[0], *argv[1:])
    output, _ = process.communicate(timeout=60)
    assert process.returncode == expected, output
    assert message.format(tmp=tmp_path) in output, output
    assert 'Traceback' not in output
