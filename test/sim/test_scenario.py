# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Scenario files: checked into frozen dataclasses; every bad value names its key."""

import dataclasses
import math

import numpy as np
import pytest

from navprop_ros.core.sensors.units import DPH, KNOT
from navprop_ros.errors import ScenarioError
from navprop_ros.sim.scenario import DEFAULTS
from navprop_ros.sim.simulate import load_scenario
from navprop_ros.sim.trajectory import build_trajectory, message_times, profile

LEG = '{heading_deg: 0, speed_kt: 80, duration_s: 10}'


def _write(tmp_path, text):
    path = tmp_path / 'sc.yaml'
    path.write_text(text)
    return path


def test_file_and_defaults(tmp_path):
    """Values from the file, the rest from the defaults, as SI where the dataclass says."""
    path = _write(tmp_path, f'seed: 4\ntrajectory:\n  legs: [{LEG}, '
                            '{heading_deg: 90, speed_mps: 3.5, duration_s: 20}]\n'
                            'coefficients: {gyro_bias_dph: [0.1, 0.2, 0.3]}\n'
                            'fixes: {period_s: 30}\n')
    sc = load_scenario(path)
    assert sc.seed == 4 and sc.rates.imu_hz == DEFAULTS['rates']['imu_hz']
    assert [leg.speed_mps for leg in sc.route.legs] == [80 * KNOT, 3.5]
    assert np.allclose(sc.coefficients.gyro_bias, np.array([0.1, 0.2, 0.3]) * DPH)
    assert sc.fixes.period_s == 30.0 and sc.fixes.sigma_m == 1.0 and sc.fixes.outages == ()
    with pytest.raises(dataclasses.FrozenInstanceError):
        sc.seed = 5
    over = load_scenario(path, {'seed': 9, 'fixes': None, 'rates': {'imu_hz': 1.0}})
    assert (over.seed, over.fixes, over.rates.imu_hz, over.rates.heading_hz) == \
        (9, None, 1.0, sc.rates.heading_hz)


@pytest.mark.parametrize('text, key', [
    ('trajectory:\n  legs: []\n', 'trajectory.legs: expected a non-empty list'),
    ('trajectory:\n  legs: [{heading_deg: north, speed_kt: 80, duration_s: 10}]\n',
     'trajectory.legs[0].heading_deg'),
    ('trajectory:\n  legs: [{heading_deg: 0, speed_kt: 80, duration_s: 10, wind: 2}]\n',
     'trajectory.legs[0].wind: unknown leg key'),
    (f'trajectory:\n  legs: [{LEG}]\nfixes: 3\n', 'fixes: expected a mapping'),
    (f'trajectory:\n  legs: [{LEG}]\nfixes: {{outages: [[5, "x"]]}}\n', 'fixes.outages[0]'),
    (f'trajectory:\n  legs: [{LEG}]\nfixes: {{outages: [[5, 2]]}}\n', 'start_s < end_s'),
    (f'trajectory:\n  legs: [{LEG}]\ncoefficients: {{gyro_bias_dph: [1, 2]}}\n',
     'coefficients: gyro_bias_dph: expected 3 numbers'),
    (f'trajectory:\n  legs: [{LEG}]\ncoefficients: {{gyro_bias_dph: [a, b, c]}}\n',
     'coefficients:'),
    (f'trajectory:\n  legs: [{LEG}]\nimu: {{gyro_lsb_rps: 0}}\n', 'imu.gyro_lsb_rps'),
    (f'trajectory:\n  legs: [{LEG}]\nstart: {{lat_deg: .nan}}\n', 'start.lat_deg'),
    (f'trajectory:\n  legs: [{LEG}]\nseed: 1.5\n', 'seed'),
    (f'trajectory:\n  legs: [{LEG}]\nrealisation: random\n', 'realisation'),
    (f'trajectory:\n  legs: [{LEG}]\nrates: 10\n', 'rates: expected a mapping'),
])
def test_bad_values_name_the_key(tmp_path, text, key):
    """A bad value (wrong type included) is a ScenarioError naming the file and the key."""
    path = _write(tmp_path, text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert str(info.value).startswith(f'{path}: ') and key in str(info.value)


def test_trajectory_closed_form(tmp_path):
    """North then east at 3 deg/s: a 30-s turn, 45 deg half-way; position by dead reckoning."""
    path = _write(tmp_path, 'trajectory:\n  turn_rate_dps: 3.0\n  legs: ['
                            '{heading_deg: 0, speed_mps: 10, duration_s: 100}, '
                            '{heading_deg: 90, speed_mps: 20, duration_s: 50}]\n'
                            'fixes: {times_s: [20, 110.4], outages: [[100, 120]]}\n')
    sc = load_scenario(path)
    t, hdg, spd = profile(sc.route, 0.1)
    assert math.isclose(t[-1], 180.0, abs_tol=1e-9)
    mid = int(round(115.0 / 0.1))
    assert math.isclose(math.degrees(hdg[mid]), 45.0, abs_tol=1e-6)
    assert math.isclose(spd[mid], 15.0, abs_tol=1e-6)  # speed ramps through the turn
    traj = build_trajectory(sc)
    r_n = 6_378_137.0 * (1 - 0.0066943799901413165) / \
        (1 - 0.0066943799901413165 * math.sin(math.radians(37.4)) ** 2) ** 1.5
    north_m = (traj.lat_rad[1000] - traj.lat_rad[0]) * (r_n + 300.0)
    assert math.isclose(north_m, 1000.0, rel_tol=1e-6)  # 100 s north at 10 m/s
    times = message_times(sc, traj.duration_s)
    assert times.fix.tolist() == [20_010_000_000]  # 110 s is inside the outage
    assert times.imu.size == 1801 and times.ins[0] == 10_000_000
