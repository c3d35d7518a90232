# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Estimate the source coefficients from the drift between fixes (``navprop-tune``).

Each bag is run through the node's pipeline (as :mod:`navprop_ros.cli.replay`
does, same parameters and remaps) with the file's model (``report``, or
``full`` with its sensitivity to the same 12 coefficients; ``fix.mode`` is
taken as ``reset``, the navigator the drift model describes). At every accepted
reference fix ``k`` the model's per-source position sensitivity
``S_k = d(east, north)/d(coefficient)`` (2 x 12, accumulated since the
previous fix along the bag's own headings and speeds) is recorded just
before the fix resets it, together with the observed drift
``y_k = INS(t_k) - fix(t_k)`` (east, north, m). The drift model is

``y_k = S_k c + e_{k-1} - e_k``

with ``e`` the fixes' errors, so the estimate is a weighted linear least
squares (:func:`scipy.optimize.lsq_linear`) in the variables ``z = c / s``
scaled by the prior 1-sigma ``s`` (the parameters' coefficients), with a
zero-mean Gaussian prior of those sigmas as extra rows (so directions the
trajectory cannot observe stay at the prior instead of drifting) and bounds
``|z| <= 20``. The 1-sigma uncertainty is the square root of the diagonal of
the inverse normal matrix ``(A^T W A + I)^-1`` (scaled back). A coefficient
whose uncertainty is under half its prior counts as observed; the written
parameters take its estimate, the others keep the prior.

Observability in level motion: a vertical accelerometer-bias component and
the scale-factor errors barely move the horizontal position, and the
per-axis accelerometer biases are seen only through their level projection
(two numbers for three axes); the report's level misalignment acts only
before the first fix. The publish rate is lowered inside the tool (the
propagation step stays the node's) because only the sensitivities are used.

Over many bags each bag's statistics (``A``, ``y``, ``r``) are one task
(:func:`navprop_ros.replay.fleet.fleet_map`: serially, in a process pool or
on Dask) and the fit combines them in the bags' order, so it is the serial
fit whatever ran them; a failed bag fails the fit (after the others finish).
"""

from dataclasses import replace
import math
from pathlib import Path
from typing import Any, Callable

import numpy as np
from numpy.typing import NDArray
import yaml  # type: ignore[import-untyped]

from navprop_ros.core.models.full_model import FullModel, FullModelConfig
from navprop_ros.core.models.model import ErrorModel, Kinematics
from navprop_ros.core.sensors.parameters import declaration, si_factor
from navprop_ros.core.models.report_model import ReportModel
from navprop_ros.core.engine.config import EngineConfig
from navprop_ros.core.engine.results import Linearisation
from navprop_ros.core.sensors.sources import (DATASHEET_KEYS, SOURCE_GROUPS, SourceCoefficients,
                                              TERM_NAMES)
from navprop_ros.pipeline.build import tool_pipeline
from navprop_ros.pipeline.params import engine_config, full_model_config, validate
from navprop_ros.bags.bagio import (Bag, check_roles, EXTRA_NAMES, resolve_name,
                                    role_topics, roles_by_topic)
from navprop_ros.bags.output_dirs import write_output
from navprop_ros.errors import NoReferenceError, ToolError
from navprop_ros.messages.msgconv import stamp_seconds
from navprop_ros.pipeline.reference import fix_record, InsTrack
from navprop_ros.replay.fleet import Cluster, fleet_map, JobFailure

__all__ = ['collect', 'collect_job', 'estimate', 'tune_from_fixes', 'TuneResult',
           'write_params', 'report_text', 'implausible_fix_fit', 'check_fix_fit',
           'PLAUSIBLE_FACTOR', 'MAX_MISALIGNMENT_ARCSEC']

_BOUND = 20.0
#: a fitted coefficient beyond this factor of its prior 1-sigma is implausible
PLAUSIBLE_FACTOR = 10.0
#: a fitted misalignment beyond this is implausible, arcsec (1 deg)
MAX_MISALIGNMENT_ARCSEC = 3600.0


class _RecordingFullModel(FullModel):
    """The full model, recording its position sensitivity to the 12 report terms at each fix."""

    def __init__(self, config: FullModelConfig, mat_bs: NDArray[np.float64], kin: Kinematics,
                 *, log: list[NDArray[np.float64]]) -> None:
        super().__init__(config, mat_bs, kin)
        self.log = log

    def reset_position(self, cov_pos_m2: NDArray[np.float64], *, mode: str = 'reset') -> None:
        """Record the sensitivity, then reset as the full model does."""
        self.log.append(self.sens[:2, :len(TERM_NAMES)].copy())
        super().reset_position(cov_pos_m2, mode=mode)


class _RecordingModel(ReportModel):
    """The report model, recording its sensitivity at every position reset."""

    def __init__(self, coefficients: SourceCoefficients, mat_bs: NDArray[np.float64],
                 kin: Kinematics, *, log: list[NDArray[np.float64]]) -> None:
        super().__init__(coefficients, mat_bs, kin)
        self.log = log

    def reset_position(self, cov_pos_m2: NDArray[np.float64], *, mode: str = 'reset') -> None:
        """Record the sensitivity, then reset as the report model does."""
        self.log.append(self.position_sensitivity()[:, :len(TERM_NAMES)].copy())
        super().reset_position(cov_pos_m2, mode=mode)


class _FixPairs:
    """Pair each reference fix with the sensitivities logged when the engine applies it.

    A fix stamped ahead of the IMU time waits in the engine and is applied
    by a later IMU sample (issue 24), in stamp order; one applied before
    alignment logs nothing (the last of the fixes applied by one feed are
    those that logged).
    """

    def __init__(self, log: list[np.ndarray]) -> None:
        self.log = log
        self.pending: list[tuple[float, Any]] = []
        #: (fix record, sensitivities) of each fix applied after alignment
        self.pairs: list[tuple[Any, np.ndarray]] = []

    def fed(self, before: int, now_s: float, fix: tuple[float, Any] | None) -> None:
        """Note one feed: the log's length before it, the engine's clock after, a fix fed."""
        if fix is not None:
            self.pending.append(fix)
        applied = [p for p in self.pending if p[0] <= now_s]
        self.pending = [p for p in self.pending if p[0] > now_s]
        new = self.log[before:]
        logged = applied[max(0, len(applied) - len(new)):]
        self.pairs += [(record, sens) for (_, record), sens in zip(logged, new[-len(logged):])
                       ] if logged else []


def _recording_factory(run: dict[str, Any], log: list[NDArray[np.float64]],
                       config: Callable[[], EngineConfig]
                       ) -> Callable[[Kinematics, Linearisation], ErrorModel]:
    """Return the model factory that records the sensitivities of ``run``'s model into ``log``."""
    full = full_model_config(run) if run['model'] == 'full' else None

    def recording_model(kin: Kinematics, where: Linearisation) -> ErrorModel:
        engine = config()
        if full is not None:
            at = replace(full, latitude_deg=where.latitude_deg, altitude_m=where.altitude_m)
            return _RecordingFullModel(at, engine.mat_bs, kin, log=log)
        return _RecordingModel(engine.coefficients, engine.mat_bs, kin, log=log)
    return recording_model


def collect(bag_path: Path, params: dict[str, Any], remaps: dict[str, str],
            reference: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return ``(A, y, r)``: per-fix sensitivities (K, 2, 12), drifts (K, 2), noise var (K, 2).

    Raises
    ------
    NoReferenceError
        The bag lacks the reference fixes or the INS output.
    """
    # the drift model holds for a navigator that resets its position at each fix
    run = dict(params, publish_rate_hz=0.01, **{'fix.mode': 'reset'},
               propagation_substeps=max(1, min(1000, round(
                   params['propagation_substeps'] * params['publish_rate_hz'] / 0.01))))
    log: list[np.ndarray] = []

    recording_model = _recording_factory(run, log, lambda: pipeline.engine.config)
    pipeline = tool_pipeline(run, model_factory=recording_model)
    router = pipeline.router
    remaps = dict(remaps)
    if reference != 'fix':  # a topic name: the reference fixes are read from it
        remaps['fix'] = resolve_name(reference)
    ins_topic = remaps.get('ins', EXTRA_NAMES['ins'])
    with Bag(bag_path) as bag:
        topics = role_topics(router.roles(), remaps)
        check_roles(bag, topics, remapped=set(remaps) & set(topics))
        for what, topic in (('reference fixes', topics['fix']), ('INS output', ins_topic)):
            if topic not in bag.topics:
                raise NoReferenceError(f'{bag.path}: no {what}: topic {topic} is not in the bag '
                                       f'(--reference ROLE_OR_TOPIC, --remap ins:=TOPIC)')
        check_roles(bag, {'ins': ins_topic}, remapped=(),
                    expected={'ins': 'sensor_msgs/msg/NavSatFix'})
        by_topic = roles_by_topic(topics, bag.topics)
        ins = InsTrack()
        pairs = _FixPairs(log)
        for topic, t_ns, msg in bag.messages(set(by_topic) | {ins_topic}):
            if topic == ins_topic and topic not in by_topic:
                ins.add(t_ns, msg)
                continue
            for role in by_topic[topic]:
                before = len(log)
                accepted = router.feed(role, msg, t_ns * 1e-9).accepted
                fix = None
                if role == 'fix' and accepted:
                    stamp = stamp_seconds(msg) if router.use_header else t_ns * 1e-9
                    fix = stamp, fix_record(msg, t_ns * 1e-9, run['fix.default_sigma_m'])
                pairs.fed(before, pipeline.engine.now, fix)
    rows_a, rows_y, rows_r = [], [], []
    previous = np.zeros(2)
    for fix_at, sens in pairs.pairs:
        var = np.diag(fix_at.cov_m2)[:2]
        error = ins.error_at(fix_at)
        if error is not None:
            rows_a.append(sens)
            rows_y.append(error)
            rows_r.append(previous + var)
        previous = var
    if not rows_a:
        raise NoReferenceError(f'{bag_path}: no fix has an INS output at its time')
    return np.array(rows_a), np.array(rows_y), np.array(rows_r)


class TuneResult:
    """Estimated coefficients with their uncertainty.

    Parameters
    ----------
    estimate, sigma, prior : ndarray, shape (12,)
        Estimate, its 1-sigma and the prior 1-sigma, SI, :data:`TERM_NAMES` order.
    epochs : int
        Fixes used.
    rms_before, rms_after : float
        RMS drift residual with zero coefficients and with the whole
        estimate (the solver's fit), m.
    rms_applied : float
        RMS drift residual with the observed coefficients' estimates and the
        others at zero: the fit that the written file applies, m.
    """

    def __init__(self, estimate: NDArray[np.float64], sigma: NDArray[np.float64],
                 prior: NDArray[np.float64], epochs: int, rms_before: float, rms_after: float,
                 rms_applied: float | None = None) -> None:
        self.estimate = estimate
        self.sigma = sigma
        self.prior = prior
        self.epochs = epochs
        self.rms_before = rms_before
        self.rms_after = rms_after
        self.rms_applied = rms_before if rms_applied is None else rms_applied

    @property
    def observed(self) -> NDArray[np.bool_]:
        """Mark the coefficients the data pin (sigma under half the prior)."""
        observed: NDArray[np.bool_] = self.sigma < 0.5 * self.prior
        return observed

    def tuned(self) -> NDArray[np.float64]:
        """Return the coefficients to use: estimate where observed, else the prior."""
        tuned: NDArray[np.float64] = np.where(self.observed, self.estimate, self.prior)
        return tuned


def estimate(a: np.ndarray, y: np.ndarray, r: np.ndarray, prior: np.ndarray) -> TuneResult:
    """Solve the bounded, prior-regularised weighted least squares."""
    from scipy.optimize import lsq_linear  # type: ignore[import-untyped]
    scale = np.where(prior > 0, prior, 1e-30)
    weights = 1.0 / np.sqrt(np.maximum(r.reshape(-1), 1e-12))
    design = a.reshape(-1, 12) * scale[None, :] * weights[:, None]
    target = y.reshape(-1) * weights
    big = np.vstack([design, np.eye(12)])
    rhs = np.concatenate([target, np.zeros(12)])
    sol = lsq_linear(big, rhs, bounds=(-_BOUND, _BOUND), method='bvls')
    normal = big.T @ big
    cov_z = np.linalg.inv(normal)
    est = sol.x * scale
    sigma = np.sqrt(np.diag(cov_z)) * scale
    resid_after = y.reshape(-1) - a.reshape(-1, 12) @ est
    observed = sigma < 0.5 * np.abs(prior)
    resid_applied = y.reshape(-1) - a.reshape(-1, 12) @ np.where(observed, est, 0.0)
    return TuneResult(est, sigma, np.abs(prior), len(a), float(np.sqrt(np.mean(y ** 2))),
                      float(np.sqrt(np.mean(resid_after ** 2))),
                      float(np.sqrt(np.mean(resid_applied ** 2))))


def collect_job(job: tuple[Path, dict[str, Any], dict[str, str], str]
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return :func:`collect` of ``(bag, params, remaps, reference)``: one bag's task."""
    return collect(*job)


def tune_from_fixes(bags: list[Path], params: dict[str, Any], remaps: dict[str, str],
                    reference: str, *, cluster: Cluster | None = None,
                    say: Callable[[str], None] | None = None) -> TuneResult:
    """Return the estimate from every bag's fixes (:func:`collect`, then :func:`estimate`).

    Raises
    ------
    ToolError
        A bag was bad input (every failed bag is named; nothing is fitted).
    JobFailure
        A bag's task failed otherwise.
    """
    outcomes = fleet_map(collect_job, [(bag, params, remaps, reference) for bag in bags],
                         cluster or Cluster(), labels=[str(bag) for bag in bags], say=say)
    failed = [o for o in outcomes if isinstance(o, (ToolError, JobFailure))]
    if any(isinstance(o, JobFailure) for o in failed):
        raise next(o for o in failed if isinstance(o, JobFailure))
    if len(failed) == 1 and len(bags) == 1:
        raise failed[0]
    if failed:
        raise ToolError(f'{len(failed)} of {len(bags)} bags failed, nothing fitted: ' +
                        '; '.join(map(str, failed)))
    parts = [o for o in outcomes if not isinstance(o, (ToolError, JobFailure))]
    a = np.concatenate([p[0] for p in parts])
    y = np.concatenate([p[1] for p in parts])
    r = np.concatenate([p[2] for p in parts])
    prior = engine_config(params).coefficients.as_vector()
    return estimate(a, y, r, np.abs(prior))


def _nest(flat: dict[str, Any]) -> dict[str, Any]:
    tree: dict[str, Any] = {}
    for name, value in flat.items():
        node = tree
        *parents, leaf = name.split('.')
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return tree


def write_params(path: Path, params: dict[str, Any], coefficients: np.ndarray) -> None:
    """Write a ``navprop: ros__parameters:`` file with the tuned coefficients.

    The parameters are 1-sigma values: each estimate is written as its
    magnitude (the budget uses the magnitude alone). A fitted source is a
    point: its upper end (``sources.<key>_max``) is written as 0.
    """
    sheet = SourceCoefficients.from_vector(np.abs(coefficients)).to_datasheet()
    values = dict(params)
    for key, items in sheet.items():
        values[f'sources.{key}'] = [float(f'{v:.6g}') for v in items]
        values[f'sources.{key}_max'] = [0.0, 0.0, 0.0]
    values = validate(values)
    text = '# written by navprop-tune\n' + yaml.safe_dump(
        {'navprop': {'ros__parameters': _nest(values)}}, sort_keys=False)
    write_output(Path(path), text)


def _headline(result: TuneResult) -> str:
    """Return the first line: what was tuned and the drift with what is applied."""
    used = int(result.observed.sum())
    if not used:
        return (f'{result.epochs} fixes; nothing tuned: no coefficient is observed (each '
                f'1-sigma stays above half its prior), so every term keeps its prior; drift '
                f'RMS {result.rms_before:.3f} m')
    return (f'{result.epochs} fixes; {used} of {len(TERM_NAMES)} coefficients tuned; drift '
            f'RMS {result.rms_before:.3f} m without, {result.rms_applied:.3f} m with the '
            f'tuned ones')


def report_text(result: TuneResult) -> str:
    """Return the printed table; an unobserved term shows no estimate (none is applied)."""
    sheet = {group: (declaration(f'sources.{key}').unit, 1.0 / si_factor(f'sources.{key}'))
             for group, key in zip(SOURCE_GROUPS, DATASHEET_KEYS)}
    lines = [_headline(result),
             f'{"term":24s} {"estimate":>12s} {"1-sigma":>10s} {"prior":>10s}  unit    used']
    for k, name in enumerate(TERM_NAMES):
        unit, factor = sheet[name.rsplit('_', 1)[0]]
        est = f'{result.estimate[k] * factor:12.4g}' if result.observed[k] else f'{"-":>12s}'
        lines.append(f'{name:24s} {est} '
                     f'{result.sigma[k] * factor:10.3g} {result.prior[k] * factor:10.3g}  '
                     f'{unit:7s} {"estimate" if result.observed[k] else "prior (unobserved)"}')
    return '\n'.join(lines)


def implausible_fix_fit(result: TuneResult) -> list[str]:
    """Return why the fit is not to be written: clamped or implausible against the prior.

    An observed coefficient at its bound (``20`` prior sigmas), beyond
    :data:`PLAUSIBLE_FACTOR` times its prior, or a misalignment beyond
    :data:`MAX_MISALIGNMENT_ARCSEC`; empty when the fit is plausible.
    """
    problems = []
    mis = 1.0 / si_factor('sources.misalignment_arcsec')
    for k, name in enumerate(TERM_NAMES):
        if not result.observed[k]:
            continue
        unit = declaration(f'sources.{DATASHEET_KEYS[k // 3]}').unit
        factor = 1.0 / si_factor(f'sources.{DATASHEET_KEYS[k // 3]}')
        est, prior = abs(float(result.estimate[k])), float(result.prior[k])
        ratio = est / prior if prior > 0 else math.inf
        figures = f'{est * factor:.4g} {unit} against a prior 1-sigma of {prior * factor:.4g}'
        if ratio >= _BOUND * (1.0 - 1e-6):
            problems.append(f'{name}: {figures}: at its clamp ({_BOUND:g}x the prior)')
        elif ratio > PLAUSIBLE_FACTOR:
            problems.append(f'{name}: {figures}: {ratio:.3g}x the prior (more than '
                            f'{PLAUSIBLE_FACTOR:g}x)')
        if name.startswith('misalignment') and est * mis > MAX_MISALIGNMENT_ARCSEC:
            problems.append(f'{name}: {est * mis:.4g} arcsec is beyond '
                            f'{MAX_MISALIGNMENT_ARCSEC:g} arcsec (1 deg)')
    return problems


def check_fix_fit(bags: list[Path], params: dict[str, Any], remaps: dict[str, str],
                  reference: str, result: TuneResult) -> str:
    """Return the held-out check: each bag's drift RMS without and with the fitted coefficients.

    The bags were not fitted; the sensitivities do not depend on the
    coefficients, so the prior's run gives them.
    """
    applied = np.where(result.observed, result.estimate, 0.0)
    lines = []
    for bag in bags:
        a, y, _ = collect(bag, params, remaps, reference)
        resid = y.reshape(-1) - a.reshape(-1, len(TERM_NAMES)) @ applied
        lines.append(f'check on {bag} (not fitted): {len(a)} fixes; drift RMS '
                     f'{float(np.sqrt(np.mean(y ** 2))):.3f} m without, '
                     f'{float(np.sqrt(np.mean(resid ** 2))):.3f} m with the fitted coefficients')
    return '\n'.join(lines)
