"""
The ``neurodyn-nav`` command: one entry point, a sub-command per job.

Each sub-command lives in its own module and exposes ``main(argv) -> int``; this module only
dispatches, so that importing it stays cheap (no rclpy unless the sub-command needs it).
"""

import importlib
import sys

_COMMANDS = {
    'run': ('neurodyn_nav.cli.run', 'headless closed loop on a scenario file (JSON + PNG)'),
    'demo': ('neurodyn_nav.cli.demo', 'the main demo (see README)'),
    'bench': ('neurodyn_nav.cli.bench', 'planner and controller benchmarks that print figures'),
    'suite': ('neurodyn_nav.cli.suite', 'closed loop over 100+ generated worlds (a table)'),
    'figures': ('neurodyn_nav.cli.figures', 'write the documentation figures'),
    'bag-report': ('neurodyn_nav.bag.report', 'summarise and plot a rosbag2 bag (no rclpy)'),
    'bag-reindex': ('neurodyn_nav.bag.reindex',
                    'rebuild a killed recording into a bag that opens (no rclpy)'),
    'reproduce': ('neurodyn_nav.cli.reproduce', 'run a recorded bag again, compare the two runs'),
    'soak': ('neurodyn_nav.cli.soak', 'many recorded scenario runs through the ROS system'),
}


def _usage():
    lines = ['usage: neurodyn-nav COMMAND [ARGS...]', '', 'commands:']
    for name, (_, text) in _COMMANDS.items():
        lines.append(f'  {name:<12} {text}')
    lines.append('')
    lines.append("'neurodyn-nav COMMAND --help' gives each command's options.")
    return '\n'.join(lines)


def main(argv=None):
    """Dispatch to a sub-command; return its exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ('-h', '--help'):
        print(_usage())
        return 0 if argv else 2
    name, rest = argv[0], argv[1:]
    if name not in _COMMANDS:
        print(f"neurodyn-nav: unknown command '{name}'\n\n{_usage()}", file=sys.stderr)
        return 2
    try:
        module = importlib.import_module(_COMMANDS[name][0])
    except ModuleNotFoundError as error:  # demo, reproduce, soak need ROS 2 (rclpy, messages)
        print(f"neurodyn-nav {name}: error: needs the Python module '{error.name}', which is not "
              'installed: source ROS 2 Jazzy and this workspace (source install/setup.bash), or '
              'use the Makefile, whose venv has everything', file=sys.stderr)
        return 2
    return int(module.main(rest) or 0)


if __name__ == '__main__':
    sys.exit(main())
