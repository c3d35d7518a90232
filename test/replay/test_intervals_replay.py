# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""navprop-replay of bags/fixes with sources given as intervals, read back independently.

The bag's own parameter file (``bags/fixes/navprop.yaml``: full model, reset
fixes every 30 s, a 20-min outage) gets a white noise, a Gauss-Markov bias and
its correlation time at a lower end, and then upper ends for them and two
random constants. Two replays: the lower ends as points, and the intervals.

- ``budget.csv``'s ``intervals`` column names the five sources on every row
  (empty for the points), as the output bag's diagnostics do;
- its ``protection_level_m`` column is the output bag's
  ``/navprop/protection_level`` read by the Foxglove ``mcap`` reader and its
  ROS 2 decoder (not rosbags, which wrote it), and that is the 1 - 1e-7
  quantile of ``/navprop/covariance``'s 2x2 block by polar quadrature;
- the interval radius is at least the lower-end point radius at every row
  (and so is the protection level); an engine that ignored the upper ends
  would give the same radius and fail the strict margin checked here;
- ``summary.txt`` says the protection level's final and largest values;
- an upper end below its lower end in the file: ``navprop-replay`` and the
  node (``navprop-node --params-file``) both exit 2 naming
  ``sources.gyro_bias_dph_max[0]``.
"""

import csv
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from gaussian_truth import level_of
from node_process import node_verdict

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
FIXES = ROOT / 'bags' / 'fixes'
RISK = 1e-7
#: the lower ends added to bags/fixes/navprop.yaml (its white noise and Gauss-Markov are 0)
LOWER = {'velocity_random_walk_mps_per_sqrt_h': [0.01] * 3,
         'gyro_bias_instability_dph': [0.003] * 3,
         'gyro_bias_correlation_time_s': [300.0] * 3}
#: the upper ends: two random constants, the white noise, the Gauss-Markov sigma and time
UPPER = {'accel_bias_ug_max': [80.0] * 3, 'gyro_bias_dph_max': [0.02] * 3,
         'velocity_random_walk_mps_per_sqrt_h_max': [0.03] * 3,
         'gyro_bias_instability_dph_max': [0.006] * 3,
         'gyro_bias_correlation_time_s_max': [3000.0] * 3}
#: the interval sources in declaration order, as budget.csv and the diagnostics name them
NAMED = ('sources.accel_bias_ug', 'sources.gyro_bias_dph',
         'sources.velocity_random_walk_mps_per_sqrt_h', 'sources.gyro_bias_instability_dph',
         'sources.gyro_bias_correlation_time_s')


def _params_file(path: Path, upper: dict) -> Path:
    tree = yaml.safe_load((FIXES / 'navprop.yaml').read_text())
    tree['navprop']['ros__parameters']['sources'].update({**LOWER, **upper})
    path.write_text(yaml.safe_dump(tree))
    return path


def _replay(params: Path, out: Path) -> subprocess.Popen:
    return subprocess.Popen([str(BIN / 'navprop-replay'), str(FIXES), '--params', str(params),
                             '--out', str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


@pytest.fixture(scope='module')
def replayed(tmp_path_factory):
    """Replay bags/fixes with the lower-end points and with the intervals (side by side)."""
    base = tmp_path_factory.mktemp('intervals')
    runs = {'point': _replay(_params_file(base / 'point.yaml', {}), base / 'point'),
            'interval': _replay(_params_file(base / 'interval.yaml', UPPER), base / 'interval')}
    for name, proc in runs.items():
        _, err = proc.communicate(timeout=300)
        assert proc.returncode == 0, (name, err)
    return {name: base / name for name in runs}


def _rows(out: Path) -> list[dict[str, str]]:
    with (out / 'budget.csv').open() as stream:
        return list(csv.DictReader(stream))


def _decoded(out: Path, topics: list[str]) -> dict[str, list]:
    """Return ``{topic: [(log_time_ns, message), ...]}`` read by mcap's own decoder."""
    messages: dict[str, list] = {topic: [] for topic in topics}
    with (out / 'outputs' / 'outputs.mcap').open('rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _, channel, message, decoded in reader.iter_decoded_messages(topics=topics):
            messages[channel.topic].append((message.log_time, decoded))
    return messages


def test_intervals_column_and_diagnostics_name_the_interval_sources(replayed):
    """Every row of the interval run names the five; the point run's column is empty."""
    rows = _rows(replayed['interval'])
    assert len(rows) > 4000
    assert {r['intervals'] for r in rows} == {';'.join(NAMED)}
    assert {r['intervals'] for r in _rows(replayed['point'])} == {''}
    diagnostics = _decoded(replayed['interval'], ['/diagnostics'])['/diagnostics']
    assert len(diagnostics) == len(rows)
    for _, array in diagnostics[::400]:
        (status,) = array.status
        assert {kv.key: kv.value for kv in status.values}['intervals'] == ', '.join(NAMED)


def test_protection_level_column_is_the_output_bags_and_the_covariances_quantile(replayed):
    """budget.csv's protection_level_m is /navprop/protection_level, the quadrature quantile.

    The CSV prints 9 significant digits (half a unit of the 9th: 5e-9 of the
    value); the quadrature at 12 rows (axis ratios 0.94 to 0.999) agrees to 1e-7
    (measured: 1.2e-9).
    """
    out = replayed['interval']
    rows = _rows(out)
    topics = ['/navprop/protection_level', '/navprop/covariance', '/navprop/horizontal_error']
    messages = _decoded(out, topics)
    levels = np.array([m.data for _, m in messages['/navprop/protection_level']])
    assert len(levels) == len(rows)
    log_s = np.array([t for t, _ in messages['/navprop/protection_level']]) * 1e-9
    np.testing.assert_allclose(log_s, [float(r['time_s']) for r in rows], rtol=0, atol=1e-6)
    np.testing.assert_allclose(levels, [float(r['protection_level_m']) for r in rows],
                               rtol=5.01e-9, atol=0)
    radii = np.array([m.data for _, m in messages['/navprop/horizontal_error']])
    assert np.all(levels > radii)
    covs = messages['/navprop/covariance']
    for k in np.linspace(10, len(rows) - 1, 12).astype(int):
        block = np.array(covs[k][1].pose.covariance).reshape(6, 6)[:2, :2]
        assert levels[k] == pytest.approx(level_of(block, RISK), rel=1e-7), k


def test_interval_budget_is_at_least_the_lower_end_budget_at_every_row(replayed):
    """radius_m and protection_level_m with the intervals >= with the lower-end points.

    Same stamps, row by row. Measured: the interval radius is 1.0007x the point
    radius at least (at 30 s, where the shared misalignment dominates), 1.073x
    at least from 10 min on, 2.04x at most; its peak in the outage 4164.7 m
    against 2430.6 m. The check asks 1.05x from 10 min on, which an engine
    ignoring the upper ends fails (1.00x).
    """
    interval, point = _rows(replayed['interval']), _rows(replayed['point'])
    assert [r['time_s'] for r in interval] == [r['time_s'] for r in point]
    for column in ('radius_m', 'protection_level_m'):
        wide = np.array([float(r[column]) for r in interval])
        narrow = np.array([float(r[column]) for r in point])
        assert np.all(wide >= narrow), column
        assert np.all(wide[600:] >= 1.05 * narrow[600:]), column  # a tick a second


def test_summary_says_the_protection_level(replayed):
    """summary.txt: the final and largest protection level at the risk, as in budget.csv."""
    out = replayed['interval']
    text = (out / 'summary.txt').read_text()
    found = re.search(r'^protection level at integrity risk 1e-07: final ([0-9.]+) m, '
                      r'max ([0-9.]+) m$', text, re.MULTILINE)
    assert found, text
    levels = [float(r['protection_level_m']) for r in _rows(out)]
    assert float(found.group(1)) == pytest.approx(levels[-1], abs=5e-4)
    assert float(found.group(2)) == pytest.approx(max(levels), abs=5e-4)


def test_an_upper_end_below_its_lower_end_is_refused_by_the_tool_and_the_node(tmp_path):
    """gyro_bias_dph_max[0] 0.005 < gyro_bias_dph[0] 0.01: exit 2, the same message from both."""
    bad = _params_file(tmp_path / 'bad.yaml', {**UPPER, 'gyro_bias_dph_max': [0.005, 0.02, 0.02]})
    message = (f'parameters: {bad}: sources.gyro_bias_dph_max[0]: 0.005 is below the lower end '
               'sources.gyro_bias_dph[0] = 0.01')
    proc = _replay(bad, tmp_path / 'out')
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 2, err
    assert 'Traceback' not in err
    assert f'navprop-replay: error: {message}' in err
    assert not (tmp_path / 'out' / 'budget.csv').exists()
    status, output = node_verdict(['--params-file', str(bad)])
    assert status == 2, output
    assert 'Traceback' not in output
    assert f'navprop-node: error: {message}' in output
