# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The budget engine's configuration: alert settings and engine settings, SI.

Defaults and ranges are the parameter declarations'
(:mod:`navprop_ros.core.sensors.parameters`): each field is checked by the
declaration of its parameter, which raises :class:`ConfigError` naming the
parameter; :func:`navprop_ros.pipeline.params.engine_config` builds both classes from
parameters.
"""

from dataclasses import dataclass, field, fields
from typing import Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from navprop_ros.core.sensors.triad import simplex_triad
from navprop_ros.core.errors import ConfigError
from navprop_ros.core.models.model import ErrorModel, Kinematics
from navprop_ros.core.sensors.parameters import declaration, default_of
from navprop_ros.core.models.report_model import ReportModel
from navprop_ros.core.engine.results import Linearisation
from navprop_ros.core.sensors.sources import REPORT_TEST_VALUES, SourceCoefficients

__all__ = ['AlertConfig', 'EngineConfig', 'ModelFactory']

#: ``factory(kin, where) -> ErrorModel``: builds the error model at alignment, linearised
#: at ``where`` (a model that uses no position ignores it)
ModelFactory = Callable[[Kinematics, Linearisation], ErrorModel]


def _pair(values: Sequence[float]) -> tuple[float, float]:
    """Return a two-number list as a tuple."""
    low, high = values
    return float(low), float(high)


def _check_fields(config: object, fields: dict[str, str]) -> None:
    """Check (and coerce) each field with the declaration of its parameter."""
    for attr, name in fields.items():
        object.__setattr__(config, attr, declaration(name).check(getattr(config, attr)))


@dataclass(frozen=True, kw_only=True)
class AlertConfig:
    """When to say *update needed*.

    Each field is the ``alert.<field>`` parameter (``risk``: ``integrity.risk``):
    its default and range are the declaration's.

    Attributes
    ----------
    threshold_m : float
        Horizontal error at ``probability`` that needs an update, m.
    probability : float
        Probability of the horizontal radius.
    lookahead_s : float
        Forecast horizon, s; beyond it the forecast is +inf.
    warn_before_s : float
        Alert when the forecast falls below this, s (at most ``lookahead_s``).
    quantity : str
        What is compared with the threshold: ``'bound'``, the elapsed bound
        (the largest radius since the last update), ``'radius'``, the
        current radius, or ``'protection_level'``, the radius at ``1 - risk``.
    hysteresis : float
        After a fix, the alert clears only below ``(1 - hysteresis)`` of the
        threshold and above ``(1 + hysteresis)`` of ``warn_before_s``.
    risk : float
        Integrity risk of the protection level (0: none).
    """

    threshold_m: float = default_of('alert.threshold_m')
    probability: float = default_of('alert.probability')
    lookahead_s: float = default_of('alert.lookahead_s')
    warn_before_s: float = default_of('alert.warn_before_s')
    quantity: str = default_of('alert.quantity')
    hysteresis: float = default_of('alert.hysteresis')
    risk: float = default_of('integrity.risk')

    def __post_init__(self) -> None:
        _check_fields(self, {f.name: 'integrity.risk' if f.name == 'risk' else f'alert.{f.name}'
                             for f in fields(self)})
        if self.warn_before_s > self.lookahead_s:
            raise ConfigError(f'alert.warn_before_s: {self.warn_before_s:g} exceeds '
                              f'alert.lookahead_s = {self.lookahead_s:g}')
        if self.quantity == 'protection_level' and self.risk <= 0.0:
            raise ConfigError("alert.quantity: 'protection_level' needs integrity.risk > 0")

    @property
    def forecast_probability(self) -> float:
        """Return the probability of the forecast radius: that of the alert quantity."""
        return 1.0 - self.risk if self.quantity == 'protection_level' else self.probability


#: EngineConfig field -> its parameter
_ENGINE_FIELDS = {'publish_rate_hz': 'publish_rate_hz', 'substeps': 'propagation_substeps',
                  'fix_default_sigma_m': 'fix.default_sigma_m', 'fix_mode': 'fix.mode',
                  'max_dt_s': 'max_dt_s',
                  'speed_hold_s': 'speed.hold_s', 'speed_max_mps': 'speed.max_mps',
                  'max_future_s': 'max_future_s', 'imu_max_rate_rps': 'imu.max_rate_rps',
                  'imu_max_force_mps2': 'imu.max_force_mps2',
                  'fix_min_sigma_m': 'fix.min_sigma_m', 'fix_max_age_s': 'fix.max_age_s',
                  'latitude_deg': 'position.latitude_deg',
                  'altitude_m': 'position.altitude_m',
                  'temperature_range_c': 'temperature.plausible_c'}


@dataclass(frozen=True, kw_only=True)
class EngineConfig:
    """Everything the engine needs, SI units.

    The scalar settings are parameters (``_ENGINE_FIELDS``): their defaults
    and ranges are the declarations'.

    Attributes
    ----------
    coefficients : SourceCoefficients
        The report's sources (used by ``model='report'``).
    mat_bs : ndarray, shape (3, 3)
        Sensor triad to body (FLU).
    model_factory : callable or None
        ``factory(kin, where) -> ErrorModel``; None builds the report model (for
        code that drives the report model directly: the parameters' default
        ``model: full`` gets its factory from
        :func:`navprop_ros.pipeline.params.engine_config`).
    alert : AlertConfig
        Alert settings.
    publish_rate_hz : float
        Snapshots per second of input time.
    substeps : int
        Propagation steps per publish period.
    fix_default_sigma_m : float
        1-sigma per axis of a fix (or reset) without covariance, m.
    fix_mode : str
        What the navigator does with a fix (``fix.mode``): ``'reset'``
        overwrites its position, ``'filter'`` is a loosely coupled Kalman
        navigator (full model only).
    max_dt_s : float
        A gap in the inputs longer than this is flagged ``time_jump``.
    speed_hold_s : float
        Keep the last speed this long, then assume ``speed_max_mps``.
    speed_max_mps : float
        Largest plausible speed, m/s; also the conservative fallback.
    mat_bi : ndarray, shape (3, 3)
        IMU frame to body frame (the mounting).
    heading_from_imu : bool
        Take the heading from the IMU orientation (``heading.source: imu``).
    max_future_s : float
        A stamp further than this ahead of the engine's clock is refused
        (``future_stamp``), s; a gap up to it is propagated.
    imu_max_rate_rps : float
        An IMU angular rate component beyond this is refused
        (``out_of_range``), rad/s.
    imu_max_force_mps2 : float
        An IMU specific-force component beyond this is refused
        (``out_of_range``), m/s^2.
    fix_min_sigma_m : float
        A fix covariance is raised to at least this 1-sigma on every axis
        (counted ``covariance_floored``), m.
    fix_max_age_s : float
        A fix stamped up to this far behind the engine's clock is applied at
        its stamp (the history re-propagated); an older one is refused
        (``fix.too_old``), s.
    latitude_deg, altitude_m : float
        ``position.latitude_deg`` and ``position.altitude_m``: where the
        model is linearised unless a fix arrives before alignment, deg, m.
    temperature_range_c : tuple of 2 float
        ``temperature.plausible_c``: a temperature outside ``[low, high]``
        is refused (``temperature.out_of_range``), degC.
    """

    coefficients: SourceCoefficients = REPORT_TEST_VALUES
    mat_bs: NDArray[np.float64] = field(default_factory=simplex_triad)
    model_factory: ModelFactory | None = None
    alert: AlertConfig = field(default_factory=AlertConfig)
    publish_rate_hz: float = default_of('publish_rate_hz')
    substeps: int = default_of('propagation_substeps')
    fix_default_sigma_m: float = default_of('fix.default_sigma_m')
    fix_mode: str = default_of('fix.mode')
    max_dt_s: float = default_of('max_dt_s')
    speed_hold_s: float = default_of('speed.hold_s')
    speed_max_mps: float = default_of('speed.max_mps')
    mat_bi: NDArray[np.float64] = field(default_factory=lambda: np.eye(3))
    heading_from_imu: bool = False
    max_future_s: float = default_of('max_future_s')
    imu_max_rate_rps: float = default_of('imu.max_rate_rps')
    imu_max_force_mps2: float = default_of('imu.max_force_mps2')
    fix_min_sigma_m: float = default_of('fix.min_sigma_m')
    fix_max_age_s: float = default_of('fix.max_age_s')
    latitude_deg: float = default_of('position.latitude_deg')
    altitude_m: float = default_of('position.altitude_m')
    temperature_range_c: tuple[float, float] = field(
        default_factory=lambda: _pair(default_of('temperature.plausible_c')))

    def __post_init__(self) -> None:
        _check_fields(self, _ENGINE_FIELDS)
        low, high = _pair(self.temperature_range_c)
        if not low < high:
            raise ConfigError(f'temperature.plausible_c: [{low:g}, {high:g}] is empty; '
                              'give [lowest, highest]')
        object.__setattr__(self, 'temperature_range_c', (low, high))
        if self.fix_mode == 'filter' and self.model_factory is None:
            raise ConfigError('fix.mode: filter needs model: full; the report model only models '
                              'a navigator that resets its position (fix.mode: reset)')

    @property
    def step_s(self) -> float:
        """Propagation step, s."""
        return 1.0 / (self.publish_rate_hz * self.substeps)

    @property
    def parameter_position(self) -> Linearisation:
        """Return the linearisation point of the parameters (``position.*``)."""
        return Linearisation(latitude_deg=self.latitude_deg, altitude_m=self.altitude_m)

    def make_model(self, kin: Kinematics, where: Linearisation | None = None) -> ErrorModel:
        """Build the error model at alignment, linearised at ``where`` (None: the parameters')."""
        if self.model_factory is not None:
            return self.model_factory(kin, self.parameter_position if where is None else where)
        return ReportModel(self.coefficients, self.mat_bs, kin)
