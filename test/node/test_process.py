# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The node as a process: colcon install, clean signals, bad parameters exit 2."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def _start(cmd, env=None, shell=False):
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=env, shell=shell, executable='/bin/bash' if shell else None,
                            start_new_session=True)


def _wait_for_line(proc, needle, timeout=30.0):
    deadline = time.monotonic() + timeout
    lines = []
    os.set_blocking(proc.stdout.fileno(), False)
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if line:
            lines.append(line)
            if needle in line:
                return lines
        elif proc.poll() is not None:
            break
        else:
            time.sleep(0.05)
    raise AssertionError(f'{needle!r} not seen; output:\n' + ''.join(lines))


def _env():
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(120 + os.getpid() % 50)
    return env


@pytest.fixture(scope='module')
def colcon_install(tmp_path_factory):
    """Build the package with colcon in a scratch workspace; return the workspace."""
    ws = tmp_path_factory.mktemp('ws')
    (ws / 'src').mkdir()
    files = subprocess.run(['git', 'ls-files', '-co', '--exclude-standard'], cwd=REPO,
                           capture_output=True, text=True, check=True).stdout.split()
    for name in files:
        src = REPO / name
        if src.is_file():
            dst = ws / 'src' / 'navprop_ros' / name
            dst.parent.mkdir(parents=True, exist_ok=True)
            dst.write_bytes(src.read_bytes())
    env = dict(os.environ)
    env['PATH'] = f'{Path(sys.executable).parent}:{env["PATH"]}'
    subprocess.run(['colcon', 'build', '--packages-select', 'navprop_ros'], cwd=ws, env=env,
                   check=True, capture_output=True, timeout=300)
    return ws


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_colcon_installed_node_runs_and_exits_cleanly(colcon_install, sig):
    """``. install/setup.bash`` then the installed ``navprop_node``; SIGINT/SIGTERM exit 0.

    ``lib/navprop_ros`` is not on PATH in ROS 2 (``ros2 run`` looks there), so
    the executable is run by its path, as ``ros2 run navprop_ros navprop_node``
    would.
    """
    exe = colcon_install / 'install' / 'navprop_ros' / 'lib' / 'navprop_ros' / 'navprop_node'
    assert exe.exists()
    env = _env()
    env['PATH'] = f'{Path(sys.executable).parent}:{env["PATH"]}'
    proc = _start(f'cd {colcon_install} && . install/setup.bash && exec {exe} '
                  f'--ros-args --params-file install/navprop_ros/share/navprop_ros/config/'
                  f'navprop.yaml', env=env, shell=True)
    try:
        _wait_for_line(proc, 'model full')
        proc.send_signal(sig)
        assert proc.wait(timeout=20) == 0
    finally:
        if proc.poll() is None:
            proc.kill()


@pytest.mark.parametrize('arg,needle', [
    ('alert.threshold_m:=-1.0', 'alert.threshold_m'),
    ('model:=kalman', 'model'),
    ('triad.matrix:=[1.0,0.2,0.0,0.0,1.0,0.0,0.0,0.0,1.0]', 'triad.matrix'),
])
def test_bad_parameter_at_start_exits_2_naming_the_key(arg, needle):
    """A bad parameter at start: exit status 2 and a message naming the key."""
    proc = subprocess.run([sys.executable, '-m', 'navprop_ros.node', '--ros-args', '-p', arg],
                          capture_output=True, text=True, timeout=60, env=_env())
    assert proc.returncode == 2, proc.stderr
    assert needle in proc.stderr
    assert 'Traceback' not in proc.stderr
