# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``consistency.inflate`` in the replay: its outputs are the node's, inflated as it publishes.

The held-out simulated run (fixes every 30 s for 30 min, the INS output in the
bag) is replayed twice with every 1-sigma a quarter of the IMU's: the window
says optimistic. With ``consistency.inflate: true`` every row of
``budget.csv`` is the plain run's radius, bound and terms times the factor the
monitor held when it was written (1 before the window was full), never less;
the forecast is never later and the alert never off where the plain run's is
on; the summary says the budget was inflated, and the output bag's
``/diagnostics`` carry the node's ``consistency.*`` key-values, read back by
the independent mcap reader.
"""

import csv

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from navprop_ros.pipeline.build import load_params
from navprop_ros.replay.run import replay_bag
from navprop_ros.sim.simulate import simulate

from consistency_support import held_out_scenario, parameter_file

RATE = '    publish_rate_hz: 0.1\n'


@pytest.fixture(scope='module')
def replays(tmp_path_factory):
    """Replay the quarter-sigma run plain and inflated; return both output directories."""
    tmp = tmp_path_factory.mktemp('inflate')
    scenario = held_out_scenario(imu_hz=1.0, aiding_hz=1.0)
    simulate(scenario, tmp / 'held_out')
    out = {}
    for name, extra in (('plain', RATE), ('inflated', RATE + '    consistency: {inflate: true}\n')):
        params = load_params(parameter_file(tmp / f'{name}.yaml', scenario, 0.25, extra))
        out[name] = (replay_bag(tmp / 'held_out', params, {}, tmp / name), tmp / name)
    return out


def _rows(out_dir):
    with (out_dir / 'budget.csv').open() as stream:
        return list(csv.DictReader(stream))


def test_inflated_rows_are_the_plain_ones_times_the_factor(replays):
    """Each row: plain x factor (>= 1), the last at the monitor's final factor."""
    (plain, plain_dir), (inflated, inflated_dir) = replays['plain'], replays['inflated']
    assert plain.window.verdict == inflated.window.verdict == 'optimistic'
    assert plain.inflation == 1.0 and inflated.inflation == pytest.approx(inflated.window.scale)
    assert inflated.inflation > 3.0
    a, b = _rows(plain_dir), _rows(inflated_dir)
    assert [r['time_s'] for r in a] == [r['time_s'] for r in b] and len(a) > 100
    radius = np.array([[float(r['radius_m']) for r in rows] for rows in (a, b)])
    factor = radius[1] / radius[0]
    assert factor.min() >= 1.0 - 1e-6  # printed to 1e-6 relative at worst
    assert factor[:10] == pytest.approx(1.0, abs=1e-6)  # the window is not full yet
    assert factor[-1] == pytest.approx(inflated.inflation, rel=1e-6)
    for key in ('bound_m', 'protection_level_m', 'misalignment_z_sigma_m', 'gyro_bias_x_sigma_m'):
        got = np.array([float(r[key]) for r in b])
        want = np.array([float(r[key]) for r in a]) * factor
        np.testing.assert_allclose(got, want, rtol=1e-5)
    ttu = np.array([[float(r['time_to_update_s']) for r in rows] for rows in (a, b)])
    assert np.all(ttu[1] <= ttu[0] * (1 + 1e-9))
    # the alert is judged at threshold / factor: the inflated radius reaches the threshold
    # within the look-ahead, the engine's own does not
    assert np.isinf(ttu[0][-1]) and np.isfinite(ttu[1][-1])
    assert all(r['update_needed'] == '1' for r, s in zip(b, a) if s['update_needed'] == '1')
    summary = (inflated_dir / 'summary.txt').read_text()
    assert f'published budget inflated {inflated.inflation:.2f}x' in summary
    assert 'published budget inflated' not in (plain_dir / 'summary.txt').read_text()


def test_output_bag_diagnostics_carry_the_monitor(replays):
    """The last /diagnostics: the node's consistency.* keys, the inflation, WARN or ERROR."""
    result, out_dir = replays['inflated']
    (bag_file,) = (out_dir / 'outputs').glob('*.mcap')
    last = None
    with bag_file.open('rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _, channel, _, decoded in reader.iter_decoded_messages(topics=['/diagnostics']):
            last = decoded.status[0]
    values = {kv.key: kv.value for kv in last.values}
    assert values['navigator.type'] == 'navsatfix'
    assert values['consistency.verdict'] == 'optimistic'
    assert int(values['consistency.epochs']) == result.window.epochs
    assert float(values['consistency.inflation']) == pytest.approx(result.inflation, abs=1e-3)
    assert int(values['count.consistency.accepted']) == sum(result.verdicts.values())
    level = last.level[0] if isinstance(last.level, bytes) else last.level
    assert level >= 1 and 'budget optimistic' in last.message
