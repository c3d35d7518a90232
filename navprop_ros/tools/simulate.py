"""``navprop-simulate``: write a realistic rosbag2 (MCAP) from a scenario file.

A scenario (YAML, safe loader; see ``config/scenarios/``) gives the start
point and time, a trajectory of level legs (heading, speed, duration) joined
by turns at a rate, the message rates, the error-source coefficients
(1-sigma, datasheet units as in the node's parameters), IMU noise, the
temperature, and optional GNSS fixes (a period or a list of times, noise, covariance,
outage windows).
The bag holds:

- ``/imu`` ``sensor_msgs/msg/Imu``: orientation (IMU = body FLU to ENU),
  angular rate (earth rate, transport rate and turn rate) and specific force
  (acceleration minus gravity, so +g on z when level) in the body frame, with
  the drawn accelerometer and gyro biases (sensor triad axes projected to the
  body), white noise and LSB quantisation;
- ``/heading`` ``std_msgs/msg/Float64`` (deg clockwise from north),
  ``/speed`` ``std_msgs/msg/Float64`` (m/s) and ``/temperature``
  ``sensor_msgs/msg/Temperature``;
- ``/fix`` ``sensor_msgs/msg/NavSatFix``: the reference, true position plus
  drawn noise with its diagonal covariance, none inside an outage;
- ``/ins/fix`` ``sensor_msgs/msg/NavSatFix``: the free-inertial navigation
  solution, true position plus the INS error.

The INS error comes from the report's model, not from a nonlinear strapdown
mechanisation (``navprop_ros.core.strapdown`` was a first, slow cut being
written alongside, with no settled API): a
:class:`~navprop_ros.core.report_propagator.ReportModel` is propagated along
the trajectory (heading and speed held as the messages give them, steps of
``model_step_s``: 0.1 s, the node's default grid) and its
sensitivities ``S(t)`` (east, north per unit coefficient) are multiplied by a
drawn coefficient vector ``c`` (each coefficient normal with the scenario's
value as 1-sigma, from ``seed``).

Design for a fair consistency statement: the INS is position-updated at
every fix, as the node's budget is: its error restarts from that fix's error
(the model's ``reset_position``), and with ``realisation: per_segment`` a new
independent ``c`` is drawn for each segment between fixes. The INS error at
the end of a segment, ``S c + e_prev``, minus the new fix's noise ``e``, then
has exactly the covariance the budget predicts plus the fix covariance, and
the epochs are independent draws (neighbours share one fix noise, small
against the drift), so containment at 95 % is a binomial fraction about
0.95. ``realisation: constant`` keeps one ``c`` for the whole bag: the case
:mod:`navprop_ros.tools.tune` recovers. ``realisation: nominal`` uses the
coefficients themselves (signed) as ``c``. Fixes and INS outputs are stamped
10 ms after the node's 1-s publish ticks, so the last budget before a fix is
the prediction for it.
"""

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from navprop_ros.core.calibration import simplex_triad
from navprop_ros.core.earth import G0, OMEGA_IE, radii_of_curvature
from navprop_ros.core.model import Kinematics
from navprop_ros.core.report_propagator import ReportModel
from navprop_ros.core.sources import SourceCoefficients
from navprop_ros.core.triad import mat_lb_from_heading
from navprop_ros.core.units import DEG, KNOT
from navprop_ros.params import read_yaml_mapping
from navprop_ros.tools.bagio import TYPESTORE
from navprop_ros.tools.errors import OutputPathError, ScenarioError, ToolError

__all__ = ['main', 'main_exit', 'load_scenario', 'simulate', 'Truth', 'SimResult']

_T = TYPESTORE.types
_DEFAULTS: dict[str, Any] = {
    'name': 'scenario',
    'seed': 0,
    'start': {'lat_deg': 37.4, 'lon_deg': -122.0, 'alt_m': 300.0, 'time_s': 1.7e9},
    'rates': {'imu_hz': 10.0, 'heading_hz': 2.0, 'speed_hz': 2.0, 'temperature_hz': 0.2,
              'ins_hz': 1.0},
    'trajectory': {'legs': [], 'turn_rate_dps': 3.0},
    'coefficients': {'misalignment_arcsec': [30.0, 30.0, 30.0],
                     'accel_bias_ug': [50.0, 50.0, 50.0],
                     'accel_scale_factor_ppm': [60.0, 60.0, 60.0],
                     'gyro_bias_dph': [0.01, 0.01, 0.01]},
    'realisation': 'per_segment',
    'model_step_s': 0.1,
    'imu': {'gyro_noise_rps': 2e-5, 'accel_noise_mps2': 2e-3, 'gyro_lsb_rps': 2.0 ** -20,
            'accel_lsb_mps2': 2.0 ** -12, 'frame_id': 'imu_link'},
    'temperature': {'mean_c': 20.0, 'amplitude_c': 2.0, 'period_s': 3600.0},
    'fixes': None,
    'topics': {'imu': '/imu', 'heading': '/heading', 'speed': '/speed',
               'temperature': '/temperature', 'fix': '/fix', 'ins': '/ins/fix'},
}
_FIX_DEFAULTS = {'period_s': 60.0, 'times_s': None, 'sigma_m': 1.0, 'sigma_up_m': 2.0,
                 'outages': []}
_TICK_OFFSET_S = 0.01


def _merge(base: dict, over: dict, where: str) -> dict:
    out = dict(base)
    for key, value in over.items():
        if key not in base:
            raise ScenarioError(f'{where}{key}: unknown scenario key (known: '
                                f'{", ".join(sorted(base))})')
        if isinstance(base[key], dict) and key != 'fixes':
            if not isinstance(value, dict):
                raise ScenarioError(f'{where}{key}: expected a mapping')
            out[key] = _merge(base[key], value, f'{where}{key}.')
        else:
            out[key] = value
    return out


def _positive(value: Any, name: str, *, zero: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or value < 0 or (value == 0 and not zero):
        raise ScenarioError(f'{name}: {value!r} must be a {"non-negative" if zero else "positive"}'
                            f' number')
    return float(value)


def load_scenario(path: Path) -> dict[str, Any]:
    """Read and check a scenario file; ScenarioError names the key."""
    tree = read_yaml_mapping(path, what='the scenario', expected='a mapping',
                             error=ScenarioError)
    if 'static' in tree:
        from navprop_ros.tools.simulate_static import load_static
        return load_static(tree, path)
    try:
        sc = _merge(_DEFAULTS, tree, '')
        for key, value in sc['rates'].items():
            _positive(value, f'rates.{key}')
        legs = sc['trajectory']['legs']
        if not isinstance(legs, list) or not legs:
            raise ScenarioError('trajectory.legs: expected a non-empty list of legs')
        for i, leg in enumerate(legs):
            if not isinstance(leg, dict) or 'heading_deg' not in leg or 'duration_s' not in leg \
                    or not ('speed_kt' in leg or 'speed_mps' in leg):
                raise ScenarioError(f'trajectory.legs[{i}]: needs heading_deg, duration_s and '
                                    f'speed_kt or speed_mps')
            _positive(leg['duration_s'], f'trajectory.legs[{i}].duration_s')
            _positive(leg.get('speed_mps', leg.get('speed_kt')), f'trajectory.legs[{i}].speed',
                      zero=True)
        _positive(sc['trajectory']['turn_rate_dps'], 'trajectory.turn_rate_dps')
        SourceCoefficients.from_datasheet(**sc['coefficients'])
        _positive(sc['model_step_s'], 'model_step_s')
        if sc['realisation'] not in ('per_segment', 'constant', 'nominal'):
            raise ScenarioError(f"realisation: {sc['realisation']!r} is not per_segment, "
                                f"constant or nominal")
        if sc['fixes'] is not None:
            sc['fixes'] = _merge(_FIX_DEFAULTS, sc['fixes'], 'fixes.')
            _positive(sc['fixes']['period_s'], 'fixes.period_s')
            _positive(sc['fixes']['sigma_m'], 'fixes.sigma_m')
            for j, window in enumerate(sc['fixes']['outages']):
                if not (isinstance(window, list) and len(window) == 2 and window[0] < window[1]):
                    raise ScenarioError(f'fixes.outages[{j}]: expected [start_s, end_s]')
    except ScenarioError as exc:
        raise ScenarioError(f'{path}: {exc}') from None
    except Exception as exc:  # noqa: BLE001 - type errors in user values
        raise ScenarioError(f'{path}: {exc}') from None
    return sc


@dataclass
class Truth:
    """The true trajectory on the model grid (0.1 s).

    Attributes
    ----------
    t : ndarray
        Time since start, s.
    heading : ndarray
        Heading, rad clockwise from north.
    speed : ndarray
        Ground speed, m/s.
    lat, lon : ndarray
        Position, rad.
    """

    t: np.ndarray
    heading: np.ndarray
    speed: np.ndarray
    lat: np.ndarray
    lon: np.ndarray


def trajectory(sc: dict[str, Any], step_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return ``(t, heading_rad, speed_mps)`` sampled every ``step_s``."""
    rate = sc['trajectory']['turn_rate_dps'] * DEG
    pieces = []  # (duration, h0, dh/dt, v0, dv/dt)
    heading = None
    speed = None
    for leg in sc['trajectory']['legs']:
        h = float(leg['heading_deg']) * DEG
        v = float(leg['speed_mps']) if 'speed_mps' in leg else float(leg['speed_kt']) * KNOT
        if heading is not None:
            turn = (h - heading + math.pi) % (2 * math.pi) - math.pi
            if abs(turn) > 1e-12:
                duration = abs(turn) / rate
                pieces.append((duration, heading, math.copysign(rate, turn), speed,
                               (v - speed) / duration))
        else:
            speed = v
        pieces.append((float(leg['duration_s']), h, 0.0, v, 0.0))
        heading, speed = h, v
    total = sum(p[0] for p in pieces)
    t = np.arange(0.0, total + 1e-9, step_s)
    hdg = np.zeros_like(t)
    spd = np.zeros_like(t)
    start = 0.0
    for duration, h0, hr, v0, vr in pieces:
        sel = (t >= start - 1e-12) & (t <= start + duration + 1e-12)
        tau = t[sel] - start
        hdg[sel] = (h0 + hr * tau) % (2 * math.pi)
        spd[sel] = v0 + vr * tau
        start += duration
    return t, hdg, spd


def _positions(sc, t, hdg, spd) -> tuple[np.ndarray, np.ndarray]:
    lat0 = sc['start']['lat_deg'] * DEG
    lon0 = sc['start']['lon_deg'] * DEG
    alt = sc['start']['alt_m']
    dt = np.diff(t, prepend=t[0])
    ve = spd * np.sin(hdg)
    vn = spd * np.cos(hdg)
    lat = np.empty_like(t)
    lon = np.empty_like(t)
    la, lo = lat0, lon0
    for k in range(t.size):
        if k:
            r_n, r_e = radii_of_curvature(la)
            la += vn[k - 1] * dt[k] / (r_n + alt)
            lo += ve[k - 1] * dt[k] / ((r_e + alt) * math.cos(la))
        lat[k], lon[k] = la, lo
    return lat, lon


@dataclass
class SimResult:
    """What the simulation drew (for tests and tuning).

    Attributes
    ----------
    segments : list of ndarray
        The coefficient vector (12,) of each segment, SI.
    fix_times : list of float
        Stamps of the published fixes, s.
    messages : dict
        Messages per topic.
    """

    segments: list
    fix_times: list
    messages: dict


def _float64_blob(values: np.ndarray) -> np.ndarray:
    blob = np.zeros((values.size, 12), dtype=np.uint8)
    blob[:, 1] = 1
    blob[:, 4:12] = np.ascontiguousarray(values, dtype='<f8').view(np.uint8).reshape(-1, 8)
    return blob


def _imu_blob(stamps_ns: np.ndarray, quat: np.ndarray, omega: np.ndarray,
              force: np.ndarray, frame_id: str) -> np.ndarray:
    """Return serialised CDR Imu messages, one row each (fixed layout)."""
    template = _T['sensor_msgs/msg/Imu'](
        header=_T['std_msgs/msg/Header'](stamp=_T['builtin_interfaces/msg/Time'](sec=0, nanosec=0),
                                         frame_id=frame_id),
        orientation=_T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0),
        orientation_covariance=np.diag([1e-6, 1e-6, 1e-5]).reshape(-1),
        angular_velocity=_T['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=0.0),
        angular_velocity_covariance=np.diag([4e-10] * 3).reshape(-1),
        linear_acceleration=_T['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=0.0),
        linear_acceleration_covariance=np.diag([4e-6] * 3).reshape(-1))
    raw = bytes(TYPESTORE.serialize_cdr(template, 'sensor_msgs/msg/Imu'))
    size = len(raw)
    # the quaternion follows the header, aligned to 8 (payload offsets are from byte 4)
    q_off = 4 + ((8 + 4 + len(frame_id) + 1 + 7) // 8) * 8
    offsets = {'q': q_off, 'w': q_off + 32 + 72, 'a': q_off + 32 + 72 + 24 + 72}
    blob = np.tile(np.frombuffer(raw, dtype=np.uint8), (stamps_ns.size, 1))
    sec = (stamps_ns // 1_000_000_000).astype('<i4')
    nsec = (stamps_ns % 1_000_000_000).astype('<u4')
    blob[:, 4:8] = sec.view(np.uint8).reshape(-1, 4)
    blob[:, 8:12] = nsec.view(np.uint8).reshape(-1, 4)
    for key, arr in (('q', quat), ('w', omega), ('a', force)):
        width = arr.shape[1] * 8
        blob[:, offsets[key]:offsets[key] + width] = \
            np.ascontiguousarray(arr, dtype='<f8').view(np.uint8).reshape(-1, width)
    assert blob.shape[1] == size
    return blob


def _navsatfix(stamp_ns: int, lat_deg: float, lon_deg: float, alt: float, cov, frame: str):
    return _T['sensor_msgs/msg/NavSatFix'](
        header=_T['std_msgs/msg/Header'](
            stamp=_T['builtin_interfaces/msg/Time'](sec=stamp_ns // 1_000_000_000,
                                                    nanosec=stamp_ns % 1_000_000_000),
            frame_id=frame),
        status=_T['sensor_msgs/msg/NavSatStatus'](status=0, service=1),
        latitude=lat_deg, longitude=lon_deg, altitude=alt,
        position_covariance=np.asarray(cov, dtype=np.float64).reshape(-1),
        position_covariance_type=2 if np.any(cov) else 0)


def simulate(sc: dict[str, Any], out: Path) -> SimResult:
    """Write the scenario's bag to ``out`` (a new rosbag2 directory)."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.writer import CompressionFormat, CompressionMode
    out = Path(out)
    if out.exists():
        raise OutputPathError(f'{out}: exists already; not overwriting')
    rng = np.random.default_rng(int(sc['seed']))
    rates = sc['rates']
    start_ns = int(round(float(sc['start']['time_s']) * 1e9))
    step = float(sc['model_step_s'])
    t, hdg, spd = trajectory(sc, step)
    lat, lon = _positions(sc, t, hdg, spd)
    alt = float(sc['start']['alt_m'])
    sigma = SourceCoefficients.from_datasheet(**sc['coefficients']).as_vector()
    mat_bs = simplex_triad()

    def draw() -> np.ndarray:
        if sc['realisation'] == 'nominal':
            return sigma.copy()
        return rng.standard_normal(12) * np.abs(sigma)

    # -- message times (ns from start) --------------------------------------------------
    def times(rate: float) -> np.ndarray:
        n = int(math.floor(t[-1] * rate + 1e-9)) + 1
        return (np.arange(n) * round(1e9 / rate)).astype(np.int64)

    t_head = times(rates['heading_hz'])
    t_speed = times(rates['speed_hz'])
    ins_ns = times(rates['ins_hz']) + int(_TICK_OFFSET_S * 1e9)
    ins_ns = ins_ns[ins_ns <= int(t[-1] * 1e9)]
    fixes = sc['fixes']
    fix_ns: list[int] = []
    if fixes is not None:
        period = fixes['period_s']
        wanted = [float(x) for x in fixes['times_s']] if fixes['times_s'] else \
            [k * period for k in range(1, int((t[-1] - _TICK_OFFSET_S) // period) + 1)]
        for tk in wanted:
            tk = round(tk)  # on the node's 1-s publish ticks
            if 0 < tk <= t[-1] - _TICK_OFFSET_S and \
                    not any(a <= tk <= b for a, b in fixes['outages']):
                fix_ns.append(int(round(tk * 1e9)) + int(_TICK_OFFSET_S * 1e9))
    fix_set = set(fix_ns)

    # -- INS error along the trajectory, as the engine sees heading and speed -------------
    grid_ns = np.round(t * 1e9).astype(np.int64)

    def held(sample_ns: np.ndarray, values: np.ndarray) -> np.ndarray:
        idx = np.searchsorted(sample_ns, grid_ns, side='right') - 1
        return values[np.clip(idx, 0, None)]

    h_msg = np.interp(t_head * 1e-9, t, np.unwrap(hdg)) % (2 * math.pi)
    v_msg = np.interp(t_speed * 1e-9, t, spd)
    h_held = held(t_head, h_msg)
    v_held = held(t_speed, v_msg)
    kin0 = Kinematics(heading_rad=float(h_held[0]), speed_mps=float(v_held[0]),
                      mat_lb=mat_lb_from_heading(float(h_held[0])))
    model = ReportModel(SourceCoefficients.from_vector(np.abs(sigma) + 1e-30), mat_bs, kin0)
    coeff = draw()
    segments = [coeff.copy()]
    e_prev = np.zeros(2)
    fix_sigma = fixes['sigma_m'] if fixes else 0.0
    fix_up = fixes['sigma_up_m'] if fixes else 0.0
    ins_set = set(int(x) for x in ins_ns)
    events = sorted(ins_set | fix_set)
    ins_err: dict[int, np.ndarray] = {}
    fix_err: dict[int, np.ndarray] = {}
    j = 0
    for ev in events:
        # propagate to the last grid point at or before the event
        while j + 1 < t.size and grid_ns[j + 1] <= ev:
            kin = Kinematics(heading_rad=float(h_held[j]), speed_mps=float(v_held[j]),
                             mat_lb=mat_lb_from_heading(float(h_held[j])))
            model.propagate(step, kin)
            j += 1
        err = model.position_sensitivity() @ coeff + e_prev
        if ev in ins_set:
            ins_err[ev] = err
        if ev in fix_set:
            noise = rng.standard_normal(2) * fix_sigma
            fix_err[ev] = noise
            model.reset_position(np.diag([fix_sigma ** 2, fix_sigma ** 2, fix_up ** 2]))
            e_prev = noise
            if sc['realisation'] == 'per_segment':
                coeff = draw()
                segments.append(coeff.copy())

    # -- IMU ------------------------------------------------------------------------------
    t_imu = times(rates['imu_hz'])
    ti = t_imu * 1e-9
    h_imu = np.interp(ti, t, np.unwrap(hdg))
    v_imu = np.interp(ti, t, spd)
    lat_imu = np.interp(ti, t, lat)
    yaw = math.pi / 2 - h_imu
    yaw_rate = -np.gradient(np.unwrap(hdg), t)
    yaw_rate_i = np.interp(ti, t, yaw_rate)
    accel_i = np.interp(ti, t, np.gradient(spd, t))
    quat = np.stack([np.zeros_like(yaw), np.zeros_like(yaw), np.sin(yaw / 2), np.cos(yaw / 2)], 1)
    # angular rate in ENU: earth rate + transport rate + turn
    r_n, r_e = radii_of_curvature(sc['start']['lat_deg'] * DEG)
    ve, vn = v_imu * np.sin(h_imu), v_imu * np.cos(h_imu)
    w_enu = np.stack([-vn / (r_n + alt), OMEGA_IE * np.cos(lat_imu) + ve / (r_e + alt),
                      OMEGA_IE * np.sin(lat_imu) + ve * np.tan(lat_imu) / (r_e + alt)
                      + yaw_rate_i], 1)
    c, s = np.cos(yaw), np.sin(yaw)
    # ENU to body (FLU) for a level vehicle: rotate by -yaw about up
    w_body = np.stack([c * w_enu[:, 0] + s * w_enu[:, 1], -s * w_enu[:, 0] + c * w_enu[:, 1],
                       w_enu[:, 2]], 1)
    f_body = np.stack([accel_i, v_imu * yaw_rate_i, np.full_like(ti, G0)], 1)
    imu = sc['imu']
    first = segments[0]
    w_body += (mat_bs @ first[9:12])[None, :] + rng.standard_normal(w_body.shape) \
        * imu['gyro_noise_rps']
    f_body += (mat_bs @ first[3:6])[None, :] + rng.standard_normal(f_body.shape) \
        * imu['accel_noise_mps2']
    w_body = np.round(w_body / imu['gyro_lsb_rps']) * imu['gyro_lsb_rps']
    f_body = np.round(f_body / imu['accel_lsb_mps2']) * imu['accel_lsb_mps2']
    quat = np.round(quat * 2.0 ** 30) / 2.0 ** 30
    imu_blob = _imu_blob(start_ns + t_imu, quat, w_body, f_body, imu['frame_id'])

    # -- write ----------------------------------------------------------------------------
    topics = sc['topics']
    writer = Writer(out, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    writer.open()
    conn = {
        'imu': writer.add_connection(topics['imu'], 'sensor_msgs/msg/Imu', typestore=TYPESTORE),
        'heading': writer.add_connection(topics['heading'], 'std_msgs/msg/Float64',
                                         typestore=TYPESTORE),
        'speed': writer.add_connection(topics['speed'], 'std_msgs/msg/Float64',
                                       typestore=TYPESTORE),
        'temperature': writer.add_connection(topics['temperature'],
                                             'sensor_msgs/msg/Temperature', typestore=TYPESTORE),
    }
    if fixes is not None:
        conn['fix'] = writer.add_connection(topics['fix'], 'sensor_msgs/msg/NavSatFix',
                                            typestore=TYPESTORE)
        conn['ins'] = writer.add_connection(topics['ins'], 'sensor_msgs/msg/NavSatFix',
                                            typestore=TYPESTORE)
    stream: list[tuple[int, int, str, Any]] = []  # (time, order, role, payload)
    for k, ns in enumerate(t_imu):
        stream.append((int(ns), 0, 'imu', k))
    for k, ns in enumerate(t_head):
        stream.append((int(ns), 1, 'heading', k))
    for k, ns in enumerate(t_speed):
        stream.append((int(ns), 2, 'speed', k))
    for k, ns in enumerate(times(rates['temperature_hz'])):
        stream.append((int(ns), 3, 'temperature', k))
    if fixes is not None:
        for ns in ins_ns:
            stream.append((int(ns), 4, 'ins', int(ns)))
        for ns in fix_ns:
            stream.append((int(ns), 5, 'fix', int(ns)))
    stream.sort()
    heading_blob = _float64_blob(np.round(h_msg / DEG * 1e6) / 1e6)
    speed_blob = _float64_blob(np.round((v_msg + rng.standard_normal(v_msg.size) * 0.01) * 1e3)
                               / 1e3)
    temp = sc['temperature']
    counts: dict[str, int] = {}
    grid_lat = lat / DEG
    grid_lon = lon / DEG
    try:
        for ns, _, role, payload in stream:
            stamp = start_ns + ns
            counts[role] = counts.get(role, 0) + 1
            if role == 'imu':
                data = imu_blob[payload].tobytes()
            elif role == 'heading':
                data = heading_blob[payload].tobytes()
            elif role == 'speed':
                data = speed_blob[payload].tobytes()
            elif role == 'temperature':
                tc = temp['mean_c'] + temp['amplitude_c'] * math.sin(
                    2 * math.pi * ns * 1e-9 / temp['period_s'])
                msg = _T['sensor_msgs/msg/Temperature'](
                    header=_T['std_msgs/msg/Header'](
                        stamp=_T['builtin_interfaces/msg/Time'](sec=stamp // 1_000_000_000,
                                                                nanosec=stamp % 1_000_000_000),
                        frame_id=imu['frame_id']),
                    temperature=round(tc, 3), variance=0.01)
                data = TYPESTORE.serialize_cdr(msg, 'sensor_msgs/msg/Temperature')
            else:
                tt = ns * 1e-9
                la = float(np.interp(tt, t, grid_lat))
                lo = float(np.interp(tt, t, grid_lon))
                r_n, r_e = radii_of_curvature(la * DEG)
                err = ins_err[payload] if role == 'ins' else fix_err[payload]
                la += err[1] / (r_n + alt) / DEG
                lo += err[0] / ((r_e + alt) * math.cos(la * DEG)) / DEG
                if role == 'ins':
                    msg = _navsatfix(stamp, la, lo, alt, np.zeros(9), 'ins')
                else:
                    up = alt + float(rng.standard_normal()) * fix_up
                    msg = _navsatfix(stamp, la, lo, up,
                                     np.diag([fix_sigma ** 2, fix_sigma ** 2, fix_up ** 2]),
                                     'gnss')
                data = TYPESTORE.serialize_cdr(msg, 'sensor_msgs/msg/NavSatFix')
            writer.write(conn[role], stamp, data)
    finally:
        writer.close()
    return SimResult(segments=segments, fix_times=[(start_ns + ns) * 1e-9 for ns in fix_ns],
                     messages=counts)


def _overrides(sc: dict[str, Any], imu_rate: float | None,
               duration_scale: float | None) -> dict[str, Any]:
    if imu_rate:
        sc['rates']['imu_hz'] = _positive(imu_rate, '--imu-rate')
    if duration_scale:
        scale = _positive(duration_scale, '--duration-scale')
        for leg in sc['trajectory']['legs']:
            leg['duration_s'] = float(leg['duration_s']) * scale
    return sc


def main(argv: list[str] | None = None) -> int:
    """Run the simulator; return the exit status."""
    parser = argparse.ArgumentParser(prog='navprop-simulate',
                                     description=__doc__.split('\n\n')[0])
    parser.add_argument('scenario', type=Path, help='scenario YAML')
    parser.add_argument('--out', type=Path, required=True, help='rosbag2 directory to create')
    parser.add_argument('--imu-rate', type=float, help='override rates.imu_hz')
    parser.add_argument('--duration-scale', type=float, help='scale every leg duration')
    args = parser.parse_args(argv)
    try:
        if '..' in args.out.parts:
            raise OutputPathError(f'--out {args.out}: a path with .. is refused')
        sc = load_scenario(args.scenario)
        if sc.get('kind') == 'static':
            from navprop_ros.tools.simulate_static import static_overrides, simulate_static
            result = simulate_static(static_overrides(sc, args.imu_rate, args.duration_scale),
                                     args.out)
        else:
            result = simulate(_overrides(sc, args.imu_rate, args.duration_scale), args.out)
    except ToolError as exc:
        print(f'navprop-simulate: error: {exc}', file=sys.stderr)
        return exc.exit_status
    total = sum(result.messages.values())
    print(f'{args.out}: {total} messages ('
          + ', '.join(f'{k} {v}' for k, v in sorted(result.messages.items()))
          + f'), {len(result.fix_times)} fixes, {len(result.segments)} error realisations')
    return 0


def main_exit() -> None:
    """Console-script entry point."""
    sys.exit(main())


if __name__ == '__main__':
    main_exit()
