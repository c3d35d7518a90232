# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Exact horizontal radius of a 2-D Gaussian against closed forms and Monte Carlo."""

import math

import numpy as np
import pytest
from scipy.stats import norm

from navprop_ros.core.errors import ConfigError
from navprop_ros.core.statistics.probability import (containment_probability, horizontal_radii,
                                                     horizontal_radius)

pytestmark = pytest.mark.colcon


@pytest.mark.parametrize('p', [0.5, 0.95, 0.99])
def test_circular_closed_form(p):
    """Equal variances: r = sigma sqrt(-2 ln(1 - p)) (Rayleigh)."""
    assert horizontal_radius(np.eye(2) * 9.0, p) == pytest.approx(
        3.0 * math.sqrt(-2 * math.log(1 - p)), rel=1e-9)


def test_one_dimensional_limit():
    """A degenerate ellipse gives the two-sided 1-D quantile."""
    assert horizontal_radius(np.diag([4.0, 0.0]), 0.95) == pytest.approx(
        2.0 * norm.ppf(0.975), rel=1e-9)


def test_elliptical_against_monte_carlo():
    """A rotated 3:1 ellipse: the radius holds 95 % of 400k samples (+-0.2 %)."""
    rng = np.random.default_rng(7)
    cov = np.array([[5.0, 2.0], [2.0, 1.5]])
    radius = horizontal_radius(cov, 0.95)
    samples = rng.multivariate_normal([0.0, 0.0], cov, size=400_000)
    frac = np.mean(np.hypot(samples[:, 0], samples[:, 1]) <= radius)
    assert frac == pytest.approx(0.95, abs=0.002)
    # and it lies strictly between the 1-D and circular bounds of the major axis
    major = np.linalg.eigvalsh(cov)[-1]
    assert math.sqrt(major) * norm.ppf(0.975) < radius < math.sqrt(
        major * -2 * math.log(0.05))


def test_vectorised_probability_and_zero():
    """containment_probability broadcasts over stacks; zero covariance has radius 0."""
    covs = np.stack([np.eye(2), 4 * np.eye(2)])
    probs = containment_probability(covs, 2.0)
    np.testing.assert_allclose(probs, [1 - math.exp(-2.0), 1 - math.exp(-0.5)], rtol=1e-9)
    assert horizontal_radius(np.zeros((3, 3))) == 0.0
    with pytest.raises(ConfigError, match='strictly between'):
        horizontal_radius(np.eye(2), 1.0)


@pytest.mark.parametrize('p', [0.5, 0.95, 0.999])
def test_table_radii_hold_their_probability(p):
    """The table-only radii of a stack hold p within 1e-5 relative, circle and line included."""
    rng = np.random.default_rng(11)
    a = rng.standard_normal((300, 2, 2)) * 10 ** rng.uniform(-2, 4, (300, 1, 1))
    covs = np.concatenate([a @ np.swapaxes(a, 1, 2), [np.eye(2) * 4.0, np.diag([9.0, 0.0])]])
    radii = horizontal_radii(covs, p)
    exact = np.array([horizontal_radius(c, p) for c in covs])
    np.testing.assert_allclose(radii, exact, rtol=1e-5)
    assert radii[-2] == pytest.approx(2.0 * math.sqrt(-2 * math.log(1 - p)), rel=1e-12)
    assert radii[-1] == pytest.approx(3.0 * norm.ppf(0.5 + 0.5 * p), rel=1e-12)
    np.testing.assert_allclose(containment_probability(covs[:-1], exact[:-1]), p, atol=2e-7)


@pytest.mark.parametrize('p', [0.01, 0.3, 0.95, 0.999])
@pytest.mark.parametrize('ratio', [2e-6, 3e-4, 0.01, 0.3, 0.9])
def test_exact_radius_to_rounding(p, ratio):
    """The exact radius is the root of the exact probability to 1e-12 relative (thin ones too).

    The table's start is refined by Halley steps until the last is below 1e-6
    of the radius: the error left must be at rounding, not the step's size,
    so the probability (the broadcasting quadrature) brackets ``p`` between
    ``r (1 - 1e-12)`` and ``r (1 + 1e-12)``.
    """
    s1, angle = 40.0, 0.7
    rot = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    cov = rot @ np.diag([s1 ** 2, (ratio * s1) ** 2]) @ rot.T
    radius = horizontal_radius(cov, p)
    below, at, above = containment_probability(
        np.stack([cov] * 3), radius * np.array([1.0 - 1e-12, 1.0, 1.0 + 1e-12]))
    assert below < p < above
    assert at == pytest.approx(p, abs=1e-14)


@pytest.mark.parametrize('p', [0.01, 0.3, 0.95, 0.999])
def test_circular_radius_to_rounding(p):
    """Equal variances: the Rayleigh closed form to 1e-12 relative."""
    assert horizontal_radius(np.eye(2) * 2.5, p) == pytest.approx(
        math.sqrt(2.5) * math.sqrt(-2 * math.log1p(-p)), rel=1e-12)
