# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The consistency monitor's simulated runs: 30 minutes, fixes every 30 s, the INS output.

The short scenario's IMU (its random constants are the node's defaults, its
white noise the angle and velocity random walks), each segment between
fixes from an independent strapdown navigator (``realisation:
per_segment``), so the fixes' innovations are independent draws.
"""

import math
from pathlib import Path

from navprop_ros.sim.simulate import load_scenario

ROOT = Path(__file__).resolve().parents[2]
SHORT = ROOT / 'test' / 'data' / 'short_scenario.yaml'
#: the held-out run of the live test (no seed the window was looked at with)
SEED = 2027


def held_out_scenario(seed: int = SEED, imu_hz: float = 5.0, aiding_hz: float = 2.0):
    """Return the 30-minute run: two legs and a turn, fixes every 30 s, no outage."""
    return load_scenario(SHORT, {
        'seed': seed,
        'rates': {'imu_hz': imu_hz, 'heading_hz': aiding_hz, 'speed_hz': aiding_hz},
        'fixes': {'period_s': 30.0, 'outages': []},
        'trajectory': {'legs': [{'heading_deg': 30.0, 'speed_kt': 80.0, 'duration_s': 900.0},
                                {'heading_deg': 120.0, 'speed_kt': 60.0,
                                 'duration_s': 870.0}]}})


def parameter_file(path: Path, scenario, factor: float, extra: str = '') -> Path:
    """Write the parameters that describe the scenario's IMU, every 1-sigma times ``factor``.

    The scenario's random constants are the node's defaults; its white noise
    (per sample at the IMU rate) is the angle and velocity random walks.
    """
    arw = scenario.imu.gyro_noise_rps / math.sqrt(scenario.rates.imu_hz) * 180 / math.pi * 60
    vrw = scenario.imu.accel_noise_mps2 / math.sqrt(scenario.rates.imu_hz) * 60

    def three(value):
        return f'[{value * factor!r}, {value * factor!r}, {value * factor!r}]'

    path.write_text(
        'navprop:\n  ros__parameters:\n    model: full\n'
        f'    position: {{latitude_deg: {scenario.start.lat_deg}}}\n'
        '    sources:\n'
        f'      angle_random_walk_deg_per_sqrt_h: {three(arw)}\n'
        f'      velocity_random_walk_mps_per_sqrt_h: {three(vrw)}\n'
        f'      misalignment_arcsec: {three(30.0)}\n'
        f'      accel_bias_ug: {three(50.0)}\n'
        f'      accel_scale_factor_ppm: {three(60.0)}\n'
        f'      gyro_bias_dph: {three(0.01)}\n' + extra)
    return path
