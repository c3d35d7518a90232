# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""No hidden error source in a simulated bag: BAG/navprop.yaml states its IMU (issue 24.13)."""

import math
import re
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from navprop_ros.cli.replay import main as replay_main
from navprop_ros.pipeline.params import engine_config, load_params_file
from navprop_ros.sim.sim_params import sim_params_text
from navprop_ros.sim.simulate import load_scenario, simulate

ROOT = Path(__file__).resolve().parents[2]
SHORT = ROOT / 'test' / 'data' / 'short_scenario.yaml'
#: the white noise the simulator used to add to a scenario without an ``imu:`` key
NOISE = {'gyro_noise_rps': 2e-5, 'accel_noise_mps2': 2e-3}
#: one 1500-s leg, 10-Hz IMU, a fix every 10 s without outage: 149 independent epochs
LONG_LEG = {'rates': {'imu_hz': 10.0, 'heading_hz': 1.0, 'speed_hz': 1.0},
            'fixes': {'period_s': 10.0, 'outages': []},
            'trajectory': {'legs': [{'heading_deg': 30.0, 'speed_kt': 80.0,
                                     'duration_s': 1500.0}]}}


def _gyro_x(bag):
    """Return the IMU's x rates from the bag's mcap file, read with mcap-ros2-support."""
    path = next(Path(bag).glob('*.mcap'))
    with path.open('rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        return np.array([msg.angular_velocity.x for _, _, _, msg in
                         reader.iter_decoded_messages(topics=['/imu'])])


def _straight_leg_jitter(bag):
    """Return the 1-sigma of successive-sample differences of the x rate on the first leg.

    On the level straight leg the true rate is the earth and transport rate,
    constant to 1e-9 rad/s over 0.1 s: what is left is white noise (times
    sqrt(2)) and the LSB (2^-20 rad/s).
    """
    gyro = _gyro_x(bag)[100:3000]  # past the start, before the turn at 330 s
    return float(np.std(np.diff(gyro))) / math.sqrt(2.0)


def test_no_white_noise_unless_the_scenario_states_it(tmp_path):
    """The short scenario has no imu: key: its IMU is noise-free; stated noise is there.

    It used to get 2e-5 rad/s per sample, which the node's defaults (no random
    walk) leave out of the budget.
    """
    simulate(load_scenario(SHORT), tmp_path / 'quiet')
    assert _straight_leg_jitter(tmp_path / 'quiet') < 1e-6  # the LSB only
    simulate(load_scenario(SHORT, {'imu': NOISE}), tmp_path / 'noisy')
    assert _straight_leg_jitter(tmp_path / 'noisy') == pytest.approx(2e-5, rel=0.1)
    values = load_params_file(tmp_path / 'quiet' / 'navprop.yaml')
    assert values['sources.angle_random_walk_deg_per_sqrt_h'] == [0.0] * 3
    assert values['sources.velocity_random_walk_mps_per_sqrt_h'] == [0.0] * 3


def test_the_parameter_file_holds_the_simulated_imu(tmp_path):
    """BAG/navprop.yaml through the parameters' one declaration gives the scenario's IMU.

    The coefficients equal the scenario's (SI); the random walks are the
    per-sample noise over sqrt(rate), by hand: 2e-5 rad/s at 10 Hz is
    6.32e-6 rad/sqrt(s) = 0.0217 deg/sqrt(h), 2e-3 m/s^2 is 0.0379 m/s/sqrt(h);
    the noise measured in the bag's messages agrees.
    """
    sc = load_scenario(SHORT, {'imu': NOISE, 'fixes': {'mode': 'filter'},
                               'coefficients': {'gyro_bias_dph': [0.02, -0.03, 0.04]}})
    simulate(sc, tmp_path / 'bag')
    values = load_params_file(tmp_path / 'bag' / 'navprop.yaml')
    got = engine_config(values).coefficients
    for group in ('misalignment', 'accel_bias', 'accel_scale_factor', 'gyro_bias',
                  'initial_velocity'):
        assert np.allclose(getattr(got, group), np.abs(getattr(sc.coefficients, group)),
                           rtol=1e-12, atol=0.0), group
    assert got.gyro_bias == pytest.approx(np.radians([0.02, 0.03, 0.04]) / 3600.0, rel=1e-12)
    arw = 2e-5 / math.sqrt(10.0)  # rad/sqrt(s)
    vrw = 2e-3 / math.sqrt(10.0)  # m/s/sqrt(s)
    assert values['sources.angle_random_walk_deg_per_sqrt_h'] == pytest.approx(
        [math.degrees(arw) * 60.0] * 3, rel=1e-12)
    assert values['sources.velocity_random_walk_mps_per_sqrt_h'] == pytest.approx(
        [vrw * 60.0] * 3, rel=1e-12)
    jitter = _straight_leg_jitter(tmp_path / 'bag')
    assert jitter == pytest.approx(arw * math.sqrt(10.0), rel=0.1)
    assert values['fix.mode'] == 'filter' and values['model'] == 'full'
    assert values['position.latitude_deg'] == 37.4
    untouched = [name for name, value in values.items() if name.startswith('sources.')
                 and 'correlation' not in name and 'random_walk' not in name
                 and name.removeprefix('sources.') not in (
                     'misalignment_arcsec', 'accel_bias_ug', 'accel_scale_factor_ppm',
                     'gyro_bias_dph', 'initial_velocity_mps')]
    assert untouched and all(values[name] == [0.0] * 3 for name in untouched)
    # an --overwrite of the bag removes its parameter file with it (part of the bag)
    simulate(sc, tmp_path / 'bag', overwrite=True)
    assert (tmp_path / 'bag' / 'navprop.yaml').read_text() == sim_params_text(sc)


def test_replay_with_the_bag_parameters_is_consistent(tmp_path, capsys):
    """Three seeds of 149 epochs, noise stated, replayed with --params BAG/navprop.yaml only.

    Pooled over the 447 epochs the 95 % containment is within 3 binomial
    standard errors (0.919, 0.981) and the mean NEES within 2 +- 3 sqrt(4/447):
    94.0, 91.3 and 94.0 % (93.1 % pooled), NEES 1.81, 2.18, 2.03. Without the
    random walks in the parameters seed 1 gives 87.2 %, NEES 2.62 (optimistic).
    The replay says at start which error sources are zero (as the node does).
    """
    inside = nees = epochs = 0.0
    for seed in (1, 2, 3):
        sc = load_scenario(SHORT, {'seed': seed, 'imu': NOISE, **LONG_LEG})
        bag = tmp_path / f'bag{seed}'
        simulate(sc, bag)
        out = tmp_path / f'out{seed}'
        assert replay_main([str(bag), '--params', str(bag / 'navprop.yaml'),
                            '--out', str(out)]) == 0
        err = capsys.readouterr().err
        assert f'navprop-replay: {bag}: not in the budget: sources.initial_velocity_mps, ' \
            'sources.gyro_scale_factor_ppm, sources.gyro_bias_instability_dph, ' in err, err
        assert 'random_walk_mps' not in err and 'angle_random_walk' not in err
        text = (out / 'summary.txt').read_text()
        m = re.search(r'consistency: (\d+) epochs; containment at 95%: ([\d.]+)%', text)
        n = int(m.group(1))
        assert n == 149, text
        epochs += n
        inside += n * float(m.group(2)) / 100.0
        nees += n * float(re.search(r'mean NEES ([\d.]+)', text).group(1))
    share = inside / epochs
    assert abs(share - 0.95) <= 3.0 * math.sqrt(0.95 * 0.05 / epochs), share
    assert abs(nees / epochs - 2.0) <= 3.0 * math.sqrt(4.0 / epochs), nees / epochs


@pytest.mark.parametrize('name', ['report_run', 'survey', 'fixes'])
def test_bundled_bags_carry_their_parameter_file(name):
    """Each simulated bag under bags/ holds the navprop.yaml its scenario gives."""
    sc = load_scenario(ROOT / 'config' / 'scenarios' / f'{name}.yaml')
    assert (ROOT / 'bags' / name / 'navprop.yaml').read_text() == sim_params_text(sc)
