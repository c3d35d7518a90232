# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Monte Carlo statistics and model mutants for the tests against the strapdown truth.

Tolerances come from the Monte Carlo's own noise: with ``N`` runs, the 95 %
radius of the sample covariance may differ from the model's by 3 standard
errors of its estimate (a bootstrap over the runs, about 3 % at N = 2000),
and the share of runs inside the model's 95 % radius must be 95 % +- 3
standard errors (``sqrt(0.95 * 0.05 / N)``, 1.5 % at N = 2000). The
mean NEES ``e^T P^-1 e`` of the runs, chi-square with ``k`` degrees of
freedom for a right model, must be ``k`` +- 3 standard errors
(``sqrt(2 k / N)``): it also sees a covariance of the right size with the
wrong shape or orientation.
"""

import dataclasses
from dataclasses import dataclass
import math

import numpy as np

from navprop_ros.core.models.full_model import FullModel, FullPhysics
from navprop_ros.core.models.model import Kinematics
from navprop_ros.core.sensors.units import KNOT
from navprop_ros.core.statistics.probability import horizontal_radius
from navprop_ros.core.truth.strapdown import generate_trajectory, Leg, rotvec_to_mat

P95 = 0.95


def turn_trajectory(duration_s, dt_s):
    """80 kt at 45 deg with a speed-up and a 90-deg turn, ``duration_s`` long in ``dt_s`` steps.

    60 s at rest heading 50 deg, 80 s of speed-up to 80 kt, 30 min straight, a 3-deg/s turn
    of 30 s, then straight to the end.
    """
    legs = [Leg(60.0), Leg(80.0, accel_mps2=80 * KNOT / 80.0), Leg(1800.0),
            Leg(30.0, turn_rate_dps=3.0), Leg(duration_s - 1970.0)]
    return generate_trajectory(legs, dt_s=dt_s, lat_deg=45.0, heading_deg=50.0)


def kin_at(traj, k, temperature=None):
    """Return the kinematics of step ``k`` (mean attitude, measured rate and force)."""
    mat = traj.mat_lb[k] @ rotvec_to_mat(0.5 * traj.dtheta_b[k])
    return Kinematics(heading_rad=0.5 * (traj.heading_rad[k] + traj.heading_rad[k + 1]),
                      speed_mps=0.5 * (traj.speed_mps[k] + traj.speed_mps[k + 1]),
                      mat_lb=mat, omega_ib_b=traj.dtheta_b[k] / traj.dt_s,
                      f_ib_b=traj.dv_b[k] / traj.dt_s, temperature_c=temperature)


def propagate_model(model, traj, out_steps, *, temps=None, fix_steps=(), fix_cov=None,
                    mode='reset', relinearise_every=60, stationary=False):
    """Propagate ``model`` along ``traj`` with fixes; return ({step: nav cov}, gains).

    ``gains`` holds the filter's (9, 2) gain at each fix (``mode='filter'``),
    for the Monte Carlo's navigators. ``stationary``: the kinematics are
    constant, so one exact step spans the gap between events.
    """
    events = sorted(set(out_steps) | set(fix_steps))
    covs, gains, k = {}, [], 0
    for event in events:
        while k < event:
            span = event - k if stationary else 1
            if not stationary and k % relinearise_every == 0:
                model.set_position(traj.lat[k], traj.alt[k])
            temp = None if temps is None else temps[k]
            model.propagate(span * traj.dt_s, kin_at(traj, k, temp))
            k += span
        if event in fix_steps:
            if mode == 'filter':
                gains.append(model.fix_gain(np.asarray(fix_cov)[:2, :2]))
            model.reset_position(fix_cov, mode=mode)
        if event in out_steps:
            covs[event] = model.nav_covariance()
    return covs, gains


@dataclass(frozen=True)
class Agreement:
    """The model's 95 % radius against a Monte Carlo's, with the MC's noise."""

    radius_model: float
    radius_mc: float
    radius_se: float
    containment: float
    containment_se: float
    nees: float
    dof: int
    n_runs: int

    @property
    def radius_ok(self) -> bool:
        """Return whether the radii agree within 3 standard errors of the MC estimate."""
        return abs(self.radius_model - self.radius_mc) <= 3.0 * self.radius_se

    @property
    def containment_ok(self) -> bool:
        """Return whether 95 % +- 3 SE of the runs lie inside the model radius."""
        return abs(self.containment - P95) <= 3.0 * self.containment_se

    @property
    def nees_ok(self) -> bool:
        """Return whether the mean NEES is within 3 standard errors of its dof."""
        return abs(self.nees - self.dof) <= 3.0 * math.sqrt(2.0 * self.dof / self.n_runs)

    @property
    def ok(self) -> bool:
        """Return whether all three criteria hold."""
        return self.radius_ok and self.containment_ok and self.nees_ok

    def __str__(self) -> str:
        return (f'radius model {self.radius_model:.2f} m, MC {self.radius_mc:.2f} '
                f'+- {self.radius_se:.2f} m (rel {self.radius_model / self.radius_mc - 1:+.2%}, '
                f'3 SE {3 * self.radius_se / self.radius_mc:.2%}); containment '
                f'{self.containment:.2%} +- {3 * self.containment_se:.2%}; mean NEES '
                f'{self.nees:.3f} ({self.dof} +- {3 * math.sqrt(2 * self.dof / self.n_runs):.3f})')


def _radius(err, cov=None):
    """Return the 95 % radius of the 1-D or 2-D Gaussian of ``cov`` (sample's if None)."""
    if cov is None:
        cov = err.T @ err / err.shape[0]
    cov = np.atleast_2d(cov)
    if cov.shape == (1, 1):
        return 1.959963984540054 * math.sqrt(cov[0, 0])
    return horizontal_radius(cov, P95)


def agreement(err, cov_model, *, seed=0, n_boot=300):
    """Compare runs ``err`` (N, k), k = 1 or 2, with the model's covariance (k, k)."""
    err = np.asarray(err, float).reshape(len(err), -1)
    n = err.shape[0]
    r_model = _radius(err, cov_model)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, n, size=(n_boot, n))
    boot = [_radius(err[i]) for i in idx]
    inside = np.mean(np.linalg.norm(err, axis=1) <= r_model)
    cov = np.atleast_2d(cov_model)
    nees = float(np.mean(np.einsum('ni,ij,nj->n', err, np.linalg.inv(cov), err)))
    return Agreement(radius_model=r_model, radius_mc=_radius(err), radius_se=float(np.std(boot)),
                     containment=float(inside), containment_se=math.sqrt(P95 * (1 - P95) / n),
                     nees=nees, dof=err.shape[1], n_runs=n)


class MutantPhysics(FullPhysics):
    """The full model's physics with one term changed; see :class:`Mutant`.

    Not fused: every step's matrices come from these methods.
    """

    fused = False

    def __init__(self, *, drop=(), no_gravity_gradient=False, frozen_mat_lb=None,
                 no_gyrocompass=False, position_only_gain=False):
        self._drop = tuple(drop)
        self._no_gradient = no_gravity_gradient
        self._frozen = frozen_mat_lb
        self._no_gyrocompass = no_gyrocompass
        self._position_only = position_only_gain

    def system_matrix(self, model, kin):
        """Return ``F`` with the dropped entries zeroed."""
        a = model.system_matrix(kin)
        for i, j in self._drop:
            a[i, j] = 0.0
        if self._no_gradient:
            a[5, 2] -= 2.0 * model.gravity / model.r_e
        return a

    def _sensor_kin(self, kin):
        if self._frozen is None:
            return kin
        return dataclasses.replace(kin, mat_lb=self._frozen)

    def input_matrix(self, model, kin):
        """Return the source inputs, with the mutation's sensor axes."""
        return model.input_matrix(self._sensor_kin(kin))

    def noise_system(self, model, kin, f_nav):
        """Return the noise systems, with the mutation's sensor axes."""
        return model.noise_system(self._sensor_kin(kin), f_nav)

    def alignment_tilt(self, model, kin, accel_l, gyro_l):
        """Return the alignment tilt, without gyrocompassing if so mutated."""
        phi = model.alignment_tilt(kin, accel_l, gyro_l)
        if self._no_gyrocompass:
            phi[..., 2] = 0.0
        return phi

    def fix_gain(self, model, r):
        """Return the gain, without its velocity and tilt rows if so mutated."""
        gain = model.fix_gain(r)
        if self._position_only:
            gain[3:] = 0.0
        return gain


class Mutant:
    """The full model with one physical term removed (to show a test can fail).

    A :class:`~navprop_ros.core.models.full_model.FullModel` built with a
    :class:`MutantPhysics`, and what a navigator does around it; every other
    attribute is the model's.

    ``drop``: entries ``(i, j)`` of the system matrix set to zero;
    ``no_gyrocompass``: self-alignment without the gyrocompassing azimuth;
    ``restart_at_fix``: a fix also zeroes velocity and tilt (the old restart);
    ``no_fix_noise``: the filter's update without ``K R K^T``;
    ``no_gravity_gradient``: the vertical channel without ``2 g / R``;
    ``position_only_gain``: the filter's gain without the velocity and tilt
    rows (their correlation with the position error ignored);
    ``frozen_sensor_axes``: the sensor errors stay resolved along the level
    axes of the alignment attitude (a turn does not turn them);
    ``no_initial_velocity``: alignment without the initial velocity error
    (its columns scaled by 1e-6, so that the covariance stays invertible).
    """

    def __init__(self, config, mat_bs, kin, *, drop=(), no_gyrocompass=False,
                 restart_at_fix=False, no_fix_noise=False, no_gravity_gradient=False,
                 position_only_gain=False, frozen_sensor_axes=False, no_initial_velocity=False):
        self.physics = MutantPhysics(
            drop=drop, no_gravity_gradient=no_gravity_gradient,
            frozen_mat_lb=np.asarray(kin.mat_lb, float) if frozen_sensor_axes else None,
            no_gyrocompass=no_gyrocompass, position_only_gain=position_only_gain)
        self._no_initial_velocity = no_initial_velocity
        self._restart = restart_at_fix
        self._no_fix_noise = no_fix_noise
        self.model = FullModel(config, mat_bs, kin, physics=self.physics)
        self._aligned()

    def __getattr__(self, name):
        return getattr(self.model, name)

    def _aligned(self):
        if self._no_initial_velocity:
            self.model.sens[:, 21:24] *= 1e-6

    def realign(self, kin):
        """Align, without the initial velocity error's columns if so mutated."""
        self.model.realign(kin)
        self._aligned()

    def fix_gain(self, r):
        """Return the gain the mutant's filter uses."""
        return self.physics.fix_gain(self.model, r)

    def reset_position(self, cov_pos_m2, *, mode='reset'):
        """Apply the fix, then the mutation."""
        model = self.model
        cov = np.asarray(cov_pos_m2, float)
        model.reset_position(cov * (1e-12 if self._no_fix_noise else 1.0), mode=mode)
        if self._restart:
            model.sens[3:9] = 0.0
            model.noise_cov[:, 3:9, :] = 0.0
            model.noise_cov[:, :, 3:9] = 0.0
