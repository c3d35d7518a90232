# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Static scenarios for ``navprop-simulate``: an IMU at rest with every stochastic error.

A scenario with a ``static:`` section (``config/scenarios/static_*.yaml``)
describes an IMU standing still, level at a heading, at a latitude, for
``duration_s`` at ``imu_hz``; the bag holds ``/imu`` only (true orientation,
earth rate and gravity reaction in the IMU frame, FLU) plus, per axis and in
the IMU's own axes:

- ``gyro``: ``bias_dph`` (turn-on, constant), ``angle_random_walk_deg_per_sqrt_h``
  (white rate noise), ``bias_instability_dph`` (flicker noise with the IEEE
  Std 952 coefficient B: its Allan deviation is flat at 0.664 B),
  ``rate_random_walk_dph_per_sqrt_h`` (random walk of the bias);
- ``accel``: ``bias_ug``, ``velocity_random_walk_mps_per_sqrt_h``,
  ``bias_instability_ug`` (flicker), ``bias_random_walk_ug_per_sqrt_h``;
- ``gyro_lsb_rps`` and ``accel_lsb_mps2``: quantisation (0 for none).

The noise sequences come from :mod:`navprop_ros.core.imu_noise`; the Allan
tool (``navprop-allan``) is tested by recovering these values.
"""

import math
from pathlib import Path
from typing import Any

import numpy as np

from navprop_ros.core.earth import OMEGA_IE
from navprop_ros.core.imu_noise import bias_random_walk, flicker_noise, white_noise
from navprop_ros.core.strapdown import earth_terms
from navprop_ros.core.rotations import mat_lb_from_heading
from navprop_ros.core.units import DEG, DEG_PER_SQRT_H, DPH, MICRO_G, MPS_PER_SQRT_H
from navprop_ros.tools.errors import OutputPathError, ScenarioError

__all__ = ['STATIC_DEFAULTS', 'load_static', 'simulate_static', 'static_overrides', 'imu_errors']

_ZERO = [0.0, 0.0, 0.0]
STATIC_DEFAULTS: dict[str, Any] = {
    'name': 'static',
    'seed': 0,
    'start': {'lat_deg': 45.0, 'lon_deg': 7.6, 'alt_m': 300.0, 'time_s': 1.7e9},
    'static': {
        'duration_s': 3600.0, 'imu_hz': 100.0, 'heading_deg': 0.0, 'frame_id': 'imu_link',
        'topic': '/imu', 'gyro_lsb_rps': 0.0, 'accel_lsb_mps2': 0.0,
        'gyro': {'bias_dph': _ZERO, 'angle_random_walk_deg_per_sqrt_h': _ZERO,
                 'bias_instability_dph': _ZERO, 'rate_random_walk_dph_per_sqrt_h': _ZERO},
        'accel': {'bias_ug': _ZERO, 'velocity_random_walk_mps_per_sqrt_h': _ZERO,
                  'bias_instability_ug': _ZERO, 'bias_random_walk_ug_per_sqrt_h': _ZERO},
    },
}
#: SI factor of each per-axis key (multiply the scenario value)
_FACTORS = {
    'bias_dph': DPH, 'angle_random_walk_deg_per_sqrt_h': DEG_PER_SQRT_H,
    'bias_instability_dph': DPH, 'rate_random_walk_dph_per_sqrt_h': DPH / 60.0,
    'bias_ug': MICRO_G, 'velocity_random_walk_mps_per_sqrt_h': MPS_PER_SQRT_H,
    'bias_instability_ug': MICRO_G, 'bias_random_walk_ug_per_sqrt_h': MICRO_G / 60.0,
}


def _merge(base: dict, over: dict, where: str) -> dict:
    out = dict(base)
    for key, value in over.items():
        if key not in base:
            raise ScenarioError(f'{where}{key}: unknown scenario key (known: '
                                f'{", ".join(sorted(base))})')
        if isinstance(base[key], dict):
            if not isinstance(value, dict):
                raise ScenarioError(f'{where}{key}: expected a mapping')
            out[key] = _merge(base[key], value, f'{where}{key}.')
        else:
            out[key] = value
    return out


def _number(value: Any, name: str, *, positive: bool) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value) or value < 0 or (positive and value == 0):
        kind = 'positive' if positive else 'non-negative'
        raise ScenarioError(f'{name}: {value!r} must be a {kind} number')
    return float(value)


def _triple(value: Any, name: str, *, signed: bool) -> np.ndarray:
    if not isinstance(value, list) or len(value) != 3:
        raise ScenarioError(f'{name}: expected 3 numbers (x, y, z)')
    if signed:
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                   and math.isfinite(v) for v in value):
            raise ScenarioError(f'{name}: expected 3 finite numbers')
        return np.array(value, dtype=float)
    return np.array([_number(v, f'{name}[{i}]', positive=False) for i, v in enumerate(value)])


def load_static(tree: dict[str, Any], path: Path) -> dict[str, Any]:
    """Check a static scenario (already read); ScenarioError names the file and key."""
    try:
        sc = _merge(STATIC_DEFAULTS, tree, '')
        st = sc['static']
        for key in ('duration_s', 'imu_hz'):
            _number(st[key], f'static.{key}', positive=True)
        for key in ('gyro_lsb_rps', 'accel_lsb_mps2'):
            _number(st[key], f'static.{key}', positive=False)
        for sensor in ('gyro', 'accel'):
            for key, value in st[sensor].items():
                st[sensor][key] = _triple(value, f'static.{sensor}.{key}',
                                          signed=key.startswith('bias_') and
                                          key in ('bias_dph', 'bias_ug'))
    except ScenarioError as exc:
        raise ScenarioError(f'{path}: {exc}') from None
    sc['kind'] = 'static'
    return sc


def _truth(sc: dict[str, Any]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return ``(mat_lb, omega_b, force_b)`` of the IMU at rest."""
    lat = sc['start']['lat_deg'] * DEG
    alt = float(sc['start']['alt_m'])
    mat_lb = mat_lb_from_heading(float(sc['static']['heading_deg']) * DEG)
    _, _, gravity, _, _ = earth_terms(np.array(lat), np.array(alt), np.zeros(3))
    omega_l = OMEGA_IE * np.array([0.0, math.cos(lat), math.sin(lat)])
    return mat_lb, mat_lb.T @ omega_l, mat_lb.T @ (-np.asarray(gravity))


def imu_errors(sc: dict[str, Any], n_samples: int,
               rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Return the gyro (rad/s) and accelerometer (m/s^2) errors, each shape (n, 3)."""
    st = sc['static']
    rate = float(st['imu_hz'])
    out = []
    for sensor, bias, white, flicker, walk in (
            ('gyro', 'bias_dph', 'angle_random_walk_deg_per_sqrt_h', 'bias_instability_dph',
             'rate_random_walk_dph_per_sqrt_h'),
            ('accel', 'bias_ug', 'velocity_random_walk_mps_per_sqrt_h', 'bias_instability_ug',
             'bias_random_walk_ug_per_sqrt_h')):
        values = st[sensor]
        err = np.tile(values[bias] * _FACTORS[bias], (n_samples, 1))
        err += white_noise(rng, n_samples, rate, values[white] * _FACTORS[white])
        err += flicker_noise(rng, n_samples, rate, values[flicker] * _FACTORS[flicker])
        err += bias_random_walk(rng, n_samples, rate, values[walk] * _FACTORS[walk])
        out.append(err)
    return out[0], out[1]


def static_overrides(sc: dict[str, Any], imu_rate: float | None,
                     duration_scale: float | None) -> dict[str, Any]:
    """Apply ``--imu-rate`` (Hz) and ``--duration-scale`` to a static scenario."""
    if imu_rate:
        sc['static']['imu_hz'] = _number(imu_rate, '--imu-rate', positive=True)
    if duration_scale:
        sc['static']['duration_s'] *= _number(duration_scale, '--duration-scale', positive=True)
    return sc


def _quantise(values: np.ndarray, lsb: float) -> np.ndarray:
    return np.round(values / lsb) * lsb if lsb > 0 else values


def simulate_static(sc: dict[str, Any], out: Path):
    """Write the static scenario's bag to ``out`` (a new rosbag2 directory).

    Returns
    -------
    SimResult
        With no segments or fixes; ``messages`` counts the IMU messages.
    """
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.writer import CompressionFormat, CompressionMode

    from navprop_ros.tools.bagio import TYPESTORE
    from navprop_ros.cdr import encode_imu_cdr
    from navprop_ros.tools.sim_bag import IMU_COVARIANCES
    from navprop_ros.tools.simulate import SimResult
    out = Path(out)
    if out.exists():
        raise OutputPathError(f'{out}: exists already; not overwriting')
    st = sc['static']
    rate = float(st['imu_hz'])
    n = int(math.floor(float(st['duration_s']) * rate + 1e-9)) + 1
    rng = np.random.default_rng(int(sc['seed']))
    _, omega_b, force_b = _truth(sc)
    gyro_err, accel_err = imu_errors(sc, n, rng)
    omega = _quantise(omega_b[None, :] + gyro_err, float(st['gyro_lsb_rps']))
    force = _quantise(force_b[None, :] + accel_err, float(st['accel_lsb_mps2']))
    yaw = math.pi / 2 - float(st['heading_deg']) * DEG  # ENU yaw of the FLU body
    quat = np.tile([0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)], (n, 1))
    start_ns = int(round(float(sc['start']['time_s']) * 1e9))
    stamps = start_ns + np.round(np.arange(n) * (1e9 / rate)).astype(np.int64)
    blob = encode_imu_cdr(stamps, quat, omega, force, frame_id=str(st['frame_id']),
                          covariances=IMU_COVARIANCES)
    writer = Writer(out, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    writer.open()
    try:
        conn = writer.add_connection(str(st['topic']), 'sensor_msgs/msg/Imu',
                                     typestore=TYPESTORE)
        write = writer.write
        for k in range(n):
            write(conn, int(stamps[k]), blob[k].tobytes())
    finally:
        writer.close()
    return SimResult(segments=[], fix_times=[], messages={'imu': n})
