# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""IMU noise terms from a static recording, by the Allan deviation (``navprop-allan``).

The overlapping Allan deviation of each gyro and accelerometer axis
(``allantools.oadev``, octave-spaced cluster times from the sample period to
a third of the record) is fitted with the three IEEE Std 952 asymptotes
(:mod:`navprop_ros.core.sensors.allan_fit`): the -1/2 slope line read at tau = 1 s
(angle and velocity random walk), the flat floor over 0.664 (bias
instability, at the tau of the smallest deviation, which becomes the
Gauss-Markov correlation time) and the +1/2 slope line read at tau = 3 s
(rate random walk and its accelerometer twin), each with a 95 % confidence
interval from the independent clusters. The fit uses cluster times from
``10 / rate`` (an IMU's anti-alias filter shapes the shortest ones).

Outputs under ``--out`` (default ``out/allan``; nothing is written outside
it): ``allan.yaml`` (a ``navprop: ros__parameters:`` fragment in the node's
names and units, per IMU axis), ``allan.csv`` (tau, clusters, deviation per
axis, SI), ``allan.png`` and ``imu_kalibr.yaml`` (Kalibr, OpenVINS and VINS
noise fields, units in comments); the table goes to stdout.

Bias instability needs the curve well past its minimum: a record of at
least 20 times the tau of the minimum. With ``--fit all`` (the default) a
sensor whose record is shorter keeps its other terms: its bias instability
and correlation time are left out of ``allan.yaml``, which says why in a
comment, as the table does (:attr:`AllanResult.unfitted`).

Refused with exit status 2: a recording that is not static (the 1-s mean of
the gyro or accelerometer norm, or of one axis, leaves the record's median by
more than white noise and bias drift explain), one too short for any term (the
random walks need 100 s) and, with ``--fit instability``, one too short for the
bias instability of either sensor.
"""

import math
import textwrap
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from navprop_ros.core.sensors.allan_fit import fit_noise_terms, independent_clusters, NoiseTerms
from navprop_ros.core.sensors.imu_noise import FLICKER_FLOOR
from navprop_ros.core.sensors.parameters import declaration, si_factor
from navprop_ros.core.sensors.units import DPH, MICRO_G
from navprop_ros.errors import ToolError
from navprop_ros.bags.imu_read import ImuSeries
from navprop_ros.bags.output_dirs import save_figure, write_output

if TYPE_CHECKING:  # matplotlib is imported when a plot is drawn
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

__all__ = ['AllanResult', 'analyse', 'kalibr_fields', 'check_static', 'cut_interval',
           'datasheet', 'correlation_times', 'write_params', 'write_kalibr', 'write_csv', 'table',
           'plot', 'NotStaticError', 'TooShortError', 'GYRO_DRIFT_RPS', 'ACCEL_DRIFT_MPS2',
           'ROWS', 'NODE_KEYS', 'IDENTITY_TRIAD', 'AXES']

#: 1-s mean norm excursions a static IMU may show from bias drift and temperature
GYRO_DRIFT_RPS = 0.2 * math.pi / 180.0
ACCEL_DRIFT_MPS2 = 0.05
_WINDOW_S = 1.0
_NOISE_SIGMAS = 6.0
#: record length per tau of the minimum that a bias-instability fit needs
_LENGTH_PER_MIN = 20.0
#: record needed for the white-noise terms alone, s (100 clusters at tau = 1 s)
_WHITE_ONLY_S = 100.0
AXES = ('x', 'y', 'z')
_SENSORS = ('gyro', 'accel')


class NotStaticError(ToolError):
    """The recording moves: the Allan fit would read motion as noise."""


class TooShortError(ToolError):
    """The recording is too short for the fit asked for."""


@dataclass(frozen=True, kw_only=True)
class AllanResult:
    """The Allan analysis of one recording.

    Attributes
    ----------
    tau : ndarray, shape (K,)
        Cluster times, s.
    clusters : ndarray of int, shape (K,)
        Independent clusters at each tau.
    adev : dict
        ``'gyro'`` (rad/s) and ``'accel'`` (m/s^2), each shape (K, 3).
    terms : dict
        ``'gyro'`` and ``'accel'``: a :class:`NoiseTerms` per axis (SI).
    rate_hz, duration_s : float
        Sample rate and record length.
    samples : int
    topic : str
    unfitted : dict
        ``allan.yaml`` key -> why the record cannot give it (a sensor's bias
        instability and correlation time when the record is too short for
        them); empty when every term is fitted.
    """

    tau: NDArray[np.float64]
    clusters: NDArray[np.int64]
    adev: dict[str, NDArray[np.float64]]
    terms: dict[str, list[NoiseTerms]]
    rate_hz: float
    duration_s: float
    samples: int
    topic: str
    unfitted: dict[str, str] = field(default_factory=dict)


def check_static(imu: ImuSeries) -> None:
    """Raise NotStaticError naming where and by how much the norms or the axes move.

    Each 1-s window's mean gyro and accelerometer norm, and the mean of each
    axis (a vehicle driving straight keeps the norms), is compared with the
    record's median; white noise explains ``6 sigma / sqrt(n)`` (sigma: the
    median within-window spread) and bias drift :data:`GYRO_DRIFT_RPS` or
    :data:`ACCEL_DRIFT_MPS2`.
    """
    per = max(int(round(_WINDOW_S * imu.rate_hz)), 2)
    count = imu.t.size // per
    if count < 1:
        return
    for sensor, values, drift, unit in (('gyro', imu.omega, GYRO_DRIFT_RPS, 'rad/s'),
                                        ('accelerometer', imu.force, ACCEL_DRIFT_MPS2, 'm/s^2')):
        # the norm and each axis: a vehicle that drives straight keeps the norms, not the axes
        columns = np.column_stack([np.linalg.norm(values, axis=1), values])[:count * per]
        for label, column in zip(('norm', *(f'{a} axis' for a in AXES)), columns.T):
            _check_window_means(imu, f'{sensor} {label}', column.reshape(count, per), drift, unit)


def _check_window_means(imu: ImuSeries, name: str, series: NDArray[np.float64], drift: float,
                        unit: str) -> None:
    """Raise NotStaticError when a 1-s mean of ``series`` (windows by row) leaves the median."""
    per = series.shape[1]
    means = series.mean(axis=1)
    spread = float(np.median(series.std(axis=1)))
    median = float(np.median(means))
    allowed = _NOISE_SIGMAS * spread / math.sqrt(per) + drift
    worst = int(np.argmax(np.abs(means - median)))
    excess = float(abs(means[worst] - median))
    if excess > allowed:
        start = imu.t[worst * per] - imu.t[0]
        raise NotStaticError(
            f'{imu.topic}: not a static recording: the {name} moves by {excess:.4g} '
            f'{unit} at {start:.1f}-{start + per / imu.rate_hz:.1f} s after the first '
            f'sample (1-s mean {means[worst]:.6g} against the median {median:.6g}); noise '
            f'explains {allowed:.3g} {unit} (white noise {allowed - drift:.2g}, bias drift '
            f'{drift:.2g}); give a static interval with --start/--end')


def _taus(rate_hz: float, duration_s: float) -> NDArray[np.float64]:
    longest = duration_s / 3.0
    count = int(math.floor(math.log2(longest * rate_hz))) + 1
    taus: NDArray[np.float64] = np.power(2.0, np.arange(count, dtype=np.float64)) / rate_hz
    return taus


def _too_short(terms: list[NoiseTerms], duration_s: float) -> str | None:
    """Return why a sensor's bias instability cannot be fitted, or None if it can."""
    worst = max(t.tau_min_s for t in terms)
    need = _LENGTH_PER_MIN * worst
    if duration_s >= need:
        return None
    return (f'the recording is {duration_s:.0f} s long: the Allan deviation reaches its '
            f'minimum at tau = {worst:.3g} s, and bias instability needs the curve well past '
            f'it: record at least {need:.0f} s ({need / 3600.0:.2f} h, '
            f'{_LENGTH_PER_MIN:.0f} x that tau), more if the minimum lies further out')


def _unfitted(result_terms: dict[str, list[NoiseTerms]], duration_s: float,
              fit: str) -> dict[str, str]:
    """Return the keys the record cannot give and why; raise if ``fit`` needs them."""
    if duration_s < _WHITE_ONLY_S:
        raise TooShortError(f'the recording is {duration_s:.0f} s long; the random walks need '
                            f'at least {_WHITE_ONLY_S:.0f} s (100 clusters at tau = 1 s)')
    if fit == 'noise':
        return {}
    out = {}
    for sensor in _SENSORS:
        why = _too_short(result_terms[sensor], duration_s)
        if why is None:
            continue
        if fit == 'instability':
            raise TooShortError(f'too short for --fit instability ({sensor}): {why}')
        instability = 'gyro_bias_instability_dph' if sensor == 'gyro' else \
            'accel_bias_instability_ug'
        out[instability] = out[f'{sensor}_bias_correlation_time_s'] = why
    return out


def analyse(imu: ImuSeries, *, fit: str = 'all') -> AllanResult:
    """Compute and fit the Allan deviations of a static :class:`ImuSeries`.

    Raises
    ------
    NotStaticError, TooShortError
        ``NotStaticError`` also for an axis without noise (nothing to fit).
    """
    import allantools  # type: ignore[import-untyped]
    check_static(imu)
    rate = imu.rate_hz
    duration = imu.t.size / rate
    tau = _taus(rate, duration)
    clusters = independent_clusters(tau, duration)
    adev: dict[str, NDArray[np.float64]] = {}
    terms: dict[str, list[NoiseTerms]] = {}
    use = tau >= 10.0 / rate
    for sensor, values in zip(_SENSORS, (imu.omega, imu.force)):
        devs = np.empty((tau.size, 3))
        for axis in range(3):
            taus_out, dev, _, _ = allantools.oadev(values[:, axis], rate=rate,
                                                   data_type='freq', taus=tau)
            if taus_out.size != tau.size:
                raise ToolError(f'{imu.topic}: the Allan deviation is undefined at some tau '
                                f'(record of {imu.t.size} samples)')
            devs[:, axis] = dev
        _check_noise(imu.topic, sensor, devs[use])
        adev[sensor] = devs
        terms[sensor] = [fit_noise_terms(tau[use], devs[use, axis], clusters[use])
                         for axis in range(3)]
    unfitted = _unfitted(terms, duration, fit)
    return AllanResult(tau=tau, clusters=clusters, adev=adev, terms=terms, rate_hz=rate,
                       duration_s=duration, samples=int(imu.t.size), topic=imu.topic,
                       unfitted=unfitted)


def _check_noise(topic: str, sensor: str, devs: NDArray[np.float64]) -> None:
    """Refuse an axis whose Allan deviation is 0 at every fitted tau: there is nothing to fit."""
    for axis in range(3):
        if not np.any(devs[:, axis] > 0.0):
            raise NotStaticError(
                f'{topic}: the {sensor} {AXES[axis]} axis has no noise (its Allan deviation '
                f'is 0 at every tau): a simulated or constant signal, not a recording of a '
                f'sensor at rest; nothing to fit')


# -- units and outputs -----------------------------------------------------------------
#: (key, sensor, attribute, factor: SI per datasheet unit, unit label); the factor and
#: the unit are those of the ``sources.<key>`` declaration (navprop_ros.core.sensors.parameters)
ROWS = tuple((key, sensor, attr, si_factor(f'sources.{key}'), declaration(f'sources.{key}').unit)
             for key, sensor, attr in (
                 ('angle_random_walk_deg_per_sqrt_h', 'gyro', 'white'),
                 ('gyro_bias_instability_dph', 'gyro', 'instability'),
                 ('rate_random_walk_dph_per_sqrt_h', 'gyro', 'random_walk'),
                 ('velocity_random_walk_mps_per_sqrt_h', 'accel', 'white'),
                 ('accel_bias_instability_ug', 'accel', 'instability'),
                 ('accel_bias_random_walk_ug_per_sqrt_h', 'accel', 'random_walk')))
#: the node's parameter keys of the fitted terms (every row has one)
NODE_KEYS = tuple(row[0] for row in ROWS)
#: the triad ``allan.yaml`` writes: an ordinary orthogonal IMU, sensor axis i = IMU axis i
IDENTITY_TRIAD = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)


def datasheet(result: AllanResult) -> dict[str, list[tuple[float, float, float]]]:
    """Return ``key -> [(value, ci_low, ci_high)] per axis`` in datasheet units."""
    out = {}
    for key, sensor, attr, factor, _ in ROWS:
        out[key] = [(getattr(t, attr) / factor, getattr(t, attr + '_ci')[0] / factor,
                     getattr(t, attr + '_ci')[1] / factor) for t in result.terms[sensor]]
    return out


def correlation_times(result: AllanResult) -> dict[str, list[float]]:
    """Return the Gauss-Markov correlation times (tau of the minimum, in [1, 1e7] s)."""
    return {f'{prefix}_bias_correlation_time_s':
            [float(min(max(t.tau_min_s, 1.0), 1e7)) for t in result.terms[sensor]]
            for prefix, sensor in (('gyro', 'gyro'), ('accel', 'accel'))}


def _unfitted_notes(result: AllanResult) -> list[tuple[list[str], str]]:
    """Return the unfitted keys grouped by their reason, in their order."""
    notes: dict[str, list[str]] = {}
    for key, why in result.unfitted.items():
        notes.setdefault(why, []).append(key)
    return [(keys, why) for why, keys in notes.items()]


def _g(value: float) -> float:
    return float(f'{value:.4g}')


def write_params(path: Path, result: AllanResult, source: str) -> None:
    """Write ``allan.yaml``: the node's parameters fitted from the recording.

    Every fitted term, per IMU axis, and ``triad.matrix`` the identity (the
    node's default is the report's tilted simplex triad); a term the record
    cannot give is left out and named, with the reason, in a comment.
    """
    import yaml  # type: ignore[import-untyped]
    values = datasheet(result)
    sources = {key: [_g(v[0]) for v in values[key]] for key in NODE_KEYS}
    sources.update({k: [_g(x) for x in v] for k, v in correlation_times(result).items()})
    order = ('angle_random_walk_deg_per_sqrt_h', 'gyro_bias_instability_dph',
             'gyro_bias_correlation_time_s', 'rate_random_walk_dph_per_sqrt_h',
             'velocity_random_walk_mps_per_sqrt_h', 'accel_bias_instability_ug',
             'accel_bias_correlation_time_s', 'accel_bias_random_walk_ug_per_sqrt_h')
    kept = {k: sources[k] for k in order if k not in result.unfitted}
    tree = {'navprop': {'ros__parameters': {'sources': kept,
                                            'triad': {'matrix': list(IDENTITY_TRIAD)}}}}
    head = (f'# navprop-allan: noise terms of {source} ({result.topic}, {result.samples} '
            f'samples at {result.rate_hz:.6g} Hz, {result.duration_s:.0f} s static)\n'
            '# IEEE Std 952 read-offs per IMU axis x, y, z; they act with model: full.\n'
            '# triad.matrix is the identity: an ordinary orthogonal IMU, sensor axis i =\n'
            '# IMU axis i (without it the node takes the report\'s tilted simplex triad);\n'
            '# write your IMU\'s axes there if they are skewed.\n'
            '# 95 % intervals: navprop-allan stdout.\n')
    for keys, why in _unfitted_notes(result):
        note = (f'not fitted: {" and ".join("sources." + k for k in keys)}: {why}; '
                'give them from the datasheet')
        head += ''.join(f'# {line}\n' for line in textwrap.wrap(note, 86))
    write_output(path, head + yaml.safe_dump(tree, sort_keys=False, default_flow_style=None))


def kalibr_fields(result: AllanResult) -> dict[str, float]:
    """Return the Kalibr / OpenVINS / VINS noise fields, SI, the largest axis of each.

    ``gyroscope_noise_density`` (rad/s/sqrt(Hz)) is the ARW,
    ``accelerometer_noise_density`` (m/s^2/sqrt(Hz)) the VRW,
    ``gyroscope_random_walk`` (rad/s^2/sqrt(Hz)) the RRW and
    ``accelerometer_random_walk`` (m/s^3/sqrt(Hz)) its accelerometer twin.
    """
    gyro, accel = result.terms['gyro'], result.terms['accel']
    return {'gyroscope_noise_density': max(t.white for t in gyro),
            'gyroscope_random_walk': max(t.random_walk for t in gyro),
            'accelerometer_noise_density': max(t.white for t in accel),
            'accelerometer_random_walk': max(t.random_walk for t in accel),
            'update_rate': result.rate_hz}


def write_kalibr(path: Path, result: AllanResult) -> None:
    """Write ``imu_kalibr.yaml`` (Kalibr's IMU file; OpenVINS and VINS read the same keys)."""
    f = kalibr_fields(result)
    write_output(
        path,
        '# IMU noise for Kalibr, OpenVINS and VINS, from navprop-allan (continuous-time\n'
        '# densities, the largest of the three axes)\n'
        f'rostopic: {result.topic}\n'
        f"update_rate: {f['update_rate']:.6g}  # Hz\n"
        f"accelerometer_noise_density: {f['accelerometer_noise_density']:.6e}"
        '  # m/s^2/sqrt(Hz) (velocity random walk)\n'
        f"accelerometer_random_walk: {f['accelerometer_random_walk']:.6e}"
        '  # m/s^3/sqrt(Hz) (accelerometer bias random walk)\n'
        f"gyroscope_noise_density: {f['gyroscope_noise_density']:.6e}"
        '  # rad/s/sqrt(Hz) (angle random walk)\n'
        f"gyroscope_random_walk: {f['gyroscope_random_walk']:.6e}"
        '  # rad/s^2/sqrt(Hz) (rate random walk)\n')


def write_csv(path: Path, result: AllanResult) -> None:
    """Write ``allan.csv``: tau, independent clusters and each axis' deviation (SI)."""
    cols = [f'{s}_{a}_{"rps" if s == "gyro" else "mps2"}' for s in _SENSORS for a in AXES]
    lines = ['tau_s,clusters,' + ','.join(cols)]
    for k, tau in enumerate(result.tau):
        devs = [result.adev[s][k, a] for s in _SENSORS for a in range(3)]
        lines.append(f'{tau:.6g},{result.clusters[k]},' + ','.join(f'{d:.6e}' for d in devs))
    write_output(path, '\n'.join(lines) + '\n')


def table(result: AllanResult) -> str:
    """Return the stdout table: each term per axis with its 95 % interval."""
    values = datasheet(result)
    tcorr = correlation_times(result)
    lines = [f'{"term":<38} {"axis":<4} {"value":>10}  {"95 % interval":<23} unit']
    for key, sensor, _, _, unit in ROWS:
        if key in result.unfitted:
            lines.append(f'{key:<38} {"xyz":<4} {"-":>10}  not fitted (below)')
            continue
        for axis, (value, low, high) in enumerate(values[key]):
            extra = ''
            if 'instability' in key:
                tau_min = tcorr[f'{sensor}_bias_correlation_time_s'][axis]
                extra = f'  (minimum at tau = {tau_min:.4g} s)'
            lines.append(f'{key:<38} {AXES[axis]:<4} {value:>10.4g}  '
                         f'[{low:.4g}, {high:.4g}]'.ljust(62) + f' {unit}{extra}')
    for keys, why in _unfitted_notes(result):
        lines.append(f'not fitted: {" and ".join(keys)}: {why} (left out of allan.yaml)')
    return '\n'.join(lines)


#: the asymptotes' words per sensor: (white noise, bias instability, bias random walk)
_ASYMPTOTE_WORDS = {
    'gyro': ('angle random walk', 'bias instability', 'rate random walk'),
    'accel': ('velocity random walk', 'bias instability', 'bias random walk'),
}


def _legend_handles(sensor: str, colors: Sequence[str], unfitted: bool) -> list['Line2D']:
    """Return the legend in words: the axes by colour, each asymptote and its read-off."""
    from matplotlib.lines import Line2D
    white, instability, walk = _ASYMPTOTE_WORDS[sensor]
    handles = [Line2D([], [], color=c, lw=1.6, label=f'{AXES[k]} axis')
               for k, c in enumerate(colors)]
    handles.append(Line2D([], [], color='k', ls=':', lw=0.9, marker='o', ms=5,
                          label=f'{white}: slope -1/2, read at tau = 1 s'))
    handles.append(Line2D([], [], color='k', ls='--', lw=0.9, marker='s', ms=5,
                          label=f'{instability}: floor 0.664 B, at the minimum'
                                + (' (not fitted)' if unfitted else '')))
    handles.append(Line2D([], [], color='k', ls='-.', lw=0.9, marker='^', ms=5,
                          label=f'{walk}: slope +1/2, read at tau = 3 s'))
    return handles


def plot(path: Path, result: AllanResult, title: str) -> 'Figure':
    """Write ``allan.png`` and return its Figure: deviation per axis, asymptotes, read-offs.

    The legend names each asymptote and its read-off point in words; a bias
    instability the record cannot give (:attr:`AllanResult.unfitted`) is
    not drawn.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=(12, 6.0), dpi=100)
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2)
    colors = ('tab:blue', 'tab:orange', 'tab:green')
    tau = result.tau
    for ax, sensor, factor, unit in ((axes[0], 'gyro', DPH, 'deg/h'),
                                     (axes[1], 'accel', MICRO_G, 'ug')):
        unfitted = f'{sensor}_bias_correlation_time_s' in result.unfitted
        for axis, color in enumerate(colors):
            terms = result.terms[sensor][axis]
            ax.loglog(tau, result.adev[sensor][:, axis] / factor, color=color, lw=1.6)
            ax.loglog(tau, terms.white / np.sqrt(tau) / factor, ':', color=color, lw=0.9)
            if not unfitted:
                ax.loglog(tau, np.full_like(tau, FLICKER_FLOOR * terms.instability / factor),
                          '--', color=color, lw=0.9)
                ax.plot([terms.tau_min_s], [FLICKER_FLOOR * terms.instability / factor], 's',
                        color=color, ms=6)
            ax.loglog(tau, terms.random_walk * np.sqrt(tau / 3.0) / factor, '-.', color=color,
                      lw=0.9)
            ax.plot([1.0], [terms.white / factor], 'o', color=color, ms=6)
            ax.plot([3.0], [terms.random_walk / factor], '^', color=color, ms=6)
        top = float(np.nanmax(result.adev[sensor])) / factor
        low = float(np.nanmin(result.adev[sensor])) / factor
        ax.set_ylim(low / 3.0, top * 3.0)
        ax.set_xlabel('cluster time tau, s')
        ax.set_ylabel(f'Allan deviation, {unit}')
        ax.set_title('gyro' if sensor == 'gyro' else 'accelerometer', fontsize=10)
        ax.grid(True, which='both', alpha=0.3)
        # under the axes, off the curves
        ax.legend(handles=_legend_handles(sensor, colors, unfitted), fontsize=7, ncol=2,
                  loc='upper center', bbox_to_anchor=(0.5, -0.14), frameon=False)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    save_figure(fig, path)
    return fig


def cut_interval(imu: ImuSeries, start: float | None, end: float | None) -> ImuSeries:
    """Return the samples from ``start`` to ``end`` s after the first (``--start/--end``)."""
    rel = imu.t - imu.t[0]
    keep = np.ones(rel.size, dtype=bool)
    if start is not None:
        keep &= rel >= start
    if end is not None:
        keep &= rel <= end
    if keep.sum() < 2:
        raise ToolError(f'--start/--end keep {int(keep.sum())} samples of {rel.size} '
                        f'(the recording is {rel[-1]:.1f} s long)')
    gaps = np.diff(imu.t[keep])
    period = float(np.median(gaps))
    if np.any(gaps > 10.0 * period):
        k = int(np.argmax(gaps))
        raise ToolError(f'{imu.topic}: a gap of {gaps[k]:.3f} s at {rel[keep][k]:.1f} s breaks '
                        f'the sample sequence; cut around it with --start/--end')
    return ImuSeries(t=imu.t[keep], omega=imu.omega[keep], force=imu.force[keep],
                     quaternion=imu.quaternion[keep], has_quaternion=imu.has_quaternion[keep],
                     topic=imu.topic)
