# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""FullModel.start_from_navigator: the budget starts from a navigator's filter covariance."""

import numpy as np
import pytest

from navprop_ros.core.errors import ConfigError
from navprop_ros.core.frames.earth import G0
from navprop_ros.core.frames.rotations import mat_lb_from_heading
from navprop_ros.core.models.full_model import FULL_TERM_NAMES, FullModel, FullModelConfig
from navprop_ros.core.models.model import Kinematics

_BIAS = np.r_[3:6, 9:12]   # the accelerometer and gyro bias columns


def _kin():
    mat = mat_lb_from_heading(0.7)
    return Kinematics(heading_rad=0.7, speed_mps=2.0, mat_lb=mat, omega_ib_b=np.zeros(3),
                      f_ib_b=mat.T @ np.array([0.0, 0.0, G0]), temperature_c=None)


def _filter_covariance(seed=3):
    """Return a filter-like covariance: tilt strongly correlated with an accelerometer bias."""
    rng = np.random.default_rng(seed)
    sigma = np.r_[[0.05] * 3, [0.02] * 3, [2e-3, 2e-3, 2e-2], [5e-3] * 3, [1e-4] * 3]
    a = rng.normal(size=(15, 15)) * 0.3 + np.eye(15)
    a[9, 7] = a[7, 9] = 3.0    # tilt about north against the east accelerometer bias
    cov = a @ a.T
    d = sigma / np.sqrt(np.diag(cov))
    return cov * np.outer(d, d)


def _model():
    cfg = FullModelConfig(misalignment_arcsec=(360.0, 360.0, 1800.0),
                          accel_bias_ug=(2000.0,) * 3, gyro_bias_dph=(500.0,) * 3,
                          angle_random_walk_deg_per_sqrt_h=(0.3,) * 3, vertical_mode='baro_aided')
    return FullModel(cfg, np.eye(3), _kin())


def test_the_start_is_the_filters_navigation_covariance_and_cross_covariance():
    """At the start: the filter's (9, 9) block exactly, its bias cross-covariance exactly.

    The bias terms' variances are the diagonal D that dominates the filter's
    bias block, so the joint covariance minus the filter's is positive
    semi-definite: the budget never starts below the filter.
    """
    p = _filter_covariance()
    model = _model()
    model.start_from_navigator(p)
    assert np.allclose(model.nav_covariance(), p[:9, :9], rtol=1e-10, atol=1e-18)
    var = model.sigma[_BIAS] ** 2
    assert np.allclose(model.sens[:, _BIAS] * var[None, :], p[:9, 9:], rtol=1e-10, atol=1e-18)
    assert np.all(var >= np.diag(p[9:, 9:]))
    joint = np.block([[p[:9, :9], p[:9, 9:]], [p[9:, :9], np.diag(var)]])
    assert np.linalg.eigvalsh(joint - p).min() > -1e-15
    # the alignment terms are gone: the filter's covariance replaces them
    terms = model.term_nav_covariances()
    for name in ('misalignment_x', 'misalignment_z', 'initial_velocity'):
        assert not np.any(terms[FULL_TERM_NAMES.index(name)])


def test_the_bias_correlation_carries_into_the_outage():
    """Propagated 30 s, the correlated start gives the covariance of the joint propagation.

    The same model started with the bias terms made independent of the
    navigation error (no cross-covariance) predicts a different drift: the
    correlation is used, not dropped.
    """
    p = _filter_covariance()
    kin = _kin()
    with_corr, without = _model(), _model()
    with_corr.start_from_navigator(p)
    q = p.copy()
    q[:9, 9:] = q[9:, :9] = 0.0
    without.start_from_navigator(q)
    for m in (with_corr, without):
        for _ in range(30):
            m.propagate(1.0, kin)
    a, b = with_corr.position_covariance(), without.position_covariance()
    assert not np.allclose(a[:2, :2], b[:2, :2], rtol=0.05)


@pytest.mark.parametrize('bad', ['shape', 'asymmetric', 'negative', 'nan'])
def test_a_bad_covariance_is_refused(bad):
    """Not (15, 15), not symmetric, not positive semi-definite or not finite: ConfigError."""
    p = _filter_covariance()
    if bad == 'shape':
        p = p[:9, :9]
    elif bad == 'asymmetric':
        p[0, 1] += 1e-3
    elif bad == 'negative':
        p[0, 0] = -p[0, 0]
    else:
        p[3, 3] = np.nan
    with pytest.raises(ConfigError, match='navigator covariance'):
        _model().start_from_navigator(p)
