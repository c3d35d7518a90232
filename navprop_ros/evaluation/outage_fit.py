# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``navprop-tune BAG --outages S``: fit the budget to GNSS-outage drifts, cross-validated.

The outages of :mod:`navprop_ros.evaluation.outages` (every ``--every`` s, each
``S`` s long) are split into two halves by alternating time blocks of ``S``
s: outages inside even blocks are fitted, those inside odd blocks are held
out, and one that runs across two blocks is dropped, so no held-out outage
shares a sample with a fitted one.

On the fitted half the budget engine runs with the parameter file's
coefficients (the prior) and each term's horizontal covariance ``U_k(t)`` is
read at every second (at the first IMU sample at or after it). Every
coefficient enters its term quadratically, so scaling a source group ``g``
by ``sqrt(theta_g)`` gives ``P(t) = sum_g theta_g U_g(t) + R(t)``, with ``R``
the reference covariance. The scales maximise the Gaussian likelihood of the
navigator's actual errors (``scipy.optimize.minimize``, L-BFGS-B on
``log10 theta`` within [-4, 4]), each outage weighted as one sample (its
seconds share one drift). Groups whose prior coefficient is zero, the
position update and the baro terms are not scaled.

The tuned parameter file then runs through the engine on the held-out half,
and the containment at ``alert.probability`` and the mean NEES there are
the figures reported: the fit never sees the outages it is judged on.
"""

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml  # type: ignore[import-untyped]
from numpy.typing import NDArray

from navprop_ros.core.sensors.sources import group_of
from navprop_ros.pipeline.params import mounting_matrix
from navprop_ros.bags.imu_read import ImuSeries
from navprop_ros.bags.output_dirs import write_output
from navprop_ros.evaluation.outages import (fixed_time_text, fixed_times, mechanise,
                                            NoWindowError, OutageRun, outage_starts, predict,
                                            Reference, run_outages, start_outage_engine,
                                            summarise, TransitionPool)
from navprop_ros.evaluation.tune import MAX_MISALIGNMENT_ARCSEC, PLAUSIBLE_FACTOR

__all__ = ['split_starts', 'term_covariances', 'fit_scales', 'tuned_params', 'run_tune',
           'report', 'write_tuned_params', 'nothing_tuned', 'fit_group', 'GROUP_PARAMS',
           'OutageTune', 'implausible_outage_fit', 'check_outage_fit']

#: fit group -> (parameter key, axes it scales: None for all)
GROUP_PARAMS: dict[str, tuple[str, tuple[int, ...] | None]] = {
    'misalignment_level': ('sources.misalignment_arcsec', (0, 1)),
    'misalignment_azimuth': ('sources.misalignment_arcsec', (2,)),
    'accel_bias': ('sources.accel_bias_ug', None),
    'accel_scale_factor': ('sources.accel_scale_factor_ppm', None),
    'gyro_bias': ('sources.gyro_bias_dph', None),
    'gyro_scale_factor': ('sources.gyro_scale_factor_ppm', None),
    'accel_bias_temperature': ('sources.accel_bias_temp_coeff_ug_per_degc', None),
    'gyro_bias_temperature': ('sources.gyro_bias_temp_coeff_dph_per_degc', None),
    'angle_random_walk': ('sources.angle_random_walk_deg_per_sqrt_h', None),
    'velocity_random_walk': ('sources.velocity_random_walk_mps_per_sqrt_h', None),
    'gyro_bias_instability': ('sources.gyro_bias_instability_dph', None),
    'accel_bias_instability': ('sources.accel_bias_instability_ug', None),
    'rate_random_walk': ('sources.rate_random_walk_dph_per_sqrt_h', None),
    'initial_velocity': ('sources.initial_velocity_mps', None),
}
_LOG_BOUND = 4.0


def fit_group(term: str) -> str | None:
    """Return the fit group of a budget term (None: not scaled)."""
    if term in ('misalignment_x', 'misalignment_y'):
        return 'misalignment_level'
    if term == 'misalignment_z':
        return 'misalignment_azimuth'
    group = group_of(term)
    return group if group in GROUP_PARAMS else None


def split_starts(starts: NDArray[np.float64], outage_s: float) -> NDArray[np.int64]:
    """Return 1 (fitted), 0 (held out) or -1 (dropped) for each outage start.

    Time is cut into blocks of ``outage_s`` from the first start; outages in
    even blocks are fitted, in odd blocks held out. An outage that runs into
    the next block would share samples with the other half and is dropped.
    """
    rel = (starts - starts[0]) / outage_s
    block = np.floor(rel + 1e-9).astype(int)
    last = np.floor(rel + 1.0 - 1e-9).astype(int)
    out = np.where(block % 2 == 0, 1, 0)
    return np.where(last == block, out, -1)


def term_covariances(params: dict[str, Any], imu: ImuSeries, ref: Reference, start: float,
                     outage_s: float, *, pool: TransitionPool | None = None
                     ) -> tuple[tuple[str, ...], NDArray[np.float64]]:
    """Return the term names and each term's (2, 2) covariance per second, (S, K, 2, 2).

    The engine is driven as :func:`navprop_ros.evaluation.outages.predict` drives
    it; the terms are read after the first sample at or after each second.
    """
    engine, i0 = start_outage_engine(params, imu, ref, start, pool=pool)
    t0 = float(imu.t[i0])
    per = int(round(imu.rate_hz))
    seconds = int(round(outage_s))
    out = []
    a = i0 + 1
    for j in range(1, seconds + 1):
        b = int(np.searchsorted(imu.t, t0 + j)) + 1
        for lo in range(a, b, max(per // 5, 1)):
            hi = min(lo + max(per // 5, 1), b)
            engine.on_imu_batch(imu.t[lo:hi], omega=imu.omega[lo:hi], force=imu.force[lo:hi])
            th = float(imu.t[hi - 1])
            engine.on_heading(th, ref.heading_at(th))
            engine.on_speed(th, float(np.hypot(*ref.velocity(th)[:2])))
        assert engine.model is not None  # aligned at the outage start
        out.append(engine.model.term_covariances())
        a = b
    assert engine.model is not None
    return tuple(engine.model.term_names), np.stack(out)


def _group_matrix(names: tuple[str, ...]) -> tuple[list[str], NDArray[np.float64]]:
    groups = sorted({g for g in map(fit_group, names) if g is not None})
    member = np.zeros((len(groups), len(names)))
    for k, name in enumerate(names):
        g = fit_group(name)
        if g is not None:
            member[groups.index(g), k] = 1.0
    return groups, member


def _nll(log_theta: NDArray[np.float64], unit: NDArray[np.float64], fixed: NDArray[np.float64],
         errors: NDArray[np.float64]) -> float:
    cov = np.einsum('g,rsgij->rsij', 10.0 ** log_theta, unit) + fixed
    det = cov[..., 0, 0] * cov[..., 1, 1] - cov[..., 0, 1] * cov[..., 1, 0]
    inv = np.linalg.inv(cov)
    maha = np.einsum('rsi,rsij,rsj->rs', errors, inv, errors)
    return float(np.mean(np.log(det) + maha))


def fit_scales(names: tuple[str, ...], terms: NDArray[np.float64], cov_ref: NDArray[np.float64],
               errors: NDArray[np.float64]) -> dict[str, float]:
    """Return the variance scale of each fit group (module docstring).

    Parameters
    ----------
    names : tuple of str
        Term names, K.
    terms : ndarray, shape (R, S, K, 2, 2)
        Term covariances of the fitted outages, m^2.
    cov_ref : ndarray, shape (R, S, 2, 2)
        Reference covariance, m^2.
    errors : ndarray, shape (R, S, 2)
        Actual errors, m.
    """
    # scipy.optimize takes a while to import: only a fit pays for it
    from scipy.optimize import minimize  # type: ignore[import-untyped]
    groups, member = _group_matrix(names)
    unit = np.einsum('gk,rskij->rsgij', member, terms)
    fixed = np.einsum('k,rskij->rsij', 1.0 - member.sum(axis=0), terms) + cov_ref
    live = [i for i in range(len(groups)) if np.any(unit[:, :, i] != 0.0)]
    if not live:  # every prior coefficient zero: nothing to scale
        return {}
    fixed = fixed + np.eye(2) * 1e-12
    start = np.zeros(len(live))
    res = minimize(_nll, start, args=(unit[:, :, live], fixed, errors), method='L-BFGS-B',
                   bounds=[(-_LOG_BOUND, _LOG_BOUND)] * len(live))
    return {groups[i]: float(10.0 ** res.x[n]) for n, i in enumerate(live)}


def tuned_params(params: dict[str, Any], scales: dict[str, float]) -> dict[str, Any]:
    """Return the parameters with each fitted group's coefficients times sqrt(scale)."""
    out = {k: (list(v) if isinstance(v, list) else v) for k, v in params.items()}
    for group, scale in scales.items():
        key, axes = GROUP_PARAMS[group]
        if key not in out:
            continue
        for axis in (axes if axes is not None else range(len(out[key]))):
            out[key][axis] = float(f'{out[key][axis] * math.sqrt(scale):.6g}')
    return out


def write_tuned_params(path: Path, params: dict[str, Any], scales: dict[str, float],
                       note: str) -> None:
    """Write the tuned parameters (a ``navprop: ros__parameters:`` file), ``note`` on top."""
    tree: dict[str, Any] = {}
    for name, value in params.items():
        if name == 'use_sim_time':
            continue
        node = tree
        *parents, leaf = name.split('.')
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    head = ''.join(f'# {line}\n' for line in note.splitlines())
    head += ''.join(f'# {g}: variance x {s:.4g}\n' for g, s in sorted(scales.items()))
    write_output(path, head + yaml.safe_dump({'navprop': {'ros__parameters': tree}},
                                             sort_keys=False, default_flow_style=None))


@dataclass(frozen=True, kw_only=True)
class OutageTune:
    """The cross-validated fit.

    Attributes
    ----------
    scales : dict
        Variance scale per fit group.
    params : dict
        Tuned parameters.
    fit_run, test_run : OutageRun
        The fitted outages (prior prediction) and the held-out ones (tuned).
    """

    scales: dict[str, float]
    params: dict[str, Any]
    fit_run: OutageRun
    test_run: OutageRun


def _run_of(imu: ImuSeries, ref: Reference, params: dict[str, Any], starts: NDArray[np.float64],
            errors: NDArray[np.float64], outage_s: float) -> OutageRun:
    seconds = np.arange(1, int(round(outage_s)) + 1, dtype=float)
    pool = TransitionPool()
    cov_pred = np.stack([predict(params, imu, ref, float(s), outage_s, pool=pool)
                         for s in starts])
    i0 = np.searchsorted(imu.t, starts)
    cov_ref = np.stack([ref.cov_at(imu.t[i] + seconds) for i in i0])
    return OutageRun(starts=starts - imu.t[0], seconds=seconds, error_en=errors,
                     cov_pred=cov_pred, cov_ref=cov_ref)


def run_tune(imu: ImuSeries, ref: Reference, params: dict[str, Any], *, outage_s: float,
             every_s: float) -> OutageTune:
    """Fit on the even blocks' outages, predict the odd blocks' with the tuned file."""
    starts = outage_starts(imu.t, ref, outage_s, every_s)
    if starts.size < 2:
        raise NoWindowError(f'{starts.size} outage window of {outage_s:g} s fits the '
                            f'recording; a cross-validated fit needs at least two')
    side = split_starts(starts, outage_s)
    if not (np.any(side == 1) and np.any(side == 0)):
        raise NoWindowError(f'{starts.size} outage windows of {outage_s:g} s do not make a '
                            f'fitted and a held-out half; a longer recording is needed')
    starts = starts[side >= 0]
    fit = side[side >= 0] == 1
    errors = mechanise(imu, ref, starts, outage_s, mounting_matrix(params))
    seconds = np.arange(1, int(round(outage_s)) + 1, dtype=float)
    i0 = np.searchsorted(imu.t, starts)
    cov_ref = np.stack([ref.cov_at(imu.t[i] + seconds) for i in i0])
    names, terms = None, []
    pool = TransitionPool()
    for s in starts[fit]:
        names, cov = term_covariances(params, imu, ref, float(s), outage_s, pool=pool)
        terms.append(cov)
    assert names is not None  # at least one outage is fitted
    scales = fit_scales(names, np.stack(terms), cov_ref[fit], errors[fit])
    tuned = tuned_params(params, scales)
    fit_run = OutageRun(starts=starts[fit] - imu.t[0], seconds=seconds, error_en=errors[fit],
                        cov_pred=np.stack(terms).sum(axis=2), cov_ref=cov_ref[fit])
    test_run = _run_of(imu, ref, tuned, starts[~fit], errors[~fit], outage_s)
    return OutageTune(scales=scales, params=tuned, fit_run=fit_run, test_run=test_run)


def report(result: OutageTune, prior: dict[str, Any], probability: float) -> str:
    """Return the printed report: scales, coefficients, held-out containment."""
    lines = [f'{"group":<24} {"variance scale":>14}  coefficients (prior -> tuned)']
    for group, scale in sorted(result.scales.items()):
        key, axes = GROUP_PARAMS[group]
        idx = list(axes) if axes is not None else list(range(len(prior[key])))
        before = ', '.join(f'{prior[key][i]:.4g}' for i in idx)
        after = ', '.join(f'{result.params[key][i]:.4g}' for i in idx)
        lines.append(f'{group:<24} {scale:>14.4g}  {key}: [{before}] -> [{after}]')
    fitted = summarise(result.fit_run, probability)
    held = summarise(result.test_run, probability)
    lines.append(f'fitted half: {result.fit_run.starts.size} outages; prior containment '
                 f'{fitted.inside.mean():.3f}, mean NEES {fitted.nees.mean():.2f}')
    lines.append(f'held-out half: {result.test_run.starts.size} outages of '
                 f'{result.test_run.seconds[-1]:.0f} s; containment at {probability:g}: '
                 f'{held.inside.mean():.3f} over every second '
                 f'({int(held.inside.sum())} of {held.inside.size}), '
                 f'{held.inside[:, -1].mean():.3f} at the end; mean NEES {held.nees.mean():.2f} '
                 f'(2 expected)')
    return '\n'.join(lines)


def nothing_tuned(result: OutageTune, prior: dict[str, Any]) -> bool:
    """Return whether the fit leaves every coefficient at the prior."""
    return all(result.params.get(key) == prior.get(key) for key, _ in GROUP_PARAMS.values())


def implausible_outage_fit(result: OutageTune) -> list[str]:
    """Return why the fit is not to be written: at a clamp or implausible against the prior.

    A variance scale at its bound (``1e-4`` or ``1e4``), a 1-sigma scaled
    by more than ten either way (the datasheet is the prior), or a tuned
    misalignment beyond one degree; empty when the fit is plausible.
    """
    problems = []
    for group, scale in sorted(result.scales.items()):
        sigma = math.sqrt(scale)
        if abs(math.log10(scale)) >= _LOG_BOUND - 1e-3:
            problems.append(f'{group}: variance x {scale:.4g}, at its clamp '
                            f'(1e-{_LOG_BOUND:g} .. 1e{_LOG_BOUND:g})')
        elif not 1.0 / PLAUSIBLE_FACTOR <= sigma <= PLAUSIBLE_FACTOR:
            problems.append(f'{group}: 1-sigma x {sigma:.3g} against the prior (beyond '
                            f'{PLAUSIBLE_FACTOR:g}x either way)')
    mis = result.params.get('sources.misalignment_arcsec', [0.0])
    if max(mis) > MAX_MISALIGNMENT_ARCSEC:
        problems.append(f'sources.misalignment_arcsec: {max(mis):.4g} arcsec is beyond '
                        f'{MAX_MISALIGNMENT_ARCSEC:g} arcsec (1 deg)')
    return problems


def check_outage_fit(runs: list[tuple[str, ImuSeries, Reference]], params: dict[str, Any], *,
                     outage_s: float, every_s: float) -> str:
    """Return the held-out check of the tuned ``params`` on recordings the fit did not see.

    Each recording's outages (started from the reference, as the fit's)
    against the tuned budget: containment at fixed outage times with their
    intervals (:func:`~navprop_ros.evaluation.outages.fixed_times`).
    """
    p = params['alert.probability']
    parts = []
    for name, imu, ref in runs:
        run = run_outages(imu, ref, params, outage_s=outage_s, every_s=every_s)
        parts.append(f'check on {name} (not fitted), tuned parameters:\n'
                     + fixed_time_text(fixed_times(run, summarise(run, p)), p))
    return ''.join(parts)
