# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The full INS error-state model (``model: full``): beyond the report.

A linear error-state model of a free-inertial strapdown INS in the local-level
frame (ENU), phi-angle form, with WGS-84, earth rate, Coriolis and transport
rate, its budget split into one term per source: :class:`FullModelConfig`
(the sources and options), :class:`FullModel` (propagation, alignment, fixes,
read-out) and :class:`FullPhysics` (how the matrices, the alignment tilt and
the fix gain are formed; the tests' mutants give their own). The state, the
equations, the vertical channel, the sources, the alignment, the two fix
modes and how the steps are applied are described in ``docs/physics.md``,
section "The full model's equations".
"""

from collections import OrderedDict
from copy import copy as shallow_copy
from dataclasses import dataclass, field, fields
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from navprop_ros.core.frames.earth import G0, OMEGA_IE, R0, gravity_wgs84, radii_of_curvature
from navprop_ros.core.errors import ConfigError
from navprop_ros.core.models.full_forecast import ForecastPlan
from navprop_ros.core.models.model import Kinematics
from navprop_ros.core.sensors.parameters import default_of, to_si
from navprop_ros.core.sensors.sources import SourceCoefficients, TERM_NAMES, vec3
from navprop_ros.core.models.step_chain import compose, discretise
from navprop_ros.core.models.stochastic import gauss_markov_psd, taylor_discretise, taylor_terms

__all__ = ['FullModelConfig', 'FullModel', 'FullPhysics', 'PRODUCTION_PHYSICS',
           'FULL_TERM_NAMES', 'CONSTANT_COLUMNS', 'NOISE_TERMS', 'FIX_MODES']

#: what a navigator does with a position fix (:meth:`FullModel.reset_position`)
FIX_MODES = ('reset', 'filter')

_AXES = ('x', 'y', 'z')
#: the random-constant columns: (term, axis) in column order
CONSTANT_COLUMNS: tuple[tuple[str, int], ...] = (
    tuple((name, TERM_NAMES.index(name) % 3) for name in TERM_NAMES)
    + tuple((f'gyro_scale_factor_{a}', i) for i, a in enumerate(_AXES))
    + tuple(('accel_bias_temperature', i) for i in range(3))
    + tuple(('gyro_bias_temperature', i) for i in range(3))
    + tuple(('initial_velocity', i) for i in range(3)))
#: the noise terms, each with its own covariance
NOISE_TERMS = ('angle_random_walk', 'velocity_random_walk', 'gyro_bias_instability',
               'accel_bias_instability', 'rate_random_walk', 'accel_bias_random_walk', 'baro')
#: every budget term, in order: the report's 12 first
FULL_TERM_NAMES = (TERM_NAMES + tuple(f'gyro_scale_factor_{a}' for a in _AXES)
                   + ('accel_bias_temperature', 'gyro_bias_temperature', 'initial_velocity')
                   + NOISE_TERMS + ('position_update',))

_N = 9            # navigation error states
_NS = 3           # shaping states per noise term (padded)
_NA = _N + _NS
_POS, _VEL, _ATT = slice(0, 3), slice(3, 6), slice(6, 9)
_MIS, _AB, _ASF, _GB, _GSF, _AT, _GT, _IV = (slice(0, 3), slice(3, 6), slice(6, 9),
                                             slice(9, 12), slice(12, 15), slice(15, 18),
                                             slice(18, 21), slice(21, 24))
_NC = len(CONSTANT_COLUMNS)
_COL_TERM = np.array([FULL_TERM_NAMES.index(t) for t, _ in CONSTANT_COLUMNS])
_ZETA = 1.0 / math.sqrt(2.0)
#: most steps held before they are applied (a chain of them holds ~7 kB per step)
_MAX_PENDING = 256
#: largest ||D F D^-1|| dt of a step composed with others (as taylor_discretise's max_norm)
_MAX_NORM = 0.5
#: f x phi in F: (flat index 9 i + j, axis k of f_l, sign) of F[i, j] = sign f_l[k]
_FX = (((3, 7), 2, -1.0), ((3, 8), 1, 1.0), ((4, 6), 2, 1.0),
       ((4, 8), 0, -1.0), ((5, 6), 1, -1.0), ((5, 7), 0, 1.0))


def _skew(v: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _zeros() -> tuple[float, float, float]:
    return (0.0, 0.0, 0.0)


@dataclass(frozen=True, kw_only=True)
class FullModelConfig:
    """Configuration of :class:`FullModel`, in datasheet units.

    Three-axis fields accept one number (all axes) or three (sensor x, y, z;
    misalignment: body forward, left, up). Signed values of the random
    constants give the deterministic error of :meth:`FullModel.position_error`;
    their magnitudes are the 1-sigma values of the covariance.

    The options that are node parameters (position, switches, vertical,
    alignment, temperature, correlation times) default to their declarations
    (:mod:`navprop_ros.core.sensors.parameters`), and every source converts to SI
    with its declared factor (:meth:`si`). The error sources default to zero
    here, a model without them, so that each can be studied alone; the
    parameters' defaults (the report's test values) reach the model through
    :func:`navprop_ros.pipeline.params.full_model_config`.

    Attributes
    ----------
    latitude_deg, altitude_m : float
        Where the model is linearised (see :meth:`FullModel.set_position`).
    earth_model : str
        ``'wgs84'`` (radii of curvature and normal gravity at the latitude) or
        ``'sphere'`` (the report's ``R0`` and ``G0``).
    earth_rate, coriolis, transport_rate : bool
        Switch the earth-rate, Coriolis and transport-rate terms.
    vertical_mode : str
        ``'ignore'`` or ``'baro_aided'``.
    baro_sigma_m, baro_correlation_time_s, baro_loop_time_constant_s : float
        Baro error (Gauss-Markov) and the loop's natural period / 2 pi.
    alignment_mode : str
        ``'optical'`` or ``'self'``.
    misalignment_arcsec : tuple
        Initial misalignment about body forward, left, up, arcsec.
    accel_bias_ug, accel_scale_factor_ppm, gyro_bias_dph, gyro_scale_factor_ppm : tuple
        Random constants per sensor axis.
    accel_bias_temp_coeff_ug_per_degc, gyro_bias_temp_coeff_dph_per_degc : tuple
        Bias temperature coefficients (per degC; the report's per-degF numbers
        times 1.8).
    calibration_temperature_c : float
        Temperature of the calibration, degC.
    angle_random_walk_deg_per_sqrt_h, velocity_random_walk_mps_per_sqrt_h : tuple
        White noise of the gyro rate and of the specific force.
    gyro_bias_instability_dph, gyro_bias_correlation_time_s : tuple
        Gauss-Markov gyro bias: steady-state sigma and correlation time.
    accel_bias_instability_ug, accel_bias_correlation_time_s : tuple
        Gauss-Markov accelerometer bias.
    rate_random_walk_dph_per_sqrt_h, accel_bias_random_walk_ug_per_sqrt_h : tuple
        Random walk of the gyro and accelerometer biases.
    initial_velocity_mps : tuple
        Velocity error at alignment, east, north, up, m/s (a random constant).
    initial_position_sigma_m : tuple
        Position sigma at alignment, east, north, up, m.
    """

    latitude_deg: float = default_of('position.latitude_deg')
    altitude_m: float = default_of('position.altitude_m')
    earth_model: str = 'wgs84'
    earth_rate: bool = default_of('full.earth_rate')
    coriolis: bool = default_of('full.coriolis')
    transport_rate: bool = default_of('full.transport_rate')
    vertical_mode: str = default_of('vertical.mode')
    baro_sigma_m: float = default_of('vertical.baro_sigma_m')
    baro_correlation_time_s: float = 600.0
    baro_loop_time_constant_s: float = 100.0
    alignment_mode: str = default_of('alignment.mode')
    misalignment_arcsec: tuple[float, float, float] = field(default_factory=_zeros)
    accel_bias_ug: tuple[float, float, float] = field(default_factory=_zeros)
    accel_scale_factor_ppm: tuple[float, float, float] = field(default_factory=_zeros)
    gyro_bias_dph: tuple[float, float, float] = field(default_factory=_zeros)
    gyro_scale_factor_ppm: tuple[float, float, float] = field(default_factory=_zeros)
    accel_bias_temp_coeff_ug_per_degc: tuple[float, float, float] = field(
        default_factory=_zeros)
    gyro_bias_temp_coeff_dph_per_degc: tuple[float, float, float] = field(
        default_factory=_zeros)
    calibration_temperature_c: float = default_of('temperature.calibration_c')
    angle_random_walk_deg_per_sqrt_h: tuple[float, float, float] = field(
        default_factory=_zeros)
    velocity_random_walk_mps_per_sqrt_h: tuple[float, float, float] = field(
        default_factory=_zeros)
    gyro_bias_instability_dph: tuple[float, float, float] = field(default_factory=_zeros)
    gyro_bias_correlation_time_s: tuple[float, float, float] = tuple(
        default_of('sources.gyro_bias_correlation_time_s'))
    accel_bias_instability_ug: tuple[float, float, float] = field(default_factory=_zeros)
    accel_bias_correlation_time_s: tuple[float, float, float] = tuple(
        default_of('sources.accel_bias_correlation_time_s'))
    rate_random_walk_dph_per_sqrt_h: tuple[float, float, float] = field(
        default_factory=_zeros)
    accel_bias_random_walk_ug_per_sqrt_h: tuple[float, float, float] = field(
        default_factory=_zeros)
    initial_velocity_mps: tuple[float, float, float] = field(default_factory=_zeros)
    initial_position_sigma_m: tuple[float, float, float] = field(default_factory=_zeros)

    _SIGNED = ('misalignment_arcsec', 'accel_bias_ug', 'accel_scale_factor_ppm',
               'gyro_bias_dph', 'gyro_scale_factor_ppm', 'accel_bias_temp_coeff_ug_per_degc',
               'gyro_bias_temp_coeff_dph_per_degc', 'initial_velocity_mps')
    _NONNEG = ('angle_random_walk_deg_per_sqrt_h', 'velocity_random_walk_mps_per_sqrt_h',
               'gyro_bias_instability_dph', 'accel_bias_instability_ug',
               'rate_random_walk_dph_per_sqrt_h', 'accel_bias_random_walk_ug_per_sqrt_h',
               'initial_position_sigma_m')
    _POSITIVE = ('gyro_bias_correlation_time_s', 'accel_bias_correlation_time_s')

    def __post_init__(self) -> None:
        self._check_sources()
        self._check_scalars()
        self._check_options()

    def _check_sources(self) -> None:
        """Turn each source into a 3-tuple; refuse negative 1-sigmas and correlation times."""
        for key in self._SIGNED + self._NONNEG + self._POSITIVE:
            arr = vec3(key, getattr(self, key), one_for_all=True, nonneg=key not in self._SIGNED)
            object.__setattr__(self, key, tuple(arr.tolist()))
        for key in self._POSITIVE:
            if min(getattr(self, key)) <= 0:
                raise ConfigError(f'{key}: correlation times must be positive')

    def _check_scalars(self) -> None:
        """Make the scalar settings floats and check their ranges."""
        for key in ('latitude_deg', 'altitude_m', 'baro_sigma_m', 'baro_correlation_time_s',
                    'baro_loop_time_constant_s', 'calibration_temperature_c'):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value):
                raise ConfigError(f'{key}: expected a finite number, got {value!r}')
            object.__setattr__(self, key, float(value))
        if not -90.0 < self.latitude_deg < 90.0:
            raise ConfigError(f'latitude_deg: {self.latitude_deg} is not in (-90, 90)')
        for key in ('baro_correlation_time_s', 'baro_loop_time_constant_s'):
            if getattr(self, key) <= 0:
                raise ConfigError(f'{key}: must be positive')
        if self.baro_sigma_m < 0:
            raise ConfigError('baro_sigma_m: must be non-negative')

    def _check_options(self) -> None:
        """Refuse switches that are not booleans and modes that are not known."""
        for key in ('earth_rate', 'coriolis', 'transport_rate'):
            if not isinstance(getattr(self, key), bool):
                raise ConfigError(f'{key}: expected true or false, got {getattr(self, key)!r}')
        for key, allowed in (('earth_model', ('wgs84', 'sphere')),
                             ('vertical_mode', ('ignore', 'baro_aided')),
                             ('alignment_mode', ('optical', 'self'))):
            if getattr(self, key) not in allowed:
                raise ConfigError(f'{key}: {getattr(self, key)!r} is not one of {allowed}')

    @classmethod
    def from_params(cls, params: dict[str, Any]) -> 'FullModelConfig':
        """Build from a parameter dictionary (e.g. ROS parameters under ``full.``).

        Raises
        ------
        ConfigError
            Naming the key, if it is unknown or its value is invalid.
        """
        known = {f.name for f in fields(cls)}
        for key in params:
            if key not in known:
                raise ConfigError(f'{key}: unknown full-model parameter')
        return cls(**params)

    @classmethod
    def from_coefficients(cls, coefficients: SourceCoefficients,
                          **kwargs: Any) -> 'FullModelConfig':
        """Build with the report's sources (SI :class:`SourceCoefficients`) and options."""
        data: dict[str, Any] = dict(coefficients.to_datasheet())
        data['initial_velocity_mps'] = tuple(coefficients.initial_velocity / float(
            to_si('sources.initial_velocity_mps', 1.0)))
        return cls(**{**data, **kwargs})

    def si(self, key: str) -> NDArray[np.float64]:
        """Return the three-axis field ``key`` (a ``sources.<key>`` parameter) in SI, (3,).

        The factor is the parameter's declaration (:mod:`navprop_ros.core.sensors.parameters`).
        """
        return np.asarray(to_si(f'sources.{key}', getattr(self, key)), dtype=float)

    def constants_si(self) -> NDArray[np.float64]:
        """Return the signed random constants, SI, in :data:`CONSTANT_COLUMNS` order (24,)."""
        return np.concatenate([self.si(key) for key in self._SIGNED])


class FullPhysics:
    """How a :class:`FullModel` forms its matrices, alignment and fix gain: the production's.

    Every model is built with :data:`PRODUCTION_PHYSICS` unless given another
    (``FullModel(..., physics=...)``): a variant with one physical term
    changed, to show that a check can fail. Each method is given the model,
    whose public methods form the production values, and returns what the
    model uses.

    With :attr:`fused` true (this class) the model forms ``F`` and ``B``
    itself from one product, and many steps at once through
    :meth:`batch_matrices` (the numbers of :meth:`system_matrix` and
    :meth:`input_matrix`, to rounding). A physics with :attr:`fused` false
    has every step's matrices formed by :meth:`system_matrix`,
    :meth:`input_matrix` and :meth:`noise_system`, one step at a time.
    """

    #: whether the model forms F, B and the noise systems itself (fused, many steps at once)
    fused: bool = True

    def system_matrix(self, model: 'FullModel', kin: Kinematics) -> NDArray[np.float64]:
        """Return ``F`` (9, 9) of one step (:meth:`FullModel.system_matrix`); not fused."""
        return model.system_matrix(kin)

    def input_matrix(self, model: 'FullModel', kin: Kinematics) -> NDArray[np.float64]:
        """Return ``B`` (9, 24) of one step (:meth:`FullModel.input_matrix`); not fused."""
        return model.input_matrix(kin)

    def noise_system(self, model: 'FullModel', kin: Kinematics, f_nav: NDArray[np.float64]
                     ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Return the noise terms' ``(A, Q)`` (:meth:`FullModel.noise_system`); not fused."""
        return model.noise_system(kin, f_nav)

    def batch_matrices(self, model: 'FullModel', kins: list[Kinematics]
                       ) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                  NDArray[np.float64]]:
        """Return ``F``, ``B`` and ``C_ls`` of many steps (:meth:`FullModel.batch_matrices`).

        Used with :attr:`fused` only.
        """
        return model.batch_matrices(kins)

    def alignment_tilt(self, model: 'FullModel', kin: Kinematics,
                       accel_l: NDArray[np.float64], gyro_l: NDArray[np.float64]
                       ) -> NDArray[np.float64]:
        """Return the self-alignment attitude error (:meth:`FullModel.alignment_tilt`)."""
        return model.alignment_tilt(kin, accel_l, gyro_l)

    def fix_gain(self, model: 'FullModel', r: NDArray[np.float64]) -> NDArray[np.float64]:
        """Return the gain of a filter fix (:meth:`FullModel.fix_gain`)."""
        return model.fix_gain(r)


#: the physics every model is built with unless given another
PRODUCTION_PHYSICS = FullPhysics()


class FullModel:
    """Full INS error-state covariance model, split into budget terms.

    The equations, the sources, the alignment and the fixes are described in
    ``docs/physics.md`` (the full model's equations).

    Parameters
    ----------
    config : FullModelConfig
        Sources and options (datasheet units).
    mat_bs : ndarray, shape (3, 3)
        Sensor triad to body (FLU).
    kin : Kinematics
        Vehicle state at alignment.
    physics : FullPhysics, optional
        How the matrices, the alignment and the fix gain are formed
        (:data:`PRODUCTION_PHYSICS` by default).
    """

    term_names = FULL_TERM_NAMES
    uses_position = True
    forecast_holds_motion = True

    def __init__(self, config: FullModelConfig, mat_bs: NDArray[np.float64],
                 kin: Kinematics, *, physics: FullPhysics | None = None) -> None:
        #: steps taken but not yet applied to the state (:meth:`propagate`)
        self._pending: list[tuple[float, Kinematics]] = []
        mat_bs = np.array(mat_bs, dtype=float)
        if mat_bs.shape != (3, 3) or not np.allclose(mat_bs.T @ mat_bs, np.eye(3), atol=1e-6):
            raise ConfigError('mat_bs: expected a (3, 3) rotation matrix')
        self.config = config
        self.mat_bs = mat_bs
        self.signed = config.constants_si()
        self.sigma = np.abs(self.signed)
        self._noise_setup()
        self._physics = PRODUCTION_PHYSICS if physics is None else physics
        # F and B from one product, many steps at once, unless the physics forms them
        self._fused = bool(self._physics.fused)
        # kinematics' matrices, step transitions and forecast plans, by key
        self._cache: OrderedDict[tuple[Any, ...], Any] = OrderedDict()
        self._cache_size = 512
        self.set_position(float(to_si('position.latitude_deg', config.latitude_deg)),
                          config.altitude_m)
        self.realign(kin)

    # -- configuration -------------------------------------------------------------
    def _noise_setup(self) -> None:
        cfg = self.config
        tau_g = np.array(cfg.gyro_bias_correlation_time_s)
        tau_a = np.array(cfg.accel_bias_correlation_time_s)
        # PSD of the driving white noise per sensor axis, SI
        psd = {
            'angle_random_walk': cfg.si('angle_random_walk_deg_per_sqrt_h') ** 2,
            'velocity_random_walk': cfg.si('velocity_random_walk_mps_per_sqrt_h') ** 2,
            'gyro_bias_instability': gauss_markov_psd(cfg.si('gyro_bias_instability_dph'), tau_g),
            'accel_bias_instability': gauss_markov_psd(cfg.si('accel_bias_instability_ug'),
                                                       tau_a),
            'rate_random_walk': cfg.si('rate_random_walk_dph_per_sqrt_h') ** 2,
            'accel_bias_random_walk': cfg.si('accel_bias_random_walk_ug_per_sqrt_h') ** 2,
        }
        decay = {'gyro_bias_instability': 1.0 / tau_g, 'accel_bias_instability': 1.0 / tau_a}
        self._p0_shaping = {
            'gyro_bias_instability': cfg.si('gyro_bias_instability_dph') ** 2,
            'accel_bias_instability': cfg.si('accel_bias_instability_ug') ** 2,
        }
        active = [name for name, value in psd.items() if np.any(value > 0)]
        if cfg.vertical_mode == 'baro_aided' and cfg.baro_sigma_m > 0:
            active.append('baro')
        self.active_noise = tuple(active)
        self._noise_terms = np.array([FULL_TERM_NAMES.index(n) for n in active], dtype=np.intp)
        m = len(active)
        self._psd = psd
        self._a_tpl = np.zeros((m, _NA, _NA))
        self._q_tpl = np.zeros((m, _NA, _NA))
        self._gyro_shaped = [j for j, n in enumerate(active)
                             if n in ('gyro_bias_instability', 'rate_random_walk')]
        self._accel_shaped = [j for j, n in enumerate(active)
                              if n in ('accel_bias_instability', 'accel_bias_random_walk')]
        #: the terms without shaping states (white noise into the navigation state), and the rest
        #: the terms without shaping states (white noise into the navigation state) come first
        self._n_white = sum(n in ('angle_random_walk', 'velocity_random_walk') for n in active)
        assert all(n in ('angle_random_walk', 'velocity_random_walk')
                   for n in active[:self._n_white])
        for j, name in enumerate(active):
            if name in decay:
                self._a_tpl[j, _N:, _N:] = -np.diag(decay[name])
            if name == 'baro':
                self._a_tpl[j, _N, _N] = -1.0 / cfg.baro_correlation_time_s
                self._q_tpl[j, _N, _N] = gauss_markov_psd(cfg.baro_sigma_m,
                                                          cfg.baro_correlation_time_s)
            elif name not in ('angle_random_walk', 'velocity_random_walk'):
                self._q_tpl[j, _N:, _N:] = np.diag(psd[name])
        mask = np.ones(_N)
        if cfg.vertical_mode == 'ignore':
            mask[[2, 5]] = 0.0
        self._mask9 = mask
        self._mask99 = np.outer(mask, mask)
        # f x phi: F[i, j] = sum_k _f_basis[9 i + j, k] f_l[k], masked
        basis = np.zeros((_N, _N, 3))
        for (i, j), k, sign in _FX:
            basis[i, j, k] = sign * self._mask99[i, j]
        self._f_basis = basis.reshape(_N * _N, 3)
        self._fx_index = np.array([_N * i + j for (i, j), _, _ in _FX])
        self._fx_axis = np.array([k for _, k, _ in _FX])
        self._fx_sign = np.array([sign * self._mask99[i, j] for (i, j), _, sign in _FX])
        mask12 = np.concatenate([mask, np.ones(_NS)])
        self._mask1212 = np.outer(mask12, mask12)

    def set_position(self, lat_rad: float, alt_m: float) -> None:
        """Set the latitude (rad) and altitude (m) the model is linearised at.

        Clears the transition cache; the error state is kept.
        """
        if not (math.isfinite(lat_rad) and abs(lat_rad) < 0.5 * math.pi and math.isfinite(alt_m)):
            raise ConfigError(f'position: latitude {lat_rad!r} rad / altitude {alt_m!r} m invalid')
        self._settle()  # the steps taken so far hold the old linearisation
        cfg = self.config
        self.lat = float(lat_rad)
        self.alt = float(alt_m)
        if cfg.earth_model == 'sphere':
            self.r_n = self.r_e = R0 + self.alt
            self.gravity = G0 * (1.0 - 2.0 * self.alt / R0)
        else:
            r_m, r_t = radii_of_curvature(self.lat)
            self.r_n, self.r_e = r_m + self.alt, r_t + self.alt
            self.gravity = gravity_wgs84(self.lat, self.alt)
        omega = OMEGA_IE if cfg.earth_rate else 0.0
        self.omega_ie_l = omega * np.array([0.0, math.cos(self.lat), math.sin(self.lat)])
        self.ws_e = math.sqrt(self.gravity / self.r_e)
        self.ws_n = math.sqrt(self.gravity / self.r_n)
        self._tan = math.tan(self.lat)
        self._sec2 = 1.0 / math.cos(self.lat) ** 2
        self._static_matrix()
        # state scaling: position m, velocity in ws m, attitude in m over R, so that
        # every coupling of the Schuler loop is ~ws and the norm is physical
        ws, r = self.ws_e, self.r_e
        d_nav = np.array([1.0, 1.0, 1.0, 1.0 / ws, 1.0 / ws, 1.0 / ws, r, r, r])
        d = np.ones((len(self.active_noise), _NA))
        d[:, :_N] = d_nav
        for j in self._gyro_shaped:
            d[j, _N:] = r / ws
        for j in self._accel_shaped:
            d[j, _N:] = 1.0 / ws ** 2
        self._sa9 = d_nav[:, None] / d_nav[None, :]
        self._sa9_rows: list[list[float]] = self._sa9.tolist()
        self._sq9 = d_nav[:, None] * d_nav[None, :]
        self._sa = d[:, :, None] / d[:, None, :]
        self._sq = d[:, :, None] * d[:, None, :]
        if 'baro' in self.active_noise:
            wn = 1.0 / cfg.baro_loop_time_constant_s
            j = self.active_noise.index('baro')
            self._a_tpl[j, 2, _N] = 2.0 * _ZETA * wn
            self._a_tpl[j, 5, _N] = wn ** 2 + 2.0 * self.gravity / self.r_e
        self._cache = OrderedDict()   # a new dict: copies may share the old one
        self._white_held: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None

    def _static_matrix(self) -> None:
        """Precompute the velocity-independent part of ``F`` and ``d omega_in``."""
        cfg = self.config
        rn, re, g = self.r_n, self.r_e, self.gravity
        w = self.omega_ie_l
        d_in = np.zeros((3, _N))
        d_in[1, 1] = -w[2] / rn
        d_in[2, 1] = w[1] / rn
        d_in[0, 4] = -1.0 / rn
        d_in[1, 3] = 1.0 / re
        # the velocity error's transport rate about up is as physical as the level ones:
        # without it, earth rate alone turns the stationary 24-h mode into Omega cos(lat)
        d_in[2, 3] = self._tan / re
        d_cor = d_in.copy()
        d_cor[1, 1] += -w[2] / rn   # 2 dW: the earth-rate part counted twice
        d_cor[2, 1] += w[1] / rn
        self._d_cor_static = d_cor
        a = np.zeros((_N, _N))
        a[_POS, _VEL] = np.eye(3)
        a[_ATT, _ATT] = -_skew(w)
        a[_ATT] += d_in
        if cfg.coriolis:
            a[_VEL, _VEL] = -_skew(2.0 * w)
        a[5, 2] += 2.0 * g / re
        if cfg.vertical_mode == 'baro_aided':
            wn = 1.0 / cfg.baro_loop_time_constant_s
            a[2, 2] -= 2.0 * _ZETA * wn
            a[5, 2] -= wn ** 2 + 2.0 * g / re
        self._f_static = a

    # -- lifecycle -----------------------------------------------------------------
    def alignment_tilt(self, kin: Kinematics, accel_l: NDArray[np.float64],
                       gyro_l: NDArray[np.float64]) -> NDArray[np.float64]:
        """Return the self-alignment attitude error of sensor errors (..., 3) level.

        ``accel_l`` and ``gyro_l`` are accelerometer and gyro errors resolved
        on the level axes (ENU, ..., 3); the result is the tilt (``phi``,
        rad) that levelling and, with earth rate, gyrocompassing leave.
        """
        f_l = kin.mat_lb @ np.asarray(kin.f_ib_b, float)
        f_up = f_l[2] if abs(f_l[2]) > 1.0 else self.gravity
        phi = np.zeros(accel_l.shape)
        phi[..., 1] = accel_l[..., 0] / f_up
        phi[..., 0] = -accel_l[..., 1] / f_up
        w_n = self.omega_ie_l[1]
        if abs(w_n) > 0.0:
            phi[..., 2] = (phi[..., 1] * self.omega_ie_l[2] - gyro_l[..., 0]) / w_n
        return phi

    def realign(self, kin: Kinematics) -> None:
        """Restart from alignment now: misalignment and initial velocity apply again."""
        self._pending = []  # the whole state is replaced
        self.sens = np.zeros((_N, _NC))
        self.sens[_ATT, _MIS] = -np.asarray(kin.mat_lb, float)
        self.sens[_VEL, _IV] = np.eye(3)
        self.noise_cov = np.zeros((len(self.active_noise), _NA, _NA))
        for j, name in enumerate(self.active_noise):
            if name in self._p0_shaping:
                self.noise_cov[j, _N:, _N:] = np.diag(self._p0_shaping[name])
        self.cov_fix = np.zeros((_N, _N))
        self.cov_fix[_POS, _POS] = np.diag(np.array(self.config.initial_position_sigma_m) ** 2)
        if self.config.alignment_mode == 'self':
            tilt = self._physics.alignment_tilt
            mat_ls = kin.mat_lb @ self.mat_bs
            f_s = self.mat_bs.T @ np.asarray(kin.f_ib_b, float)
            w_s = self.mat_bs.T @ np.asarray(kin.omega_ib_b, float)
            zero = np.zeros((3, 3))
            self.sens[_ATT, _AB] = tilt(self, kin, mat_ls.T, zero).T
            self.sens[_ATT, _ASF] = tilt(self, kin, (mat_ls * f_s).T, zero).T
            self.sens[_ATT, _GB] = tilt(self, kin, zero, mat_ls.T).T
            self.sens[_ATT, _GSF] = tilt(self, kin, zero, (mat_ls * w_s).T).T
            for j, name in enumerate(self.active_noise):
                if name not in self._p0_shaping:
                    continue
                accel = name.startswith('accel')
                trans = np.zeros((_NA, _NS))
                trans[_N:] = np.eye(_NS)
                trans[_ATT] = tilt(
                    self, kin, mat_ls.T if accel else zero, zero if accel else mat_ls.T).T
                self.noise_cov[j] = trans @ np.diag(self._p0_shaping[name]) @ trans.T
        self._apply_mask()

    def start_from_navigator(self, cov: NDArray[np.float64]) -> None:
        """Restart from a navigator's filter covariance instead of an alignment.

        ``cov`` (15, 15), SI, is the covariance of ``[dr, dv, phi, accel
        bias, gyro bias]``: position, velocity and attitude errors (ENU, m,
        m/s, rad, the model's phi-angle convention) and the residual biases
        of the bias estimates the navigator subtracts, on the sensor axes
        (m/s^2, rad/s). Misalignment and initial velocity no longer apply
        (the filter's covariance replaces them); the bias terms take the
        filter's residual bias and its correlation with the navigation error;
        the scale factors, the temperature terms and the noise terms keep the
        datasheet's values from here on.

        The bias terms are independent constants per sensor axis, so the
        filter's bias block ``B`` is replaced by the diagonal ``D`` with
        ``D_ii = sum_j |B_ij|``: ``D - B`` is diagonally dominant, hence
        positive semi-definite, and the covariance started here is the
        filter's plus a positive semi-definite part. The budget is never
        smaller than the filter's covariance implies.

        Raises
        ------
        ConfigError
            If ``cov`` is not a finite, symmetric (15, 15) matrix, or is not
            positive semi-definite within rounding.
        """
        p = np.asarray(cov, dtype=float)
        if p.shape != (15, 15) or not np.all(np.isfinite(p)) \
                or not np.allclose(p, p.T, rtol=1e-9, atol=1e-15):
            raise ConfigError('navigator covariance: expected a finite, symmetric (15, 15) matrix')
        p = 0.5 * (p + p.T)
        scale = np.sqrt(np.maximum(np.diag(p), 1e-300))
        if np.linalg.eigvalsh(p / np.outer(scale, scale)).min() < -1e-9:
            raise ConfigError('navigator covariance: not positive semi-definite')
        p_bb = p[9:, 9:]
        d = np.maximum(np.abs(p_bb).sum(axis=1), 1e-300)
        p_nb = p[:9, 9:]
        cols = np.r_[np.arange(_NC)[_AB], np.arange(_NC)[_GB]]
        self._pending = []  # the whole state is replaced
        sens = np.zeros((_N, _NC))
        sens[:, cols] = p_nb / d[None, :]
        self.sens = sens
        self.sigma = self.sigma.copy()
        self.signed = self.signed.copy()
        self.sigma[cols] = np.sqrt(d)
        self.signed[cols] = np.sqrt(d)
        rest = p[:9, :9] - (p_nb / d[None, :]) @ p_nb.T
        self.cov_fix = 0.5 * (rest + rest.T)
        self.noise_cov = np.zeros((len(self.active_noise), _NA, _NA))
        for j, name in enumerate(self.active_noise):
            if name in self._p0_shaping:
                self.noise_cov[j, _N:, _N:] = np.diag(self._p0_shaping[name])
        self._apply_mask()

    def _apply_mask(self) -> None:
        self.sens *= self._mask9[:, None]
        self.cov_fix *= self._mask99
        self.noise_cov *= self._mask1212

    def reset_position(self, cov_pos_m2: NDArray[np.float64], *, mode: str = 'reset') -> None:
        """Apply a position fix of covariance (3, 3) ENU, m^2.

        ``mode='reset'``: the navigator overwrites its position with the fix.
        The position error becomes the fix's error, correlated with nothing;
        velocity, tilt and every source keep their covariance and their
        correlations with each other. ``mode='filter'``: a loosely coupled
        Kalman navigator, the Joseph-form update of the whole covariance with
        the sources as consider parameters. In ``vertical_mode='ignore'`` only
        the horizontal block is used.

        Raises
        ------
        ConfigError
            If the covariance is not a finite (3, 3) matrix or the mode unknown.
        """
        cov = np.asarray(cov_pos_m2, dtype=float)
        if cov.shape != (3, 3) or not np.all(np.isfinite(cov)):
            raise ConfigError('position fix covariance: expected a finite (3, 3) matrix')
        if mode not in FIX_MODES:
            raise ConfigError(f'fix.mode: {mode!r} is not one of {FIX_MODES}')
        cov = 0.5 * (cov + cov.T)
        rows = [0, 1] if self.config.vertical_mode == 'ignore' else [0, 1, 2]
        r = cov[np.ix_(rows, rows)]
        if mode == 'reset':
            self._overwrite_position(rows, r)
        else:
            self._kalman_update(rows, r)
        self._apply_mask()

    def _overwrite_position(self, rows: list[int], r: NDArray[np.float64]) -> None:
        """Replace the position error of ``rows`` by an independent one of covariance ``r``."""
        self.sens[rows] = 0.0
        self.noise_cov[:, rows, :] = 0.0
        self.noise_cov[:, :, rows] = 0.0
        self.cov_fix[rows, :] = 0.0
        self.cov_fix[:, rows] = 0.0
        self.cov_fix[np.ix_(rows, rows)] = r

    def fix_gain(self, r: NDArray[np.float64]) -> NDArray[np.float64]:
        """Return the Kalman gain of a position fix, shape (9, k) (``k = len(r)``).

        Parameters
        ----------
        r : ndarray, shape (k, k)
            Fix covariance of the measured position rows (east, north[, up]),
            m^2; ``k`` is 2 in ``vertical_mode='ignore'``, else 3.

        Returns
        -------
        ndarray, shape (9, k)
            Correction of ``[dr, dv, phi]`` (m, m/s, rad) per metre of
            innovation.
        """
        k = np.asarray(r).shape[0]
        p = self.nav_covariance()
        h = np.eye(_N)[:k]
        s = h @ p @ h.T + r
        gain = np.asarray(np.linalg.lstsq(s, h @ p, rcond=1e-15)[0].T, dtype=np.float64)
        return gain

    def _kalman_update(self, rows: list[int], r: NDArray[np.float64]) -> None:
        """Joseph-form update of every part with the gain of the whole covariance."""
        gain = self._physics.fix_gain(self, r)
        a = np.eye(_N) - gain @ np.eye(_N)[rows]
        self.sens = a @ self.sens
        t = np.eye(_NA)
        t[:_N, :_N] = a
        self.noise_cov = t @ self.noise_cov @ t.T
        self.cov_fix = a @ self.cov_fix @ a.T + gain @ r @ gain.T

    def share_transitions(self, other: 'FullModel') -> bool:
        """Use ``other``'s transition cache from now on if both are the same system.

        The cache holds the matrices, step transitions and forecast plans by
        kinematics and step; they depend on the configuration, the triad and
        the position too, so the cache is shared only when those are equal
        (then every entry is exactly what this model would compute). For many
        models along one recording (``navprop-outages``' overlapping outages).

        Returns
        -------
        bool
            Whether the cache is now shared.
        """
        if self.config != other.config or not np.array_equal(self.mat_bs, other.mat_bs) \
                or (self.lat, self.alt) != (other.lat, other.alt):
            return False
        self._cache = other._cache
        return True

    def copy(self) -> 'FullModel':
        """Return an independent copy (sharing the read-only transition cache)."""
        new = shallow_copy(self)
        # the steps not yet applied go with the copy: copying reads nothing
        new._pending = list(self._pending)
        new._sens = self._sens.copy()
        new._cov_fix = self._cov_fix.copy()
        new._noise_cov = self._noise_cov.copy()
        return new

    @property
    def pending_steps(self) -> int:
        """Return how many steps are taken (:meth:`propagate`) but not applied yet."""
        return len(self._pending)

    # -- the error state, with the steps taken applied first ------------------------
    @property
    def sens(self) -> NDArray[np.float64]:
        """Sensitivity of ``[dr, dv, phi]`` to each unit random constant, (9, 24), SI."""
        self._settle()
        return self._sens

    @sens.setter
    def sens(self, value: NDArray[np.float64]) -> None:
        self._settle()
        self._sens = value

    @property
    def cov_fix(self) -> NDArray[np.float64]:
        """Covariance of the initial position error and the fixes' part, (9, 9), SI."""
        self._settle()
        return self._cov_fix

    @cov_fix.setter
    def cov_fix(self, value: NDArray[np.float64]) -> None:
        self._settle()
        self._cov_fix = value

    @property
    def noise_cov(self) -> NDArray[np.float64]:
        """Covariance of each active noise term over ``[dr, dv, phi, shaping]``, (m, 12, 12)."""
        self._settle()
        return self._noise_cov

    @noise_cov.setter
    def noise_cov(self, value: NDArray[np.float64]) -> None:
        self._settle()
        self._noise_cov = value

    # -- dynamics ------------------------------------------------------------------
    def system_matrix(self, kin: Kinematics) -> NDArray[np.float64]:
        """Return the (9, 9) navigation error dynamics ``F`` for ``kin`` (SI, 1/s).

        The part of the heading and speed (:meth:`_moving_matrix`, cached)
        plus the specific-force coupling ``f x phi``, one product of the
        per-attitude basis (:meth:`_attitude_inputs`) with the body specific
        force.
        """
        f_b = np.asarray(kin.f_ib_b, float)
        basis = self._attitude_inputs(np.asarray(kin.mat_lb, float), kin.temperature_c)[1]
        moving = self._moving_matrix(kin.heading_rad, kin.speed_mps)
        out: NDArray[np.float64] = moving + np.dot(basis[:_N * _N, :3], f_b).reshape(_N, _N)
        return out

    def _moving_matrix(self, heading: float, speed: float) -> NDArray[np.float64]:
        """Return ``F`` without ``f x phi`` for a heading (rad) and speed (m/s), (9, 9), cached.

        Masked (``vertical_mode='ignore'``) and read-only.
        """
        key = ('moving', heading, speed)
        hit: NDArray[np.float64] | None = self._cache.get(key)
        if hit is not None:
            return hit
        cfg = self.config
        ve, vn = speed * math.sin(heading), speed * math.cos(heading)
        rn, re, tl = self.r_n, self.r_e, self._tan
        a = self._f_static.copy()
        d_cor = self._d_cor_static
        if cfg.transport_rate and speed != 0.0:
            rho = np.array([-vn / rn, ve / re, ve * tl / re])
            a[0, 1] += ve * tl / rn
            a[0, 0] -= vn * tl / rn
            a[0, 2] -= ve / re
            a[1, 2] -= vn / rn
            a[_ATT, _ATT] -= _skew(rho)
            a[6, 2] += vn / rn ** 2
            a[7, 2] -= ve / re ** 2
            a[8, 1] += ve * self._sec2 / (re * rn)
            a[8, 2] -= ve * tl / re ** 2
            if cfg.coriolis:
                a[_VEL, _VEL] -= _skew(rho)
                d_cor = d_cor.copy()
                d_cor[0, 2] += vn / rn ** 2
                d_cor[1, 2] -= ve / re ** 2
                d_cor[2, 1] += ve * self._sec2 / (re * rn)
                d_cor[2, 2] -= ve * tl / re ** 2
        if cfg.coriolis and speed != 0.0:
            # -(2 dW + drho) x v = v x (2 dW + drho)
            a[_VEL] += _skew(np.array([ve, vn, 0.0])) @ d_cor
        out: NDArray[np.float64] = a * self._mask99
        out.setflags(write=False)
        self._remember(key, out)
        return out

    def input_matrix(self, kin: Kinematics) -> NDArray[np.float64]:
        """Return the (9, 24) response rate of the state to each unit random constant.

        The columns of the attitude and temperature (:meth:`_attitude_inputs`,
        cached) plus the scale-factor columns, one product of the attitude's
        basis with the body specific force and rate.
        """
        b_fixed, basis = self._attitude_inputs(np.asarray(kin.mat_lb, float),
                                               kin.temperature_c)
        body = np.concatenate((np.asarray(kin.f_ib_b, float), np.asarray(kin.omega_ib_b, float)))
        out: NDArray[np.float64] = b_fixed + np.dot(basis[_N * _N:], body).reshape(_N, _NC)
        return out

    def _fused_matrices(self, kin: Kinematics, mat_lb: NDArray[np.float64],
                        body: NDArray[np.float64]
                        ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Return :meth:`system_matrix` and :meth:`input_matrix` from one product.

        ``body`` (6,) is ``(f_ib_b, omega_ib_b)``; the per-attitude basis maps
        it to the specific-force part of ``F`` and the scale-factor columns of
        ``B`` at once (the same sums as the two methods).
        """
        b_fixed, basis = self._attitude_inputs(mat_lb, kin.temperature_c)
        moving = self._moving_matrix(kin.heading_rad, kin.speed_mps)
        v = np.dot(basis, body)
        f_nav: NDArray[np.float64] = moving + v[:_N * _N].reshape(_N, _N)
        b: NDArray[np.float64] = b_fixed + v[_N * _N:].reshape(_N, _NC)
        return f_nav, b

    def _attitude_inputs(self, mat_lb: NDArray[np.float64], temp: float | None
                         ) -> tuple[NDArray[np.float64], ...]:
        """Return the inputs that depend on the attitude and temperature only, cached.

        ``(B0, S)``: ``B0`` (9, 24) with the bias and temperature columns (the
        scale-factor and initial-velocity ones zero), and ``S`` (9 * 9 + 9 * 24, 6)
        the responses to the body specific force and rate
        ``(f_ib_b, omega_ib_b)``: first the ``f x phi`` part of ``F``
        (``f = mat_lb f_ib_b``), then the scale-factor columns of ``B``:
        ``C_ls diag(mat_bs^T f)`` in the velocity rows,
        ``-C_ls diag(mat_bs^T omega)`` in the attitude rows
        (``C_ls = mat_lb @ mat_bs``), masked.
        """
        key = ('inputs', mat_lb.tobytes(), temp)
        hit: tuple[NDArray[np.float64], ...] | None = self._cache.get(key)
        if hit is not None:
            return hit
        mat_ls = mat_lb @ self.mat_bs
        d_t = 0.0 if temp is None else float(temp) - self.config.calibration_temperature_c
        b = np.zeros((_N, _NC))
        b[_VEL, _AB] = mat_ls
        b[_ATT, _GB] = -mat_ls
        b[_VEL, _AT] = mat_ls * d_t
        b[_ATT, _GT] = -mat_ls * d_t
        # S[(i, c), k]: column c of the triad's axis j times mat_bs[k, j]
        sf_basis = np.zeros((_N, _NC, 6))
        sf_basis[_VEL, _ASF, :3] = (mat_ls * self._mask9[_VEL, None])[:, :, None] * self.mat_bs.T
        sf_basis[_ATT, _GSF, 3:] = (-mat_ls * self._mask9[_ATT, None])[:, :, None] * self.mat_bs.T
        basis = np.zeros((_N * _N + _N * _NC, 6))
        basis[:_N * _N, :3] = self._f_basis @ mat_lb
        basis[_N * _N:] = sf_basis.reshape(_N * _NC, 6)
        out = (b * self._mask9[:, None], basis)
        for arr in out:
            arr.setflags(write=False)
        self._remember(key, out)
        return out

    def noise_system(self, kin: Kinematics, f_nav: NDArray[np.float64]
                     ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Return each active noise term's augmented ``A`` and PSD ``Q``, (m, 12, 12).

        The state is ``[dr, dv, phi, shaping (3)]``; the shaping states are the
        Gauss-Markov or random-walk bias on the sensor axes (or the baro error).
        ``Q`` is read-only (cached on the attitude).
        """
        a_fixed, q = self._noise_inputs(np.asarray(kin.mat_lb, float))
        a = a_fixed.copy()
        a[:, :_N, :_N] = f_nav * self._mask99
        return a, q

    def _noise_inputs(self, mat_lb: NDArray[np.float64]
                      ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Return the noise terms' ``A`` without ``F`` and their ``Q``, (m, 12, 12), cached."""
        key = ('noise', mat_lb.tobytes())
        hit: tuple[NDArray[np.float64], NDArray[np.float64]] | None = self._cache.get(key)
        if hit is not None:
            return hit
        mat_ls = mat_lb @ self.mat_bs
        a = self._a_tpl.copy()
        q = self._q_tpl.copy()
        for j in self._gyro_shaped:
            a[j, _ATT, _N:] = -mat_ls
        for j in self._accel_shaped:
            a[j, _VEL, _N:] = mat_ls
        for j, name in enumerate(self.active_noise):
            if name == 'angle_random_walk':
                q[j, _ATT, _ATT] = (mat_ls * self._psd[name]) @ mat_ls.T
            elif name == 'velocity_random_walk':
                q[j, _VEL, _VEL] = (mat_ls * self._psd[name]) @ mat_ls.T
        out = (a * self._mask1212, q * self._mask1212)
        for arr in out:
            arr.setflags(write=False)
        self._remember(key, out)
        return out

    def _matrices(self, kin: Kinematics
                  ) -> tuple[tuple[Any, ...], NDArray[np.float64], NDArray[np.float64]]:
        """Return ``(key, F, B)`` for ``kin``, cached on the kinematics.

        ``key`` identifies the kinematics (bit for bit); ``F`` is
        :meth:`system_matrix` (9, 9) and ``B`` :meth:`input_matrix` (9, 24),
        read-only (from one product, :meth:`_fused_matrices`, unless the
        physics forms them: :attr:`FullPhysics.fused`).
        """
        temp = kin.temperature_c
        mat_lb = np.asarray(kin.mat_lb, float)
        omega_b = np.asarray(kin.omega_ib_b, float)
        f_b = np.asarray(kin.f_ib_b, float)
        key = (kin.heading_rad, kin.speed_mps, mat_lb.tobytes(), omega_b.tobytes(),
               f_b.tobytes(), None if temp is None else float(temp))
        hit: tuple[tuple[Any, ...], NDArray[np.float64], NDArray[np.float64]] | None = \
            self._cache.get(key)
        if hit is None:
            if self._fused:
                f_nav, b = self._fused_matrices(kin, mat_lb, np.concatenate((f_b, omega_b)))
            else:
                physics = self._physics
                f_nav, b = physics.system_matrix(self, kin), physics.input_matrix(self, kin)
            f_nav.setflags(write=False)
            b.setflags(write=False)
            hit = (key, f_nav, b)
            self._remember(key, hit)
        return hit

    def _remember(self, key: tuple[Any, ...], value: Any) -> None:
        """Store ``value`` in the transition cache, dropping the oldest entry when full."""
        self._cache[key] = value
        if len(self._cache) > self._cache_size:
            self._cache.popitem(last=False)

    def _step(self, dt_s: float, kin: Kinematics) -> tuple[Any, ...]:
        """Return the parts of one step, cached on the kinematics.

        ``(Phi, Psi B, Q_white, Phi_shaped, Q_shaped, Phi^T / 2,
        Phi_shaped^T / 2)``: the navigation transition (9, 9) and input
        response (9, 24); the white-noise terms' (angle and velocity random
        walk, first in :attr:`active_noise`) added covariance (w, 9, 9), which
        share ``Phi``, or None; the shaped terms' transitions and added
        covariances (s, 12, 12), all discretised in one stacked series, or
        None; the halved transposes for :meth:`propagate` (contiguous).
        """
        kin_key, f_nav, b = self._matrices(kin)
        key = ('step', dt_s, kin_key)
        hit: tuple[Any, ...] | None = self._cache.get(key)
        if hit is not None:
            self._cache.move_to_end(key)
            return hit
        n_white = self._n_white
        a_j, q_j = self._noise_parts(kin, f_nav)
        # the white-noise terms drive the navigation state directly: their transition is
        # the navigation one, so their Q_d comes from the same series
        q_white = self._white_psd(q_j) if n_white and q_j is not None else None
        # the scaling (velocity in ws m, attitude in m over R) only chooses the base step
        phi, psi, q_w = taylor_discretise(f_nav, q_white, dt_s, scale=self._sa9,
                                          norm=self._scaled_norm(kin, f_nav))
        gamma = np.dot(psi, b)
        phi_s = q_s = None
        if a_j is not None and q_j is not None and len(a_j) > n_white:
            phi_s, _, q_s = taylor_discretise(a_j[n_white:], q_j[n_white:], dt_s,
                                              scale=self._sa[n_white:])
        half_s = None if phi_s is None else np.multiply(phi_s.mT, 0.5, order='C')
        out = (phi, gamma, q_w, phi_s, q_s, np.multiply(phi.T, 0.5, order='C'), half_s)
        for arr in out:
            if arr is not None:
                arr.setflags(write=False)
        self._remember(key, out)
        return out

    def _scaled_norm(self, kin: Kinematics, f_nav: NDArray[np.float64]) -> float | None:
        """Return ``||D F D^-1||_inf`` of ``F = f_nav`` in the state scaling, or None.

        The same number as :func:`~navprop_ros.core.models.stochastic.taylor_discretise`
        computes, bit for bit, with less work: the part of the heading and
        speed has nothing in the velocity rows' attitude columns, where all
        of ``f x phi`` is, so its row sums (cached with it) plus those three
        rows' attitude columns, added in the same order, are the row sums of
        ``F``. None (compute it all) if the physics forms ``F`` (not fused).
        """
        if not self._fused:
            return None
        sums = self._moving_row_sums(kin.heading_rad, kin.speed_mps)
        if sums is None:
            return None
        scale = self._sa9_rows
        best = max(sums)
        for r, row in enumerate(f_nav[_VEL, _ATT].tolist(), start=3):
            acc = sums[r]
            for c, value in enumerate(row, start=6):
                acc += abs(value) * scale[r][c]
            best = max(best, acc)
        return best

    def _moving_row_sums(self, heading: float, speed: float) -> list[float] | None:
        """Return the row sums of ``|D M D^-1|`` of :meth:`_moving_matrix`, cached.

        None if ``M`` has anything in the velocity rows' attitude columns.
        """
        key = ('moving_sums', heading, speed)
        if key in self._cache:
            hit: list[float] | None = self._cache[key]
            return hit
        moving = self._moving_matrix(heading, speed)
        out = None
        if not np.any(moving[_VEL, _ATT]):
            out = [sum(row) for row in (np.abs(moving) * self._sa9).tolist()]
        self._remember(key, out)
        return out

    def _noise_parts(self, kin: Kinematics, f_nav: NDArray[np.float64]
                     ) -> tuple[NDArray[np.float64] | None, NDArray[np.float64] | None]:
        """Return :meth:`noise_system`'s ``(A, Q)``; ``A`` None when no term needs it.

        With only white-noise terms active their ``A`` is never used (they
        share ``Phi``), so unless the physics forms the noise systems (not
        fused) only its cached ``Q`` is looked up, the same array.
        """
        if not self.active_noise:
            return None, None
        if len(self.active_noise) == self._n_white and self._fused:
            return None, self._noise_inputs(np.asarray(kin.mat_lb, float))[1]
        return self._physics.noise_system(self, kin, f_nav)

    def _white_psd(self, q_j: NDArray[np.float64]) -> NDArray[np.float64]:
        """Return the white-noise terms' navigation PSD (w, 9, 9), contiguous, cached.

        ``q_j`` is a read-only array of the cache (:meth:`noise_system`), so the
        result is kept for the same object (identity, as long as it is held).
        """
        held = self._white_held
        if held is not None and held[0] is q_j:
            return held[1]
        q: NDArray[np.float64] = np.ascontiguousarray(q_j[:self._n_white, :_N, :_N])
        q.setflags(write=False)
        self._white_held = (q_j, q)
        return q

    def _transition(self, dt_s: float, kin: Kinematics) -> tuple[NDArray[np.float64], ...]:
        """Return ``(Phi, Psi B, Phi_j, Q_j)`` for one step, every noise term (m, 12, 12)."""
        phi, gamma, q_w, phi_s, q_s = self._step(dt_s, kin)[:5]
        m, n_white = len(self.active_noise), self._n_white
        phi_j = np.zeros((m, _NA, _NA))
        q_d = np.zeros((m, _NA, _NA))
        if q_w is not None:
            phi_j[:n_white, :_N, :_N] = phi
            phi_j[:n_white, _N:, _N:] = np.eye(_NS)
            q_d[:n_white, :_N, :_N] = q_w
        if phi_s is not None:
            phi_j[n_white:] = phi_s
            q_d[n_white:] = q_s
        return phi, gamma, phi_j, q_d

    def propagate(self, dt_s: float, kin: Kinematics) -> None:
        """Propagate by ``dt_s`` (s, > 0) holding ``kin`` constant; exact.

        The step is taken now and applied to the state when the state is
        next read (or after :data:`_MAX_PENDING` steps): consecutive steps
        are then composed in a few batched products (:meth:`_settle`). The
        numbers are those of applying each step in turn, to rounding.
        """
        if not dt_s > 0.0:
            return
        pending = self._pending
        pending.append((float(dt_s), kin))
        if len(pending) >= _MAX_PENDING:
            self._settle()

    def _settle(self) -> None:
        """Apply the steps taken since the state was last read.

        One step, or a model whose physics forms the matrices (not fused),
        goes step by step (:meth:`_propagate_one`, the cached transitions); more
        are built and composed at once (:meth:`_settle_many`).
        """
        pending = self._pending
        if not pending:
            return
        self._pending = []
        if len(pending) == 1 or not self._fused:
            for dt_s, kin in pending:
                self._propagate_one(dt_s, kin)
            return
        self._settle_many(pending)

    def _propagate_one(self, dt_s: float, kin: Kinematics) -> None:
        """Apply one step to the state, from the cached step transitions.

        A white-noise term's shaping rows and columns stay zero (its
        transition is ``diag(Phi, I)`` and its added covariance is on the
        navigation block), so only its navigation block is propagated.
        """
        phi, gamma, q_w, phi_s, q_s, half_t, half_s = self._step(dt_s, kin)
        sens = np.dot(phi, self._sens)
        sens += gamma
        self._sens = sens
        if np.count_nonzero(self._cov_fix):  # zero (no initial sigma, no fix yet) stays zero
            self._cov_fix = phi @ self._cov_fix @ phi.T
        if not self.active_noise:
            return
        noise = self._noise_cov.copy()
        n_white = self._n_white
        # P+ = H + H^T + Q_d with H = (Phi P) (Phi^T / 2): exactly symmetric, as Q_d is
        if q_w is not None:
            nav = noise[:n_white, :_N, :_N]
            p = np.dot(np.matmul(phi, nav).reshape(-1, _N), half_t).reshape(nav.shape)
            p += p.mT
            np.add(p, q_w, out=nav)
        if phi_s is not None:
            p = np.matmul(phi_s, noise[n_white:]) @ half_s
            p += p.mT
            np.add(p, q_s, out=noise[n_white:])
        self._noise_cov = noise

    # -- many steps at once ----------------------------------------------------------
    def _settle_many(self, pending: list[tuple[float, Kinematics]]) -> None:
        """Apply the steps ``pending`` ``(dt_s, kin)``, built and composed at once.

        The same system, input and noise matrices as :meth:`_step` builds one
        by one (:meth:`batch_matrices`, through the physics), the same series (one recursion
        for all, :func:`~navprop_ros.core.models.step_chain.discretise`), composed
        with the state (:func:`~navprop_ros.core.models.step_chain.compose`). A
        step too long for the series without halving (a jump) goes alone.
        """
        dt_s = np.array([dt for dt, _ in pending])
        kins = [kin for _, kin in pending]
        f_nav, b, mat_ls = self._physics.batch_matrices(self, kins)
        x = (np.abs(f_nav) * self._sa9).sum(axis=-1).max(axis=-1) * dt_s
        a_shaped = self._stacked_shaped(f_nav, mat_ls)
        if a_shaped is not None:
            scale = self._sa[self._n_white:]
            x = np.maximum(x, (np.abs(a_shaped) * scale).sum(axis=-1).max(axis=(-2, -1)) * dt_s)
        if float(x.max()) > _MAX_NORM:
            self._settle_apart(pending, x)
            return
        terms = taylor_terms(float(x.max()), with_q=bool(self.active_noise))
        self._compose_nav(f_nav, b, mat_ls, dt_s, terms)
        if a_shaped is not None:
            self._compose_shaped(a_shaped, dt_s, terms)

    def _settle_apart(self, pending: list[tuple[float, Kinematics]],
                      x: NDArray[np.float64]) -> None:
        """Apply ``pending``: each long step (``x > _MAX_NORM``) alone, the runs between at once."""
        start = 0
        for end in np.flatnonzero(x > _MAX_NORM).tolist() + [len(pending)]:
            run = pending[start:end]
            if len(run) > 1:
                self._settle_many(run)
            elif run:
                self._propagate_one(*run[0])
            if end < len(pending):
                self._propagate_one(*pending[end])
            start = end + 1

    def _compose_nav(self, f_nav: NDArray[np.float64], b: NDArray[np.float64],
                     mat_ls: NDArray[np.float64], dt_s: NDArray[np.float64],
                     terms: int) -> None:
        """Apply the steps to the sensitivity, the white-noise terms and ``cov_fix``."""
        n_white = self._n_white
        q_white = self._stacked_white(mat_ls) if n_white else None
        phi, psi, q_d = discretise(f_nav, q_white, dt_s, terms)
        with_fix = bool(np.count_nonzero(self._cov_fix))  # zero stays zero
        n_cov = n_white + with_fix
        covs = _N + _NC
        rows = np.zeros((len(dt_s) + 1, _N, covs + _N * n_cov))
        # the state first, as a step row with Phi = 0
        rows[0, :, _N:covs] = self._sens
        if n_white:
            rows[0, :, covs:covs + _N * n_white] = \
                self._noise_cov[:n_white, :_N, :_N].transpose(1, 0, 2).reshape(_N, -1)
        if with_fix:
            rows[0, :, covs + _N * n_white:] = self._cov_fix
        rows[1:, :, :_N] = phi
        np.matmul(psi, b, out=rows[1:, :, _N:covs])
        if q_d is not None:
            rows[1:, :, covs:covs + _N * n_white] = q_d
        out = compose(rows, _N, n_cov)
        self._sens = out[:, _N:covs].copy()
        if with_fix:
            self._cov_fix = out[:, covs + _N * n_white:].copy()
        if n_white:
            noise = self._noise_cov.copy()
            noise[:n_white, :_N, :_N] = \
                out[:, covs:covs + _N * n_white].reshape(_N, n_white, _N).transpose(1, 0, 2)
            self._noise_cov = noise

    def _compose_shaped(self, a_shaped: NDArray[np.float64], dt_s: NDArray[np.float64],
                        terms: int) -> None:
        """Apply the steps to the shaped noise terms (their own transitions)."""
        n_white = self._n_white
        q = np.broadcast_to(self._q_tpl[n_white:] * self._mask1212, a_shaped.shape)
        phi, _, q_d = discretise(a_shaped, q, dt_s, terms)
        rows = np.zeros((len(dt_s) + 1,) + a_shaped.shape[1:-1] + (2 * _NA,))
        rows[0, ..., _NA:] = self._noise_cov[n_white:]
        rows[1:, ..., :_NA] = phi
        rows[1:, ..., _NA:] = q_d
        noise = self._noise_cov.copy()
        noise[n_white:] = compose(rows, _NA, 1)[..., _NA:]
        self._noise_cov = noise

    def _stacked_moving(self, kins: list[Kinematics]) -> NDArray[np.float64]:
        """Return :meth:`_moving_matrix` of each step, (m, 9, 9), a new array."""
        held: list[NDArray[np.float64]] = []
        index: list[int] = []
        last: tuple[float, float] | None = None
        for kin in kins:
            key = (kin.heading_rad, kin.speed_mps)
            if key != last:
                held.append(self._moving_matrix(*key))
                last = key
            index.append(len(held) - 1)
        if len(held) == 1:
            return np.repeat(held[0][None], len(kins), axis=0)
        out: NDArray[np.float64] = np.array(held)[index]
        return out

    def batch_matrices(self, kins: list[Kinematics]
                       ) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                  NDArray[np.float64]]:
        """Return ``F`` (m, 9, 9), ``B`` (m, 9, 24) and ``C_ls`` (m, 3, 3) of each step.

        :meth:`system_matrix` and :meth:`input_matrix` of each, with the
        specific-force and scale-factor parts formed directly: ``f x phi``
        from ``f_l = mat_lb f_ib_b``, the scale-factor columns as
        ``C_ls diag(mat_bs^T f_ib_b)`` and ``-C_ls diag(mat_bs^T omega_ib_b)``.
        ``F`` and ``B`` are new arrays; ``C_ls`` is a read-only broadcast of
        one matrix when every step holds the same ``mat_lb`` object.
        """
        f_b = np.array([kin.f_ib_b for kin in kins], dtype=float)
        w_b = np.array([kin.omega_ib_b for kin in kins], dtype=float)
        f_nav = self._stacked_moving(kins)
        first = kins[0].mat_lb
        if all(kin.mat_lb is first for kin in kins):
            # one attitude held (the engine shares the matrix while heading and tilt stay)
            mat_lb_1 = np.asarray(first, dtype=float)
            f_l = f_b @ mat_lb_1.T
            mat_ls = np.broadcast_to(mat_lb_1 @ self.mat_bs, (len(kins), 3, 3))
        else:
            mat_lb = np.array([kin.mat_lb for kin in kins], dtype=float)
            f_l = np.matmul(mat_lb, f_b[:, :, None])[:, :, 0]
            mat_ls = np.matmul(mat_lb, self.mat_bs)
        f_nav.reshape(len(kins), _N * _N)[:, self._fx_index] += f_l[:, self._fx_axis] \
            * self._fx_sign
        ls_v = mat_ls * self._mask9[_VEL, None]
        ls_a = mat_ls * self._mask9[_ATT, None]
        b = np.zeros((len(kins), _N, _NC))
        b[:, _VEL, _AB] = ls_v
        b[:, _ATT, _GB] = -ls_a
        b[:, _VEL, _ASF] = ls_v * (f_b @ self.mat_bs)[:, None, :]
        b[:, _ATT, _GSF] = -ls_a * (w_b @ self.mat_bs)[:, None, :]
        temps = [kin.temperature_c for kin in kins]
        if any(t is not None for t in temps):
            calib = self.config.calibration_temperature_c
            d_t = np.array([0.0 if t is None else float(t) - calib for t in temps])[:, None, None]
            b[:, _VEL, _AT] = ls_v * d_t
            b[:, _ATT, _GT] = -ls_a * d_t
        return f_nav, b, mat_ls

    def _stacked_white(self, mat_ls: NDArray[np.float64]) -> NDArray[np.float64]:
        """Return the white-noise terms' navigation PSD of each step, side by side.

        Shape (m, 9, 9 w): ``C_ls diag(psd) C_ls^T`` in the attitude (angle
        random walk) or velocity (velocity random walk) block, masked, as
        :meth:`noise_system` has them.
        """
        n_white = self._n_white
        q = np.zeros((mat_ls.shape[0], _N, _N * n_white))
        # one attitude held (a broadcast C_ls): one block for every step
        each = mat_ls[:1] if mat_ls.strides[0] == 0 else mat_ls
        for j, name in enumerate(self.active_noise[:n_white]):
            rows = _ATT if name == 'angle_random_walk' else _VEL
            cols = slice(_N * j + rows.start, _N * j + rows.stop)
            q[:, rows, cols] = (each * self._psd[name]) @ each.mT
        q *= np.tile(self._mask99, n_white)
        return q

    def _stacked_shaped(self, f_nav: NDArray[np.float64], mat_ls: NDArray[np.float64]
                        ) -> NDArray[np.float64] | None:
        """Return the shaped noise terms' ``A`` of each step, (m, s, 12, 12), or None.

        As :meth:`noise_system` has them: ``F`` with the shaping states'
        coupling (``-C_ls`` into the attitude, ``C_ls`` into the velocity)
        and decay.
        """
        n_white = self._n_white
        n_shaped = len(self.active_noise) - n_white
        if not n_shaped:
            return None
        a = np.empty((f_nav.shape[0], n_shaped, _NA, _NA))
        a[:] = self._a_tpl[n_white:]
        a[:, :, :_N, :_N] = f_nav[:, None]
        for j in self._gyro_shaped:
            a[:, j - n_white, _ATT, _N:] = -mat_ls
        for j in self._accel_shaped:
            a[:, j - n_white, _VEL, _N:] = mat_ls
        a *= self._mask1212
        return a

    # -- read-out ------------------------------------------------------------------
    def term_nav_covariances(self) -> NDArray[np.float64]:
        """Return each term's (9, 9) navigation-error covariance, shape (n_terms, 9, 9)."""
        out = np.zeros((len(FULL_TERM_NAMES), _N, _N))
        scaled = self.sens * self.sigma[None, :]
        np.add.at(out, _COL_TERM, np.einsum('ik,jk->kij', scaled, scaled))
        for j, name in enumerate(self.active_noise):
            out[FULL_TERM_NAMES.index(name)] = self.noise_cov[j, :_N, :_N]
        out[-1] = self.cov_fix
        return out

    def nav_covariance(self) -> NDArray[np.float64]:
        """Return the (9, 9) covariance of ``[dr, dv, phi]`` (ENU; m, m/s, rad)."""
        scaled = self.sens * self.sigma[None, :]
        out: NDArray[np.float64] = (scaled @ scaled.T + self.cov_fix
                                    + self.noise_cov[:, :_N, :_N].sum(axis=0))
        return out

    def position_covariance(self) -> NDArray[np.float64]:
        """Return the (3, 3) position-error covariance, ENU, m^2.

        With ``vertical_mode='ignore'`` the vertical row and column are 0.
        """
        return self.nav_covariance()[_POS, _POS]

    def attitude_covariance(self) -> NDArray[np.float64]:
        """Return the (3, 3) attitude-error covariance about E, N, U, rad^2."""
        return self.nav_covariance()[_ATT, _ATT]

    def term_covariances(self) -> NDArray[np.float64]:
        """Return each term's (2, 2) horizontal covariance, shape (n_terms, 2, 2), m^2.

        They add up to the horizontal block of :meth:`position_covariance`.
        """
        return self.term_nav_covariances()[:, :2, :2]

    def term_variances(self) -> NDArray[np.float64]:
        """Return each term's horizontal variance, the trace of its :meth:`term_covariances`.

        Shape (n_terms,), m^2; equal to the traces (the same sums in the same
        order) without forming the (9, 9) blocks, and they add up to the
        trace of the horizontal block of :meth:`position_covariance`.
        """
        n_terms = len(FULL_TERM_NAMES)
        scaled = self.sens[:2] * self.sigma[None, :]
        squares = scaled * scaled
        east = np.bincount(_COL_TERM, weights=squares[0], minlength=n_terms)
        north = np.bincount(_COL_TERM, weights=squares[1], minlength=n_terms)
        out: NDArray[np.float64] = (east + north).astype(np.float64, copy=False)
        noise = self.noise_cov
        out[self._noise_terms] = noise[:, 0, 0] + noise[:, 1, 1]
        out[-1] = self.cov_fix[0, 0] + self.cov_fix[1, 1]
        return out

    def covariances(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Return :meth:`position_covariance` and :meth:`attitude_covariance` at once.

        Both (3, 3), ENU (m^2, rad^2), from one :meth:`nav_covariance`.
        """
        nav = self.nav_covariance()
        return nav[_POS, _POS], nav[_ATT, _ATT]

    def position_error(self) -> NDArray[np.float64]:
        """Return the deterministic (east, north) error of the signed random constants, m."""
        return self.sens[:2] @ self.signed

    def forecast_covariances(self, kin: Kinematics,
                             horizons_s: tuple[float, ...]) -> NDArray[np.float64]:
        """Return the horizontal covariance at each future horizon, (J, 2, 2), m^2.

        With ``kin`` held, the state at every horizon is a fixed linear map
        of the state now (:class:`~navprop_ros.core.models.full_forecast.ForecastPlan`,
        built once per kinematics and horizon set from the same cached step
        transitions as :meth:`propagate`), so a forecast is a few batched
        matrix products instead of a propagation.

        Parameters
        ----------
        kin : Kinematics
            Held constant over the forecast.
        horizons_s : tuple of float
            Times ahead, s, rising.
        """
        return self.forecast_plan(kin, horizons_s).covariances(self)

    def forecast_plan(self, kin: Kinematics, horizons_s: tuple[float, ...]) -> ForecastPlan:
        """Return the forecast plan of ``kin`` and ``horizons_s``, built once and cached.

        It depends on the kinematics and the horizons only, not on the error
        state: building it ahead (``BudgetEngine.prepare_forecast``) reads
        nothing the budget holds.
        """
        kin_key, _, _ = self._matrices(kin)
        key = ('forecast', kin_key, tuple(horizons_s))
        plan: ForecastPlan | None = self._cache.get(key)
        if plan is None:
            plan = ForecastPlan.build(lambda dt_s: self._transition(dt_s, kin), key[2])
            self._remember(key, plan)
        else:
            # kept while in use: the propagation's per-sample entries must not evict it
            self._cache.move_to_end(key)
        return plan
