"""The node's parameters: names, defaults, ranges, validation and loading.

One schema serves the node (which declares each entry with a
``ParameterDescriptor``) and the tools (which read the same
``config/*.yaml`` files in the ``ros__parameters`` format). Datasheet units
are in the names; :func:`engine_config` converts to SI. Nothing here imports
rclpy.
"""

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from navprop_ros.core.config import AlertConfig, EngineConfig
from navprop_ros.core.calibration import simplex_triad
from navprop_ros.core.errors import ConfigError
from navprop_ros.core.sources import SourceCoefficients
from navprop_ros.core.triad import check_rotation, mat_from_rpy
from navprop_ros.core.units import DEG

__all__ = ['ParamSpec', 'SCHEMA', 'defaults', 'validate', 'engine_config', 'load_params_file',
           'mounting_matrix', 'NODE_NAME', 'read_yaml_mapping']

NODE_NAME = 'navprop'


@dataclass(frozen=True, kw_only=True)
class ParamSpec:
    """One parameter: name, default, description and its allowed values.

    Attributes
    ----------
    name : str
        Dotted parameter name.
    default : bool, int, float, str or list of float
        Default value; its type is the parameter's type.
    description : str
        One line for ``ParameterDescriptor.description``, with units.
    low, high : float or None
        Inclusive numeric range (each element for arrays).
    choices : tuple of str
        Allowed strings.
    length : int or None
        Required array length.
    """

    name: str
    default: Any
    description: str
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] = ()
    length: int | None = None

    def check(self, value: Any) -> Any:
        """Return ``value`` coerced to the parameter's type, or raise ConfigError."""
        kind = type(self.default)
        if kind is bool:
            if not isinstance(value, bool):
                raise ConfigError(f'{self.name}: expected true or false, got {value!r}')
            return value
        if kind is str:
            if not isinstance(value, str):
                raise ConfigError(f'{self.name}: expected a string, got {value!r}')
            if self.choices and value not in self.choices:
                raise ConfigError(f'{self.name}: {value!r} is not one of '
                                  f'{", ".join(self.choices)}')
            return value
        if kind is list:
            if not isinstance(value, (list, tuple)) or isinstance(value, str):
                raise ConfigError(f'{self.name}: expected a list of {self.length} numbers')
            items = [self._number(v, index=i) for i, v in enumerate(value)]
            if self.length is not None and len(items) != self.length:
                raise ConfigError(f'{self.name}: expected {self.length} numbers, '
                                  f'got {len(items)}')
            return items
        number = self._number(value)
        return int(number) if kind is int else number

    def _number(self, value: Any, index: int | None = None) -> float:
        where = self.name if index is None else f'{self.name}[{index}]'
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f'{where}: expected a number, got {value!r}')
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f'{where}: {value} is not finite')
        if self.low is not None and value < self.low:
            raise ConfigError(f'{where}: {value:g} is below the minimum {self.low:g}')
        if self.high is not None and value > self.high:
            raise ConfigError(f'{where}: {value:g} is above the maximum {self.high:g}')
        return value


def _triad_default() -> list[float]:
    return [float(x) for x in simplex_triad().T.reshape(-1)]


SCHEMA: tuple[ParamSpec, ...] = (
    ParamSpec(name='model', default='report', choices=('report', 'full'),
              description="error model: 'report' (the report's Table 1) or 'full'"),
    ParamSpec(name='sources.misalignment_arcsec', default=[30.0, 30.0, 30.0], length=3,
              low=-36000.0, high=36000.0,
              description='initial misalignment 1-sigma, arcsec: report X, Y (level), Z'),
    ParamSpec(name='sources.accel_bias_ug', default=[50.0, 50.0, 50.0], length=3,
              low=-1e6, high=1e6, description='accelerometer bias per triad axis, micro-g'),
    ParamSpec(name='sources.accel_scale_factor_ppm', default=[60.0, 60.0, 60.0], length=3,
              low=-1e6, high=1e6,
              description='accelerometer scale-factor error per triad axis, ppm'),
    ParamSpec(name='sources.gyro_bias_dph', default=[0.01, 0.01, 0.01], length=3,
              low=-3600.0, high=3600.0, description='gyro bias per triad axis, deg/h'),
    ParamSpec(name='sources.gyro_scale_factor_ppm', default=[0.0, 0.0, 0.0], length=3,
              low=-1e6, high=1e6, description='gyro scale-factor error per triad axis, ppm (full)'),
    ParamSpec(name='sources.angle_random_walk_deg_per_sqrt_h', default=[0.0, 0.0, 0.0],
              length=3, low=0.0, high=100.0,
              description='gyro angle random walk, deg/sqrt(h) (full)'),
    ParamSpec(name='sources.velocity_random_walk_mps_per_sqrt_h', default=[0.0, 0.0, 0.0],
              length=3, low=0.0, high=100.0,
              description='accelerometer velocity random walk, m/s/sqrt(h) (full)'),
    ParamSpec(name='sources.gyro_bias_instability_dph', default=[0.0, 0.0, 0.0], length=3,
              low=0.0, high=3600.0,
              description='gyro bias instability (Gauss-Markov sigma), deg/h (full)'),
    ParamSpec(name='sources.gyro_bias_correlation_time_s', default=[3600.0, 3600.0, 3600.0],
              length=3, low=1.0, high=1e7,
              description='gyro bias Gauss-Markov correlation time, s (full)'),
    ParamSpec(name='sources.accel_bias_instability_ug', default=[0.0, 0.0, 0.0], length=3,
              low=0.0, high=1e6,
              description='accelerometer bias instability (Gauss-Markov sigma), ug (full)'),
    ParamSpec(name='sources.accel_bias_correlation_time_s', default=[3600.0, 3600.0, 3600.0],
              length=3, low=1.0, high=1e7,
              description='accelerometer bias Gauss-Markov correlation time, s (full)'),
    ParamSpec(name='sources.rate_random_walk_dph_per_sqrt_h', default=[0.0, 0.0, 0.0],
              length=3, low=0.0, high=1e3,
              description='gyro rate random walk, deg/h/sqrt(h) (full)'),
    ParamSpec(name='sources.accel_bias_temp_coeff_ug_per_degc', default=[0.0, 0.0, 0.0],
              length=3, low=-1e5, high=1e5,
              description='accelerometer bias temperature coefficient, ug/degC (full)'),
    ParamSpec(name='sources.gyro_bias_temp_coeff_dph_per_degc', default=[0.0, 0.0, 0.0],
              length=3, low=-1e3, high=1e3,
              description='gyro bias temperature coefficient, deg/h/degC (full)'),
    ParamSpec(name='temperature.calibration_c', default=20.0, low=-100.0, high=200.0,
              description='sensor temperature at calibration, degC (full)'),
    ParamSpec(name='alignment.mode', default='optical', choices=('optical', 'self'),
              description="'self': initial tilt correlated with accelerometer bias (full)"),
    ParamSpec(name='vertical.mode', default='ignore', choices=('ignore', 'baro_aided'),
              description="vertical channel: 'ignore' or 'baro_aided' (full)"),
    ParamSpec(name='vertical.baro_sigma_m', default=3.0, low=0.01, high=1e4,
              description='baro altitude 1-sigma, m (full, baro_aided)'),
    ParamSpec(name='position.latitude_deg', default=45.0, low=-89.9, high=89.9,
              description='latitude for earth rate and gravity, deg (full)'),
    ParamSpec(name='position.altitude_m', default=0.0, low=-1000.0, high=1e5,
              description='altitude above the ellipsoid, m (full)'),
    ParamSpec(name='full.earth_rate', default=True, description='model earth rate (full)'),
    ParamSpec(name='full.coriolis', default=True, description='model Coriolis (full)'),
    ParamSpec(name='full.transport_rate', default=True, description='model transport rate (full)'),
    ParamSpec(name='triad.matrix', default=_triad_default(), length=9, low=-1.0, high=1.0,
              description='sensor axes in the body frame (FLU), row-major: row i is axis i'),
    ParamSpec(name='imu.mounting_rpy_deg', default=[0.0, 0.0, 0.0], length=3,
              low=-360.0, high=360.0,
              description='rotation from the IMU frame to the body frame, roll pitch yaw, deg'),
    ParamSpec(name='heading.source', default='topic', choices=('topic', 'imu', 'odom'),
              description="heading from 'topic' (Float64, deg cw from north), 'imu' or 'odom'"),
    ParamSpec(name='speed.source', default='topic', choices=('topic', 'twist', 'odom'),
              description="speed from 'topic' (Float64, m/s), 'twist' or 'odom'"),
    ParamSpec(name='speed.max_mps', default=100.0, low=0.1, high=1e4,
              description='largest plausible speed, m/s; assumed when speed is stale'),
    ParamSpec(name='speed.hold_s', default=2.0, low=0.0, high=3600.0,
              description='keep the last speed this long before assuming speed.max_mps, s'),
    ParamSpec(name='alert.threshold_m', default=5556.0, low=1e-3, high=1e8,
              description='horizontal error at alert.probability that needs an update, m'),
    ParamSpec(name='alert.probability', default=0.95, low=0.5, high=0.999999,
              description='probability of the horizontal radius (0.95: ANP/EPU)'),
    ParamSpec(name='alert.lookahead_s', default=7200.0, low=1.0, high=864000.0,
              description='forecast horizon, s; beyond it time_to_update is +inf'),
    ParamSpec(name='alert.warn_before_s', default=600.0, low=0.0, high=864000.0,
              description='raise update_needed when the forecast falls below this, s'),
    ParamSpec(name='alert.use_envelope', default=True,
              description='alert on the Schuler envelope bound (true) or the radius (false)'),
    ParamSpec(name='alert.hysteresis', default=0.05, low=0.0, high=0.5,
              description='fraction below the threshold before a fix clears the alert'),
    ParamSpec(name='fix.default_sigma_m', default=5.0, low=1e-3, high=1e6,
              description='1-sigma per axis of a fix without covariance (and of ~/reset), m'),
    ParamSpec(name='imu_timeout_s', default=1.0, low=0.001, high=3600.0,
              description='IMU silent this long: diagnostic ERROR and update_needed, s'),
    ParamSpec(name='heading_timeout_s', default=2.0, low=0.001, high=3600.0,
              description='heading silent this long: diagnostic WARN, s'),
    ParamSpec(name='speed_timeout_s', default=2.0, low=0.001, high=3600.0,
              description='speed silent this long: diagnostic WARN, s'),
    ParamSpec(name='max_dt_s', default=1.0, low=0.001, high=86400.0,
              description='input gap that is flagged as a time jump, s'),
    ParamSpec(name='publish_rate_hz', default=1.0, low=0.01, high=100.0,
              description='budget outputs per second of input time, Hz'),
    ParamSpec(name='propagation_substeps', default=10, low=1, high=1000,
              description='exact propagation steps per publish period'),
    ParamSpec(name='time_source', default='header', choices=('header', 'receive'),
              description="stamp inputs by their 'header' or by 'receive' time"),
    ParamSpec(name='input_qos', default='sensor_data', choices=('sensor_data', 'reliable'),
              description="QoS of the inputs: 'sensor_data' (best effort) or 'reliable'"),
    ParamSpec(name='frame_id', default='map', description='frame_id of ~/covariance (ENU)'),
)

_BY_NAME = {spec.name: spec for spec in SCHEMA}


def defaults() -> dict[str, Any]:
    """Return every parameter's default, by name."""
    return {spec.name: spec.default for spec in SCHEMA}


def validate(values: dict[str, Any], *, partial: bool = False) -> dict[str, Any]:
    """Check names, types, ranges and cross-parameter rules.

    Parameters
    ----------
    values : dict
        Parameter values by dotted name.
    partial : bool
        Fill missing names with defaults (True) or require none missing.

    Returns
    -------
    dict
        The complete, coerced parameter set.

    Raises
    ------
    ConfigError
        Naming the first offending key.
    """
    unknown = sorted(set(values) - set(_BY_NAME) - {'use_sim_time'})
    if unknown:
        raise ConfigError(f'{unknown[0]}: unknown parameter')
    merged = defaults()
    merged.update({k: v for k, v in values.items() if k != 'use_sim_time'})
    out = {name: _BY_NAME[name].check(value) for name, value in merged.items()}
    check_rotation(np.array(out['triad.matrix']).reshape(3, 3), name='triad.matrix')
    if out['alert.warn_before_s'] > out['alert.lookahead_s']:
        raise ConfigError(f"alert.warn_before_s: {out['alert.warn_before_s']:g} exceeds "
                          f"alert.lookahead_s = {out['alert.lookahead_s']:g}")
    return out


def mounting_matrix(values: dict[str, Any]) -> np.ndarray:
    """Return ``mat_bi``: IMU frame to body frame, from ``imu.mounting_rpy_deg``."""
    roll, pitch, yaw = (float(v) * DEG for v in values['imu.mounting_rpy_deg'])
    return mat_from_rpy(roll, pitch, yaw)


def full_model_config(values: dict[str, Any]):
    """Return the :class:`~navprop_ros.core.full_model.FullModelConfig` of the parameters."""
    from navprop_ros.core.full_model import FullModelConfig

    def triple(name: str) -> tuple[float, float, float]:
        return tuple(float(v) for v in values[name])

    return FullModelConfig(
        latitude_deg=values['position.latitude_deg'], altitude_m=values['position.altitude_m'],
        earth_rate=values['full.earth_rate'], coriolis=values['full.coriolis'],
        transport_rate=values['full.transport_rate'], vertical_mode=values['vertical.mode'],
        baro_sigma_m=values['vertical.baro_sigma_m'], alignment_mode=values['alignment.mode'],
        misalignment_arcsec=triple('sources.misalignment_arcsec'),
        accel_bias_ug=triple('sources.accel_bias_ug'),
        accel_scale_factor_ppm=triple('sources.accel_scale_factor_ppm'),
        gyro_bias_dph=triple('sources.gyro_bias_dph'),
        gyro_scale_factor_ppm=triple('sources.gyro_scale_factor_ppm'),
        accel_bias_temp_coeff_ug_per_degc=triple('sources.accel_bias_temp_coeff_ug_per_degc'),
        gyro_bias_temp_coeff_dph_per_degc=triple('sources.gyro_bias_temp_coeff_dph_per_degc'),
        calibration_temperature_c=values['temperature.calibration_c'],
        angle_random_walk_deg_per_sqrt_h=triple('sources.angle_random_walk_deg_per_sqrt_h'),
        velocity_random_walk_mps_per_sqrt_h=triple('sources.velocity_random_walk_mps_per_sqrt_h'),
        gyro_bias_instability_dph=triple('sources.gyro_bias_instability_dph'),
        gyro_bias_correlation_time_s=triple('sources.gyro_bias_correlation_time_s'),
        accel_bias_instability_ug=triple('sources.accel_bias_instability_ug'),
        accel_bias_correlation_time_s=triple('sources.accel_bias_correlation_time_s'),
        rate_random_walk_dph_per_sqrt_h=triple('sources.rate_random_walk_dph_per_sqrt_h'))


def engine_config(values: dict[str, Any], *, model_factory=None) -> EngineConfig:
    """Build the engine's SI configuration from validated parameters.

    ``model: full`` builds :class:`~navprop_ros.core.full_model.FullModel`
    unless a ``model_factory`` is given.
    """
    mat_bs_full = np.array(values['triad.matrix'], dtype=float).reshape(3, 3).T
    if model_factory is None and values['model'] == 'full':
        from navprop_ros.core.full_model import FullModel
        config = full_model_config(values)

        def model_factory(kin):
            return FullModel(config, mat_bs_full, kin)
    coefficients = SourceCoefficients.from_datasheet(
        misalignment_arcsec=values['sources.misalignment_arcsec'],
        accel_bias_ug=values['sources.accel_bias_ug'],
        accel_scale_factor_ppm=values['sources.accel_scale_factor_ppm'],
        gyro_bias_dph=values['sources.gyro_bias_dph'])
    alert = AlertConfig(threshold_m=values['alert.threshold_m'],
                        probability=values['alert.probability'],
                        lookahead_s=values['alert.lookahead_s'],
                        warn_before_s=values['alert.warn_before_s'],
                        use_envelope=values['alert.use_envelope'],
                        hysteresis=values['alert.hysteresis'])
    mat_bs = np.array(values['triad.matrix'], dtype=float).reshape(3, 3).T
    return EngineConfig(coefficients=coefficients, mat_bs=mat_bs, alert=alert,
                        model_factory=model_factory,
                        publish_rate_hz=values['publish_rate_hz'],
                        substeps=int(values['propagation_substeps']),
                        fix_default_sigma_m=values['fix.default_sigma_m'],
                        max_dt_s=values['max_dt_s'], speed_hold_s=values['speed.hold_s'],
                        speed_max_mps=values['speed.max_mps'], mat_bi=mounting_matrix(values),
                        heading_from_imu=values['heading.source'] == 'imu')


def _flatten(tree: dict[str, Any], prefix: str = '') -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            flat.update(_flatten(value, name + '.'))
        else:
            flat[name] = value
    return flat


def read_yaml_mapping(path: Path, *, what: str, expected: str,
                      error: type[Exception] = ConfigError) -> dict[str, Any]:
    """Read a YAML file with the safe loader; it must hold a mapping.

    Raises
    ------
    error
        ``"<path>: cannot read <what>: ..."`` or ``"<path>: expected <expected>"``.
    """
    try:
        tree = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise error(f'{path}: cannot read {what}: {exc}') from None
    if not isinstance(tree, dict):
        raise error(f'{path}: expected {expected}')
    return tree


def load_params_file(path: Path, *, node_name: str = NODE_NAME) -> dict[str, Any]:
    """Read a ``ros__parameters`` YAML file (safe loader) and validate it.

    Entries under ``/**``, ``<node_name>`` or ``/<node_name>`` apply, in
    that order.

    Raises
    ------
    ConfigError
        With the file name and the offending key.
    """
    tree = read_yaml_mapping(path, what='parameters',
                             expected='a mapping of node names to ros__parameters')
    values: dict[str, Any] = {}
    found = False
    for key in ('/**', node_name, '/' + node_name):
        section = tree.get(key)
        if isinstance(section, dict) and isinstance(section.get('ros__parameters'), dict):
            values.update(_flatten(section['ros__parameters']))
            found = True
    if not found:
        raise ConfigError(f"{path}: no '{node_name}: ros__parameters:' section")
    try:
        return validate(values, partial=True)
    except ConfigError as exc:
        raise ConfigError(f'{path}: {exc}') from None
