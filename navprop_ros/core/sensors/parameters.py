# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Every parameter of the budget, declared once: name, type, default, unit, range.

This module is the one home of each parameter's datasheet unit, its factor to
SI, its range, its default and its description. Everything else derives from
it: the node's ``ParameterDescriptor`` objects, the parameter-file checks of
the node and the tools (:mod:`navprop_ros.pipeline.params`), the core configurations'
defaults, ranges and SI conversion (:class:`~navprop_ros.core.sensors.sources.SourceCoefficients`,
:class:`~navprop_ros.core.models.full_model.FullModelConfig`, the alert and engine
settings), the simulator's error sampling and the README's parameter table.

Names carry the datasheet unit (``_arcsec``, ``_ug``, ``_ppm``, ``_dph``);
``si_factor`` converts: ``value_si = value * si_factor``. Nothing here imports
rclpy.
"""

import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
from numpy.typing import NDArray

from navprop_ros.core.errors import ConfigError
from navprop_ros.core.sensors.triad import simplex_triad_rows
from navprop_ros.core.sensors.units import (ARCSEC, DEG, DEG_PER_SQRT_H, DPH, HOUR, MICRO_G,
                                            MPS_PER_SQRT_H, PPM)

__all__ = ['Declaration', 'DECLARATIONS', 'declaration', 'default_of', 'si_factor',
           'to_si', 'markdown_row', 'markdown_table', 'KINDS', 'UPPER_ENDS',
           'ERROR_SOURCES']

#: the parameter types, as ROS knows them
KINDS = ('bool', 'int', 'float', 'str', 'floats')
#: the longest value a message repeats whole (a refused value may be a megabyte)
_SHOWN_CHARS = 80


def _shown(value: Any) -> str:
    """Return ``repr(value)``, cut to :data:`_SHOWN_CHARS` with its length said."""
    text = repr(value)
    if len(text) <= _SHOWN_CHARS:
        return text
    return f'{text[:_SHOWN_CHARS - 20]}... ({len(text)} characters)'


@dataclass(frozen=True, kw_only=True)
class Declaration:
    """One parameter, declared once.

    Attributes
    ----------
    name : str
        Dotted parameter name (``sources.gyro_bias_dph``).
    kind : str
        One of :data:`KINDS`; ``'floats'`` is a list of ``length`` numbers.
    description : str
        One line for ``ParameterDescriptor.description``.
    default : bool, int, float, str, list of float or None
        The default; None when ``default_factory`` gives it.
    default_factory : callable or None
        Returns the default (for a default computed from data).
    unit : str
        Datasheet unit of the value as written (``deg/h``); empty if none.
    si_factor : float
        Multiply the value by this to get SI.
    low, high : float or None
        Inclusive range, of each element for ``'floats'``.
    sigma : bool
        The value is a 1-sigma (or a magnitude): negative values are refused
        with that reason.
    choices : tuple of str
        The allowed strings of a ``'str'`` parameter (empty: any string).
    length : int or None
        Number of elements of a ``'floats'`` parameter.
    default_label : str
        How the README table names a computed default.
    upper_end_of : str
        The parameter whose interval this one closes (``sources.<name>_max``
        of ``sources.<name>``): zero on every axis means a point, the value
        of ``upper_end_of`` alone. Empty for an ordinary parameter.
    """

    name: str
    kind: str
    description: str
    default: Any = None
    default_factory: Callable[[], Any] | None = None
    unit: str = ''
    si_factor: float = 1.0
    low: float | None = None
    high: float | None = None
    sigma: bool = False
    choices: tuple[str, ...] = ()
    length: int | None = None
    default_label: str = ''
    upper_end_of: str = ''

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ConfigError(f'{self.name}: kind {self.kind!r} is not one of {KINDS}')
        if (self.default is None) == (self.default_factory is None):
            raise ConfigError(f'{self.name}: give exactly one of default, default_factory')

    def default_value(self) -> Any:
        """Return the default (a fresh list for ``'floats'``)."""
        if self.default_factory is not None:
            return self.default_factory()
        return list(self.default) if self.kind == 'floats' else self.default

    def check(self, value: Any) -> Any:
        """Return ``value`` coerced to the declared type, or raise ConfigError.

        An integer is accepted where a float is declared (alone or in a list);
        the range is checked after the conversion.

        Raises
        ------
        ConfigError
            ``"<name>: <reason>"`` (``"<name>[i]: ..."`` for a list element).
        """
        if self.kind == 'bool':
            if not isinstance(value, bool):
                raise ConfigError(f'{self.name}: expected true or false, got {_shown(value)}')
            return value
        if self.kind == 'str':
            return self._check_str(value)
        if self.kind == 'floats':
            return self._check_list(value)
        number = self._number(value)
        if self.kind == 'int':
            if number != int(number):
                raise ConfigError(f'{self.name}: expected an integer, got {_shown(value)}')
            return int(number)
        return number

    def _check_str(self, value: Any) -> str:
        if not isinstance(value, str):
            raise ConfigError(f'{self.name}: expected a string, got {_shown(value)}')
        if self.choices and value not in self.choices:
            raise ConfigError(f'{self.name}: {_shown(value)} is not one of '
                              f'{", ".join(self.choices)}')
        return value

    def _check_list(self, value: Any) -> list[float]:
        if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)):
            raise ConfigError(f'{self.name}: expected a list of {self.length} numbers, '
                              f'got {_shown(value)}')
        if self.length is not None and len(value) != self.length:
            raise ConfigError(f'{self.name}: expected {self.length} numbers, got {len(value)}')
        return [self._number(v, index=i) for i, v in enumerate(value)]

    def _number(self, value: Any, index: int | None = None) -> float:
        where = self.name if index is None else f'{self.name}[{index}]'
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f'{where}: expected a number, got {_shown(value)}')
        number = float(value)
        if not math.isfinite(number):
            raise ConfigError(f'{where}: {number} is not finite')
        if self.sigma and number < 0:
            raise ConfigError(f'{where}: {number:g} is negative; a 1-sigma must be >= 0')
        if self.low is not None and number < self.low:
            raise ConfigError(f'{where}: {number:g} is below the minimum {self.low:g}')
        if self.high is not None and number > self.high:
            raise ConfigError(f'{where}: {number:g} is above the maximum {self.high:g}')
        return number

    def to_si(self, value: Any) -> Any:
        """Return ``value`` (datasheet unit) in SI: a float, or an ndarray for lists."""
        if self.kind == 'floats':
            return np.asarray(value, dtype=float) * self.si_factor
        return float(value) * self.si_factor


def _sigmas(name: str, default: float, unit: str, factor: float, high: float,
            what: str) -> Declaration:
    return Declaration(name=f'sources.{name}', kind='floats', length=3, default=[default] * 3,
                       unit=unit, si_factor=factor, low=0.0, high=high, sigma=True,
                       description=f'{what}, per sensor axis')


def _three(name: str, default: float, unit: str, low: float, high: float,
           what: str) -> Declaration:
    return Declaration(name=name, kind='floats', length=3, default=[default] * 3, unit=unit,
                       low=low, high=high, description=what)


_SOURCES = (
    _sigmas('misalignment_arcsec', 30.0, 'arcsec', ARCSEC, 36000.0,
            "initial misalignment 1-sigma: the report's X, Y (level) and Z (azimuth)"),
    Declaration(name='sources.initial_velocity_mps', kind='floats', length=3,
                default=[0.0] * 3, unit='m/s', low=0.0, high=1000.0, sigma=True,
                description='initial velocity error 1-sigma at alignment (and ~/realign), '
                            'east, north, up (up: vertical.mode baro_aided, full)'),
    _sigmas('accel_bias_ug', 50.0, 'ug', MICRO_G, 1e6, 'accelerometer bias 1-sigma'),
    _sigmas('accel_scale_factor_ppm', 60.0, 'ppm', PPM, 1e6,
            'accelerometer scale-factor error 1-sigma'),
    _sigmas('gyro_bias_dph', 0.01, 'deg/h', DPH, 3600.0, 'gyro bias 1-sigma'),
    _sigmas('gyro_scale_factor_ppm', 0.0, 'ppm', PPM, 1e6,
            'gyro scale-factor error 1-sigma (full)'),
    _sigmas('angle_random_walk_deg_per_sqrt_h', 0.0, 'deg/sqrt(h)', DEG_PER_SQRT_H, 100.0,
            'gyro angle random walk (full)'),
    _sigmas('velocity_random_walk_mps_per_sqrt_h', 0.0, 'm/s/sqrt(h)', MPS_PER_SQRT_H, 100.0,
            'accelerometer velocity random walk (full)'),
    _sigmas('gyro_bias_instability_dph', 0.0, 'deg/h', DPH, 3600.0,
            'gyro bias instability: the Gauss-Markov 1-sigma (full)'),
    _three('sources.gyro_bias_correlation_time_s', 3600.0, 's', 1.0, 1e7,
           'gyro bias Gauss-Markov correlation time (full)'),
    _sigmas('accel_bias_instability_ug', 0.0, 'ug', MICRO_G, 1e6,
            'accelerometer bias instability: the Gauss-Markov 1-sigma (full)'),
    _three('sources.accel_bias_correlation_time_s', 3600.0, 's', 1.0, 1e7,
           'accelerometer bias Gauss-Markov correlation time (full)'),
    _sigmas('rate_random_walk_dph_per_sqrt_h', 0.0, 'deg/h/sqrt(h)', DPH / math.sqrt(HOUR),
            1e3, 'gyro rate random walk (full)'),
    _sigmas('accel_bias_random_walk_ug_per_sqrt_h', 0.0, 'ug/sqrt(h)',
            MICRO_G / math.sqrt(HOUR), 1e6, 'accelerometer bias random walk (full)'),
    _sigmas('accel_bias_temp_coeff_ug_per_degc', 0.0, 'ug/degC', MICRO_G, 1e5,
            'accelerometer bias temperature coefficient 1-sigma (full)'),
    _sigmas('gyro_bias_temp_coeff_dph_per_degc', 0.0, 'deg/h/degC', DPH, 1e3,
            'gyro bias temperature coefficient 1-sigma (full)'),
)


def _upper_end(lower: Declaration) -> Declaration:
    """Return the declaration of ``<lower>_max``, the upper end of ``lower``'s interval."""
    return Declaration(name=f'{lower.name}_max', kind='floats', length=3, default=[0.0] * 3,
                       unit=lower.unit, si_factor=lower.si_factor, low=0.0, high=lower.high,
                       sigma=lower.sigma, upper_end_of=lower.name,
                       description=f'upper end of {lower.name} (the lower end), per axis; '
                                   '0 on every axis: a point')


#: ``sources.<name>_max``: the upper end of each source's interval (docs/physics.md)
_SOURCE_UPPER_ENDS = tuple(_upper_end(lower) for lower in _SOURCES)

_FULL = (
    Declaration(name='temperature.calibration_c', kind='float', default=20.0, unit='degC',
                low=-100.0, high=200.0, description='sensor temperature at calibration (full)'),
    Declaration(name='alignment.mode', kind='str', default='optical', choices=('optical', 'self'),
                description="'self': initial tilt correlated with the accelerometer bias (full)"),
    Declaration(name='vertical.mode', kind='str', default='ignore',
                choices=('ignore', 'baro_aided'),
                description="vertical channel: 'ignore' or 'baro_aided' (full)"),
    Declaration(name='vertical.baro_sigma_m', kind='float', default=3.0, unit='m', low=0.01,
                high=1e4, description='baro altitude 1-sigma (full, baro_aided)'),
    Declaration(name='position.latitude_deg', kind='float', default=45.0, unit='deg',
                si_factor=DEG, low=-89.9, high=89.9,
                description='latitude for earth rate and gravity (full)'),
    Declaration(name='position.altitude_m', kind='float', default=0.0, unit='m', low=-1000.0,
                high=1e5, description='altitude above the ellipsoid (full)'),
    Declaration(name='full.earth_rate', kind='bool', default=True,
                description='model the earth rate (full)'),
    Declaration(name='full.coriolis', kind='bool', default=True,
                description='model Coriolis (full)'),
    Declaration(name='full.transport_rate', kind='bool', default=True,
                description='model the transport rate (full)'),
)

_GEOMETRY_AND_INPUTS = (
    Declaration(name='triad.matrix', kind='floats', length=9, default_factory=simplex_triad_rows,
                default_label='the simplex triad', low=-1.0, high=1.0,
                description='sensor axes in the body frame (FLU), row-major: row i is axis i; '
                            'orthonormal within 1e-6'),
    _three('imu.mounting_rpy_deg', 0.0, 'deg', -360.0, 360.0,
           'rotation from the IMU frame to the body frame: roll, pitch, yaw'),
    Declaration(name='heading.source', kind='str', default='topic',
                choices=('topic', 'imu', 'odom'),
                description="heading from 'topic' (Float64, deg cw from north), 'imu' or 'odom'"),
    Declaration(name='speed.source', kind='str', default='topic',
                choices=('topic', 'twist', 'odom'),
                description="speed from 'topic' (Float64, m/s), 'twist' or 'odom'"),
    Declaration(name='speed.max_mps', kind='float', default=100.0, unit='m/s', low=0.1,
                high=1e4, description='largest plausible speed; assumed when speed is stale'),
    Declaration(name='speed.hold_s', kind='float', default=2.0, unit='s', low=0.0, high=3600.0,
                description='keep the last speed this long before assuming speed.max_mps'),
)

_ALERT = (
    Declaration(name='alert.threshold_m', kind='float', default=5556.0, unit='m', low=1e-3,
                high=1e8,
                description='horizontal error at alert.probability that needs an update '
                            '(5556 m: 3 nmi)'),
    Declaration(name='alert.probability', kind='float', default=0.95, low=0.5, high=0.999999,
                description='probability of the horizontal radius (0.95: ANP/EPU)'),
    Declaration(name='alert.lookahead_s', kind='float', default=7200.0, unit='s', low=1.0,
                high=864000.0, description='forecast horizon; beyond it time_to_update is +inf'),
    Declaration(name='alert.warn_before_s', kind='float', default=600.0, unit='s', low=0.0,
                high=864000.0,
                description='raise update_needed when the forecast falls below this; '
                            'at most alert.lookahead_s'),
    Declaration(name='alert.quantity', kind='str', default='bound',
                choices=('bound', 'radius', 'protection_level'),
                description="what the alert compares with the threshold: 'bound', the elapsed "
                            "bound ~/error_bound (the largest radius since the last update), "
                            "'radius', the current radius, or 'protection_level', "
                            "~/protection_level (RNP's alert limit)"),
    Declaration(name='alert.hysteresis', kind='float', default=0.05, low=0.0, high=0.5,
                description='fraction below the threshold before a fix clears the alert'),
    Declaration(name='integrity.risk', kind='float', default=1e-7, low=0.0, high=0.05,
                description='integrity risk of ~/protection_level, the radius holding the '
                            'error with probability 1 - risk under the Gaussian budget; 0: '
                            'off; else at least 1e-12'),
    Declaration(name='fix.default_sigma_m', kind='float', default=5.0, unit='m', low=1e-3,
                high=1e6, description='1-sigma per axis of a fix without covariance '
                                      '(and of ~/reset)'),
    Declaration(name='fix.mode', kind='str', default='reset', choices=('reset', 'filter'),
                description="what the navigator does with a fix: 'reset' overwrites its "
                            "position (velocity, tilt and biases carry on); 'filter' is a "
                            "loosely coupled Kalman navigator (model: full only)"),
    Declaration(name='fix.max_age_s', kind='float', default=30.0, unit='s', low=0.0,
                high=600.0, description='a fix stamped up to this far behind the budget '
                                        'clock is applied at its stamp and the budget '
                                        're-propagated; an older one is refused '
                                        '(fix.too_old); 0 refuses every late fix'),
    Declaration(name='fix.min_sigma_m', kind='float', default=0.1, unit='m', low=1e-4,
                high=1e3, description='smallest 1-sigma per axis of a fix covariance; a '
                                      'smaller one is raised to it (counted)'),
    Declaration(name='imu.max_rate_rps', kind='float', default=35.0, unit='rad/s', low=0.1,
                high=1e300, description='largest plausible IMU angular rate component; '
                                        'beyond it a sample is refused (imu.out_of_range)'),
    Declaration(name='imu.max_force_mps2', kind='float', default=2000.0, unit='m/s^2',
                low=1.0, high=1e300,
                description='largest plausible IMU specific force component; beyond it a '
                            'sample is refused (imu.out_of_range)'),
    Declaration(name='temperature.plausible_c', kind='floats', length=2,
                default=[-100.0, 200.0], unit='degC', low=-1e4, high=1e4,
                description='[lowest, highest] plausible sensor temperature; beyond it a '
                            'Temperature is refused (temperature.out_of_range)'),
)

_NODE = (
    Declaration(name='imu_timeout_s', kind='float', default=1.0, unit='s', low=0.001,
                high=3600.0, description='IMU silent this long: diagnostic ERROR and '
                                         'update_needed'),
    Declaration(name='heading_timeout_s', kind='float', default=2.0, unit='s', low=0.001,
                high=3600.0, description='heading silent this long: diagnostic WARN; no budget '
                                         'this long after the start for a known cause (an IMU '
                                         'without orientation): ERROR'),
    Declaration(name='speed_timeout_s', kind='float', default=2.0, unit='s', low=0.001,
                high=3600.0, description='speed silent this long: diagnostic WARN'),
    Declaration(name='max_dt_s', kind='float', default=1.0, unit='s', low=0.001, high=86400.0,
                description='input gap that is flagged as a time jump'),
    Declaration(name='max_future_s', kind='float', default=86400.0, unit='s', low=0.001,
                high=1e7, description='a stamp this far ahead of the budget clock is refused '
                                      '(future_stamp), an auxiliary one this far behind the '
                                      'IMU time too (stale_stamp)'),
    Declaration(name='publish_rate_hz', kind='float', default=1.0, unit='Hz', low=0.01,
                high=100.0, description='budget outputs per second of input time'),
    Declaration(name='propagation_substeps', kind='int', default=10, low=1, high=1000,
                description='exact propagation steps per publish period'),
    Declaration(name='time_source', kind='str', default='header', choices=('header', 'receive'),
                description="stamp inputs by their 'header' or by 'receive' time"),
    Declaration(name='input_qos', kind='str', default='sensor_data',
                choices=('sensor_data', 'reliable'),
                description="QoS of the inputs: 'sensor_data' (best effort) or 'reliable'"),
    Declaration(name='frame_id', kind='str', default='map',
                description='frame_id of ~/covariance (ENU)'),
)

#: the consistency monitor (set at start only: its window holds the evidence)
_MONITOR = (
    Declaration(name='navigator.type', kind='str', default='auto',
                choices=('auto', 'navsatfix', 'odometry', 'pose'),
                description="message type of the navigator input: 'auto' (the topic's, "
                            "from the ROS graph), 'navsatfix', 'odometry' or 'pose'"),
    Declaration(name='navigator.tolerance_s', kind='float', default=0.5, unit='s',
                low=0.001, high=60.0,
                description='navigator messages this close before and after a fix give its '
                            'position there; else the fix is not compared'),
    Declaration(name='consistency.window', kind='int', default=20, low=2, high=1000,
                description='fixes in the consistency window (mean NEES against chi-square, '
                            '2N dof)'),
    Declaration(name='consistency.inflate', kind='bool', default=False,
                description='multiply the published radius, bound and covariance by '
                            'max(1, consistency.scale)'),
)

#: every parameter, in the order of the README table and the node's declarations
DECLARATIONS: tuple[Declaration, ...] = (
    (Declaration(name='model', kind='str', default='full', choices=('report', 'full'),
                 description="error model: 'full' (the error-state model: WGS-84, earth "
                             "rate, Coriolis, transport rate) or 'report' (the report's "
                             "Table 1 as printed)"),)
    + _SOURCES + _SOURCE_UPPER_ENDS + _FULL + _GEOMETRY_AND_INPUTS + _ALERT + _NODE + _MONITOR)

_BY_NAME = {d.name: d for d in DECLARATIONS}
#: lower end -> the declaration of its upper end (``sources.<name>`` -> ``..._max``)
UPPER_ENDS = {d.upper_end_of: d for d in DECLARATIONS if d.upper_end_of}
#: the error sources (1-sigma ``sources.*`` parameters, not their upper ends), in order
ERROR_SOURCES = tuple(d.name for d in DECLARATIONS if d.name.startswith('sources.') and d.sigma
                      and not d.upper_end_of)


#: parameters renamed: old name -> how to write it now (a file with the old name is refused)
RENAMED = {
    'alert.use_envelope': "alert.quantity: 'bound' (was use_envelope: true) or 'radius' "
                          "(was false)",
}


def declaration(name: str) -> Declaration:
    """Return the declaration of ``name``.

    Raises
    ------
    ConfigError
        ``"<name>: unknown parameter"``, or ``"<name>: renamed: use ..."``
        for a name in :data:`RENAMED`.
    """
    try:
        return _BY_NAME[name]
    except KeyError:
        if name in RENAMED:
            raise ConfigError(f'{name}: renamed: use {RENAMED[name]}') from None
        raise ConfigError(f'{name}: unknown parameter') from None


def default_of(name: str) -> Any:
    """Return the declared default of ``name``."""
    return declaration(name).default_value()


def si_factor(name: str) -> float:
    """Return the factor from the datasheet unit of ``name`` to SI."""
    return declaration(name).si_factor


def to_si(name: str, value: Any) -> NDArray[np.float64] | float:
    """Return ``value`` of parameter ``name`` in SI (an ndarray for a list)."""
    out: NDArray[np.float64] | float = declaration(name).to_si(value)
    return out


def _cell(value: Any) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, list):
        return '[' + ', '.join(f'{v:g}' for v in value) + ']'
    if isinstance(value, float):
        return f'{value:g}'
    return str(value)


def _range_cell(decl: Declaration) -> str:
    if decl.choices:
        return ', '.join(f'`{c}`' for c in decl.choices)
    if decl.low is None or decl.high is None:
        return ''
    return f'[{decl.low:g}, {decl.high:g}]'


def _default_cell(decl: Declaration) -> str:
    if decl.default_label:
        return decl.default_label
    return f'`{_cell(decl.default_value())}`'


def markdown_row(decl: Declaration) -> str:
    """Return the README table row of one declaration.

    A parameter with an upper end says so in its meaning: the ``_max`` has no
    row of its own (same unit, range and a default of 0: a point).
    """
    meaning = decl.description
    if decl.name in UPPER_ENDS:
        meaning += f'; `{UPPER_ENDS[decl.name].name}`: the upper end of an interval'
    return (f'| `{decl.name}` | {_default_cell(decl)} | {decl.unit} | {_range_cell(decl)} | '
            f'{meaning} |')


def markdown_table() -> str:
    """Return the README's parameter table (Markdown), a row per declaration but the upper ends."""
    head = ['| name | default | unit | range | meaning |', '|---|---|---|---|---|']
    return '\n'.join(head + [markdown_row(d) for d in DECLARATIONS if not d.upper_end_of])
