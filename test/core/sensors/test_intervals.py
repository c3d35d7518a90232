# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The interval budget overbounds every point budget in its box, tick by tick.

Issue 29, "Overbound, checked numerically". A box of intervals on a random
constant, a white noise and a Gauss-Markov bias (sigma and correlation time) is
budgeted by the node's own path: :func:`~navprop_ros.pipeline.params.validate`,
then :func:`~navprop_ros.pipeline.params.full_model_config` or
:func:`~navprop_ros.pipeline.params.engine_config`, which apply
:func:`~navprop_ros.core.sensors.intervals.overbounding_values`. Each point of
the box (every corner, and five log-spaced interior correlation times with the
sigma at its ends) is budgeted the same way as a point set. Along a simulated
trajectory (the strapdown truth's reference,
:func:`~navprop_ros.core.truth.strapdown.generate_trajectory`) and along the
bundled bag ``bags/fixes`` (fixes every 30 s, a 20-min outage), the interval
budget's 95 % horizontal radius must be at least every point budget's at every
tick: free, with reset fixes and with filter fixes (full model), and for the
report model with its constant sources (free and reset).

The only slack is rounding (:data:`ROUNDING`): the budgets are deterministic.
Each check also shows it can fail: a naive "overbound" of a Gauss-Markov term
(``sigma_hi`` at ``tau_hi``, or at ``tau_lo`` without the
``sqrt(tau_hi / tau_lo)`` factor) falls below some point of the box at some
tick, and a report budget with one source at its lower end falls below the
upper corner.
"""

import functools
import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from navprop_ros.bags.bagio import Bag
from navprop_ros.core.engine.budget import BudgetEngine
from navprop_ros.core.errors import ConfigError
from navprop_ros.core.models.full_model import FullModel
from navprop_ros.core.sensors.intervals import (gauss_markov_overbound, interval_sources,
                                                overbounding_values)
from navprop_ros.core.sensors.triad import simplex_triad
from navprop_ros.core.statistics.probability import horizontal_radius
from navprop_ros.pipeline.build import load_params, tool_pipeline
from navprop_ros.pipeline.params import defaults, engine_config, full_model_config, validate
from navprop_ros.replay.replayer import Replayer

from mc_support import kin_at, propagate_model, turn_trajectory

ROOT = Path(__file__).resolve().parents[3]
FIXES_BAG = ROOT / 'bags' / 'fixes'
#: relative slack of ``interval >= point``: rounding only (the budgets are deterministic)
ROUNDING = 1e-9
#: a naive overbound must fall below some point by more than this (far beyond rounding)
REFUTED = 1e-3
#: the number of interior correlation times (log-spaced, ends excluded)
N_INTERIOR = 5

#: sources.<name> -> (lower end, upper end): gyro constant, angle random walk, gyro GM
GYRO_BOX = {
    'sources.gyro_bias_dph': (0.005, 0.01),
    'sources.angle_random_walk_deg_per_sqrt_h': (0.002, 0.005),
    'sources.gyro_bias_instability_dph': (0.02, 0.05),
    'sources.gyro_bias_correlation_time_s': (300.0, 3000.0),
}
#: the accelerometer's: constant, velocity random walk, GM
ACCEL_BOX = {
    'sources.accel_bias_ug': (20.0, 50.0),
    'sources.velocity_random_walk_mps_per_sqrt_h': (0.01, 0.03),
    'sources.accel_bias_instability_ug': (10.0, 30.0),
    'sources.accel_bias_correlation_time_s': (120.0, 1200.0),
}
#: the report model's constant sources
REPORT_BOX = {
    'sources.misalignment_arcsec': (20.0, 40.0),
    'sources.accel_bias_ug': (30.0, 60.0),
    'sources.accel_scale_factor_ppm': (60.0, 120.0),
    'sources.gyro_bias_dph': (0.005, 0.01),
}
#: what the simulated runs hold besides the box (a point)
SIM_BASE = {'position.latitude_deg': 45.0, 'sources.misalignment_arcsec': [20.0] * 3,
            'sources.accel_bias_ug': [30.0] * 3, 'sources.accel_scale_factor_ppm': [0.0] * 3,
            'sources.gyro_bias_dph': [0.005] * 3}
SIM_DT_S = 10.0
FIX_COV = np.diag([25.0, 25.0, 100.0])


# -- the box and its points ------------------------------------------------------------
def _gauss_markov_names(box):
    """Return the box's (sigma, tau) names: its last two (every box here ends with them)."""
    names = list(box)
    return (names[-2], names[-1]) if names[-1].endswith('correlation_time_s') else (None, None)


def box_points(box, *, every_corner=True):
    """Return every point the interval budget must overbound, ``{name: value}`` each.

    The corners of the box, and for a Gauss-Markov pair :data:`N_INTERIOR`
    log-spaced interior correlation times with the sigma at each end and
    the other sources at each corner (``every_corner=False``: all at their
    lower ends, or all at their upper ends; for the costlier replays).
    """
    names = list(box)
    points = [dict(zip(names, c)) for c in itertools.product(*(box[n] for n in names))]
    sigma, tau = _gauss_markov_names(box)
    if tau is None:
        return points
    others = [n for n in names if n not in (sigma, tau)]
    interior = np.geomspace(*box[tau], N_INTERIOR + 2)[1:-1]
    corners = (itertools.product(*(box[n] for n in others)) if every_corner
               else [[box[n][0] for n in others], [box[n][1] for n in others]])
    for t, s, c in itertools.product(interior, box[sigma], corners):
        points.append({**dict(zip(others, c)), sigma: s, tau: float(t)})
    return points


def interval_values(box, base):
    """Return the validated parameters with each source of ``box`` an interval."""
    values = dict(base)
    for name, (lo, hi) in box.items():
        values[name] = [lo] * 3
        values[name + '_max'] = [hi] * 3
    return validate(values)


def point_values(point, base):
    """Return the validated parameters with each source of ``point`` at that value."""
    return validate({**base, **{name: [value] * 3 for name, value in point.items()}})


#: the naive Gauss-Markov "overbounds" (the other sources at their upper ends)
AT_TAU_HI = 'sigma_hi at tau_hi'
AT_TAU_LO = 'sigma_hi at tau_lo without sqrt(tau_hi / tau_lo)'


def naive_points(box):
    """Return the naive overbounds of ``box``: :data:`AT_TAU_HI` and :data:`AT_TAU_LO`."""
    _, tau = _gauss_markov_names(box)
    upper = {name: hi for name, (_, hi) in box.items()}
    return {AT_TAU_HI: upper, AT_TAU_LO: {**upper, tau: box[tau][0]}}


def refuted_in(regime):
    """Return the naive overbounds the check must refute in ``regime``.

    Free, the long correlation time drives the larger drift (low
    frequencies), so :data:`AT_TAU_LO` falls short; with fixes the error
    between them also sees the high frequencies, where the short one is
    larger, so :data:`AT_TAU_HI` falls short too.
    """
    return (AT_TAU_LO,) if regime == 'free' else (AT_TAU_LO, AT_TAU_HI)


# -- budgets along a simulated trajectory ----------------------------------------------
@functools.lru_cache(maxsize=None)
def sim_trajectory():
    """80 kt with a speed-up and a 90-deg turn at 45 deg, 2 h in 10-s steps."""
    return turn_trajectory(7200.0, SIM_DT_S)


#: regime -> (fix.mode, fix steps): none; a reset every 10 min; a filter fix every 5 min
def _regimes(n):
    return {'free': ('reset', ()), 'reset': ('reset', tuple(range(60, n, 60))),
            'filter': ('filter', tuple(range(30, n, 30)))}


def sim_full_radii(values, regime):
    """Return the full model's 95 % radius at every step of :func:`sim_trajectory`."""
    traj = sim_trajectory()
    n = traj.dtheta_b.shape[0]
    mode, fixes = _regimes(n)[regime]
    model = FullModel(full_model_config(values), simplex_triad(), kin_at(traj, 0))
    steps = tuple(range(1, n + 1))
    covs, _ = propagate_model(model, traj, steps, fix_steps=fixes, fix_cov=FIX_COV, mode=mode)
    return np.array([horizontal_radius(covs[s][:2, :2], 0.95) for s in steps])


def sim_report_radii(values, regime):
    """Return the report engine's radius at every tick along :func:`sim_trajectory`.

    Heading and speed of the reference at 1 Hz (``engine_config`` builds the
    report model); a reset fix every 10 min in regime ``'reset'``.
    """
    traj = sim_trajectory()
    engine = BudgetEngine(engine_config(values))
    radii = []
    fix_every = {'free': None, 'reset': 600}[regime]
    for i, t in enumerate(np.arange(0.0, traj.time_s[-1] + 0.5, 1.0)):
        k = min(int(t // SIM_DT_S), traj.time_s.size - 1)
        snaps = list(engine.on_heading(t, float(traj.heading_rad[k])).snapshots)
        snaps += engine.on_speed(t, float(traj.speed_mps[k])).snapshots
        if fix_every and i and i % fix_every == 0:
            snaps += engine.on_fix(t, FIX_COV).snapshots
        radii += [s.radius_m for s in snaps]
    return np.array(radii)


# -- budgets along the bundled bag -----------------------------------------------------
class _Radii:
    """A replay sink keeping each snapshot's stamp and radius (full precision)."""

    def __init__(self):
        self.rows = []

    def write(self, snap):
        self.rows.append((snap.stamp_s, snap.radius_m))


@functools.lru_cache(maxsize=None)
def bag_params():
    """Return the bag's own parameters (its simulated IMU), a tick every 50 s."""
    return {**load_params(FIXES_BAG / 'navprop.yaml'), 'publish_rate_hz': 0.02}


def bag_radii(values):
    """Replay ``bags/fixes`` through the node's pipeline; return the radius at every tick."""
    sink = _Radii()
    with Bag(FIXES_BAG) as bag:
        Replayer(bag, tool_pipeline(values), {}, [sink]).run()
    stamps, radii = np.array(sink.rows).T
    return stamps, radii


# -- the comparison --------------------------------------------------------------------
def worst_ratio(upper, budgets):
    """Return the smallest ``upper / point`` over every point and tick, and where."""
    worst = (math.inf, None, None)
    for label, radii in budgets:
        assert radii.shape == upper.shape
        ratio = upper / radii
        i = int(np.argmin(ratio))
        if ratio[i] < worst[0]:
            worst = (float(ratio[i]), label, i)
    return worst


def check_overbound(box, radii_of, base, *, every_corner=True):
    """Return (worst interval/point ratio, where, {naive: its worst ratio}) of ``box``."""
    budgets = [(point, radii_of(point_values(point, base)))
               for point in box_points(box, every_corner=every_corner)]
    interval = radii_of(interval_values(box, base))
    naive = {name: worst_ratio(radii_of(point_values(p, base)), budgets)[0]
             for name, p in naive_points(box).items()} if _gauss_markov_names(box)[0] else {}
    return worst_ratio(interval, budgets), naive


def _assert_overbounds(label, worst, naive, refuted=()):
    """Interval >= every point at every tick; each naive overbound in ``refuted`` is not."""
    ratio, point, tick = worst
    print(f'{label}: min interval/point radius {ratio:.6f} (tick {tick}, point {point}); '
          + ', '.join(f'naive {k}: {v:.4f}' for k, v in naive.items()))
    assert ratio >= 1.0 - ROUNDING, f'{label}: below {point} at tick {tick}: {ratio}'
    for name in refuted:  # the mutants: the same check fails them
        assert naive[name] < 1.0 - REFUTED, f'{label}: the naive {name} passes'


# -- the tests -------------------------------------------------------------------------
@pytest.mark.parametrize('regime', ['free', 'reset', 'filter'])
def test_full_model_overbounds_the_gyro_box_on_a_simulated_run(regime):
    """Gyro constant, ARW and GM (sigma, tau) as intervals: interval >= every point."""
    values = {**SIM_BASE, 'fix.mode': 'filter' if regime == 'filter' else 'reset'}
    worst, naive = check_overbound(GYRO_BOX, lambda v: sim_full_radii(v, regime), values)
    _assert_overbounds(f'full, gyro box, sim, {regime}', worst, naive, refuted_in(regime))


@pytest.mark.parametrize('regime', ['free', 'reset', 'filter'])
def test_full_model_overbounds_the_accel_box_on_a_simulated_run(regime):
    """Accelerometer constant, VRW and GM (sigma, tau) as intervals: interval >= every point."""
    values = {**SIM_BASE, 'fix.mode': 'filter' if regime == 'filter' else 'reset'}
    worst, naive = check_overbound(ACCEL_BOX, lambda v: sim_full_radii(v, regime), values)
    _assert_overbounds(f'full, accel box, sim, {regime}', worst, naive,
                       refuted_in(regime))


@pytest.mark.parametrize('regime', ['free', 'reset'])
def test_report_model_overbounds_its_box_on_a_simulated_run(regime):
    """The report's four constant sources as intervals: interval >= every corner.

    Mutant: the budget with the gyro bias at its lower end (the others at
    their upper ends) falls below the upper corner.
    """
    base = {**SIM_BASE, 'model': 'report', 'publish_rate_hz': 0.1}
    radii_of = functools.partial(sim_report_radii, regime=regime)
    worst, _ = check_overbound(REPORT_BOX, radii_of, base)
    _assert_overbounds(f'report, sim, {regime}', worst, {})
    upper = {name: hi for name, (_, hi) in REPORT_BOX.items()}
    low_gyro = {**upper, 'sources.gyro_bias_dph': REPORT_BOX['sources.gyro_bias_dph'][0]}
    mutant = worst_ratio(radii_of(point_values(low_gyro, base)),
                         [('upper', radii_of(point_values(upper, base)))])[0]
    print(f'report, sim, {regime}: gyro bias at its lower end / upper corner: {mutant:.4f}')
    assert mutant < 1.0 - REFUTED


@pytest.mark.parametrize('mode', ['reset', 'filter'])
def test_full_model_overbounds_the_gyro_box_on_the_bundled_bag(mode):
    """``bags/fixes`` replayed (full model, its own IMU plus the gyro box), every tick."""
    base = {**bag_params(), 'fix.mode': mode}
    worst, naive = check_overbound(GYRO_BOX, lambda v: bag_radii(v)[1], base,
                                   every_corner=False)
    _assert_overbounds(f'full, gyro box, bags/fixes, {mode}', worst, naive,
                       refuted_in(mode))


def test_report_model_overbounds_its_box_on_the_bundled_bag():
    """``bags/fixes`` replayed with ``model: report`` and reset fixes, every tick."""
    base = {**bag_params(), 'model': 'report', 'fix.mode': 'reset'}
    worst, _ = check_overbound(REPORT_BOX, lambda v: bag_radii(v)[1], base)
    _assert_overbounds('report, bags/fixes, reset', worst, {})


# -- the pieces ------------------------------------------------------------------------
@pytest.mark.parametrize('name', ['sources.gyro_bias_dph',
                                  'sources.gyro_bias_correlation_time_s',
                                  'sources.velocity_random_walk_mps_per_sqrt_h'])
def test_an_upper_end_below_its_lower_end_is_refused_by_axis(name):
    """``sources.X_max[i]`` below ``sources.X[i]``: refused, naming the upper end and axis."""
    lo = 10.0 if name.endswith('correlation_time_s') else 0.01
    with pytest.raises(ConfigError, match=rf'^{name}_max\[1\]: .* below the lower end '
                                          rf'{name}\[1\]'):
        validate({name: [lo] * 3, name + '_max': [2 * lo, 0.5 * lo, 2 * lo]})
    # equal ends are an interval of width zero: accepted, and budgeted as the point
    values = validate({name: [lo] * 3, name + '_max': [lo] * 3})
    assert interval_sources(values) == (name,)
    assert overbounding_values(values) == overbounding_values(validate({name: [lo] * 3}))


@pytest.mark.parametrize('base', ['defaults', 'bag', 'sim'])
def test_the_overbound_of_a_point_set_is_the_set(base):
    """Without any ``_max`` the budget's parameters are the user's, unchanged."""
    values = {'defaults': lambda: validate(defaults()), 'bag': bag_params,
              'sim': lambda: point_values({name: hi for name, (_, hi) in GYRO_BOX.items()},
                                          SIM_BASE)}[base]()
    assert interval_sources(values) == ()
    assert overbounding_values(values) == values


def test_the_overbound_of_an_interval_box():
    """Each constant and white noise at its upper end; the GM pair at (sigma_hi r, tau_lo)."""
    both = {**GYRO_BOX, **ACCEL_BOX}
    values = overbounding_values(interval_values(both, SIM_BASE))
    for name in ('sources.gyro_bias_dph', 'sources.angle_random_walk_deg_per_sqrt_h',
                 'sources.accel_bias_ug', 'sources.velocity_random_walk_mps_per_sqrt_h'):
        assert values[name] == [both[name][1]] * 3
    for sigma, tau in (_gauss_markov_names(GYRO_BOX), _gauss_markov_names(ACCEL_BOX)):
        s_hi, (t_lo, t_hi) = both[sigma][1], both[tau]
        assert values[sigma] == pytest.approx([s_hi * math.sqrt(t_hi / t_lo)] * 3, rel=1e-15)
        assert values[tau] == [t_lo] * 3
    assert all(values[n + '_max'] == [0.0] * 3 for n in both)


def continuous_psd(sigma, tau, w):
    """Return the PSD ``2 s^2 tau / (1 + w^2 tau^2)`` of a stationary first-order GM."""
    return 2.0 * sigma ** 2 * tau / (1.0 + (w * tau) ** 2)


def discrete_psd(sigma, tau, dt, theta):
    """Return the PSD of the GM sampled at ``dt`` (AR(1), ``phi = exp(-dt / tau)``).

    ``x_k = phi x_{k-1} + e_k``, ``var e = s^2 (1 - phi^2)``:
    ``S(theta) = s^2 (1 - phi^2) / (1 - 2 phi cos(theta) + phi^2)``, ``theta`` in [0, pi],
    written without cancellation for ``dt << tau``: ``1 - phi = -expm1(-dt / tau)`` and
    ``1 - 2 phi cos(theta) + phi^2 = (1 - phi)^2 + 4 phi sin^2(theta / 2)``.
    """
    phi = np.exp(-dt / tau)
    one_minus = -np.expm1(-dt / tau)
    return sigma ** 2 * one_minus * (1.0 + phi) / (one_minus ** 2
                                                   + 4.0 * phi * np.sin(0.5 * theta) ** 2)


BOXES_1D = [(0.02, 0.05, 300.0, 3000.0), (10.0, 30.0, 120.0, 1200.0), (1.0, 1.0, 1.0, 1e5)]


@pytest.mark.parametrize('s_lo, s_hi, t_lo, t_hi', BOXES_1D)
def test_gauss_markov_overbound_dominates_every_psd_in_the_box(s_lo, s_hi, t_lo, t_hi):
    """Continuous PSD and the AR(1) PSD at several steps: the bound is above all of them.

    Over 60 correlation times (ends included), the sigma at both ends, 400
    frequencies from 1e-4/tau_hi to 1e3/tau_lo (and 0); sampled at steps from
    1e-3 tau_lo to 10 tau_hi. Mutants: ``sigma_hi`` at ``tau_hi`` falls below
    at high frequency, ``sigma_hi`` at ``tau_lo`` (no factor) at low frequency.
    """
    sigma_b, tau_b = gauss_markov_overbound([s_hi] * 3, [t_lo] * 3, [t_hi] * 3)
    assert sigma_b.shape == tau_b.shape == (3,)
    sb, tb = float(sigma_b[0]), float(tau_b[0])
    taus = np.geomspace(t_lo, t_hi, 60)[:, None]
    w = np.concatenate([[0.0], np.geomspace(1e-4 / t_hi, 1e3 / t_lo, 400)])[None, :]
    for s in (s_lo, s_hi):
        assert np.all(continuous_psd(sb, tb, w) >= continuous_psd(s, taus, w) * (1 - 1e-12))
    theta = np.concatenate([[0.0], np.geomspace(1e-6, math.pi, 300)])[None, :]
    for dt in (1e-3 * t_lo, 0.1 * t_lo, t_lo, math.sqrt(t_lo * t_hi), t_hi, 10 * t_hi):
        for s in (s_lo, s_hi):
            assert np.all(discrete_psd(sb, tb, dt, theta)
                          >= discrete_psd(s, taus, dt, theta) * (1 - 1e-12)), dt
    if t_hi > t_lo:
        box = continuous_psd(s_hi, taus, w)
        assert np.any(continuous_psd(s_hi, t_hi, w) < box * (1 - REFUTED))
        assert np.any(continuous_psd(s_hi, t_lo, w) < box * (1 - REFUTED))
        box_d = discrete_psd(s_hi, taus, 1.0, theta)
        assert np.any(discrete_psd(s_hi, t_hi, 1.0, theta) < box_d * (1 - REFUTED))
        assert np.any(discrete_psd(s_hi, t_lo, 1.0, theta) < box_d * (1 - REFUTED))


def test_gauss_markov_overbound_refuses_a_bad_interval():
    """``tau_lo <= 0`` or ``tau_hi < tau_lo``: a ConfigError naming the correlation times."""
    for lo, hi in ((0.0, 10.0), (100.0, 10.0)):
        with pytest.raises(ConfigError, match='correlation times'):
            gauss_markov_overbound([1.0] * 3, [lo] * 3, [hi] * 3)
