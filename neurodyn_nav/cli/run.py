"""``neurodyn-nav run SCENARIO.yaml``: the headless runner (JSON result, PNG figure, summary)."""

import argparse
import json
import pathlib
import sys

from neurodyn_nav.core.config import load_params, packaged_params
from neurodyn_nav.core.runner import run
from neurodyn_nav.core.scenario import load_scenario


def summary(result):
    """Return the one-paragraph summary of a run."""
    status = 'reached the goal' if result['reached'] else (
        'found the goal unreachable' if result['unreachable'] else 'did not reach the goal')
    text = (f"{result['scenario']} ({result['tracking']} tracking): the robot {status} after "
            f"{result['steps']} steps, {'with' if result['collided'] else 'without'} a collision; "
            f"path length {result['path_length']:.2f} m; {result['planner']['iterations']} "
            f"network updates at {result['planner']['ms_per_update']:.2f} ms each over "
            f"{result['planner']['neurons']} neurons; wall time {result['wall_time_s']:.2f} s.")
    if result.get('tracking_metrics'):
        m = result['tracking_metrics']
        text += (f" Tracking: RMS lateral error {m['rms_lateral_error']:.3f} m, max "
                 f"{m['max_lateral_error']:.3f} m, max |du2/ds| {m['max_du2_ds']:.3f}.")
    if result['events']:
        text += f" Events fired: {len(result['events'])}."
    if result.get('recoveries'):
        text += (' Recoveries (no progress, backed up and replanned): '
                 f"{result['recoveries']}.")
    return text


def public(result):
    """Return the JSON-serialisable part of a result."""
    return {k: v for k, v in result.items() if not k.startswith('_')}


def main(argv=None):
    """Run a scenario; exit 0 when the run finished (reached or not), 2 on bad input."""
    parser = argparse.ArgumentParser(prog='neurodyn-nav run', description=__doc__)
    parser.add_argument('scenario', help='scenario YAML file')
    parser.add_argument('--json', metavar='OUT.json', help='write the result as JSON')
    parser.add_argument('--plot', metavar='OUT.png', help='write the figure')
    parser.add_argument('--params', metavar='FILE.yaml',
                        help='parameter file (config/neurodyn_nav.yaml format; default: the '
                        'packaged one, as the nodes)')
    parser.add_argument('--tracking', choices=('none', 'neural', 'conventional'),
                        default='none', help='none: move exactly to each command location')
    parser.add_argument('--updates-per-step', type=int, default=None,
                        help='network updates per command step')
    args = parser.parse_args(argv)
    try:
        params = load_params(args.params) if args.params else packaged_params()
        options = params.run_options
        options.tracking = args.tracking
        if args.updates_per_step is not None:
            options.updates_per_step = args.updates_per_step
        scenario = load_scenario(args.scenario)
        result = run(scenario, field_params=params.field, options=options,
                     tracking_params=params.tracking, car_params=params.car)
    except (ValueError, OSError) as error:
        print(f'neurodyn-nav run: error: {error}', file=sys.stderr)
        return 2
    print(summary(result))
    try:
        if args.json:
            pathlib.Path(args.json).write_text(json.dumps(public(result), indent=1))
        if args.plot:
            from neurodyn_nav.figures.draw import plot_run
            plot_run(result, args.plot)
    except OSError as error:  # a folder that does not exist, a disk that is full
        print(f'neurodyn-nav run: error: cannot write the result: {error}', file=sys.stderr)
        return 2
    return 0
