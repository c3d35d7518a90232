# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Start ``navprop-node`` as its own process and read whether it ran or refused to."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from navprop_ros.replay.live_demo import stop_node

__all__ = ['command', 'node_env', 'node_verdict', 'stop']

BIN = Path(sys.executable).parent


def node_env():
    """Return the environment of a node process: a ROS domain of this test process's own."""
    return dict(os.environ, ROS_DOMAIN_ID=str(170 + os.getpid() % 50))


def node_verdict(args):
    """Start the node with ``--ros-args *args``; return (0, '') once it runs, else its exit.

    A node that starts (it logs ``model ...``) is stopped with SIGINT and must
    exit 0; one that does not is waited for and its status and whole output
    (stdout and stderr) are returned.
    """
    proc = subprocess.Popen([str(BIN / 'navprop-node'), '--ros-args', *args],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=node_env(), start_new_session=True)
    out = []
    try:
        os.set_blocking(proc.stdout.fileno(), False)
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline and proc.poll() is None:
            line = proc.stdout.readline()
            out.append(line)
            if ']: model ' in line:  # the logger is the node's name: navprop, robot1.navprop
                proc.send_signal(signal.SIGINT)
                assert proc.wait(timeout=20) == 0
                return 0, ''
            if not line:
                time.sleep(0.05)
        proc.wait(timeout=20)
        out.append(proc.stdout.read() or '')
        return proc.returncode, ''.join(out)
    finally:
        if proc.poll() is None:
            proc.kill()


def command(name):
    """Return the console script ``name``, or its module run by this interpreter."""
    exe = BIN / name
    if exe.exists():
        return [str(exe)]
    module = {'navprop-node': 'navprop_ros.node', 'navprop-replay': 'navprop_ros.cli.replay'}
    return [sys.executable, '-m', module[name]]


def stop(proc):
    """Stop a node process as the live demo does; return what it printed."""
    stop_node(proc)
    return proc.stdout.read() if proc.stdout else ''
