# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Protection level at an integrity risk against an independent 2-D Gaussian quantile.

The truth is ``test/support/gaussian_truth.py``: polar quadrature of the
bivariate normal outside the disc and Brent's root, none of it the
package's formula (an erf integral along the major axis).
"""

import math

import numpy as np
import pytest

from navprop_ros.core.errors import ConfigError
from navprop_ros.core.statistics.probability import horizontal_radius, protection_level

from gaussian_truth import quantile, tail

pytestmark = pytest.mark.colcon


def _rotated(s1, s2, angle):
    c, s = math.cos(angle), math.sin(angle)
    rot = np.array([[c, -s], [s, c]])
    return rot @ np.diag([s1 * s1, s2 * s2]) @ rot.T


@pytest.mark.parametrize('risk', [1e-5, 1e-7])
@pytest.mark.parametrize('ratio', [1.0, 0.999, 0.5, 0.1, 0.01])
def test_protection_level_is_the_gaussian_quantile(risk, ratio):
    """Circular to strongly elliptical (1:100), turned off the axes: within 1e-7 of the truth.

    Measured: within 1.2e-9 for axis ratios 0.1 to 1, within 2.5e-8 at 0.01.
    """
    s1 = 40.0
    cov = _rotated(s1, s1 * ratio, 0.7)
    truth = quantile(s1, s1 * ratio, risk, xtol=1e-15, rtol=1e-15)
    level = protection_level(cov, risk)
    assert level == pytest.approx(truth, rel=1e-7)
    # it is the tail it says: the risk to 1e-5 of itself
    assert tail(s1, s1 * ratio, level) == pytest.approx(risk, rel=1e-5)


@pytest.mark.parametrize('risk', [1e-5, 1e-7, 1e-9, 1e-12])
def test_circular_ratio_to_the_95_percent_radius(risk):
    """Equal variances: PL / R95 = sqrt(ln(1 / risk) / ln(20)) (Rayleigh), to 1e-9."""
    cov = np.diag([9.0, 9.0, 4.0])
    ratio = protection_level(cov, risk) / horizontal_radius(cov, 0.95)
    assert ratio == pytest.approx(math.sqrt(math.log(1.0 / risk) / math.log(20.0)), rel=1e-9)


def test_protection_level_exceeds_every_smaller_radius():
    """A smaller risk gives a larger radius, and each exceeds the 95 % radius."""
    cov = _rotated(30.0, 3.0, 1.2)
    levels = [protection_level(cov, r) for r in (1e-3, 1e-5, 1e-7, 1e-9)]
    assert horizontal_radius(cov, 0.95) < levels[0]
    assert all(a < b for a, b in zip(levels, levels[1:]))


def test_zero_covariance_and_refused_risks():
    """A zero covariance has a zero level; a risk outside [1e-12, 0.5) is refused, named."""
    assert protection_level(np.zeros((3, 3)), 1e-7) == 0.0
    for risk in (0.0, 1e-13, 0.5, math.nan):
        with pytest.raises(ConfigError, match='integrity.risk'):
            protection_level(np.eye(2), risk)
