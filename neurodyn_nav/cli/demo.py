"""
``neurodyn-nav demo``: the ROS system end to end on the house where Door L closes.

Starts ``record``, ``simulator``, ``controller``, ``planner``, the lifecycle ``manager`` and
``scenario`` as processes (:class:`neurodyn_nav.launcher.System`) on ``house_door_closes``
with ``config/neurodyn_nav.yaml``, the nodes on the simulator's clock (``publish_clock``, at
``--real-time-factor``), waits for the scenario's end, stops the nodes and the recorder in
order, prints the driver's summary and where the bag is, and plots the run from the bag
(``neurodyn-nav bag-report``'s figure). Ctrl-C stops everything cleanly (the bag is closed).
"""

import argparse
import datetime
import json
import pathlib
import signal
import sys

from neurodyn_nav.core.config import PACKAGED
from neurodyn_nav.core.scenario import load_scenario, ScenarioError
from neurodyn_nav.launcher import share_dir, System
from neurodyn_nav.ros import params as ros_params


def _parse(argv):
    share = share_dir()
    parser = argparse.ArgumentParser(prog='neurodyn-nav demo', description=__doc__.split('\n')[1])
    parser.add_argument('--out', type=pathlib.Path, default=pathlib.Path('out'),
                        help='folder for the bag, the figure, the summary and the logs')
    parser.add_argument('--scenario', type=pathlib.Path,
                        default=share / 'config' / 'scenarios' / 'house_door_closes.yaml',
                        help='scenario file (default: house_door_closes)')
    parser.add_argument('--params', type=pathlib.Path,
                        default=share / PACKAGED, help='parameter file')
    parser.add_argument('--speed', type=float, default=4.0,
                        help='run the robot this many times faster than the parameter file '
                             'says (same path geometry; 1: the paper 1 m/s, about 5 min; '
                             'default: %(default)s)')
    parser.add_argument('--timeout', type=float, default=None,
                        help='give up after this many seconds (default: 600 / speed + 60)')
    parser.add_argument('--real-time-factor', type=float, default=1.0,
                        help="the nodes run on the simulator's clock (/clock), this many "
                             'simulated seconds per wall second (default: %(default)s); a '
                             'loaded machine slows the clock instead of the run')
    parser.add_argument('--wall-clock', action='store_true',
                        help="run the nodes on the wall clock instead of the simulator's")
    parser.add_argument('--no-record', action='store_true', help='do not record a bag')
    return parser.parse_args(argv)


def main(argv=None) -> int:
    """Run the demo; return 0 when the robot reached the goal without a collision."""
    options = _parse(sys.argv[1:] if argv is None else argv)
    try:
        scenario = load_scenario(options.scenario)
        base = ros_params.read_params_file(options.params)
        clock = {} if options.wall_clock else ros_params.sim_time_overrides(
            options.real_time_factor)
        overrides = ros_params.merge(
            ros_params.speed_overrides(options.speed, base),
            ros_params.scenario_overrides(scenario), clock,
            {'scenario_driver': {'timeout': options.timeout or 600.0 / options.speed}})
    except (ScenarioError, ValueError, OSError) as error:
        print(f'neurodyn-nav demo: error: {error}', file=sys.stderr)
        return 2
    stamp = datetime.datetime.now().strftime('%Y%m%d-%H%M%S')
    out = options.out.resolve()
    name = options.scenario.stem
    bag = None if options.no_record else out / f'{name}_{stamp}'
    clock = 'the wall clock' if options.wall_clock else \
        f"the simulator's clock at {options.real_time_factor:g}x real time"
    print(f'demo: {scenario.name} at {options.speed:g}x speed on {clock}; nodes: record, '
          f'simulator, controller, planner, manager, scenario; logs in {out / "logs"}',
          flush=True)
    system = System(scenario=options.scenario, params_file=options.params, overrides=overrides,
                    log_dir=out / 'logs', bag=bag, echo=lambda line: print(f'  scenario: {line}',
                                                                           flush=True))
    # Ctrl-C and SIGTERM: stop the children in order (they are in their own process group)
    for signum in (signal.SIGINT, signal.SIGTERM):  # also when started with SIGINT ignored
        signal.signal(signum, signal.default_int_handler)
    interrupted = False
    code = None
    try:
        system.start()
        slowest = 1.0 if options.wall_clock else min(1.0, options.real_time_factor)
        code = system.wait(timeout=(options.timeout or 600.0 / options.speed) / slowest + 60.0)
    except KeyboardInterrupt:
        interrupted = True
        print('demo: interrupted: stopping the nodes', flush=True)
    except RuntimeError as error:
        print(f'demo: error: {error}', file=sys.stderr, flush=True)
    finally:
        codes = system.stop()
    if bag is not None:
        state = 'complete' if codes.get('record') == 0 else \
            f'recorder exit code {codes.get("record")}'
        print(f'demo: bag: {bag} ({state})', flush=True)
    if interrupted:
        return 130
    result = system.result
    if result is None:
        print('demo: the scenario driver gave no summary; see the logs', file=sys.stderr)
        return 1
    summary = out / f'{name}_{stamp}.json'
    summary.write_text(json.dumps(result, indent=1))
    outcome = 'reached the goal' if result['reached'] else 'did not reach the goal'
    print(f'demo: the robot {outcome} {"with" if result["collided"] else "without"} a '
          f'collision after {result["time_s"]:.1f} s, path length {result["path_length"]:.1f} m, '
          f'{len(result["events_fired"])} event(s) fired; summary {summary}', flush=True)
    if bag is not None and codes.get('record') == 0:
        from neurodyn_nav.bag import report
        figure = out / f'{name}_{stamp}.png'
        report.main([str(bag), '--plot', str(figure)])
    return 0 if code == 0 else 1
