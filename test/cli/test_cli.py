# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Every console script: ``--version``, a plain-text ``--help`` with an example and exit statuses.

The scripts are read from setup.py's entry points and the version from
package.xml, so a new tool or a version bump is checked without editing
this test. Each tool's ``main`` is called in this process (argparse exits
with status 0 for ``--help`` and ``--version``), as its console script does.
"""

import importlib
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from navprop_ros.cli.common import add_remap, error_status, parse_tool_args, tool_parser
from navprop_ros.bags.errors import BagNotFoundError
from navprop_ros.errors import ToolError
from navprop_ros.evaluation.report_table import TableInputError

ROOT = Path(__file__).resolve().parents[2]
ENTRY = re.compile(r"'([\w-]+) = ([\w.]+):main_exit'")
SCRIPTS = sorted({(name, module) for name, module in ENTRY.findall(
    (ROOT / 'setup.py').read_text()) if name != 'navprop_node'})  # navprop_node: an alias


def _call(name, module, option, capsys):
    """Return ``(status, stdout)`` of ``name option`` run through the module's main."""
    main = importlib.import_module(module).main
    argv = [name, option] if module == 'navprop_ros.node.main' else [option]
    try:
        status = main(argv)
    except SystemExit as exc:
        status = exc.code
    return status, capsys.readouterr().out


def test_entry_points_found():
    """setup.py's listing was read (eight tools and the node)."""
    assert len(SCRIPTS) >= 9 and ('navprop-replay', 'navprop_ros.cli.replay') in SCRIPTS


@pytest.mark.parametrize('name,module', SCRIPTS)
def test_version(name, module, capsys):
    """``--version`` prints the name and package.xml's version, status 0."""
    version = ET.parse(ROOT / 'package.xml').getroot().findtext('version')
    status, out = _call(name, module, '--version', capsys)
    assert status == 0
    assert out.strip() == f'{name} (navprop_ros) {version}'


@pytest.mark.parametrize('name,module', SCRIPTS)
def test_help_plain_with_example_and_exit_statuses(name, module, capsys):
    """``--help``: no reST markup, an example running the tool itself, the exit statuses."""
    status, out = _call(name, module, '--help', capsys)
    assert status == 0
    assert out.startswith(f'usage: {name}')
    for markup in ('``', ':class:', ':func:', ':mod:', '`~'):
        assert markup not in out, (markup, out)
    example = out.split('example:', 1)[1]
    assert re.search(rf'^  {name} ', example, re.M), out
    statuses = out.split('exit status', 1)[1]
    assert re.search(r'\b0\b', statuses) and re.search(r'\b2\b', statuses), out


def test_defaults_shown_and_demo_says_what_it_does(capsys):
    """Defaults appear in the help; navprop-demo says it prints Table 2."""
    _, out = _call('navprop-replay', 'navprop_ros.cli.replay', '--help', capsys)
    assert '(default: out/replay)' in ' '.join(out.split())
    _, out = _call('navprop-demo', 'navprop_ros.cli.demo', '--help', capsys)
    assert "print the report's Table 2" in ' '.join(out.split())
    assert '(default: out/demo-table)' in out


def test_demo_out_file_is_refused_in_its_own_name(tmp_path, capsys):
    """``navprop-demo --out FILE``: exit 2, the message names navprop-demo and the file."""
    from navprop_ros.cli import demo
    target = tmp_path / 'a_file'
    target.write_text('not a directory')
    assert demo.main(['--out', str(target)]) == 2
    captured = capsys.readouterr()
    assert captured.err.startswith(f'navprop-demo: error: {target}: cannot create')
    assert 'navprop-table' not in captured.err and captured.out == ''
    assert target.read_text() == 'not a directory'


def _remap_parser():
    parser = tool_parser('probe', 'probe.', examples=['probe BAG'])
    parser.add_argument('bags', nargs='*', type=Path, metavar='BAG')
    add_remap(parser)
    return parser


@pytest.mark.parametrize('argv', [
    ['b1', '--remap', 'imu:=/imu/data', 'odom:=/odom'],
    ['b1', '--remap', 'imu:=/imu/data', '--remap', 'odom:=/odom'],
    ['--remap', 'imu:=/imu/data', 'odom:=/odom', 'b1'],
    ['--remap', 'imu:=/imu/data', 'b1', '--remap', 'odom:=/odom'],
])
def test_remap_several_rules_after_one_flag(argv):
    """Several rules after one flag equal one per flag; words after the rules are bags."""
    args = parse_tool_args(_remap_parser(), argv)
    assert args.remap == ['imu:=/imu/data', 'odom:=/odom']
    assert args.bags == [Path('b1')]


def test_remap_without_a_bag_is_a_usage_error(capsys):
    """All words taken as rules: the bag is missing, exit status 2 naming BAG."""
    with pytest.raises(SystemExit) as exc:
        parse_tool_args(_remap_parser(), ['--remap', 'imu:=/imu/data'])
    assert exc.value.code == 2
    assert 'required: BAG' in capsys.readouterr().err


class _Status3Error(ToolError):
    exit_status = 3


@pytest.mark.parametrize('exc,status', [
    (BagNotFoundError('/no/bag: no such bag'), 2),
    (TableInputError('runs.csv:row 2: bad'), 2),  # no exit_status: 2
    (_Status3Error('odd'), 3)])
def test_error_status_prints_one_line_and_returns_the_status(exc, status, capsys):
    """``PROG: error: MESSAGE`` on stderr only; the error's own exit status, else 2."""
    assert error_status('navprop-x', exc) == status
    out, err = capsys.readouterr()
    assert out == '' and err == f'navprop-x: error: {exc}\n'


_REPORT_RUN = ROOT / 'bags' / 'report_run'
#: every tool that writes, with its arguments before --out (the output is refused before the
#: bag or scenario is read, so each call is quick)
_WRITERS = [
    ('navprop-replay', 'navprop_ros.cli.replay', [_REPORT_RUN], 'dir'),
    ('navprop-tune', 'navprop_ros.cli.tune', [_REPORT_RUN], 'file'),
    ('navprop-tune', 'navprop_ros.cli.tune', [_REPORT_RUN, '--outages', '10', '--params',
                                              ROOT / 'config' / 'rover_datasheet.yaml'], 'file'),
    ('navprop-outages', 'navprop_ros.cli.outages',
     [_REPORT_RUN, '--params', ROOT / 'config' / 'rover_datasheet.yaml'], 'dir'),
    ('navprop-allan', 'navprop_ros.cli.allan', [_REPORT_RUN], 'dir'),
    ('navprop-simulate', 'navprop_ros.cli.simulate',
     [ROOT / 'config' / 'scenarios' / 'report_run.yaml'], 'dir'),
    ('navprop-demo', 'navprop_ros.cli.demo', [], 'dir'),
]


@pytest.mark.parametrize('name,module,argv,kind', _WRITERS)
def test_existing_output_refused_without_overwrite(name, module, argv, kind, tmp_path, capsys):
    """One rule: an existing non-empty --out is refused with exit 2 and left as it was."""
    out = tmp_path / 'earlier'
    if kind == 'dir':
        out.mkdir()
        (out / 'result.txt').write_text('an earlier run')
        kept = out / 'result.txt'
    else:
        out.write_text('an earlier run')
        kept = out
    main = importlib.import_module(module).main
    status = main([str(a) for a in argv] + ['--out', str(out)])
    err = capsys.readouterr().err
    assert status == 2, err
    assert err.startswith(f'{name}: error: --out {out}: ') and err.count('\n') == 1, err
    assert 'give --overwrite' in err
    assert kept.read_text() == 'an earlier run'
    assert sorted(p.name for p in tmp_path.iterdir()) == ['earlier']


@pytest.mark.parametrize('name,module,argv,kind', _WRITERS)
def test_every_writer_has_overwrite(name, module, argv, kind, capsys):
    """``--overwrite`` is in every writing tool's help."""
    status, out = _call(name, module, '--help', capsys)
    assert status == 0 and '--overwrite' in out


def test_makefile_demos_pass_overwrite():
    """``make demo`` and ``make demo-table`` write into the same directory every time."""
    text = (ROOT / 'Makefile').read_text()
    assert 'navprop-replay bags/report_run --out out/demo --overwrite' in text
    assert 'navprop-demo --overwrite' in text
