"""
Bad files and bad command lines (issue 12, part 1).

Scenario files, map files, parameter files, bags and the ``neurodyn-nav`` sub-commands.

Each case is one row of docs/robustness.md (its id is the test's parameter id). The command is
run in this process through ``neurodyn_nav.cli.main`` (an exception that escaped it would be a
traceback for the user); it must return exit code 2 (bag-report: 1, docs/bags.md) and print the
row's message on stderr. A few cases also run as real processes (``python -m neurodyn_nav``) to
check the whole path: exit code and no ``Traceback`` in the output.
"""

import os
import pathlib
import subprocess
import sys

from neurodyn_nav import cli
from neurodyn_nav.core import planner as core_planner
import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from test_bag_report import odom_msg, write_bag  # noqa: E402, I100

ROOT = pathlib.Path(__file__).resolve().parent.parent
MAPS = ROOT / 'config' / 'maps'
GOOD_MAP = (MAPS / 'open_50x30.yaml').read_text().replace('open_50x30.pgm', 'open.pgm')
GOOD_SCENARIO = ('map: map.yaml\nstart: {x: 5.0, y: 5.0, yaw: 0.0}\n'
                 'goal: {x: 40.0, y: 25.0}\n')
PGM = (MAPS / 'open_50x30.pgm').read_bytes()


def _scenario(**replace):
    """Return the good scenario text with ``key: value`` lines replaced or added."""
    lines = dict(line.split(': ', 1) for line in GOOD_SCENARIO.splitlines())
    lines.update(replace)
    return ''.join(f'{k}: {v}\n' for k, v in lines.items() if v is not None)


# id: (scenario text, {map file: text}, {image file: bytes}, expected message)
SCENARIOS = {
    'scenario-missing': (None, {}, {}, 'scenario file not found'),
    'scenario-not-yaml': ('map: [unclosed\n', {}, {}, 'not valid YAML'),
    'scenario-not-mapping': ('- 1\n- 2\n', {}, {}, 'scenario: must be a mapping'),
    'scenario-unknown-key': (_scenario(speed='2.0'), {}, {}, "unknown field(s) ['speed']"),
    'scenario-missing-goal': (_scenario(goal=None), {}, {}, "missing field 'goal'"),
    'scenario-start-wrong-type': (_scenario(start='{x: five, y: 5.0, yaw: 0.0}'), {}, {},
                                  "start.x: must be a number, got 'five'"),
    'scenario-start-no-yaw': (_scenario(start='{x: 5.0, y: 5.0}'), {}, {},
                              "start: missing field 'yaw'"),
    'scenario-start-nan': (_scenario(start='{x: .nan, y: 5.0, yaw: 0.0}'), {}, {},
                           'start.x: must be finite'),
    'scenario-headings-out-of-range': (_scenario(headings='2'), {}, {},
                                       'headings: must be an integer in [4, 360], got 2'),
    'scenario-radius-negative': (_scenario(robot_radius='-1.0'), {}, {},
                                 'robot_radius: must be >= 0, got -1.0'),
    'scenario-max-steps-zero': (_scenario(max_steps='0'), {}, {},
                                'max_steps: must be an integer >= 1, got 0'),
    'scenario-map-missing': (_scenario(map='nowhere.yaml'), {}, {}, 'nowhere.yaml not found'),
    'scenario-start-off-map': (_scenario(start='{x: 500.0, y: 5.0, yaw: 0.0}'), {}, {},
                               'start (500.0, 5.0) is off the map'),
    'scenario-goal-off-map': (_scenario(goal='{x: -3.0, y: 5.0}'), {}, {}, 'off the map'),
    'scenario-start-in-obstacle': (
        _scenario(map='walled.yaml', start='{x: 10.5, y: 10.5, yaw: 0.0}'),
        {'walled.yaml': GOOD_MAP.replace('open.pgm', 'walled.pgm')}, {'walled.pgm': 'walled'},
        'start (10.5, 10.5) is inside an obstacle'),
    'scenario-goal-in-obstacle': (
        _scenario(map='walled.yaml', goal='{x: 10.5, y: 20.5}'),
        {'walled.yaml': GOOD_MAP.replace('open.pgm', 'walled.pgm')}, {'walled.pgm': 'walled'},
        'inside an obstacle'),
    'scenario-event-box-three-numbers': (
        GOOD_SCENARIO + 'events:\n  - when: {after_steps: 3}\n    add_obstacles: [[1, 2, 3]]\n',
        {}, {}, 'events[0].add_obstacles[0]: a box is [x0, y0, x1, y1], got [1, 2, 3]'),
    'scenario-event-box-text': (
        GOOD_SCENARIO + 'events:\n  - when: {after_steps: 3}\n    add_obstacles: [[1, 2, 3, '
        "'x']]\n", {}, {}, "events[0].add_obstacles[0]: must be a number, got 'x'"),
    'scenario-event-no-trigger': (
        GOOD_SCENARIO + 'events:\n  - add_obstacles: [[1, 2, 3, 4]]\n', {}, {},
        "events[0]: missing field 'when'"),
    'scenario-event-two-triggers': (
        GOOD_SCENARIO + 'events:\n  - when: {after_steps: 3, near: {x: 1, y: 1}}\n'
        '    goal: {x: 20, y: 20}\n', {}, {}, 'give exactly one of near (with within) or '
        'after_steps'),
    'scenario-event-within-zero': (
        GOOD_SCENARIO + 'events:\n  - when: {near: {x: 1, y: 1}, within: 0}\n'
        '    goal: {x: 20, y: 20}\n', {}, {}, 'events[0].when.within: must be > 0, got 0.0'),
    # map files
    'map-not-found': (_scenario(map='gone.yaml'), {}, {}, 'gone.yaml not found'),
    'map-empty-yaml': (None, {'map.yaml': ''}, {},
                       'expected a mapping with image, resolution, origin'),
    'map-no-image-field': (None, {'map.yaml': GOOD_MAP.replace('image: open.pgm\n', '')}, {},
                           "missing field 'image'"),
    'map-image-missing': (None, {'map.yaml': GOOD_MAP.replace('open.pgm', 'gone.pgm')}, {},
                          'gone.pgm: map image not found'),
    'map-truncated-pgm-data': (None, {}, {'open.pgm': PGM[:200]},
                               'truncated PGM data (168 of 1500 pixels)'),
    'map-truncated-pgm-header': (None, {}, {'open.pgm': b'P5\n50'}, 'truncated PGM header'),
    'map-wrong-magic': (None, {}, {'open.pgm': b'P6' + PGM[2:]},
                        "not a PGM image (magic b'P6', expected P5 or P2)"),
    'map-png-not-an-image': (None, {'map.yaml': GOOD_MAP.replace('open.pgm', 'open.png')},
                             {'open.png': b'not a png at all'}, 'cannot read image'),
    'map-empty-image': (None, {}, {'open.pgm': b'P5\n0 0\n255\n'},
                        'bad PGM size or maxval (0 x 0, 255)'),
    'map-resolution-zero': (None, {'map.yaml': GOOD_MAP.replace('resolution: 1.0',
                                                                'resolution: 0')}, {},
                            "field 'resolution' must be > 0, got 0.0"),
    'map-resolution-negative': (None, {'map.yaml': GOOD_MAP.replace('resolution: 1.0',
                                                                    'resolution: -0.5')}, {},
                                "field 'resolution' must be > 0, got -0.5"),
    'map-resolution-text': (None, {'map.yaml': GOOD_MAP.replace('resolution: 1.0',
                                                                'resolution: fine')}, {},
                            "field 'resolution' must be a number, got 'fine'"),
    'map-thresholds-out-of-order': (
        None, {'map.yaml': GOOD_MAP.replace('occupied_thresh: 0.65', 'occupied_thresh: 0.1')},
        {}, 'need 0 <= free_thresh <= occupied_thresh <= 1, got 0.25 and 0.1'),
    'map-rotated-origin': (None, {'map.yaml': GOOD_MAP.replace('[0.0, 0.0, 0.0]',
                                                               '[0.0, 0.0, 0.5]')}, {},
                           'rotated map origins (yaw 0.5) are not supported'),
    'map-origin-two-numbers': (None, {'map.yaml': GOOD_MAP.replace('[0.0, 0.0, 0.0]',
                                                                   '[0.0, 0.0]')}, {},
                               "field 'origin' must be [x, y, yaw]"),
    'map-ascii-pgm-bad-pixel': (None, {}, {'open.pgm': b'P2\n50 30\n255\n' + b'254 ' * 1499 +
                                           b'x\n'}, 'bad PGM data: pixels must be integers'),
    'map-bad-mode': (None, {'map.yaml': GOOD_MAP.replace('trinary', 'colour')}, {},
                     "field 'mode' must be trinary, scale or raw, got 'colour'"),
}


def _walled():
    """Return the open map's PGM with a wall in column 10 (rows of y 5 .. 25 [m])."""
    header = b'P5\n# neurodyn_nav map\n50 30\n255\n'
    pixels = bytearray(PGM[len(header):])
    for row in range(5, 26):  # image rows from the top: y = 29 - row
        pixels[row * 50 + 10] = 0
    return header + bytes(pixels)


def _write_case(folder, scenario, maps, images):
    folder.mkdir(parents=True, exist_ok=True)
    (folder / 'open.pgm').write_bytes(PGM)
    (folder / 'map.yaml').write_text(GOOD_MAP)
    for name, text in maps.items():
        (folder / name).write_text(text)
    for name, data in images.items():
        (folder / name).write_bytes(_walled() if data == 'walled' else data)
    path = folder / 'scenario.yaml'
    if scenario is None and not (maps or images):
        return path  # the scenario file itself is missing
    path.write_text(GOOD_SCENARIO if scenario is None else scenario)
    return path


def cli_run(argv, capsys):
    """Run ``neurodyn-nav ARGV`` in this process; return (exit code, stdout, stderr)."""
    try:
        code = cli.main([str(a) for a in argv])
    except SystemExit as leave:  # argparse's usage errors
        code = leave.code
    out, err = capsys.readouterr()
    assert 'Traceback' not in out + err
    return code, out, err


@pytest.mark.parametrize('case', sorted(SCENARIOS))
def test_bad_scenario_and_map_files_get_exit_code_2_and_the_message(case, tmp_path, capsys):
    scenario, maps, images, message = SCENARIOS[case]
    path = _write_case(tmp_path, scenario, maps, images)
    code, _, err = cli_run(['run', path], capsys)
    assert code == 2, err
    assert err.startswith('neurodyn-nav run: error: ')
    assert message in err, err


def test_a_twenty_million_cell_map_is_refused_before_it_takes_the_memory(tmp_path, capsys):
    """5000 x 4000 cells x 24 headings: refused by Planner.set_map (MAX_NEURONS)."""
    huge = b'P5\n5000 4000\n255\n' + b'\xfe' * (5000 * 4000)
    path = _write_case(tmp_path, None, {}, {'open.pgm': huge})
    code, _, err = cli_run(['run', path], capsys)
    assert code == 2
    assert ('map of 5000 x 4000 cells x 24 headings = 480,000,000 neurons is more than the '
            'planner takes (50,000,000') in err
    assert core_planner.MAX_NEURONS == 50_000_000


def test_a_sixteen_bit_pgm_is_read_with_its_maxval(tmp_path, capsys):
    """A 16-bit PGM (maxval 65535) is a valid map_server image: it is read, not refused."""
    header = b'P5\n50 30\n65535\n'
    pixels = bytearray(b'\xff\xfe' * 1500)  # 65534/65535: free
    for row in range(5, 26):
        pixels[2 * (row * 50 + 10):2 * (row * 50 + 10) + 2] = b'\x00\x00'  # the wall
    path = _write_case(tmp_path, _scenario(start='{x: 5.5, y: 5.5, yaw: 0.0}',
                                           goal='{x: 15.5, y: 15.5}'),
                       {}, {'open.pgm': header + bytes(pixels)})
    code, out, err = cli_run(['run', path, '--json', tmp_path / 'out.json'], capsys)
    assert code == 0, err
    assert 'reached the goal' in out and 'without a collision' in out


# --- parameter files and options of run -----------------------------------------------------

PARAMS = {
    'params-missing': ('gone.yaml', 'parameter file not found'),
    'params-unknown-node': ('unknown_node:\n  ros__parameters: {}\n',
                            "unknown node section(s) ['unknown_node']"),
    'params-unknown-name': ('neural_field_planner:\n  ros__parameters: {speed: 3}\n',
                            "neural_field_planner: unknown parameter 'speed'"),
    'params-out-of-range': ('neural_field_planner:\n  ros__parameters: {A: -1.0}\n',
                            'planner parameter A=-1.0 is out of range'),
    'params-wrong-type': ('neural_field_planner:\n  ros__parameters: {A: fast}\n',
                          "planner parameter A must be a number, got 'fast'"),
    'params-not-mapping': ('neural_field_planner: 3\n', 'neural_field_planner must be a mapping'),
}


@pytest.mark.parametrize('case', sorted(PARAMS))
def test_bad_parameter_files_get_exit_code_2_and_the_message(case, tmp_path, capsys):
    text, message = PARAMS[case]
    scenario = _write_case(tmp_path, GOOD_SCENARIO, {}, {})
    params = tmp_path / 'params.yaml'
    if text.endswith('.yaml'):
        params = tmp_path / text
    else:
        params.write_text(text)
    code, _, err = cli_run(['run', scenario, '--params', params], capsys)
    assert code == 2, err
    assert message in err, err


# --- the command line -------------------------------------------------------------------------

COMMANDS = {
    'cli-no-command': ([], 2, 'usage: neurodyn-nav COMMAND'),
    'cli-unknown-command': (['fly'], 2, "neurodyn-nav: unknown command 'fly'"),
    'cli-run-no-scenario': (['run'], 2, 'the following arguments are required: scenario'),
    'cli-run-bad-tracking': (['run', 'x.yaml', '--tracking', 'fast'], 2,
                             "argument --tracking: invalid choice: 'fast'"),
    'cli-run-updates-not-int': (['run', 'x.yaml', '--updates-per-step', 'many'], 2,
                                "argument --updates-per-step: invalid int value: 'many'"),
    'cli-run-updates-zero': (['run', '{scenario}', '--updates-per-step', '0'], 2,
                             'updates_per_step must be an integer >= 1, got 0'),
    'cli-run-unknown-option': (['run', 'x.yaml', '--speed', '3'], 2,
                               'unrecognized arguments: --speed 3'),
    'cli-run-json-missing-folder': (['run', '{scenario}', '--json', '{tmp}/missing/out.json'], 2,
                                    'neurodyn-nav run: error: cannot write the result: [Errno 2]'),
    'cli-run-plot-missing-folder': (['run', '{scenario}', '--plot', '{tmp}/missing/out.png'], 2,
                                    'neurodyn-nav run: error: cannot write the result: [Errno 2]'),
    'cli-suite-bad-size': (['suite', '--size', 'big'], 2, 'error'),
    'cli-suite-bad-seeds': (['suite', '--seeds', 'a-b'], 2, 'error'),
    'cli-suite-bad-tracking': (['suite', '--tracking', 'fast', '--worlds', '1'], 2, 'error'),
    'cli-suite-no-worlds': (['suite', '--worlds', '0'], 2, '--worlds must be >= 1, got 0'),
    'cli-suite-bad-workers': (['suite', '--workers', '0', '--worlds', '1'], 2,
                              '--workers must be 1 or 2, got 0'),
    'cli-suite-size-out-of-order': (['suite', '--size', '5,3', '--worlds', '1'], 2,
                                    '--size: need 20 <= LO <= HI <= 400, got 5,3'),
    'cli-demo-unknown-option': (['demo', '--bogus'], 2, 'unrecognized arguments: --bogus'),
    'cli-reproduce-not-a-bag': (['reproduce', '{tmp}'], 2, 'is not a rosbag2 bag: it has no '
                                'metadata.yaml'),
    'cli-bench-unknown-option': (['bench', '--fast'], 2, 'unrecognized arguments: --fast'),
    'cli-figures-unknown-option': (['figures', '--dpi', '3'], 2, 'unrecognized arguments'),
    'cli-bag-report-no-bag': (['bag-report'], 2, 'the following arguments are required: DIR'),
    'cli-reproduce-missing-bag': (['reproduce', '{tmp}/gone'], 2, 'does not exist'),
    'cli-reproduce-bad-speed': (['reproduce', '{tmp}/gone', '--speed', 'x'], 2,
                                "argument --speed: invalid float value: 'x'"),
}


@pytest.mark.parametrize('case', sorted(COMMANDS))
def test_bad_command_lines_get_exit_code_2_and_the_message(case, tmp_path, capsys):
    argv, expected, message = COMMANDS[case]
    scenario = _write_case(tmp_path, GOOD_SCENARIO, {}, {})
    argv = [a.format(scenario=scenario, tmp=tmp_path) for a in argv]
    code, out, err = cli_run(argv, capsys)
    assert code == expected, out + err
    assert message in out + err, out + err


# --- bags -------------------------------------------------------------------------------------


def _good_bag(path):
    return write_bag(path, [('/odom', 'nav_msgs/msg/Odometry', 0.1, odom_msg(0.1, 1.0, 2.0))])


def _bag_case(case, tmp_path):
    """Write the bag of ``case``; return its path."""
    bag = tmp_path / 'bag'
    if case == 'bag-missing':
        return bag
    if case == 'bag-empty-folder':
        bag.mkdir()
        return bag
    if case == 'bag-no-messages':
        return write_bag(bag, [])
    if case == 'bag-metadata-without-storage':
        _good_bag(bag)
        for storage in bag.glob('*.mcap'):
            storage.unlink()
        return bag
    if case == 'bag-storage-without-metadata':
        _good_bag(bag)
        (bag / 'metadata.yaml').unlink()
        return bag
    if case == 'bag-truncated':
        _good_bag(bag)
        storage = next(bag.glob('*.mcap'))
        storage.write_bytes(storage.read_bytes()[:40])
        return bag
    if case == 'bag-metadata-not-yaml':
        _good_bag(bag)
        (bag / 'metadata.yaml').write_text('rosbag2_bagfile_information: [unclosed\n')
        return bag
    if case == 'bag-unknown-type':
        return write_bag(bag, [('/odom', 'nav_msgs/msg/Odometry', 0.1, odom_msg(0.1, 1.0, 2.0)),
                               ('/mystery', 'my_pkg/msg/Mystery', 0.2, b'\x00\x01\x00\x00')],
                         types={'/mystery': ('my_pkg/msg/Mystery', 'int32 a\n')})
    raise AssertionError(case)


BAGS = {
    'bag-missing': (1, 'it does not exist'),
    'bag-empty-folder': (1, 'it has no metadata.yaml, nor any .mcap or .db3 file'),
    'bag-no-messages': (1, 'is empty: it has no messages'),
    'bag-metadata-without-storage': (1, 'cannot read the bag'),
    'bag-storage-without-metadata': (1, 'it has no metadata.yaml; to read the storage file '
                                        'alone, pass'),
    'bag-truncated': (1, 'corrupt'),
    'bag-metadata-not-yaml': (1, 'cannot read the bag'),
    'bag-unknown-type': (0, '/mystery'),
}


@pytest.mark.parametrize('case', sorted(BAGS))
def test_bad_bags_get_a_message_and_no_traceback(case, tmp_path, capsys):
    expected, message = BAGS[case]
    bag = _bag_case(case, tmp_path)
    code, out, err = cli_run(['bag-report', bag], capsys)
    assert code == expected, out + err
    assert message in out + err, out + err
    if expected:
        assert err.startswith('bag-report: error: '), err


# --- a few of them as real processes ----------------------------------------------------------

PROCESSES = ['scenario-unknown-key', 'map-truncated-pgm-data', 'map-wrong-magic',
             'cli-unknown-command', 'bag-truncated', 'cli-run-bad-tracking']


@pytest.mark.parametrize('case', PROCESSES)
def test_as_a_process_no_traceback_reaches_the_user(case, tmp_path):
    if case in SCENARIOS:
        argv, expected = ['run', _write_case(tmp_path, *SCENARIOS[case][:3])], 2
    elif case in BAGS:
        argv, expected = ['bag-report', _bag_case(case, tmp_path)], BAGS[case][0]
    else:
        argv, expected = COMMANDS[case][:2]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(ROOT)] + os.environ.get('PYTHONPATH', '').split(os.pathsep)))
    done = subprocess.run([sys.executable, '-m', 'neurodyn_nav', *map(str, argv)],
                          capture_output=True, text=True, env=env, timeout=120)
    assert done.returncode == expected, done.stdout + done.stderr
    assert 'Traceback' not in done.stdout + done.stderr
    assert 'error' in done.stderr or 'unknown' in done.stderr
