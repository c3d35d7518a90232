# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The tools never write over an input, and never write through a link under ``--out``.

Issue 24, cases 10 and 11, on real files and the real tools (each tool's
``main``, as its console script calls it):

- an output that is, holds or lies inside an input (a bag, ``--params``, a
  scenario, ``--runs``), also through a symbolic link, is refused with exit
  status 2 and a message naming both, even with ``--overwrite``; the input
  is byte-identical afterwards;
- an output file under ``--out`` that is a symbolic link to a file
  elsewhere, or a per-bag subdirectory that is a link, is refused with exit
  status 2 (also with ``--overwrite``); the file elsewhere is byte-identical.
"""

import ast
import hashlib
import importlib
import os
import shutil
from pathlib import Path

import pytest

from navprop_ros.bags.output_dirs import open_output, write_output
from navprop_ros.errors import OutputPathError

ROOT = Path(__file__).resolve().parents[2]
REPORT_RUN = ROOT / 'bags' / 'report_run'
PARAMS = ROOT / 'config' / 'rover_datasheet.yaml'
SCENARIO = ROOT / 'test' / 'data' / 'short_scenario.yaml'
RUNS = ROOT / 'navprop_ros' / 'data' / 'table2_calibration.csv'


def _digest(path: Path) -> dict[str, str]:
    """Return each file's SHA-256 under ``path`` (or of ``path``), by relative name."""
    files = sorted(p for p in path.rglob('*') if p.is_file()) if path.is_dir() else [path]
    return {str(p.relative_to(path) if path.is_dir() else p.name):
            hashlib.sha256(p.read_bytes()).hexdigest() for p in files}


def _main(module: str, argv: list, capsys) -> tuple[int, str]:
    status = importlib.import_module(module).main([str(a) for a in argv])
    err = capsys.readouterr().err
    assert 'Traceback' not in err
    return status, err


def _error(err: str, prog: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f'{prog}: error: '), err
    return lines[0]


def _bag_in(directory: Path, name: str = 'mybag') -> Path:
    directory.mkdir(parents=True, exist_ok=True)
    return Path(shutil.copytree(REPORT_RUN, directory / name))


# --- case 10: an input is never under, equal to or around an output ----------------------------

def test_replay_refuses_out_holding_the_bag_even_with_overwrite(tmp_path, capsys, monkeypatch):
    """The issue's run: ``navprop-replay out/replay/outputs`` with the default ``--out``."""
    monkeypatch.chdir(tmp_path)
    bag = _bag_in(tmp_path / 'out' / 'replay', 'outputs')
    before = _digest(bag)
    for extra in ([], ['--overwrite']):
        status, err = _main('navprop_ros.cli.replay', ['out/replay/outputs', *extra], capsys)
        assert status == 2
        line = _error(err, 'navprop-replay')
        if extra:  # without --overwrite the non-empty --out is refused first, also safe
            assert line == ('navprop-replay: error: --out out/replay: holds the input '
                            'out/replay/outputs; an input is never written over, replaced or '
                            'deleted (not even with --overwrite): name another --out')
        assert _digest(bag) == before
    assert sorted(p.name for p in (tmp_path / 'out' / 'replay').iterdir()) == ['outputs']


@pytest.mark.parametrize('where', ['equal', 'inside', 'through_link', 'params_in_out'])
def test_replay_refuses_every_overlap(tmp_path, capsys, where):
    """--out the bag itself, inside it, holding it through a link, holding --params."""
    bag = _bag_in(tmp_path / 'data')
    params = tmp_path / 'out' / 'params.yaml'
    argv = [bag]
    if where == 'equal':
        out, relation, inp = bag, 'is', bag
    elif where == 'inside':
        out, relation, inp = bag / 'replayed', 'is inside', bag
    elif where == 'through_link':
        out = tmp_path / 'link'
        out.symlink_to(tmp_path / 'data')
        relation, inp = 'holds', bag
    else:
        params.parent.mkdir()
        shutil.copy(PARAMS, params)
        out, relation, inp = tmp_path / 'out', 'holds', params
        argv += ['--params', params, '--remap', 'imu:=/imu/data_raw']
    before = _digest(tmp_path / 'data'), _digest(params) if params.exists() else None
    status, err = _main('navprop_ros.cli.replay', [*argv, '--out', out, '--overwrite'], capsys)
    assert status == 2
    line = _error(err, 'navprop-replay')
    assert f'--out {out}: {relation} the input {inp};' in line
    assert (_digest(tmp_path / 'data'), _digest(params) if params.exists() else None) == before


def test_multi_bag_replay_refuses_a_bag_under_out(tmp_path, capsys):
    """Two bags into one --out: the second bag lies in --out; refused, both bags intact."""
    out = tmp_path / 'out'
    first = _bag_in(tmp_path / 'data', 'first')
    second = _bag_in(out, 'second')
    before = _digest(first), _digest(second)
    status, err = _main('navprop_ros.cli.replay',
                        [first, second, '--out', out, '--overwrite'], capsys)
    assert status == 2
    assert f'--out {out}: holds the input {second};' in _error(err, 'navprop-replay')
    assert (_digest(first), _digest(second)) == before


#: every other writer: (module, argv with {bag} {params} {scenario} {runs} {out}, the input
#: that lies in the output, how the output relates to it)
_OTHERS = [
    ('navprop_ros.cli.allan', ['{out}/bag', '--out', '{out}', '--overwrite'], 'bag', 'holds'),
    ('navprop_ros.cli.outages', ['{bag}', '--params', '{out}/p.yaml', '--out', '{out}',
                                 '--overwrite'], 'params', 'holds'),
    ('navprop_ros.cli.tune', ['{bag}', '--params', '{params}', '--out', '{params}',
                              '--overwrite'], 'params', 'is'),
    ('navprop_ros.cli.tune', ['{bag}', '--params', '{params}', '--outages', '10', '--out',
                              '{params}', '--overwrite'], 'params', 'is'),
    ('navprop_ros.cli.simulate', ['{out}/s.yaml', '--out', '{out}', '--overwrite'], 'scenario',
     'holds'),
    ('navprop_ros.cli.table', ['--runs', '{out}/runs.csv', '--plot', '{out}'], 'runs', 'holds'),
]


@pytest.mark.parametrize('module,argv,kind,relation', _OTHERS)
def test_every_writer_refuses_an_input_in_its_output(tmp_path, capsys, module, argv, kind,
                                                     relation):
    """allan, outages, tune, simulate, table: exit 2 naming both paths; the input intact."""
    out = tmp_path / 'out'
    out.mkdir()
    params = tmp_path / 'p.yaml'
    shutil.copy(PARAMS, params)
    inputs = {'bag': out / 'bag', 'params': out / 'p.yaml' if 'outages' in module else params,
              'scenario': out / 's.yaml', 'runs': out / 'runs.csv'}
    shutil.copytree(REPORT_RUN, inputs['bag'])
    shutil.copytree(REPORT_RUN, tmp_path / 'bag')
    shutil.copy(PARAMS, out / 'p.yaml')
    shutil.copy(SCENARIO, inputs['scenario'])
    shutil.copy(RUNS, inputs['runs'])
    before = _digest(tmp_path)
    values = {'bag': tmp_path / 'bag', 'params': params, 'out': out}
    status, err = _main(module, [a.format(**values) for a in argv], capsys)
    assert status == 2
    line = _error(err, 'navprop-' + module.rsplit('.', 1)[1])
    option = '--plot' if 'table' in module else '--out'
    target = params if kind == 'params' and 'tune' in module else out
    assert f'{option} {target}: {relation} the input {inputs[kind]};' in line, line
    assert _digest(tmp_path) == before


# --- case 11: never written through a link -----------------------------------------------------

@pytest.mark.parametrize('module,argv,name', [
    ('navprop_ros.cli.replay', [REPORT_RUN], 'budget.csv'),
    ('navprop_ros.cli.replay', [REPORT_RUN], 'summary.txt'),
    ('navprop_ros.cli.outages', [REPORT_RUN, '--params', PARAMS], 'summary.txt'),
    ('navprop_ros.cli.allan', [REPORT_RUN], 'allan.yaml'),
])
def test_symlinked_output_file_is_refused(tmp_path, capsys, module, argv, name):
    """An output under --out that links to a file elsewhere: exit 2; the file elsewhere kept."""
    victim = tmp_path / 'elsewhere' / 'precious.txt'
    victim.parent.mkdir()
    victim.write_text('the user\'s own file\n')
    out = tmp_path / 'out'
    out.mkdir()
    (out / name).symlink_to(victim)
    for extra in ([], ['--overwrite']):
        status, err = _main(module, [*argv, '--out', out, *extra], capsys)
        assert status == 2
        line = _error(err, 'navprop-' + module.rsplit('.', 1)[1])
        if extra:
            assert f'{out / name}: a symbolic link; an output is never written through one' \
                in line
        assert victim.read_text() == 'the user\'s own file\n'
        assert (out / name).is_symlink()


def test_symlinked_tune_out_is_refused(tmp_path, capsys):
    """``navprop-tune --out`` a link to a file elsewhere: exit 2, the file kept."""
    victim = tmp_path / 'precious.yaml'
    victim.write_text('keep: me\n')
    link = tmp_path / 'tuned.yaml'
    link.symlink_to(victim)
    status, err = _main('navprop_ros.cli.tune',
                        [REPORT_RUN, '--out', link, '--overwrite'], capsys)
    assert status == 2
    assert f'--out {link}: a symbolic link' in _error(err, 'navprop-tune')
    assert victim.read_text() == 'keep: me\n'


def test_demo_plot_through_a_link_is_refused_when_written(tmp_path, capsys):
    """navprop-demo's plots are named as they are drawn: the write itself refuses the link."""
    victim = tmp_path / 'precious.png'
    victim.write_bytes(b'not a plot')
    out = tmp_path / 'out'
    out.mkdir()
    (out / 'run_602.png').symlink_to(victim)
    status, err = _main('navprop_ros.cli.demo', ['--out', out, '--overwrite'], capsys)
    assert status == 2
    assert _error(err, 'navprop-demo') == (
        f'navprop-demo: error: {out / "run_602.png"}: a symbolic link; an output is never '
        f'written through one: remove it or name another --out')
    assert victim.read_bytes() == b'not a plot'


@pytest.mark.parametrize('target', ['escapes', 'inside'])
def test_symlinked_per_bag_subdirectory_is_refused(tmp_path, capsys, target):
    """Two bags: ``--out/<bag>`` a link (out of --out, or to a sibling): exit 2, nothing written."""
    first, second = _bag_in(tmp_path / 'a', 'first'), _bag_in(tmp_path / 'b', 'second')
    out = tmp_path / 'out'
    out.mkdir()
    elsewhere = tmp_path / 'elsewhere' if target == 'escapes' else out / 'other'
    elsewhere.mkdir()
    (out / 'first').symlink_to(elsewhere)
    status, err = _main('navprop_ros.cli.replay',
                        [first, second, '--out', out, '--overwrite'], capsys)
    assert status == 2
    line = _error(err, 'navprop-replay')
    assert 'first' in line and ('a symbolic link' in line or 'escapes' in line), line
    assert list(elsewhere.iterdir()) == []


def test_open_output_never_writes_through_a_link(tmp_path):
    """The one writer: a symbolic link refused; a hard link's other name keeps its bytes."""
    victim = tmp_path / 'victim'
    victim.write_bytes(b'outside')
    link = tmp_path / 'link'
    link.symlink_to(victim)
    with pytest.raises(OutputPathError, match='a symbolic link'):
        open_output(link)
    dangling = tmp_path / 'dangling'
    dangling.symlink_to(tmp_path / 'nowhere')
    with pytest.raises(OutputPathError, match='a symbolic link'):
        write_output(dangling, 'x')
    assert not (tmp_path / 'nowhere').exists()
    hard = tmp_path / 'hard'
    os.link(victim, hard)
    write_output(hard, 'new output')
    assert victim.read_bytes() == b'outside' and hard.read_text() == 'new output'
    with pytest.raises(OutputPathError, match='not a file'):
        write_output(tmp_path, 'x')


_WRITE_CALLS = ('write_text', 'write_bytes', 'savefig')


def _direct_writes(source: str, where: str) -> list[str]:
    """Return each call in ``source`` that writes a file but not through output_dirs' helper."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if not isinstance(node, ast.Call):
            continue
        func = node.func
        name = func.attr if isinstance(func, ast.Attribute) else getattr(func, 'id', '')
        mode = next((a.value for a in node.args[1:2] if isinstance(a, ast.Constant)), None)
        mode = next((k.value.value for k in node.keywords if k.arg == 'mode'
                     and isinstance(k.value, ast.Constant)), mode)
        opens_for_writing = name == 'open' and isinstance(mode, str) and set(mode) & set('wax+')
        if name in _WRITE_CALLS or opens_for_writing:
            found.append(f'{where}:{node.lineno}: {name}')
    return found


def test_every_output_is_written_by_the_one_helper():
    """No write_text, write_bytes, savefig or open(..., 'w') outside bags/output_dirs.py."""
    helper = ROOT / 'navprop_ros' / 'bags' / 'output_dirs.py'
    found = [hit for path in sorted((ROOT / 'navprop_ros').rglob('*.py')) if path != helper
             for hit in _direct_writes(path.read_text(), str(path.relative_to(ROOT)))]
    assert found == []


def test_the_scan_finds_each_kind_of_direct_write():
    """The scan above sees every kind of direct write, so its empty result means something."""
    sample = ("path.write_text('x')\npath.write_bytes(b'x')\nfig.savefig(path)\n"
              "open(path, 'w')\npath.open(mode='ab')\nopen(path, 'rb')\npath.open()\n")
    assert _direct_writes(sample, 'sample') == [
        'sample:1: write_text', 'sample:2: write_bytes', 'sample:3: savefig', 'sample:4: open',
        'sample:5: open']
