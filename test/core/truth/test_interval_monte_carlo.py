# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The interval budget against a Monte Carlo whose true sources range over the box.

Issue 29, "Overbound, checked by Monte Carlo". The nonlinear strapdown truth
(:func:`~navprop_ros.core.truth.monte_carlo.run_monte_carlo`) runs navigators
whose gyro errors are drawn anywhere in a box of intervals: the true
Gauss-Markov correlation time of each run is at ``tau_lo`` (a third of the
runs), at ``tau_hi`` (a third) or log-uniform between (a third); the true
Gauss-Markov sigma, the gyro bias sigma and the angle random walk are at their
upper ends in half the runs and uniform in their intervals in the others. The
interval budget (:func:`~navprop_ros.pipeline.params.full_model_config` of the
interval parameters, :func:`~navprop_ros.core.sensors.intervals.overbounding_values`
applied) must hold at least 95 % of the runs inside its 95 % radius, pooled
over seeds and output times, free, with reset fixes and with filter fixes (the
navigators use the interval model's Kalman gains, as a navigator tuned with
the overbound would).

The criterion is one-sided: the lower end of the pooled containment's
99 % one-sided confidence interval, ``c - 2.33 SE``, must be at least 95 %.
``SE`` is the standard error of the mean over runs of each run's share of
output times inside (the output times of a run are correlated, so the runs
are the independent units). Each run's error is Gaussian with a covariance
the overbound dominates, and by Anderson's theorem a centred disc holds a
Gaussian of a smaller covariance with a larger probability, so each run is
inside with probability at least 95 % and the margin is expected to be wide.
The same criterion holds in each third of the runs (``tau`` at each end,
and between).

Mutants: the point budget at the lower ends of the box must fail (the upper
end of its 99 % interval below 95 %) in every regime; the naive overbound
``sigma_hi`` at ``tau_lo`` (no ``sqrt(tau_hi / tau_lo)``) fails free, and
``sigma_hi`` at ``tau_hi`` fails with filter fixes.
"""

import dataclasses
import functools
import math

import numpy as np
import pytest

from navprop_ros.core.models.full_model import FullModel
from navprop_ros.core.sensors.triad import simplex_triad
from navprop_ros.core.sensors.units import DEG_PER_SQRT_H, DPH
from navprop_ros.core.statistics.probability import horizontal_radius
from navprop_ros.core.truth.monte_carlo import FixPlan, run_monte_carlo
from navprop_ros.core.truth.strapdown import sample_imu_errors
from navprop_ros.pipeline.params import full_model_config, validate

from mc_support import agreement, kin_at, propagate_model, turn_trajectory

pytestmark = pytest.mark.slow
N_RUNS = 2000
SEEDS = (2901, 2902, 2903)
#: one-sided 99 % normal quantile
Z99 = 2.326
P95 = 0.95
DT_S = 10.0
FIX_SIGMA_M = 5.0
FIX_COV = np.diag([FIX_SIGMA_M ** 2, FIX_SIGMA_M ** 2, 100.0])
TAU = 'sources.gyro_bias_correlation_time_s'
GM_SIGMA = 'sources.gyro_bias_instability_dph'
#: sources.<name> -> (lower end, upper end); the Gauss-Markov term dominates
BOX = {
    'sources.gyro_bias_dph': (0.002, 0.005),
    'sources.angle_random_walk_deg_per_sqrt_h': (0.002, 0.005),
    GM_SIGMA: (0.02, 0.05),
    TAU: (300.0, 3000.0),
}
#: the point sources of every run
BASE = {'position.latitude_deg': 45.0, 'sources.misalignment_arcsec': [10.0] * 3,
        'sources.accel_bias_ug': [20.0] * 3, 'sources.accel_scale_factor_ppm': [0.0] * 3}


def interval_values():
    """Return the validated parameters with the box as intervals."""
    values = dict(BASE)
    for name, (lo, hi) in BOX.items():
        values[name] = [lo] * 3
        values[name + '_max'] = [hi] * 3
    return validate(values)


def point_values(point):
    """Return the validated parameters with the box's sources at ``point``."""
    return validate({**BASE, **{name: [value] * 3 for name, value in point.items()}})


LOWER = {name: lo for name, (lo, _) in BOX.items()}
UPPER = {name: hi for name, (_, hi) in BOX.items()}
#: the budgets held to the Monte Carlo: the overbound, and the mutants
BUDGETS = {
    'interval': interval_values,
    'lower ends': lambda: point_values(LOWER),
    'sigma_hi at tau_lo': lambda: point_values({**UPPER, TAU: BOX[TAU][0]}),
    'sigma_hi at tau_hi': lambda: point_values(UPPER),
}


@functools.lru_cache(maxsize=None)
def trajectory():
    """80 kt with a speed-up and a 90-deg turn at 45 deg, 1.5 h in 10-s steps."""
    return turn_trajectory(5400.0, DT_S)


def regime(name):
    """Return (fix.mode, fix steps, output steps) of a regime.

    Free; a reset every 20 min; a filter fix every 5 min. The outputs are
    every 5 min, one step before a fix where there is one (the Monte Carlo
    records the error before a fix at its step, the model after it).
    """
    n = trajectory().dtheta_b.shape[0]
    every_5_min = tuple(range(29, n, 30))
    return {'free': ('reset', (), every_5_min),
            'reset': ('reset', tuple(range(120, n, 120)), every_5_min),
            'filter': ('filter', tuple(range(30, n, 30)), every_5_min)}[name]


def model_covs(values, name):
    """Return the full model's ({output step: nav cov}, filter gains) in regime ``name``."""
    mode, fixes, outs = regime(name)
    traj = trajectory()
    model = FullModel(full_model_config(values), simplex_triad(), kin_at(traj, 0))
    return propagate_model(model, traj, outs, fix_steps=fixes, fix_cov=FIX_COV, mode=mode)


def _end_or_between(rng, lo, hi, n):
    """Return ``n`` values: a third at ``lo``, a third at ``hi``, a third log-uniform between."""
    which = rng.integers(0, 3, size=n)
    between = lo * (hi / lo) ** rng.uniform(size=n)
    return np.where(which == 0, lo, np.where(which == 1, hi, between))


def _upper_or_within(rng, lo, hi, n):
    """Return ``n`` values: half at ``hi``, half uniform in ``[lo, hi]``."""
    return np.where(rng.uniform(size=n) < 0.5, hi, rng.uniform(lo, hi, size=n))


def true_errors(rng, n=N_RUNS):
    """Return the runs' sensor errors, each with its own sources in the box, and the taus.

    The correlation time and the sigmas are per run, the same on the three
    axes; ``ImuErrors``' Gauss-Markov, bias and noise fields broadcast over
    the runs (shape (n, 3)).
    """
    errors = sample_imu_errors(full_model_config(point_values(UPPER)), n, rng)
    tau = _end_or_between(rng, *BOX[TAU], n)[:, None]
    gm_sigma = _upper_or_within(rng, *BOX[GM_SIGMA], n)[:, None] * DPH
    bias_sigma = _upper_or_within(rng, *BOX['sources.gyro_bias_dph'], n)[:, None] * DPH
    arw = _upper_or_within(rng, *BOX['sources.angle_random_walk_deg_per_sqrt_h'], n)[:, None]
    ones = np.ones((1, 3))
    errors = dataclasses.replace(
        errors, gyro_gm_tau=tau * ones, gyro_gm_sigma=gm_sigma * ones,
        gyro_bias=rng.standard_normal((n, 3)) * bias_sigma, arw=arw * DEG_PER_SQRT_H * ones)
    return errors, tau[:, 0]


@functools.lru_cache(maxsize=None)
def monte_carlo(name):
    """Run the Monte Carlo of regime ``name`` over :data:`SEEDS`; return (distances, taus).

    ``distances``: horizontal error (m) of every run at every output, (runs, outputs).
    """
    mode, fixes, outs = regime(name)
    plan = None
    if fixes:  # the navigators' filter is the interval budget's
        _, gains = model_covs(interval_values(), name)
        plan = FixPlan(steps=fixes, mode=mode, sigma_m=(FIX_SIGMA_M, FIX_SIGMA_M),
                       gains=tuple(gains))
    dist, taus = [], []
    for seed in SEEDS:
        rng = np.random.default_rng(seed)
        errors, tau = true_errors(rng)
        result = run_monte_carlo(trajectory(), simplex_triad(), errors, rng, output_steps=outs,
                                 fixes=plan)
        dist.append(np.linalg.norm(result.pos_err[:, :, :2], axis=2))
        taus.append(tau)
    return np.concatenate(dist), np.concatenate(taus)


@dataclasses.dataclass(frozen=True)
class Containment:
    """The share of runs inside a radius, pooled over output times, with its noise."""

    share: float
    se: float
    n_runs: int

    @property
    def lower(self):
        """Return the lower end of the one-sided 99 % interval."""
        return self.share - Z99 * self.se

    @property
    def upper(self):
        """Return the upper end of the one-sided 99 % interval."""
        return self.share + Z99 * self.se

    def __str__(self):
        return (f'{self.share:.2%} (SE {self.se:.2%}, 99 % one-sided [{self.lower:.2%}, '
                f'{self.upper:.2%}], {self.n_runs} runs)')


def containment(inside):
    """Return the :class:`Containment` of ``inside`` (runs, outputs), runs independent."""
    per_run = inside.mean(axis=1)
    n = per_run.size
    return Containment(share=float(per_run.mean()),
                       se=float(per_run.std(ddof=1) / math.sqrt(n)), n_runs=n)


def budget_radii(budget, name):
    """Return ``budget``'s 95 % radius at each output of regime ``name``, m."""
    covs, _ = model_covs(BUDGETS[budget](), name)
    return np.array([horizontal_radius(covs[s][:2, :2], P95) for s in regime(name)[2]])


def budget_containment(budget, name):
    """Return the pooled :class:`Containment` of ``budget``'s 95 % radius, and per third."""
    radius = budget_radii(budget, name)
    dist, tau = monte_carlo(name)
    inside = dist <= radius[None, :]
    lo, hi = BOX[TAU]
    thirds = {'tau_lo': tau == lo, 'tau_hi': tau == hi, 'between': (tau > lo) & (tau < hi)}
    return containment(inside), {k: containment(inside[m]) for k, m in thirds.items()}


@pytest.mark.parametrize('name', ['free', 'reset', 'filter'])
def test_interval_budget_contains_95_percent_over_the_box(name):
    """Pooled over seeds and outputs, and in each third: 99 % lower end >= 95 %."""
    pooled, thirds = budget_containment('interval', name)
    print(f'{name}: interval budget contains {pooled}; '
          + '; '.join(f'{k} {v}' for k, v in thirds.items()))
    # how conservative: the budget's radius over the runs' 95 % quantile, per output
    margin = budget_radii('interval', name) / np.quantile(monte_carlo(name)[0], P95, axis=0)
    print(f'{name}: interval radius / Monte Carlo 95 % radius {margin.min():.2f} to '
          f'{margin.max():.2f}')
    assert pooled.lower >= P95, f'{name}: {pooled}'
    for third, got in thirds.items():
        assert got.lower >= P95, f'{name}, {third}: {got}'


#: regime -> the mutant budgets that must fail there
MUTANTS = {'free': ('lower ends', 'sigma_hi at tau_lo'),
           'reset': ('lower ends',),
           'filter': ('lower ends', 'sigma_hi at tau_hi')}


@pytest.mark.parametrize('name', list(MUTANTS))
def test_point_budgets_in_the_box_fail_the_same_check(name):
    """The lower ends fail everywhere; each naive GM overbound fails where it should."""
    for budget in BUDGETS:
        if budget != 'interval':
            print(f'{name}: {budget} contains {budget_containment(budget, name)[0]}')
    for budget in MUTANTS[name]:
        pooled, _ = budget_containment(budget, name)
        assert pooled.upper < P95, f'{name}: {budget} passes: {pooled}'


def test_the_truth_takes_a_correlation_time_per_run():
    """Runs at tau_lo and at tau_hi side by side each agree with their own point model.

    ``ImuErrors.gyro_gm_tau`` of shape (n, 3): the truth's Gauss-Markov update
    broadcasts it per run. Half the runs at each end (sigma, bias sigma and
    ARW at their upper ends), free for 1.5 h: each half's 95 % radius and
    containment agree with the full model at its corner within the Monte
    Carlo's 3 standard errors (``mc_support.agreement``), at every output; the
    two corners' radii differ by far more than that.
    """
    rng = np.random.default_rng(2910)
    n = N_RUNS
    errors = sample_imu_errors(full_model_config(point_values(UPPER)), n, rng)
    tau = np.where(np.arange(n) < n // 2, BOX[TAU][0], BOX[TAU][1])[:, None] * np.ones((1, 3))
    errors = dataclasses.replace(errors, gyro_gm_tau=tau)
    outs = (180, 360, 539)
    result = run_monte_carlo(trajectory(), simplex_triad(), errors, rng, output_steps=outs)
    half = {BOX[TAU][0]: slice(0, n // 2), BOX[TAU][1]: slice(n // 2, n)}
    radii = {}
    for t, rows in half.items():
        traj = trajectory()
        model = FullModel(full_model_config(point_values({**UPPER, TAU: t})), simplex_triad(),
                          kin_at(traj, 0))
        covs, _ = propagate_model(model, traj, outs)
        for i, s in enumerate(outs):
            got = agreement(result.pos_err[rows, i, :2], covs[s][:2, :2], seed=i)
            print(f'tau {t:g} s, step {s}: {got}')
            assert got.radius_ok and got.containment_ok, f'tau {t:g}, step {s}: {got}'
            radii[t, s] = got
    last = outs[-1]
    lo, hi = radii[BOX[TAU][0], last], radii[BOX[TAU][1], last]
    assert abs(lo.radius_mc - hi.radius_mc) > 3.0 * (lo.radius_se + hi.radius_se)
