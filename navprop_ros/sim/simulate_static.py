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

The noise sequences come from :mod:`navprop_ros.core.sensors.imu_noise`; the Allan
tool (``navprop-allan``) is tested by recovering these values.
"""

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from navprop_ros.bags.bagio import TYPESTORE
from navprop_ros.core.frames.earth import OMEGA_IE
from navprop_ros.core.sensors.imu_noise import sensor_errors
from navprop_ros.core.sensors.parameters import si_factor
from navprop_ros.core.truth.strapdown import earth_terms
from navprop_ros.core.frames.rotations import mat_lb_from_heading
from navprop_ros.core.sensors.units import DEG
from navprop_ros.errors import OutputPathError, ScenarioError
from navprop_ros.messages.cdr import encode_imu_cdr
from navprop_ros.sim.scenario import merge_keys, positive, Start
from navprop_ros.sim.sim_bag import IMU_COVARIANCES, SimResult

__all__ = ['STATIC_DEFAULTS', 'load_static', 'simulate_static', 'static_overrides', 'imu_errors',
           'StaticScenario', 'StaticSpec', 'GyroErrors', 'AccelErrors']

Triple = tuple[float, float, float]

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
#: the ``sources.*`` parameter whose unit each per-axis key has
_SOURCE_OF = {
    'bias_dph': 'sources.gyro_bias_dph',
    'angle_random_walk_deg_per_sqrt_h': 'sources.angle_random_walk_deg_per_sqrt_h',
    'bias_instability_dph': 'sources.gyro_bias_instability_dph',
    'rate_random_walk_dph_per_sqrt_h': 'sources.rate_random_walk_dph_per_sqrt_h',
    'bias_ug': 'sources.accel_bias_ug',
    'velocity_random_walk_mps_per_sqrt_h': 'sources.velocity_random_walk_mps_per_sqrt_h',
    'bias_instability_ug': 'sources.accel_bias_instability_ug',
    'bias_random_walk_ug_per_sqrt_h': 'sources.accel_bias_random_walk_ug_per_sqrt_h',
}
#: SI factor of each per-axis key (multiply the scenario value), from the declarations
_FACTORS = {key: si_factor(name) for key, name in _SOURCE_OF.items()}


@dataclass(frozen=True, kw_only=True)
class GyroErrors:
    """Gyro errors per IMU axis (x, y, z), in the keys' units."""

    bias_dph: Triple
    angle_random_walk_deg_per_sqrt_h: Triple
    bias_instability_dph: Triple
    rate_random_walk_dph_per_sqrt_h: Triple


@dataclass(frozen=True, kw_only=True)
class AccelErrors:
    """Accelerometer errors per IMU axis (x, y, z), in the keys' units."""

    bias_ug: Triple
    velocity_random_walk_mps_per_sqrt_h: Triple
    bias_instability_ug: Triple
    bias_random_walk_ug_per_sqrt_h: Triple


@dataclass(frozen=True, kw_only=True)
class StaticSpec:
    """The ``static:`` section: duration (s), IMU rate (Hz), heading (deg), frame, topic."""

    duration_s: float
    imu_hz: float
    heading_deg: float
    frame_id: str
    topic: str
    gyro_lsb_rps: float
    accel_lsb_mps2: float
    gyro: GyroErrors
    accel: AccelErrors


@dataclass(frozen=True, kw_only=True)
class StaticScenario:
    """A checked static scenario (see the module docstring for the keys)."""

    name: str
    seed: int
    start: Start
    static: StaticSpec


def _finite(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ScenarioError(f'{name}: {value!r} must be a finite number')
    return float(value)


def _triple(value: Any, name: str, *, signed: bool) -> Triple:
    if not isinstance(value, list) or len(value) != 3:
        raise ScenarioError(f'{name}: expected 3 numbers (x, y, z)')
    if signed:
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                   and math.isfinite(v) for v in value):
            raise ScenarioError(f'{name}: expected 3 finite numbers')
        x, y, z = (float(v) for v in value)
    else:
        x, y, z = (positive(v, f'{name}[{i}]', zero=True) for i, v in enumerate(value))
    return x, y, z


def _sensor(values: dict[str, Any], sensor: str) -> dict[str, Triple]:
    """Return a sensor's per-axis errors checked (biases signed, the rest >= 0)."""
    return {key: _triple(value, f'static.{sensor}.{key}', signed=key in ('bias_dph', 'bias_ug'))
            for key, value in values.items()}


def _seed(value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ScenarioError(f'seed: {value!r} must be a non-negative integer')
    return value


def _static_spec(st: dict[str, Any]) -> StaticSpec:
    return StaticSpec(
        duration_s=positive(st['duration_s'], 'static.duration_s'),
        imu_hz=positive(st['imu_hz'], 'static.imu_hz'),
        heading_deg=_finite(st['heading_deg'], 'static.heading_deg'),
        frame_id=str(st['frame_id']), topic=str(st['topic']),
        gyro_lsb_rps=positive(st['gyro_lsb_rps'], 'static.gyro_lsb_rps', zero=True),
        accel_lsb_mps2=positive(st['accel_lsb_mps2'], 'static.accel_lsb_mps2', zero=True),
        gyro=GyroErrors(**_sensor(st['gyro'], 'gyro')),
        accel=AccelErrors(**_sensor(st['accel'], 'accel')))


def load_static(tree: dict[str, Any], path: Path) -> StaticScenario:
    """Check a static scenario (already read); ScenarioError names the file and key."""
    try:
        sc = merge_keys(STATIC_DEFAULTS, tree, '')
        return StaticScenario(
            name=str(sc['name']), seed=_seed(sc['seed']),
            start=Start(**{k: _finite(v, f'start.{k}') for k, v in sc['start'].items()}),
            static=_static_spec(sc['static']))
    except ScenarioError as exc:
        raise ScenarioError(f'{path}: {exc}') from None


def _truth(sc: StaticScenario) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                        NDArray[np.float64]]:
    """Return ``(mat_lb, omega_b, force_b)`` of the IMU at rest."""
    lat = sc.start.lat_deg * DEG
    alt = sc.start.alt_m
    mat_lb = mat_lb_from_heading(sc.static.heading_deg * DEG)
    _, _, gravity, _, _ = earth_terms(np.array(lat), np.array(alt), np.zeros(3))
    omega_l = OMEGA_IE * np.array([0.0, math.cos(lat), math.sin(lat)])
    return mat_lb, mat_lb.T @ omega_l, mat_lb.T @ (-np.asarray(gravity))


def imu_errors(sc: StaticScenario, n_samples: int,
               rng: np.random.Generator) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Return the gyro (rad/s) and accelerometer (m/s^2) errors, each shape (n, 3)."""
    st = sc.static
    rate = st.imu_hz
    out = []
    for sensor, bias, white, flicker, walk in (
            ('gyro', 'bias_dph', 'angle_random_walk_deg_per_sqrt_h', 'bias_instability_dph',
             'rate_random_walk_dph_per_sqrt_h'),
            ('accel', 'bias_ug', 'velocity_random_walk_mps_per_sqrt_h', 'bias_instability_ug',
             'bias_random_walk_ug_per_sqrt_h')):
        errors = getattr(st, sensor)

        def si(key: str) -> NDArray[np.float64]:
            return np.array(getattr(errors, key), dtype=float) * _FACTORS[key]
        out.append(sensor_errors(rng, n_samples, rate, bias=si(bias), density=si(white),
                                 instability=si(flicker), walk=si(walk)))
    return out[0], out[1]


def static_overrides(sc: StaticScenario, imu_rate: float | None,
                     duration_scale: float | None) -> StaticScenario:
    """Return a static scenario with ``--imu-rate`` (Hz) and ``--duration-scale`` applied."""
    st = sc.static
    if imu_rate:
        st = replace(st, imu_hz=positive(imu_rate, '--imu-rate'))
    if duration_scale:
        st = replace(st, duration_s=st.duration_s * positive(duration_scale, '--duration-scale'))
    return replace(sc, static=st)


def _quantise(values: np.ndarray, lsb: float) -> np.ndarray:
    return np.round(values / lsb) * lsb if lsb > 0 else values


def simulate_static(sc: StaticScenario, out: Path) -> SimResult:
    """Write the static scenario's bag to ``out`` (a new rosbag2 directory).

    Returns
    -------
    SimResult
        With no segments or fixes; ``messages`` counts the IMU messages.
    """
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
    out = Path(out)
    if out.exists():
        raise OutputPathError(f'{out}: exists already; not overwriting')
    st = sc.static
    rate = st.imu_hz
    n = int(math.floor(st.duration_s * rate + 1e-9)) + 1
    rng = np.random.default_rng(sc.seed)
    _, omega_b, force_b = _truth(sc)
    gyro_err, accel_err = imu_errors(sc, n, rng)
    omega = _quantise(omega_b[None, :] + gyro_err, st.gyro_lsb_rps)
    force = _quantise(force_b[None, :] + accel_err, st.accel_lsb_mps2)
    yaw = math.pi / 2 - st.heading_deg * DEG  # ENU yaw of the FLU body
    quat = np.tile([0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)], (n, 1))
    start_ns = int(round(sc.start.time_s * 1e9))
    stamps = start_ns + np.round(np.arange(n) * (1e9 / rate)).astype(np.int64)
    blob = encode_imu_cdr(stamps, quat, omega, force, frame_id=st.frame_id,
                          covariances=IMU_COVARIANCES)
    writer = Writer(out, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    writer.open()
    try:
        conn = writer.add_connection(st.topic, 'sensor_msgs/msg/Imu',
                                     typestore=TYPESTORE)
        write = writer.write
        for k in range(n):
            write(conn, int(stamps[k]), blob[k].tobytes())
    finally:
        writer.close()
    return SimResult(segments=[], fix_times=[], messages={'imu': n})
