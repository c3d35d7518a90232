# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``navprop-live-demo`` exits cleanly: the real node and the real demo on a DDS domain.

The demo's spin thread used to be left inside rcl when the interpreter
exited, which aborts the process ("terminate called without an active
exception", status 134) in about 2 of 3 runs. Three short runs must each
exit 0 with the node's budget printed and no abort on stderr.
"""

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_live_demo_exits_0_three_times():
    """Three runs of one simulated minute at 600x: status 0, a budget row, no abort."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(100 + os.getpid() % 50))
    for run in range(3):
        proc = subprocess.run([sys.executable, '-m', 'navprop_ros.cli.live_demo',
                               '--minutes', '1', '--speedup', '600'],
                              capture_output=True, text=True, timeout=120, cwd=ROOT, env=env)
        assert 'terminate called' not in proc.stderr, (run, proc.stderr)
        assert proc.returncode == 0, (run, proc.returncode, proc.stderr)
        rows = [line for line in proc.stdout.splitlines() if line.strip().startswith('0.')]
        assert rows, proc.stdout  # the node answered: a row of its budget at t = 0 min
        assert 'alert timeline:' in proc.stdout
