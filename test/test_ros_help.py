"""``--help`` on every console script: its usage on stdout, exit 0, and no node on the graph."""

import os
import subprocess

import pytest
from ros_util import executable
from test_ros_static import console_scripts

NODE_STARTED = ('planner: ', 'controller: ', 'simulator: ')  # the first log line of each node


@pytest.mark.parametrize('name', sorted(console_scripts()))
@pytest.mark.parametrize('flag', ['--help', '-h'])
def test_help_prints_usage_and_exits_0(name, flag):
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    done = subprocess.run(executable(name) + [flag], env=env, capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 0, done.stderr
    assert 'usage:' in done.stdout, done.stdout
    assert 'Traceback' not in done.stdout + done.stderr
    # the node was never created: none of its start-up log lines
    assert not any(line in done.stdout + done.stderr for line in NODE_STARTED), done.stderr
