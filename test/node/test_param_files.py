# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The node process and navprop-replay judge the same parameter files the same way.

Each file is the shipped ``config/jackal.yaml`` plus one change; the real
node (``navprop-node --ros-args --params-file F`` on a domain of this test
process) and ``navprop-replay`` of the bundled Jackal bag must agree: both
accept it (the node starts, the replay exits 0), or both exit 2 with the same
message after ``error:``.
"""

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from node_process import node_env, node_verdict

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
JACKAL = ROOT / 'bags' / 'jackal_imu_odom.bag'
JACKAL_REMAP = ['--remap', 'imu:=/imu/data', '--remap', 'odom:=/jackal_velocity_controller/odom']

#: case -> (change to config/jackal.yaml's ros__parameters, expected message tail or None)
CASES = {
    'as_shipped': ({}, None),
    'integers': ({'alert': {'threshold_m': 1000}, 'sources': {'accel_bias_ug': [50, 50, 50]}},
                 None),
    'typo': ({'alert': {'treshold_m': 1000.0}}, 'alert.treshold_m: unknown parameter'),
    'negative_sigma': ({'sources': {'gyro_bias_dph': [-0.01, 0.01, 0.01]}},
                       'sources.gyro_bias_dph[0]: -0.01 is negative; a 1-sigma must be >= 0'),
    'negative_integer': ({'alert': {'threshold_m': -1}},
                         'alert.threshold_m: -1 is below the minimum 0.001'),
    'string': ({'alert': {'threshold_m': '1000'}},
               "alert.threshold_m: expected a number, got '1000'"),
    'out_of_range': ({'alert': {'probability': 0.3}},
                     'alert.probability: 0.3 is below the minimum 0.5'),
    'unknown_section': ({'alerts': {'threshold_m': 1000.0}},
                        'alerts.threshold_m: unknown parameter'),
    'renamed': ({'alert': {'use_envelope': True}},
                "alert.use_envelope: renamed: use alert.quantity: 'bound' (was use_envelope: "
                "true) or 'radius' (was false)"),
    'inconsistent': ({'alert': {'warn_before_s': 9000.0}},
                     'alert.warn_before_s: 9000 exceeds alert.lookahead_s = 7200'),
    'other_node_only': ('navprp', "no 'navprop: ros__parameters:' section for node /navprop "
                                  "(sections: 'navprp'; '/**' applies to every node)"),
}

#: case -> (the node's section name, node remaps, the tools' options); the file is written as
#: text with exponent floats, as a user writes noise densities (rcl reads them as doubles)
NAMED = {
    'exponents': ('navprop', [], []),
    'namespaced': ('/robot1/navprop', ['-r', '__ns:=/robot1'], ['--namespace', '/robot1']),
    'renamed': ('nav2', ['-r', '__node:=nav2'], ['--node-name', 'nav2']),
    'wildcard_namespace': ('/*/navprop', ['-r', '__ns:=/robot2'], ['--namespace', '/robot2']),
}
EXPONENT_LINES = ('    alert:\n      threshold_m: 1e4\n'
                  '    sources:\n      gyro_bias_dph: [1e-2, 1e-2, 1.0e-2]\n')


def _write(tmp_path: Path, case: str) -> Path:
    change, _ = CASES[case]
    tree = yaml.safe_load((ROOT / 'config' / 'jackal.yaml').read_text())
    if isinstance(change, str):  # the parameters under another node's name
        tree = {change: tree['navprop']}
    else:
        params = tree['navprop']['ros__parameters']
        for section, values in change.items():
            params.setdefault(section, {}).update(values)
    path = tmp_path / f'{case}.yaml'
    path.write_text(yaml.safe_dump(tree))
    return path


def _error_line(text: str, program: str) -> str:
    lines = [line for line in text.splitlines() if line.startswith(f'{program}: error: ')]
    assert len(lines) == 1, text
    return lines[0].removeprefix(f'{program}: error: ')


def _node_verdict(args: list[str]) -> tuple[int, str]:
    """Start the node; return (0, '') once it runs and stops on SIGINT, else (status, message)."""
    status, text = node_verdict(args)
    if status == 0:
        return 0, ''
    assert 'Traceback' not in text, text
    return status, _error_line(text, 'navprop-node')


def _replay_verdict(path: Path, out: Path) -> tuple[int, str]:
    proc = subprocess.run([str(BIN / 'navprop-replay'), str(JACKAL), '--params', str(path),
                           *JACKAL_REMAP, '--out', str(out)],
                          capture_output=True, text=True, timeout=300)
    assert 'Traceback' not in proc.stderr, proc.stderr
    if proc.returncode == 0:
        return 0, ''
    return proc.returncode, _error_line(proc.stderr, 'navprop-replay')


@pytest.mark.parametrize('case', sorted(CASES))
def test_node_and_replay_give_the_same_verdict_and_message(tmp_path, case):
    """Same file, same verdict: accepted by both, or exit 2 with one message naming the key."""
    path = _write(tmp_path, case)
    _, tail = CASES[case]
    node = _node_verdict(['--params-file', str(path)])
    replay = _replay_verdict(path, tmp_path / 'out')
    expected = (0, '') if tail is None else (2, f'parameters: {path}: {tail}')
    assert node == expected
    assert replay == expected


def _write_named(tmp_path: Path, section: str) -> Path:
    """config/jackal.yaml under another section name, with exponent floats added."""
    text = (ROOT / 'config' / 'jackal.yaml').read_text()
    text = text.replace('navprop:\n  ros__parameters:\n',
                        f'{section}:\n  ros__parameters:\n{EXPONENT_LINES}', 1)
    path = tmp_path / 'named.yaml'
    path.write_text(text)
    return path


@pytest.mark.parametrize('case', sorted(NAMED))
def test_node_and_replay_read_the_file_as_rcl_does(tmp_path, case):
    """Exponent floats and namespaced or renamed sections: both start, as rcl reads the file."""
    section, remaps, options = NAMED[case]
    path = _write_named(tmp_path, section)
    assert _node_verdict(['--params-file', str(path), *remaps]) == (0, '')
    proc = subprocess.run([str(BIN / 'navprop-replay'), str(JACKAL), '--params', str(path),
                           *JACKAL_REMAP, *options, '--out', str(tmp_path / 'out')],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    unnamed = subprocess.run([str(BIN / 'navprop-replay'), str(JACKAL), '--params', str(path),
                              *JACKAL_REMAP, '--out', str(tmp_path / 'out2')],
                             capture_output=True, text=True, timeout=300)
    assert (unnamed.returncode == 0) == (not options), unnamed.stderr


@pytest.mark.parametrize('arg,expected', [
    ('alert.treshold_m:=100.0', (2, 'parameters: alert.treshold_m: unknown parameter')),
    ('alert.use_envelope:=false', (2, "parameters: alert.use_envelope: renamed: use "
                                      "alert.quantity: 'bound' (was use_envelope: true) or "
                                      "'radius' (was false)")),
    ('alert.quantity:=radius', (0, '')),
    ('alert.threshold_m:=1000', (0, '')),
    ('sources.accel_bias_ug:=[50,50,50]', (0, '')),
    ('alert.threshold_m:=-1', (2, 'parameters: alert.threshold_m: -1 is below the minimum 0.001')),
    ('sources.gyro_bias_dph:=[-0.01,0.01,0.01]',
     (2, 'parameters: sources.gyro_bias_dph[0]: -0.01 is negative; a 1-sigma must be >= 0')),
])
def test_node_judges_dash_p_as_a_file_entry(arg, expected):
    """``-p`` overrides meet the same checks and messages (without a file name)."""
    assert _node_verdict(['-p', arg]) == expected


def test_ros_args_help_prints_usage_and_exits_2():
    """``navprop-node --ros-args --help``: the usage, status 2, no traceback."""
    proc = subprocess.run([str(BIN / 'navprop-node'), '--ros-args', '--help'],
                          capture_output=True, text=True, timeout=60, env=node_env())
    assert proc.returncode == 2
    assert proc.stderr.startswith('usage: navprop-node [-h] [--version] [--ros-args')
    assert 'Traceback' not in proc.stderr
    assert '--params-file' in proc.stderr and 'exit status' in proc.stderr
