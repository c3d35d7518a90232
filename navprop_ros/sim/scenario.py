# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Simulation scenarios: a YAML file read into frozen, checked dataclasses.

The file (safe loader; see ``config/scenarios/``) holds the keys of
:data:`DEFAULTS`, each optional: ``name``, ``seed``, ``start`` (point and
time), ``rates`` (message rates, Hz), ``trajectory`` (level ``legs`` of
heading, speed and duration joined by turns at ``turn_rate_dps``),
``coefficients`` (1-sigma, datasheet units as in the node's parameters),
``realisation``, ``model_step_s``, ``imu`` (noise, LSB, frame), ``temperature``,
``fixes`` (a period or a list of times, noise, outage windows, what the
navigator does with a fix: ``mode``; none when absent), ``ins_truth``
(``strapdown``, the default, or the circular ``report_model`` of the tuner's
self-test) and ``topics``. Every bad key or value raises
:class:`~navprop_ros.errors.ScenarioError` naming the file and the key.
"""

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from navprop_ros.core.errors import ConfigError
from navprop_ros.core.sensors.sources import SourceCoefficients
from navprop_ros.core.sensors.units import KNOT
from navprop_ros.pipeline.params import read_yaml_mapping
from navprop_ros.errors import ScenarioError

__all__ = ['read_scenario_tree', 'scenario_from_file_tree', 'scenario_from_tree', 'merge_keys',
           'Scenario', 'Start', 'Rates', 'Leg', 'Route', 'ImuSpec', 'TemperatureSpec', 'FixSpec',
           'Topics', 'DEFAULTS', 'REALISATIONS', 'FIX_MODES', 'INS_TRUTHS', 'positive',
           'message_rate', 'check_message_count', 'MAX_RATE_HZ', 'MAX_MESSAGES']

#: the highest message rate a scenario may ask for, Hz (the fastest IMUs sample at a few kHz)
MAX_RATE_HZ = 10_000.0
#: the most messages one simulated bag may hold (each takes about 0.5 kB of memory while
#: it is simulated: 1e7 is about 5 GB)
MAX_MESSAGES = 10_000_000

#: the scenario keys and their defaults
DEFAULTS: dict[str, Any] = {
    'name': 'scenario',
    'seed': 0,
    'start': {'lat_deg': 37.4, 'lon_deg': -122.0, 'alt_m': 300.0, 'time_s': 1.7e9},
    'rates': {'imu_hz': 10.0, 'heading_hz': 2.0, 'speed_hz': 2.0, 'temperature_hz': 0.2,
              'ins_hz': 1.0},
    'trajectory': {'legs': [], 'turn_rate_dps': 3.0, 'accel_mps2': 0.5},
    'coefficients': {'misalignment_arcsec': [30.0, 30.0, 30.0],
                     'accel_bias_ug': [50.0, 50.0, 50.0],
                     'accel_scale_factor_ppm': [60.0, 60.0, 60.0],
                     'gyro_bias_dph': [0.01, 0.01, 0.01]},
    'realisation': 'per_segment',
    'model_step_s': 0.1,
    # no white noise unless the scenario states it (no hidden error source: BAG/navprop.yaml)
    'imu': {'gyro_noise_rps': 0.0, 'accel_noise_mps2': 0.0, 'gyro_lsb_rps': 2.0 ** -20,
            'accel_lsb_mps2': 2.0 ** -12, 'frame_id': 'imu_link'},
    'temperature': {'mean_c': 20.0, 'amplitude_c': 2.0, 'period_s': 3600.0},
    'fixes': None,
    'ins_truth': 'strapdown',
    'topics': {'imu': '/imu', 'heading': '/heading', 'speed': '/speed',
               'temperature': '/temperature', 'fix': '/fix', 'ins': '/ins/fix'},
}
_FIX_DEFAULTS: dict[str, Any] = {'period_s': 60.0, 'times_s': None, 'sigma_m': 1.0,
                                 'sigma_up_m': 2.0, 'outages': [], 'mode': 'reset'}
#: what the simulated navigator does with a fix (see :mod:`navprop_ros.sim.strapdown_ins`)
FIX_MODES = ('reset', 'filter')
#: the ways to draw the error coefficients (see :mod:`navprop_ros.sim.simulate`)
REALISATIONS = ('per_segment', 'constant', 'nominal')
#: where the INS solution comes from (see :mod:`navprop_ros.sim.simulate`)
INS_TRUTHS = ('strapdown', 'report_model')


@dataclass(frozen=True, kw_only=True)
class Start:
    """Start point (geodetic, deg and m) and time (s since the epoch)."""

    lat_deg: float
    lon_deg: float
    alt_m: float
    time_s: float


@dataclass(frozen=True, kw_only=True)
class Rates:
    """Message rates, Hz."""

    imu_hz: float
    heading_hz: float
    speed_hz: float
    temperature_hz: float
    ins_hz: float


@dataclass(frozen=True, kw_only=True)
class Leg:
    """A level leg: heading (deg clockwise from north), speed (m/s), duration (s)."""

    heading_deg: float
    speed_mps: float
    duration_s: float


@dataclass(frozen=True, kw_only=True)
class Route:
    """The legs in order, joined by turns at ``turn_rate_dps`` (deg/s).

    Between two legs of one heading and different speeds the speed changes
    along track at ``accel_mps2`` (m/s^2); in a turn it changes evenly over
    the turn.
    """

    legs: tuple[Leg, ...]
    turn_rate_dps: float
    accel_mps2: float = 0.5


@dataclass(frozen=True, kw_only=True)
class ImuSpec:
    """IMU white noise (1-sigma per sample), LSB and frame id."""

    gyro_noise_rps: float
    accel_noise_mps2: float
    gyro_lsb_rps: float
    accel_lsb_mps2: float
    frame_id: str


@dataclass(frozen=True, kw_only=True)
class TemperatureSpec:
    """Temperature: a sine of ``amplitude_c`` about ``mean_c``, period ``period_s``."""

    mean_c: float
    amplitude_c: float
    period_s: float


@dataclass(frozen=True, kw_only=True)
class FixSpec:
    """Reference fixes: every ``period_s`` or at ``times_s`` (s from start), noise in m.

    ``outages`` are ``(start_s, end_s)`` windows without fixes. ``mode`` is
    what the simulated navigator does with a fix: ``reset`` overwrites its
    position, ``filter`` is a loosely coupled error-state Kalman filter.
    """

    period_s: float
    times_s: tuple[float, ...] | None
    sigma_m: float
    sigma_up_m: float
    outages: tuple[tuple[float, float], ...]
    mode: str = 'reset'


@dataclass(frozen=True, kw_only=True)
class Topics:
    """The bag's topic names."""

    imu: str
    heading: str
    speed: str
    temperature: str
    fix: str
    ins: str


@dataclass(frozen=True, kw_only=True)
class Scenario:
    """A checked scenario (see the module docstring for the keys).

    ``coefficients`` holds the 1-sigma error coefficients (SI);
    ``fixes`` is None for a bag without fixes and INS output.
    """

    name: str
    seed: int
    start: Start
    rates: Rates
    route: Route
    coefficients: SourceCoefficients
    realisation: str
    model_step_s: float
    imu: ImuSpec
    temperature: TemperatureSpec
    fixes: FixSpec | None
    topics: Topics
    ins_truth: str = 'strapdown'


def positive(value: Any, name: str, *, zero: bool = False) -> float:
    """Return ``value`` as a float; ScenarioError unless a finite number > 0 (>= 0 with zero)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or value < 0 or (value == 0 and not zero):
        raise ScenarioError(f'{name}: {value!r} must be a {"non-negative" if zero else "positive"}'
                            f' number')
    return float(value)


def message_rate(value: Any, name: str) -> float:
    """Return a message rate, Hz; ScenarioError unless in (0, :data:`MAX_RATE_HZ`]."""
    rate = positive(value, name)
    if rate > MAX_RATE_HZ:
        raise ScenarioError(f'{name}: {value!r} Hz is more than {MAX_RATE_HZ:g} Hz')
    return rate


def check_message_count(rates_hz: Mapping[str, float], duration_s: float) -> None:
    """Refuse a bag of more than :data:`MAX_MESSAGES` messages (rates in Hz, over ``duration_s``).

    Raises
    ------
    ScenarioError
        Naming the count, the rates and the duration.
    """
    count = duration_s * sum(rates_hz.values())
    if count > MAX_MESSAGES:
        rates = ', '.join(f'{k} {v:g}' for k, v in rates_hz.items())
        raise ScenarioError(f'{count:.3g} messages ({rates} over {duration_s:.0f} s) are '
                            f'more than {MAX_MESSAGES:.0e} (about 0.5 kB of memory each while '
                            f'simulated); lower the rates (--imu-rate) or the duration '
                            f'(--duration-scale)')


def _finite(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ScenarioError(f'{name}: {value!r} must be a finite number')
    return float(value)


def _text(value: Any, name: str) -> str:
    if not isinstance(value, str) or not value:
        raise ScenarioError(f'{name}: {value!r} must be a non-empty string')
    return value


def merge_keys(base: Mapping[str, Any], over: Any, where: str) -> dict[str, Any]:
    """Return ``base`` updated by ``over``; a key not in ``base`` is a ScenarioError."""
    if not isinstance(over, Mapping):
        raise ScenarioError(f'{where.rstrip(".") or "scenario"}: expected a mapping')
    out = dict(base)
    for key, value in over.items():
        if key not in base:
            raise ScenarioError(f'{where}{key}: unknown scenario key (known: '
                                f'{", ".join(sorted(base))})')
        if isinstance(base[key], dict):
            out[key] = merge_keys(base[key], value, f'{where}{key}.')
        else:
            out[key] = value
    return out


def _overlay(tree: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    """Return ``tree`` with ``over`` laid on it (mappings merged, other values replaced)."""
    out = dict(tree)
    for key, value in over.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = _overlay(out[key], value)
        else:
            out[key] = value
    return out


def _leg(leg: Any, i: int) -> Leg:
    where = f'trajectory.legs[{i}]'
    if not isinstance(leg, dict) or 'heading_deg' not in leg or 'duration_s' not in leg \
            or not ('speed_kt' in leg or 'speed_mps' in leg):
        raise ScenarioError(f'{where}: needs heading_deg, duration_s and speed_kt or speed_mps')
    unknown = set(leg) - {'heading_deg', 'duration_s', 'speed_kt', 'speed_mps'}
    if unknown:
        raise ScenarioError(f'{where}.{sorted(unknown)[0]}: unknown leg key (known: '
                            f'duration_s, heading_deg, speed_kt, speed_mps)')
    if 'speed_mps' in leg:
        speed = positive(leg['speed_mps'], f'{where}.speed', zero=True)
    else:
        speed = positive(leg['speed_kt'], f'{where}.speed', zero=True) * KNOT
    return Leg(heading_deg=_finite(leg['heading_deg'], f'{where}.heading_deg'), speed_mps=speed,
               duration_s=positive(leg['duration_s'], f'{where}.duration_s'))


def _route(tree: Mapping[str, Any]) -> Route:
    legs = tree['legs']
    if not isinstance(legs, list) or not legs:
        raise ScenarioError('trajectory.legs: expected a non-empty list of legs')
    return Route(legs=tuple(_leg(leg, i) for i, leg in enumerate(legs)),
                 turn_rate_dps=positive(tree['turn_rate_dps'], 'trajectory.turn_rate_dps'),
                 accel_mps2=positive(tree['accel_mps2'], 'trajectory.accel_mps2'))


def _coefficients(tree: Mapping[str, Any]) -> SourceCoefficients:
    try:
        return SourceCoefficients.from_datasheet(**tree)
    except (ConfigError, TypeError, ValueError) as exc:
        raise ScenarioError(f'coefficients: {exc}') from None


def _outage(window: Any, j: int) -> tuple[float, float]:
    where = f'fixes.outages[{j}]'
    if not (isinstance(window, list) and len(window) == 2):
        raise ScenarioError(f'{where}: expected [start_s, end_s]')
    start, end = _finite(window[0], where), _finite(window[1], where)
    if not start < end:
        raise ScenarioError(f'{where}: expected [start_s, end_s] with start_s < end_s')
    return start, end


def _ins_truth(value: Any) -> str:
    if value not in INS_TRUTHS:
        raise ScenarioError(f'ins_truth: {value!r} is not one of {", ".join(INS_TRUTHS)}')
    return str(value)


def _fixes(value: Any) -> FixSpec | None:
    if value is None:
        return None
    tree = merge_keys(_FIX_DEFAULTS, value, 'fixes.')
    times = tree['times_s']
    if times is not None and not isinstance(times, list):
        raise ScenarioError('fixes.times_s: expected a list of times, s')
    outages = tree['outages']
    if not isinstance(outages, list):
        raise ScenarioError('fixes.outages: expected a list of [start_s, end_s]')
    if tree['mode'] not in FIX_MODES:
        raise ScenarioError(f"fixes.mode: {tree['mode']!r} is not one of {', '.join(FIX_MODES)}")
    return FixSpec(
        mode=str(tree['mode']),
        period_s=positive(tree['period_s'], 'fixes.period_s'),
        times_s=None if times is None else tuple(
            _finite(x, f'fixes.times_s[{k}]') for k, x in enumerate(times)),
        sigma_m=positive(tree['sigma_m'], 'fixes.sigma_m'),
        sigma_up_m=positive(tree['sigma_up_m'], 'fixes.sigma_up_m', zero=True),
        outages=tuple(_outage(w, j) for j, w in enumerate(outages)))


def _imu(tree: Mapping[str, Any]) -> ImuSpec:
    return ImuSpec(
        gyro_noise_rps=positive(tree['gyro_noise_rps'], 'imu.gyro_noise_rps', zero=True),
        accel_noise_mps2=positive(tree['accel_noise_mps2'], 'imu.accel_noise_mps2', zero=True),
        gyro_lsb_rps=positive(tree['gyro_lsb_rps'], 'imu.gyro_lsb_rps'),
        accel_lsb_mps2=positive(tree['accel_lsb_mps2'], 'imu.accel_lsb_mps2'),
        frame_id=_text(tree['frame_id'], 'imu.frame_id'))


def _seed(value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ScenarioError(f'seed: {value!r} must be a non-negative integer')
    return value


def _realisation(value: Any) -> str:
    if value not in REALISATIONS:
        raise ScenarioError(f'realisation: {value!r} is not per_segment, constant or nominal')
    realisation: str = value
    return realisation


def scenario_from_tree(tree: Mapping[str, Any]) -> Scenario:
    """Check a scenario mapping (the file's content) and return the Scenario.

    Raises
    ------
    ScenarioError
        Naming the first unknown or bad key.
    """
    sc = merge_keys(DEFAULTS, tree, '')
    start, temp = sc['start'], sc['temperature']
    return Scenario(
        name=_text(sc['name'], 'name'),
        seed=_seed(sc['seed']),
        start=Start(**{k: _finite(v, f'start.{k}') for k, v in start.items()}),
        rates=Rates(**{k: message_rate(v, f'rates.{k}') for k, v in sc['rates'].items()}),
        route=_route(sc['trajectory']),
        coefficients=_coefficients(sc['coefficients']),
        realisation=_realisation(sc['realisation']),
        model_step_s=positive(sc['model_step_s'], 'model_step_s'),
        imu=_imu(sc['imu']),
        temperature=TemperatureSpec(
            mean_c=_finite(temp['mean_c'], 'temperature.mean_c'),
            amplitude_c=_finite(temp['amplitude_c'], 'temperature.amplitude_c'),
            period_s=positive(temp['period_s'], 'temperature.period_s')),
        fixes=_fixes(sc['fixes']),
        ins_truth=_ins_truth(sc['ins_truth']),
        topics=Topics(**{k: _text(v, f'topics.{k}') for k, v in sc['topics'].items()}))


def read_scenario_tree(path: Path,
                       overrides: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Read a scenario file's mapping with ``overrides`` laid over it (not yet checked).

    Parameters
    ----------
    path : Path
        Scenario YAML.
    overrides : mapping, optional
        Keys laid over the file's before the checks (mappings merged key by
        key, other values, lists included, replaced), e.g.
        ``{'seed': 4, 'fixes': {'outages': []}}``.
    """
    tree: dict[str, Any] = read_yaml_mapping(path, what='the scenario', expected='a mapping',
                                             error=ScenarioError)
    return _overlay(tree, overrides or {})


def scenario_from_file_tree(tree: Mapping[str, Any], path: Path) -> Scenario:
    """Return :func:`scenario_from_tree`; a ScenarioError names the file too."""
    try:
        return scenario_from_tree(tree)
    except ScenarioError as exc:
        raise ScenarioError(f'{path}: {exc}') from None
