"""
``neurodyn-nav soak``: many consecutive scenario runs through the ROS system, each recorded.

Every run starts a fresh :class:`neurodyn_nav.launcher.System` (recorder, simulator,
controller, planner, scenario driver; one node at a time) on one scenario at ``--speed`` times
the paper's speed (``neurodyn_nav.ros.params.speed_overrides``), waits for the driver's
summary, stops the processes in order and reads the bag. The scenarios: the shipped ones
(config/scenarios), then generated worlds (``neurodyn-nav suite``'s reachable seeded worlds,
written as scenario files), in turn until ``--runs``.

Messages lost in a bag: the simulator publishes one odometry message per tick of ``1 / rate``
and moves the robot by at most ``|v| / rate`` per tick, so two consecutive odometry messages of
the bag that lie ``k`` ticks of travel apart mean ``k - 1`` messages missing (counted while the
robot drives, ``|v| > 0.05 m/s``); each driver input the bag lacks (map, initial pose, goal, at
least one obstacles layer) counts one more. The table: runs, reached, collisions, timeouts,
messages lost, and the odometry the bag holds against ``rate x duration``.
"""

import argparse
import json
import math
import pathlib
import shutil
import sys
import time

from neurodyn_nav.core.config import PACKAGED
from neurodyn_nav.core.scenario import load_scenario, ScenarioError

DEFAULT_RUNS = 100
DEFAULT_SIZE = (30, 60)  # [cells a side] generated worlds (smaller than the suite's: time)
MOVING = 0.05            # [m/s] odometry gaps are counted above this speed
BEGIN, END = '<!-- soak:begin -->', '<!-- soak:end -->'


def scenario_files(runs: int, folder: pathlib.Path, *, size=DEFAULT_SIZE) -> list:
    """Return ``runs`` scenario files: the shipped ones, then generated worlds (seeds 0, 1 ...)."""
    from neurodyn_nav.cli import suite
    from neurodyn_nav.launcher import share_dir
    shipped = sorted((share_dir() / 'config' / 'scenarios').glob('*.yaml'))
    files = shipped[:runs]
    seed = 0
    while len(files) < runs:
        world, _ = suite.make_world(seed, size=size)
        files.append(world.write(folder / 'scenarios'))
        seed += 1
    return files


def odometry_lost(odom, rate: float) -> int:
    """
    Return how many odometry messages are missing between those of ``odom`` (in order).

    ``odom``: ``(stamp, x [m], y [m], |v| [m/s])`` per message; ``rate`` [Hz]: the simulator's
    (one message per tick, ``|v| / rate`` metres of travel per tick).
    """
    lost = 0
    for (_, x0, y0, v0), (_, x1, y1, v1) in zip(odom, odom[1:]):
        if v0 > MOVING and v1 > MOVING:
            ticks = math.hypot(x1 - x0, y1 - y0) / (v1 / rate)
            lost += max(0, int(round(ticks)) - 1)
    return lost


def bag_losses(bag: pathlib.Path, rate: float) -> dict:
    """
    Return what ``bag`` holds: odometry count, its span [s], odometry lost, inputs missing.

    See the module's docstring for how a lost message is counted.
    """
    from neurodyn_nav.bag import common
    store = common.typestore()
    counts = {}
    odom = []  # (x, y, |v|)
    reader = common.open_bag(bag)
    try:
        for connection, stamp, data in common.read_messages(reader):
            name = connection.topic.rsplit('/', 1)[-1]
            counts[name] = counts.get(name, 0) + 1
            if name == 'odom':
                msg = store.deserialize_cdr(data, connection.msgtype)
                p = msg.pose.pose.position
                odom.append((stamp, p.x, p.y, abs(msg.twist.twist.linear.x)))
    finally:
        reader.close()
    lost = odometry_lost(odom, rate)
    missing = [name for name in ('map', 'initialpose', 'goal_pose', 'obstacles')
               if not counts.get(name)]
    span = (odom[-1][0] - odom[0][0]) / 1e9 if len(odom) > 1 else 0.0
    return {'odom': len(odom), 'odom_span_s': span, 'odom_lost': lost,
            'inputs_missing': missing, 'lost': lost + len(missing), 'counts': counts}


def run_one(scenario: pathlib.Path, *, speed: float, out: pathlib.Path, index: int,
            keep_bag: bool = False) -> dict:
    """Run ``scenario`` through the ROS system once, recorded; return its row."""
    from neurodyn_nav.ros import params as ros_params
    from neurodyn_nav.launcher import share_dir, System
    params_file = share_dir() / PACKAGED
    base = ros_params.read_params_file(params_file)
    loaded = load_scenario(scenario)
    timeout = 600.0 / speed
    overrides = ros_params.merge(ros_params.speed_overrides(speed, base),
                                 ros_params.scenario_overrides(loaded),
                                 {'scenario_driver': {'timeout': timeout}})
    bag = out / 'bags' / f'{index:03d}_{scenario.stem}'
    row = {'run': index, 'scenario': scenario.stem, 'reached': False, 'collided': False,
           'timed_out': False, 'error': None}
    started = time.monotonic()
    system = System(scenario=scenario, params_file=params_file, overrides=overrides,
                    log_dir=out / 'logs' / f'{index:03d}', bag=bag)
    try:
        system.start()
        code = system.wait(timeout=timeout + 60.0)
        if code is None:
            row['timed_out'] = True
    except RuntimeError as error:
        row['error'] = str(error)
    finally:
        codes = system.stop()
    row['wall_s'] = time.monotonic() - started
    result = system.result or {}
    row['reached'] = bool(result.get('reached'))
    row['collided'] = bool(result.get('collided'))
    row['timed_out'] = row['timed_out'] or bool(result.get('timed_out'))
    if not result and row['error'] is None:
        row['error'] = 'no summary from the driver'
    row['record_code'] = codes.get('record')
    rate = float(base['robot_simulator']['rate'])
    try:
        row.update(bag_losses(bag, rate))
    except Exception as error:  # a bag that cannot be read: every message of it is lost
        row.update({'odom': 0, 'odom_span_s': 0.0, 'odom_lost': 0, 'inputs_missing': ['bag'],
                    'lost': 1, 'counts': {}})
        row['error'] = row['error'] or f'bag: {error}'
    row['odom_expected'] = int(round(row['odom_span_s'] * rate)) + (1 if row['odom'] else 0)
    if not keep_bag and row['lost'] == 0 and row['error'] is None:
        shutil.rmtree(bag, ignore_errors=True)
    return row


def table(rows: list) -> str:
    """Return the Markdown table of the soak (one line)."""
    runs = len(rows)
    reached = sum(r['reached'] for r in rows)
    collisions = sum(r['collided'] for r in rows)
    timeouts = sum(r['timed_out'] for r in rows)
    errors = sum(r['error'] is not None for r in rows)
    lost = sum(r['lost'] for r in rows)
    odom = sum(r['odom'] for r in rows)
    expected = sum(r['odom_expected'] for r in rows)
    share = f'{100.0 * odom / expected:.1f} %' if expected else '-'
    return '\n'.join([
        '| runs | reached | collisions | timeouts | errors | messages lost | odometry in the '
        'bags / rate x duration |',
        '|---|---|---|---|---|---|---|',
        f'| {runs} | {reached} | {collisions} | {timeouts} | {errors} | {lost} | '
        f'{odom} / {expected} ({share}) |'])


def write_section(path: pathlib.Path, text: str) -> None:
    """Replace the text between the soak markers of ``path`` with ``text``."""
    doc = path.read_text()
    head, sep, rest = doc.partition(BEGIN)
    _, sep2, tail = rest.partition(END)
    if not sep or not sep2:
        raise ValueError(f'{path}: no {BEGIN} ... {END} markers')
    path.write_text(f'{head}{BEGIN}\n{text}\n{END}{tail}')


def _parse(argv):
    parser = argparse.ArgumentParser(prog='neurodyn-nav soak', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--runs', type=int, default=DEFAULT_RUNS,
                        help='consecutive runs (default %(default)s)')
    parser.add_argument('--speed', type=float, default=4.0,
                        help="speed factor of the nodes (default %(default)s, the demo's)")
    parser.add_argument('--out', type=pathlib.Path, default=pathlib.Path('out/soak'),
                        help='folder for scenarios, logs, kept bags and soak.json')
    parser.add_argument('--doc', type=pathlib.Path, help='write the table between the '
                        f'markers {BEGIN} and {END} of this file')
    parser.add_argument('--keep-bags', action='store_true', help='keep every bag (default: '
                        'only those of runs with a loss or an error)')
    return parser.parse_args(argv)


def main(argv=None) -> int:
    """Run the soak; return 0 with no collision and no lost message, else 1 (2: bad input)."""
    options = _parse(sys.argv[1:] if argv is None else argv)
    if options.runs < 1:
        print(f'neurodyn-nav soak: error: --runs must be >= 1, got {options.runs}',
              file=sys.stderr)
        return 2
    if not (math.isfinite(options.speed) and 0.1 <= options.speed <= 10.0):
        print(f'neurodyn-nav soak: error: --speed must lie in [0.1, 10], got {options.speed}',
              file=sys.stderr)
        return 2
    out = options.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    try:
        files = scenario_files(options.runs, out)
    except (ScenarioError, ValueError, OSError) as error:
        print(f'neurodyn-nav soak: error: {error}', file=sys.stderr)
        return 2
    rows = []
    began = time.monotonic()
    try:
        for index, scenario in enumerate(files):
            row = run_one(scenario, speed=options.speed, out=out, index=index,
                          keep_bag=options.keep_bags)
            rows.append(row)
            outcome = 'reached' if row['reached'] else 'NOT reached'
            print(f"[{index + 1}/{len(files)}] {row['scenario']}: {outcome}"
                  f"{', COLLISION' if row['collided'] else ''}"
                  f"{', timeout' if row['timed_out'] else ''}, lost {row['lost']}, "
                  f"odom {row['odom']}/{row['odom_expected']}, {row['wall_s']:.0f} s"
                  f"{', ' + row['error'] if row['error'] else ''}", flush=True)
            (out / 'soak.json').write_text(json.dumps(rows, indent=1))
    except KeyboardInterrupt:
        print('soak: interrupted', file=sys.stderr)
    wall = time.monotonic() - began
    text = table(rows)
    print()
    print(text)
    print(f'\n{len(rows)} runs in {wall:.0f} s at speed {options.speed:g}')
    if options.doc is not None and rows:
        write_section(options.doc, f'{text}\n\n`neurodyn-nav soak --runs {options.runs} '
                      f'--speed {options.speed:g}`: {len(rows)} runs in {wall:.0f} s.')
    ok = rows and not any(r['collided'] or r['lost'] for r in rows)
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
