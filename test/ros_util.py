"""Helpers for tests that start real node processes from the colcon install tree."""

import os
import pathlib
import subprocess
import sys

PACKAGE = 'neurodyn_nav'

_MODULES = {
    'planner': 'neurodyn_nav.ros.planner_node',
    'controller': 'neurodyn_nav.ros.controller_node',
    'simulator': 'neurodyn_nav.ros.simulator_node',
    'scenario': 'neurodyn_nav.ros.scenario_node',
    'obstacles': 'neurodyn_nav.ros.obstacles',
    'record': 'neurodyn_nav.bag.record',
    'replay': 'neurodyn_nav.bag.replay',
    'neurodyn-nav': 'neurodyn_nav.cli',
}


def install_prefix():
    """Return the install prefix of this package (from AMENT_PREFIX_PATH), or None."""
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix and (pathlib.Path(prefix) / 'lib' / PACKAGE).is_dir():
            return pathlib.Path(prefix)
    return None


def executable(name):
    """
    Return the argv prefix that runs executable ``name``.

    Under ``colcon test`` this is the console script in ``install/<pkg>/lib/<pkg>/`` (what
    ``ros2 run`` starts); a bare ``pytest`` in the source tree falls back to ``python -m``.
    """
    prefix = install_prefix()
    if prefix is not None:
        path = prefix / 'lib' / PACKAGE / name
        if path.is_file():
            return [str(path)]
    return [sys.executable, '-m', _MODULES[name]]


def share_dir():
    """Return the package's share directory (install tree), else the source tree's root."""
    prefix = install_prefix()
    if prefix is not None and (prefix / 'share' / PACKAGE).is_dir():
        return prefix / 'share' / PACKAGE
    return pathlib.Path(__file__).resolve().parent.parent


def start(name, *args, **kwargs):
    """Start executable ``name`` with ``args`` as a process with DDS kept on loopback."""
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.update(kwargs.pop('env', {}))
    return subprocess.Popen(executable(name) + [str(a) for a in args], env=env,
                            stdout=kwargs.pop('stdout', subprocess.PIPE),
                            stderr=kwargs.pop('stderr', subprocess.STDOUT), text=True, **kwargs)


def stop(process, timeout=10.0):
    """Stop a process with SIGINT (Ctrl-C), then SIGKILL; return (returncode, output)."""
    if process.poll() is None:
        process.send_signal(2)
        try:
            process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
    output = process.stdout.read() if process.stdout else ''
    return process.returncode, output
