# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""navprop-table: the exact command-line interface, run as a subprocess."""

import csv
import io
import subprocess
import sys

import pytest

from navprop_ros.core.models.calibration import calibration_rows, RUN_COLUMNS

pytestmark = pytest.mark.colcon


def _run(*args):
    return subprocess.run([sys.executable, '-m', 'navprop_ros.cli.table', *args],
                          capture_output=True, text=True, timeout=120)


def _write(tmp_path, rows, columns=RUN_COLUMNS):
    path = tmp_path / 'runs.csv'
    with path.open('w', newline='') as f:
        writer = csv.DictWriter(f, fieldnames=list(columns), extrasaction='ignore')
        writer.writeheader()
        writer.writerows(rows)
    return path


def test_calibration_rows_in_order_feet(tmp_path):
    """Output header and one row per input row, in order, within tolerance."""
    rows = calibration_rows()[::-1]
    proc = _run('--runs', str(_write(tmp_path, rows)))
    assert proc.returncode == 0, proc.stderr
    out = list(csv.DictReader(io.StringIO(proc.stdout)))
    assert proc.stdout.splitlines()[0] == 'run,dx_ft,dy_ft,rss_ft'
    assert [r['run'] for r in out] == [r['run'] for r in rows]
    for got, ref in zip(out, rows):
        assert abs(float(got['dx_ft']) - float(ref['report_dx_ft'])) <= max(
            15, 0.01 * float(got['rss_ft']))


def test_metres_and_plots(tmp_path):
    """--units m converts; --plot writes one PNG per run."""
    rows = calibration_rows()[:3]
    feet = list(csv.DictReader(io.StringIO(_run('--runs', str(_write(tmp_path, rows))).stdout)))
    proc = _run('--runs', str(_write(tmp_path, rows)), '--units', 'm', '--plot',
                str(tmp_path / 'plots'))
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines()[0] == 'run,dx_m,dy_m,rss_m'
    metres = list(csv.DictReader(io.StringIO(proc.stdout)))
    for f, m in zip(feet, metres):
        assert float(m['rss_m']) == pytest.approx(float(f['rss_ft']) * 0.3048, abs=0.1)
    pngs = sorted(p.name for p in (tmp_path / 'plots').glob('*.png'))
    assert pngs == [f'run_{r["run"]}.png' for r in rows]
    assert all((tmp_path / 'plots' / p).read_bytes()[:4] == b'\x89PNG' for p in pngs)


def test_extra_columns_ignored_and_columns_by_name(tmp_path):
    """Columns are matched by name, in any order; others are ignored."""
    rows = calibration_rows()[:2]
    cols = list(RUN_COLUMNS)[::-1] + ['note']
    proc = _run('--runs', str(_write(tmp_path, rows, cols)))
    assert proc.returncode == 0, proc.stderr
    assert len(proc.stdout.splitlines()) == 3


@pytest.mark.parametrize('case,expect', [
    ('missing', "row 1: column 'gyro_bias_z_dph' is missing"),
    ('nonnumeric', "row 3: column 'speed_kt': 'fast' is not a number"),
    ('empty', 'the file is empty'),
    ('negative', "row 2: column 't_min': time -5 is negative"),
])
def test_bad_input_names_file_row_column(tmp_path, case, expect):
    """Bad input exits 2 with file, row and column named, and no traceback."""
    rows = [dict(r) for r in calibration_rows()[:2]]
    cols = list(RUN_COLUMNS)
    if case == 'missing':
        cols.remove('gyro_bias_z_dph')
    if case == 'nonnumeric':
        rows[1]['speed_kt'] = 'fast'
    if case == 'negative':
        rows[0]['t_min'] = '-5'
    path = _write(tmp_path, rows, cols)
    if case == 'empty':
        path.write_text('')
    proc = _run('--runs', str(path))
    assert proc.returncode == 2
    assert str(path) in proc.stderr
    assert expect in proc.stderr
    assert 'Traceback' not in proc.stderr
    assert proc.stdout == ''


def test_plot_names_the_source_and_marks_the_report(tmp_path):
    """Each plot's title names its error source; the report's values sit at the read-out time."""
    from navprop_ros.core.models.calibration import parse_run
    from navprop_ros.core.sensors.triad import simplex_triad
    from navprop_ros.core.sensors.units import FOOT
    from navprop_ros.evaluation.report_table import report_values, run_figure
    rows = {r['run']: r for r in calibration_rows()}
    path = _write(tmp_path, list(rows.values()), columns=list(next(iter(rows.values()))))
    report = report_values(path)
    for run_id, source in (('602', 'misalignment x 30 arcsec'), ('613', 'gyro bias z 0.01 deg/h'),
                           ('608', 'accel scale factor')):
        run = parse_run(rows[run_id])
        fig = run_figure(run, simplex_triad(), 'm', 1.0, report[run_id])
        ax = fig.axes[0]
        assert ax.get_title().startswith(f'run {run_id}: {source}'), ax.get_title()
        marks = [line for line in ax.get_lines() if line.get_marker() == 'D']
        expected = [float(rows[run_id][k]) * FOOT for k in ('report_dx_ft', 'report_dy_ft',
                                                            'report_rss_ft') if rows[run_id][k]]
        assert [m.get_xdata()[0] for m in marks] == [float(rows[run_id]['t_min'])] * len(expected)
        assert [m.get_ydata()[0] for m in marks] == pytest.approx(expected)
