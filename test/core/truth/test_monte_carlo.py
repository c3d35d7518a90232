# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The error models against a Monte Carlo of navigators: tests that can fail.

Each case runs N sampled navigators through the nonlinear WGS-84 strapdown
mechanisation (:mod:`navprop_ros.core.truth.monte_carlo`) and compares the model's
95 % radius with the tolerances of the Monte Carlo's own noise
(``test/support/mc_support.py``). Each case also shows that the comparison fails
when one physical term is removed from the model (a mutant), so a pass means
something. The Monte Carlo of a case runs once per session (cached).
"""

import dataclasses
import functools

import numpy as np
import pytest

from navprop_ros.core.sensors.triad import simplex_triad
from navprop_ros.core.models.full_model import FullModel, FullModelConfig
from navprop_ros.core.truth.monte_carlo import BaroLoop, FixPlan, run_monte_carlo
from navprop_ros.core.sensors.sources import REPORT_TEST_VALUES
from navprop_ros.core.truth.strapdown import Leg, generate_trajectory, sample_imu_errors
from navprop_ros.core.sensors.units import KNOT, MINUTE

from mc_support import agreement, kin_at, Mutant, propagate_model

pytestmark = pytest.mark.slow
N_RUNS = 2000
FIX_SIGMA_M = 5.0
FIX_COV = np.diag([FIX_SIGMA_M ** 2, FIX_SIGMA_M ** 2, 100.0])
REPORT_CFG = FullModelConfig.from_coefficients(REPORT_TEST_VALUES, latitude_deg=45.0)


@dataclasses.dataclass(frozen=True)
class Case:
    """A Monte Carlo, and how to propagate a model along it."""

    cfg: FullModelConfig
    traj: object
    mat_bs: np.ndarray
    out_steps: tuple
    pos_err: np.ndarray
    fix_steps: tuple = ()
    mode: str = 'reset'
    temps: np.ndarray = None
    stationary: bool = False
    rows: tuple = (0, 1)

    def model_covs(self, cls=FullModel, **mutation):
        """Return the model's covariances at the output steps (and the filter gains)."""
        temp = None if self.temps is None else self.temps[0]
        model = cls(self.cfg, self.mat_bs, kin_at(self.traj, 0, temp), **mutation)
        return propagate_model(model, self.traj, self.out_steps, temps=self.temps,
                               fix_steps=self.fix_steps, fix_cov=FIX_COV, mode=self.mode,
                               stationary=self.stationary)

    def agreements(self, cls=FullModel, **mutation):
        """Return the :class:`Agreement` at each output step."""
        covs, _ = self.model_covs(cls, **mutation)
        rows = list(self.rows)
        return [agreement(self.pos_err[:, i][:, rows], covs[s][np.ix_(rows, rows)], seed=i)
                for i, s in enumerate(self.out_steps)]


def _run(cfg, traj, mat_bs, out_steps, seed, *, fix_steps=(), mode='reset', temps=None,
         stationary=False, alignment='optical', baro=None, rows=(0, 1)):
    rng = np.random.default_rng(seed)
    errors = sample_imu_errors(cfg, N_RUNS, rng)
    case = Case(cfg=cfg, traj=traj, mat_bs=mat_bs, out_steps=tuple(out_steps), pos_err=None,
                fix_steps=tuple(fix_steps), mode=mode, temps=temps, stationary=stationary,
                rows=rows)
    plan = None
    if fix_steps:
        _, gains = case.model_covs()
        plan = FixPlan(steps=tuple(fix_steps), mode=mode, sigma_m=(FIX_SIGMA_M, FIX_SIGMA_M),
                       gains=tuple(gains))
    result = run_monte_carlo(traj, mat_bs, errors, rng, output_steps=out_steps,
                             alignment=alignment, temperature_c=temps, fixes=plan, baro=baro)
    return dataclasses.replace(case, pos_err=result.pos_err)


def _check(case, label, **mutation):
    got = case.agreements(**({'cls': Mutant, **mutation} if mutation else {}))
    for s, a in zip(case.out_steps, got):
        print(f'{label} t={s * case.traj.dt_s / MINUTE:.0f} min: {a}')
    return got


# -- the cases ------------------------------------------------------------------------
@functools.lru_cache(maxsize=None)
def free_inertial_24h():
    """Stationary at 45 deg for 24 h with earth rate: the 24-h and Foucault modes."""
    cfg = FullModelConfig(misalignment_arcsec=20, accel_bias_ug=30, gyro_bias_dph=0.01,
                          angle_random_walk_deg_per_sqrt_h=0.003, latitude_deg=45.0)
    traj = generate_trajectory([Leg(24 * 3600.0)], dt_s=60.0, lat_deg=45.0)
    return _run(cfg, traj, simplex_triad(), (360, 720, 1440), 101, stationary=True)


@functools.lru_cache(maxsize=None)
def cruise_with_fix(mode, fix_min, out_min):
    """80 kt with the report's test values, one fix (reset or filter)."""
    dt = 10.0
    legs = [Leg(60.0), Leg(80.0, accel_mps2=80 * KNOT / 80.0), Leg(max(out_min) * 60.0 - 140.0)]
    traj = generate_trajectory(legs, dt_s=dt, lat_deg=45.0, heading_deg=50.0)
    steps = tuple(int(m * 60 / dt) for m in out_min)
    return _run(REPORT_CFG, traj, simplex_triad(), steps, 202 + fix_min,
                fix_steps=(int(fix_min * 60 / dt),), mode=mode)


@functools.lru_cache(maxsize=None)
def self_alignment():
    """Self-aligned at rest (levelling, gyrocompassing), then away with a turn."""
    cfg = FullModelConfig(misalignment_arcsec=5, accel_bias_ug=50, gyro_bias_dph=0.01,
                          accel_scale_factor_ppm=100, gyro_scale_factor_ppm=100,
                          alignment_mode='self', latitude_deg=45.0)
    legs = [Leg(120.0), Leg(60.0, accel_mps2=0.5), Leg(600.0), Leg(30.0, turn_rate_dps=3.0),
            Leg(2790.0)]
    traj = generate_trajectory(legs, dt_s=5.0, lat_deg=45.0, heading_deg=20.0)
    return _run(cfg, traj, simplex_triad(), (360, 720), 303, alignment='self')


@functools.lru_cache(maxsize=None)
def baro_aided():
    """Baro-inertial vertical channel: 1 h at 80 kt, a loop of 300 s (2-s steps).

    The loop's damping is integrated to first order in the step (about
    ``k1 dt / 4`` on the height at 10-s steps); 2-s steps keep that at 0.2 %.
    """
    cfg = FullModelConfig(accel_bias_ug=20, misalignment_arcsec=10,
                          velocity_random_walk_mps_per_sqrt_h=0.02, vertical_mode='baro_aided',
                          baro_sigma_m=3.0, baro_correlation_time_s=600.0,
                          baro_loop_time_constant_s=300.0, latitude_deg=45.0)
    traj = generate_trajectory([Leg(3600.0)], dt_s=2.0, lat_deg=45.0, heading_deg=70.0,
                               speed_mps=80 * KNOT)
    baro = BaroLoop(sigma_m=3.0, correlation_time_s=600.0, loop_time_constant_s=300.0)
    return _run(cfg, traj, simplex_triad(), (900, 1800), 404, baro=baro, rows=(2,))


@functools.lru_cache(maxsize=None)
def manoeuvring_2h():
    """2 h with turns and speed changes, every source, a temperature ramp."""
    cfg = FullModelConfig(misalignment_arcsec=30, accel_bias_ug=50, accel_scale_factor_ppm=200,
                          gyro_bias_dph=0.01, gyro_scale_factor_ppm=200,
                          angle_random_walk_deg_per_sqrt_h=0.005,
                          velocity_random_walk_mps_per_sqrt_h=0.02,
                          gyro_bias_instability_dph=0.005, gyro_bias_correlation_time_s=900,
                          accel_bias_instability_ug=20, accel_bias_correlation_time_s=600,
                          rate_random_walk_dph_per_sqrt_h=0.003,
                          accel_bias_random_walk_ug_per_sqrt_h=5,
                          accel_bias_temp_coeff_ug_per_degc=5,
                          gyro_bias_temp_coeff_dph_per_degc=0.002, latitude_deg=45.0)
    legs = []
    for i in range(4):
        legs += [Leg(1200.0), Leg(30.0 if i % 2 == 0 else 60.0, turn_rate_dps=3.0 if i % 2 == 0
                                  else -3.0),
                 Leg(20.0, accel_mps2=0.5 if i % 2 == 0 else -0.5), Leg(500.0)]
    legs.append(Leg(7200.0 - sum(leg.duration_s for leg in legs)))
    traj = generate_trajectory(legs, dt_s=5.0, lat_deg=45.0, heading_deg=10.0, speed_mps=30.0)
    temps = 20.0 + 6.0 * np.minimum(traj.time_s[:-1] / 3600.0, 1.0)
    return _run(cfg, traj, simplex_triad(), (720, 1440), 505, temps=temps)


@functools.lru_cache(maxsize=None)
def initial_velocity():
    """80 kt at 45 deg for 1 h with only an initial velocity error (0.5, 0.3 m/s E, N)."""
    cfg = FullModelConfig(initial_velocity_mps=(0.5, 0.3, 0.0), latitude_deg=45.0)
    traj = generate_trajectory([Leg(3600.0)], dt_s=10.0, lat_deg=45.0, heading_deg=30.0,
                               speed_mps=80 * KNOT)
    return _run(cfg, traj, simplex_triad(), (60, 150, 360), 606)


CASES = {
    'free_inertial_24h': (free_inertial_24h, {'drop': [(8, 3)]}),
    'self_alignment': (self_alignment, {'no_gyrocompass': True}),
    'reset_fix': (lambda: cruise_with_fix('reset', 30, (35, 50, 72)), {'restart_at_fix': True}),
    'filter_fix': (lambda: cruise_with_fix('filter', 30, (35, 50, 72)),
                   {'position_only_gain': True}),
    'baro_aided': (baro_aided, {'no_gravity_gradient': True}),
    'manoeuvring_2h': (manoeuvring_2h, {'frozen_sensor_axes': True}),
    'initial_velocity': (initial_velocity, {'no_initial_velocity': True}),
}


@pytest.mark.parametrize('name', list(CASES))
def test_model_agrees_with_monte_carlo(name):
    """Radius within 3 SE of the MC's and containment 95 % +- 3 SE at every output."""
    case = CASES[name][0]()
    for a in _check(case, name):
        assert a.ok, f'{name}: {a}'


@pytest.mark.parametrize('name', list(CASES))
def test_mutant_fails_the_monte_carlo(name):
    """The same check rejects the model with one physical term removed."""
    factory, mutation = CASES[name]
    got = _check(factory(), f'{name} mutant', **mutation)
    assert not all(a.ok for a in got), f'{name}: the mutant {mutation} passes'


def test_reset_fix_at_42_min_radius_at_84_min():
    """The figure of docs/physics.md: reset at 42 min, 95 % radius at 84 min within 3 %."""
    case = cruise_with_fix('reset', 42, (84,))
    (a,) = _check(case, 'reset at 42 min')
    assert a.ok
    assert a.radius_model == pytest.approx(a.radius_mc, rel=0.03)
    print(f'report test values, 80 kt, 45 deg, reset at 42 min: radius at 84 min '
          f'{a.radius_model / 0.3048:.0f} ft (model) vs {a.radius_mc / 0.3048:.0f} ft (MC)')


def test_reset_regrows_faster_than_a_fresh_alignment():
    """5 min after a reset at 30 min the MC's radius beats a fresh alignment's 5-min radius."""
    case = cruise_with_fix('reset', 30, (35, 50, 72))
    traj = case.traj
    start = case.fix_steps[0]
    kin = kin_at(traj, start)
    fresh = FullModel(dataclasses.replace(REPORT_CFG, initial_position_sigma_m=(
        FIX_SIGMA_M, FIX_SIGMA_M, 10.0)), case.mat_bs, kin)
    fresh.propagate(5 * MINUTE, kin)
    mc = agreement(case.pos_err[:, 0, :2], fresh.position_covariance()[:2, :2])
    assert mc.radius_mc > 2.0 * mc.radius_model
