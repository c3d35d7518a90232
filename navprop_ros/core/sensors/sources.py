# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Deterministic error sources of the report: names, units and test values.

Each source is a random constant per triad axis. Coefficients are stored in SI
(rad, m/s^2, dimensionless, rad/s) in a fixed order so that a budget can name
every term. The initial velocity error (``sources.initial_velocity_mps``, not
one of the report's sources) travels with them: a random constant per ENU
axis at alignment, its own budget term ``initial_velocity`` in both models.
"""

import functools
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from navprop_ros.core.errors import ConfigError
from navprop_ros.core.sensors.parameters import si_factor

__all__ = [
    'AXES', 'SOURCE_GROUPS', 'TERM_NAMES', 'SourceCoefficients',
    'REPORT_TEST_VALUES', 'group_of', 'DATASHEET_KEYS', 'vec3',
]

AXES = ('x', 'y', 'z')
#: source groups, in the order of the coefficient vector
SOURCE_GROUPS = ('misalignment', 'accel_bias', 'accel_scale_factor', 'gyro_bias')
#: one name per coefficient: ``<group>_<axis>``
TERM_NAMES = tuple(f'{group}_{axis}' for group in SOURCE_GROUPS for axis in AXES)
#: the parameter (``sources.<key>``) of each group, in datasheet units
DATASHEET_KEYS = ('misalignment_arcsec', 'accel_bias_ug', 'accel_scale_factor_ppm',
                  'gyro_bias_dph')


@functools.lru_cache(maxsize=256)
def group_of(term: str) -> str:
    """Return the source group of a term name (``gyro_bias_x`` -> ``gyro_bias``).

    Only a per-axis suffix is removed; a term without one (``position_update``,
    ``angle_random_walk``) is its own group.
    """
    base, _, axis = term.rpartition('_')
    return base if base and axis in AXES else term


def vec3(name: str, value: ArrayLike, *, one_for_all: bool = False,
         nonneg: bool = False) -> NDArray[np.float64]:
    """Return a three-axis value as a finite (3,) float array, or raise naming ``name``.

    Parameters
    ----------
    name : str
        The key or field named in the error.
    value : array_like
        Three numbers (x, y, z), or one for all axes with ``one_for_all``.
    one_for_all : bool
        Accept one number and repeat it on the three axes (the full model's
        configuration).
    nonneg : bool
        Refuse negative values.

    Returns
    -------
    ndarray, shape (3,)
        float64 (a view of ``value`` if it already is a float array).

    Raises
    ------
    ConfigError
        If ``value`` is not three (or one) finite numbers, or is negative
        with ``nonneg``.
    """
    arr = np.asarray(value, dtype=float).reshape(-1)
    if one_for_all:
        if arr.size == 1:
            arr = np.repeat(arr, 3)
        if arr.shape != (3,) or not np.all(np.isfinite(arr)):
            raise ConfigError(f'{name}: expected one or three finite numbers, got {value!r}')
    else:
        if arr.shape != (3,):
            raise ConfigError(f'{name}: expected 3 numbers (x, y, z), got {arr.size}')
        if not np.all(np.isfinite(arr)):
            raise ConfigError(f'{name}: values must be finite, got {arr.tolist()}')
    if nonneg and np.any(arr < 0):
        raise ConfigError(f'{name}: values must be non-negative, got {arr.tolist()}')
    return arr


@dataclass(frozen=True, kw_only=True)
class SourceCoefficients:
    """One-sigma (or deterministic) source coefficients, SI, per triad axis.

    Attributes
    ----------
    misalignment : ndarray, shape (3,)
        Initial misalignment, rad: the report's X and Y level terms and the
        Z (azimuth) term.
    accel_bias : ndarray, shape (3,)
        Accelerometer bias along each sensor axis, m/s^2.
    accel_scale_factor : ndarray, shape (3,)
        Accelerometer scale-factor error, dimensionless.
    gyro_bias : ndarray, shape (3,)
        Gyro bias about each sensor axis, rad/s.
    initial_velocity : ndarray, shape (3,)
        Velocity error at alignment, east, north, up (ENU), m/s; not part of
        :meth:`as_vector` (the report's 12) nor of :meth:`to_datasheet`.
    """

    misalignment: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    accel_bias: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    accel_scale_factor: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    gyro_bias: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    initial_velocity: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        for group in SOURCE_GROUPS + ('initial_velocity',):
            object.__setattr__(self, group, vec3(group, getattr(self, group)))

    @classmethod
    def from_datasheet(cls, *, misalignment_arcsec: ArrayLike = (0, 0, 0),
                       accel_bias_ug: ArrayLike = (0, 0, 0),
                       accel_scale_factor_ppm: ArrayLike = (0, 0, 0),
                       gyro_bias_dph: ArrayLike = (0, 0, 0),
                       initial_velocity_mps: ArrayLike = (0, 0, 0)) -> 'SourceCoefficients':
        """Build from datasheet units: arcsec, micro-g, ppm, deg/h (and m/s).

        The factors are those of the ``sources.*`` parameter declarations
        (:mod:`navprop_ros.core.sensors.parameters`).
        """
        given = {'misalignment_arcsec': misalignment_arcsec, 'accel_bias_ug': accel_bias_ug,
                 'accel_scale_factor_ppm': accel_scale_factor_ppm, 'gyro_bias_dph': gyro_bias_dph}
        groups = {group: vec3(key, given[key]) * si_factor(f'sources.{key}')
                  for group, key in zip(SOURCE_GROUPS, DATASHEET_KEYS)}
        initial = vec3('initial_velocity_mps', initial_velocity_mps) * si_factor(
            'sources.initial_velocity_mps')
        return cls(**groups, initial_velocity=initial)

    @classmethod
    def from_vector(cls, vector: NDArray[np.float64]) -> 'SourceCoefficients':
        """Build from a (12,) SI vector in :data:`TERM_NAMES` order."""
        vec = np.asarray(vector, dtype=float).reshape(4, 3)
        return cls(**{group: vec[i] for i, group in enumerate(SOURCE_GROUPS)})

    def as_vector(self) -> NDArray[np.float64]:
        """Return the (12,) SI vector in :data:`TERM_NAMES` order."""
        return np.concatenate([getattr(self, group) for group in SOURCE_GROUPS])

    def to_datasheet(self) -> dict[str, list[float]]:
        """Return the coefficients in datasheet units, keyed by parameter name."""
        return {key: (getattr(self, group) / si_factor(f'sources.{key}')).tolist()
                for group, key in zip(SOURCE_GROUPS, DATASHEET_KEYS)}


#: the report's test values (section 3): 30 arcsec, 50 ug, 60 ppm, 0.01 deg/h
REPORT_TEST_VALUES = SourceCoefficients.from_datasheet(
    misalignment_arcsec=(30.0, 30.0, 30.0), accel_bias_ug=(50.0, 50.0, 50.0),
    accel_scale_factor_ppm=(60.0, 60.0, 60.0), gyro_bias_dph=(0.01, 0.01, 0.01))
