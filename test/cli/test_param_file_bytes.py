# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""A parameter file that is not UTF-8: every program that reads one exits 2 with one line."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent


@pytest.mark.parametrize('program,args', [
    ('navprop-node', ['--ros-args', '--params-file', '{params}']),
    ('navprop-replay', ['bags/survey', '--params', '{params}', '--out', '{out}']),
    ('navprop-tune', ['bags/fixes', '--reference', 'fix', '--params', '{params}']),
    ('navprop-outages', ['bags/fixes', '--params', '{params}', '--out', '{out}']),
])
def test_latin1_parameter_file_is_exit_2_naming_the_file(tmp_path, program, args):
    """The same message from the node and the tools: the file and the first bad byte."""
    params = tmp_path / 'latin.yaml'
    params.write_bytes('/**:\n  ros__parameters:\n    frame_id: "caf\xe9"\n'.encode('latin-1'))
    argv = [a.format(params=params, out=tmp_path / 'out') for a in args]
    proc = subprocess.run([str(BIN / program), *argv], cwd=ROOT, capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 2, proc.stderr
    assert 'Traceback' not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert lines[-1] == f'{program}: error: parameters: {params}: not UTF-8 text (byte 42)'
