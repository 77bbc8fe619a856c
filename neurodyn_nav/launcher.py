"""
A small launcher: the nodes of one run as processes (launch_ros is not installable here).

:class:`System` starts ``record`` (optional), ``simulator``, ``controller``, ``planner`` (managed
nodes with ``autostart: false``), the lifecycle ``manager`` that brings them up in that order,
and ``scenario`` (or, to reproduce a run, ``replay`` of its inputs) from the install tree (the
console scripts ``ros2 run`` would start) with the parameter file and per-node overrides, each
with DDS kept on this machine, and stops them in order: first the driver (or the replay) and
the planner, then the controller (its last command is a zero Twist), the simulator, and the
recorder last, so that the bag holds the whole run. The bag's metadata keeps the run's
parameters (``custom_data``, :data:`neurodyn_nav.bag.common.PARAMETERS_KEY`).
"""

import json
import os
import pathlib
import signal
import subprocess
import sys
import threading
import time

from neurodyn_nav.bag.common import PARAMETERS_KEY
from neurodyn_nav.ros.params import merge, node_arguments, NODES, read_params_file

PACKAGE = 'neurodyn_nav'
#: the managed nodes of a run, in the order the lifecycle manager brings them up
MANAGED = ('simulator', 'controller', 'planner')

_MODULES = {
    'planner': 'neurodyn_nav.ros.planner_node',
    'controller': 'neurodyn_nav.ros.controller_node',
    'simulator': 'neurodyn_nav.ros.simulator_node',
    'scenario': 'neurodyn_nav.ros.scenario_node',
    'manager': 'neurodyn_nav.ros.manager',
    'obstacles': 'neurodyn_nav.ros.obstacles',
    'obstacle_server': 'neurodyn_nav.ros.obstacle_server',
    'navigate': 'neurodyn_nav.ros.navigate',
    'record': 'neurodyn_nav.bag.record',
    'replay': 'neurodyn_nav.bag.replay',
    'neurodyn-nav': 'neurodyn_nav.cli',
}


def install_prefix():
    """Return this package's install prefix (from AMENT_PREFIX_PATH), or None."""
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix and (pathlib.Path(prefix) / 'lib' / PACKAGE).is_dir():
            return pathlib.Path(prefix)
    return None


def executable(name: str) -> list:
    """Return the argv prefix of executable ``name``: the console script, else ``python -m``."""
    prefix = install_prefix()
    if prefix is not None and (prefix / 'lib' / PACKAGE / name).is_file():
        return [str(prefix / 'lib' / PACKAGE / name)]
    return [sys.executable, '-m', _MODULES[name]]


def share_dir() -> pathlib.Path:
    """Return the package's share directory (install tree), else the source tree's root."""
    prefix = install_prefix()
    if prefix is not None and (prefix / 'share' / PACKAGE).is_dir():
        return prefix / 'share' / PACKAGE
    return pathlib.Path(__file__).resolve().parents[1]


def ros_environment() -> dict:
    """Return this process's environment with DDS discovery kept on this machine."""
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    env['PYTHONUNBUFFERED'] = '1'
    return env


def wait_for_log(path: pathlib.Path, process, *, since: int = 0,
                 timeout: float = 20.0) -> None:
    """
    Wait until ``process`` has logged past byte ``since`` of ``path`` (its node exists), or ended.

    The nodes start one after another: when their DDS participants came up together, a link
    between two of them was, now and then, never established (docs/ros.md, "The node tests").
    """
    deadline = time.monotonic() + timeout
    while path.stat().st_size <= since and process.poll() is None and \
            time.monotonic() < deadline:
        time.sleep(0.05)


class System:
    """The processes of one run; use as a context manager (stops everything on exit)."""

    def __init__(self, *, scenario, params_file, overrides: dict, log_dir,
                 bag=None, echo=None, replay=None) -> None:
        """
        Prepare a run of ``scenario`` (a file) with ``params_file`` and per-node ``overrides``.

        ``bag``: record the run into this new folder. ``log_dir``: each process's output goes
        to ``<log_dir>/<name>.log``. ``echo(line)`` gets the scenario driver's output lines.
        ``replay``: instead of the scenario driver, start ``replay`` with these arguments
        (``scenario`` is then None).
        """
        self.scenario = None if scenario is None else pathlib.Path(scenario)
        self.replay = replay
        self.params_file = pathlib.Path(params_file)
        self.overrides = overrides
        self.log_dir = pathlib.Path(log_dir)
        self.bag = None if bag is None else pathlib.Path(bag)
        self.echo = echo
        self.processes = {}  # name -> Popen
        self.result = None
        self.driver_output = []
        self._reader = None

    def _spawn(self, name: str, args: list, *, pipe: bool = False) -> subprocess.Popen:
        self.log_dir.mkdir(parents=True, exist_ok=True)
        log = open(self.log_dir / f'{name}.log', 'w')
        process = subprocess.Popen(
            executable(name) + [str(a) for a in args], env=ros_environment(),
            stdout=subprocess.PIPE if pipe else log, stderr=log, text=True,
            stdin=subprocess.DEVNULL, process_group=0)
        process.log = log
        self.processes[name] = process
        return process

    def parameters(self) -> dict:
        """Return the run's parameters ``{node: {name: value}}``: the file and the overrides."""
        return merge(read_params_file(self.params_file), self.overrides)

    def start(self) -> None:
        """Start the recorder (if any), the three nodes, the manager, the driver (or replay)."""
        if self.bag is not None:
            process = self._spawn('record', [
                '-o', self.bag,
                '--custom-data', f'{PARAMETERS_KEY}={json.dumps(self.parameters())}'])
            wait_for_log(pathlib.Path(process.log.name), process)
        managed = merge(self.overrides, {NODES[name]: {'autostart': False}
                                         for name in MANAGED})
        for name in MANAGED:
            process = self._spawn(name, node_arguments(NODES[name], self.params_file, managed))
            wait_for_log(pathlib.Path(process.log.name), process)
        # the lifecycle manager brings them up in order (configure all, then activate all)
        names = {'node_names': [NODES[name] for name in MANAGED], 'autostart': True}
        process = self._spawn('manager', node_arguments(
            NODES['manager'], self.params_file, merge(self.overrides, {NODES['manager']: names})))
        wait_for_log(pathlib.Path(process.log.name), process)
        if self.bag is not None:
            time.sleep(0.5)  # the recorder sees the nodes' publishers before the map goes out
        if self.replay is not None:
            self._spawn('replay', self.replay)
            return
        wait = ['--wait-for', 'recorder'] if self.bag is not None else []  # one-shots in the bag
        driver = self._spawn('scenario', [self.scenario, *wait] + node_arguments(
            NODES['scenario'], self.params_file, self.overrides), pipe=True)
        self._reader = threading.Thread(target=self._read_driver, args=(driver,), daemon=True)
        self._reader.start()

    def _read_driver(self, process) -> None:
        for line in process.stdout:
            line = line.rstrip('\n')
            self.driver_output.append(line)
            if line.startswith('{'):
                try:
                    self.result = json.loads(line)
                except ValueError:
                    pass
            if self.echo is not None:
                self.echo(line)

    def wait(self, timeout: float = None) -> int:
        """
        Wait until the scenario driver ends (or a node dies); return the driver's exit code.

        Returns None on ``timeout`` [s].
        """
        deadline = None if timeout is None else time.monotonic() + timeout
        driver = self.processes['scenario']
        while driver.poll() is None:
            self.check(but='scenario')
            if deadline is not None and time.monotonic() > deadline:
                return None
            time.sleep(0.1)
        self._reader.join(timeout=5.0)
        return driver.returncode

    def check(self, *, but: str = None) -> None:
        """
        Raise RuntimeError if a process (other than ``but``) has ended.

        :raises RuntimeError: naming the process, its exit code and its log.
        """
        for name, process in self.processes.items():
            if name != but and process.poll() is not None:
                raise RuntimeError(f'{name} exited with code {process.returncode}; see '
                                   f'{self.log_dir / (name + ".log")}')

    def stop(self, timeout: float = 10.0) -> dict:
        """
        Stop every process in order (recorder last); return their exit codes.

        SIGINT first (Ctrl-C), SIGTERM after ``timeout`` [s], SIGKILL after another; a second
        Ctrl-C meanwhile skips to SIGTERM, so that the recorder still closes its bag.
        """
        codes = {}
        for name in ('scenario', 'replay', 'manager', 'planner', 'controller', 'simulator',
                     'record'):
            process = self.processes.get(name)
            if process is None:
                continue
            for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
                if process.poll() is not None:
                    break
                process.send_signal(sig)
                try:
                    process.wait(timeout=timeout)
                except (subprocess.TimeoutExpired, KeyboardInterrupt):
                    continue
            process.wait()
            process.log.close()
            codes[name] = process.returncode
        return codes

    def __enter__(self) -> 'System':
        """Start the processes."""
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        """Stop the processes."""
        self.stop()
