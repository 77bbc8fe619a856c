"""Helpers for tests that start real node processes from the colcon install tree."""

import os
import subprocess

# One lookup of executables and shared files for the demo launcher and the tests.
from neurodyn_nav.launcher import executable, install_prefix, share_dir  # noqa: E402, F401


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
