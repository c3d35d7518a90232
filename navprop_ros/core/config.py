"""The budget engine's configuration: alert settings and engine settings, SI.

Each class checks its own ranges and raises :class:`ConfigError` naming the
key; :func:`navprop_ros.params.engine_config` builds them from parameters.
"""

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from numpy.typing import NDArray

from navprop_ros.core.calibration import simplex_triad
from navprop_ros.core.errors import ConfigError
from navprop_ros.core.model import ErrorModel, Kinematics
from navprop_ros.core.probability import check_probability
from navprop_ros.core.report_propagator import ReportModel
from navprop_ros.core.sources import REPORT_TEST_VALUES, SourceCoefficients

__all__ = ['AlertConfig', 'EngineConfig', 'ModelFactory']

#: ``factory(kin) -> ErrorModel``: builds the error model at alignment
ModelFactory = Callable[[Kinematics], ErrorModel]


@dataclass(frozen=True, kw_only=True)
class AlertConfig:
    """When to say *update needed*.

    Attributes
    ----------
    threshold_m : float
        Horizontal error at ``probability`` that needs an update, m (> 0).
    probability : float
        Probability of the horizontal radius, in (0, 1).
    lookahead_s : float
        Forecast horizon, s; beyond it the forecast is +inf.
    warn_before_s : float
        Alert when the forecast falls below this, s.
    use_envelope : bool
        Alert on the Schuler envelope bound instead of the current radius.
    hysteresis : float
        After a fix, the alert clears only below ``(1 - hysteresis)`` of the
        threshold and above ``(1 + hysteresis)`` of ``warn_before_s``.
    """

    threshold_m: float = 1852.0
    probability: float = 0.95
    lookahead_s: float = 7200.0
    warn_before_s: float = 600.0
    use_envelope: bool = True
    hysteresis: float = 0.05

    def __post_init__(self) -> None:
        if not self.threshold_m > 0 or not math.isfinite(self.threshold_m):
            raise ConfigError(f'alert.threshold_m: {self.threshold_m} must be positive')
        check_probability(self.probability, name='alert.probability')
        if not self.lookahead_s > 0:
            raise ConfigError(f'alert.lookahead_s: {self.lookahead_s} must be positive')
        if not 0 <= self.warn_before_s <= self.lookahead_s:
            raise ConfigError(f'alert.warn_before_s: {self.warn_before_s} must lie in '
                              f'[0, alert.lookahead_s = {self.lookahead_s}]')
        if not 0 <= self.hysteresis < 1:
            raise ConfigError(f'alert.hysteresis: {self.hysteresis} must lie in [0, 1)')


@dataclass(frozen=True, kw_only=True)
class EngineConfig:
    """Everything the engine needs, SI units.

    Attributes
    ----------
    coefficients : SourceCoefficients
        The report's sources (used by ``model='report'``).
    mat_bs : ndarray, shape (3, 3)
        Sensor triad to body (FLU).
    model_factory : callable or None
        ``factory(kin) -> ErrorModel``; None builds the report model.
    alert : AlertConfig
        Alert settings.
    publish_rate_hz : float
        Snapshots per second of input time.
    substeps : int
        Propagation steps per publish period.
    fix_default_sigma_m : float
        1-sigma per axis of a fix (or reset) without covariance, m.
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
    """

    coefficients: SourceCoefficients = REPORT_TEST_VALUES
    mat_bs: NDArray[np.float64] = field(default_factory=simplex_triad)
    model_factory: ModelFactory | None = None
    alert: AlertConfig = field(default_factory=AlertConfig)
    publish_rate_hz: float = 1.0
    substeps: int = 10
    fix_default_sigma_m: float = 5.0
    max_dt_s: float = 1.0
    speed_hold_s: float = 2.0
    speed_max_mps: float = 100.0
    mat_bi: NDArray[np.float64] = field(default_factory=lambda: np.eye(3))
    heading_from_imu: bool = False

    def __post_init__(self) -> None:
        if not 0 < self.publish_rate_hz <= 1000:
            raise ConfigError(f'publish_rate_hz: {self.publish_rate_hz} must lie in (0, 1000]')
        if not 1 <= int(self.substeps) <= 1000:
            raise ConfigError(f'substeps: {self.substeps} must lie in [1, 1000]')
        for name in ('fix_default_sigma_m', 'max_dt_s', 'speed_max_mps'):
            value = getattr(self, name)
            if not value > 0 or not math.isfinite(value):
                raise ConfigError(f'{name}: {value} must be positive and finite')
        if not self.speed_hold_s >= 0:
            raise ConfigError(f'speed_hold_s: {self.speed_hold_s} must not be negative')

    @property
    def step_s(self) -> float:
        """Propagation step, s."""
        return 1.0 / (self.publish_rate_hz * self.substeps)

    def make_model(self, kin: Kinematics) -> ErrorModel:
        """Build the error model at alignment."""
        if self.model_factory is not None:
            return self.model_factory(kin)
        return ReportModel(self.coefficients, self.mat_bs, kin)
