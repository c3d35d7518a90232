# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Hostile YAML as a parameter or scenario file: exit 2 with one line naming it, never a hang.

Issue 24, case 12. Each file is written into ``tmp_path`` and given to the
real programs as processes: ``navprop-node --ros-args --params-file F`` (the
node's start, :func:`navprop_ros.node.main.check_arguments`),
``navprop-replay --params F``, ``navprop-outages --params F`` and
``navprop-tune --params F``, and as a scenario to ``navprop-simulate``. Each
must end (``timeout=30``: a hang fails the test instead of stalling it) with
exit status 2, no traceback and one error line naming the file; the node and
the tools give the same message, as they judge a file with one function
(:func:`navprop_ros.pipeline.params.load_params_file`).
"""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
HEAD = 'navprop:\n  ros__parameters:\n'


def _bomb(indent: str = '') -> str:
    """Return a "billion laughs": ten levels of nine aliases each (9**9 copies expanded)."""
    lines = [f'{indent}l0: &l0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    lines += [f'{indent}l{k}: &l{k} [' + ', '.join([f'*l{k - 1}'] * 9) + ']'
              for k in range(1, 10)]
    return '\n'.join(lines) + '\n'


def _nested(levels: int) -> str:
    return '{a: ' * levels + '1' + '}' * levels


def _params_file(tmp_path: Path, case: str) -> tuple[Path, str]:
    """Write one hostile parameter file; return it and the expected message after its name."""
    path = tmp_path / f'{case}.yaml'
    if case == 'alias_bomb':
        path.write_text(HEAD + _bomb('    '))
        assert len(path.read_bytes()) < 1000  # the bomb is 948 bytes
        return path, ':4: aliases are not supported (as in rcl)'
    if case == 'deep':
        path.write_text(HEAD + f'    x: {_nested(40)}\n')
        return path, ':3: nested deeper than 32 levels'
    if case == 'very_deep':  # beyond libyaml's own limit: refused while scanning
        path.write_text(HEAD + '    x: ' + '[' * 200_000 + ']' * 200_000 + '\n')
        return path, ':3: not YAML: exceeded maximum nesting depth'
    if case == 'huge_integer':
        path.write_text(HEAD + '    imu_timeout_s: ' + '9' * 100_000 + '\n')
        return path, f": imu_timeout_s: expected a number, got '{'9' * 59}... (100002 characters)"
    if case == 'invalid_utf8':
        path.write_bytes(HEAD.encode() + b'    frame_id: "\xff\xfe"\n')
        return path, ': not UTF-8 text (byte 43)'
    if case == 'many_nodes':  # under 1 MiB, half a million scalars (64 s to parse by PyYAML)
        count = ((1 << 20) - len(HEAD) - 20) // 2
        path.write_text(HEAD + '    x: [' + ','.join(['1'] * count) + ']\n')
        return path, ':3: more than 10000 YAML nodes (a parameter file has a few hundred)'
    assert case == 'oversize'  # 121 MB as in the issue, sparse: only the first MiB is read
    with path.open('wb') as stream:
        stream.write(HEAD.encode())
        stream.truncate(121 << 20)
    return path, ': larger than 1048576 bytes; not a parameter file'


PARAMS_CASES = ['alias_bomb', 'deep', 'very_deep', 'huge_integer', 'invalid_utf8', 'many_nodes',
                'oversize']

#: program -> its arguments around the parameter file
PROGRAMS = {
    'navprop-node': ['--ros-args', '--params-file', '{params}'],
    'navprop-replay': ['bags/survey', '--params', '{params}', '--out', '{out}'],
    'navprop-outages': ['bags/fixes', '--params', '{params}', '--out', '{out}'],
    'navprop-tune': ['bags/fixes', '--params', '{params}'],
}


def _env() -> dict[str, str]:
    return dict(os.environ, ROS_DOMAIN_ID=str(170 + os.getpid() % 50))


def _refusal(program: str, argv: list[str]) -> str:
    """Run ``program``; assert it ended with exit 2 in one error line; return its message."""
    proc = subprocess.run([str(BIN / program), *argv], cwd=ROOT, capture_output=True,
                          text=True, timeout=30, env=_env())  # a hang: TimeoutExpired, a failure
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert 'Traceback' not in proc.stderr, proc.stderr[-2000:]
    lines = [line for line in proc.stderr.splitlines() if line.startswith(f'{program}: error: ')]
    assert len(lines) == 1, proc.stderr[-2000:]
    assert len(lines[0]) < 400  # a refused megabyte is not repeated whole
    return lines[0].removeprefix(f'{program}: error: ')


@pytest.mark.parametrize('case', PARAMS_CASES)
def test_hostile_parameter_file_is_refused_alike_by_node_and_tools(tmp_path, case):
    """The node's start and every tool reading --params: exit 2, one message naming the file."""
    path, tail = _params_file(tmp_path, case)
    before = path.stat().st_size
    programs = PROGRAMS if case in ('alias_bomb', 'many_nodes') else \
        {k: PROGRAMS[k] for k in ('navprop-node', 'navprop-replay')}
    for program, args in programs.items():
        argv = [a.format(params=path, out=tmp_path / 'out') for a in args]
        assert _refusal(program, argv) == f'parameters: {path}{tail}', program
    assert path.stat().st_size == before and not (tmp_path / 'out').exists()


def _scenario(tmp_path: Path, case: str) -> tuple[Path, str]:
    path = tmp_path / f'{case}.yaml'
    short = (ROOT / 'test' / 'data' / 'short_scenario.yaml').read_text()
    text, tail = {
        'alias_bomb': (_bomb(), 'line 2, column 10: aliases are not supported (as in rcl)'),
        'deep': (f'x: {_nested(40)}\n' + short, 'line 1, column 129: nested deeper than 32 '
                                                'levels'),
        'very_deep': ('x: ' + '[' * 200_000 + ']' * 200_000 + '\n',
                      'column 1003: exceeded maximum nesting depth'),
        'huge_integer': (short + 'seed2: ' + '9' * 100_000 + '\n',
                         'an integer of 100000 characters is refused (at most 64)'),
        'sexagesimal': ('x: ' + ':'.join(['1'] * 300_000) + '\n' + short,
                        'line 1, column 4: an integer of 599999 characters is refused'),
        'many_nodes': ('x: [' + ','.join(['1'] * 400_000) + ']\n' + short,
                       'line 1, column 19999: more than 10000 YAML nodes'),
        'bad_date': ('when: 2024-13-45\n' + short, 'month must be in 1..12'),
    }[case]
    path.write_text(text)
    return path, tail


@pytest.mark.parametrize('case', ['alias_bomb', 'deep', 'very_deep', 'huge_integer',
                                  'sexagesimal', 'many_nodes', 'bad_date'])
def test_hostile_scenario_is_refused(tmp_path, case):
    """navprop-simulate: the parameter files' limits, by the same functions; no bag written."""
    path, tail = _scenario(tmp_path, case)
    message = _refusal('navprop-simulate', [str(path), '--out', str(tmp_path / 'bag')])
    assert message.startswith(f'{path}: cannot read the scenario: ') and tail in message, message
    assert not (tmp_path / 'bag').exists()
