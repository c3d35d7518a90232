# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""One covariance at least each of several: the Loewner bound the engine publishes with shadows.

Closed forms: diagonal covariances give the element-wise maximum; one that
holds the other is returned as it is. Random covariances (hypothesis): the
bound minus each is positive semidefinite, its trace is at most the sum of
the traces (Weyl), and the 95 % radius of its horizontal block holds each
one's.
"""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from navprop_ros.core.statistics.dominance import dominating_covariance
from navprop_ros.core.statistics.probability import horizontal_radius

pytestmark = pytest.mark.colcon


def _min_excess(big, small):
    """Smallest eigenvalue of ``big - small`` relative to the largest of ``big``."""
    return np.linalg.eigvalsh(big - small)[0] / np.linalg.eigvalsh(big)[-1]


def test_diagonal_covariances_give_the_element_wise_maximum():
    """diag(4, 1, 2) and diag(1, 9, 2): diag(4, 9, 2), exactly."""
    a, b = np.diag([4.0, 1.0, 2.0]), np.diag([1.0, 9.0, 2.0])
    np.testing.assert_allclose(dominating_covariance([a, b]), np.diag([4.0, 9.0, 2.0]),
                               rtol=1e-14, atol=1e-14)


def test_a_covariance_that_holds_the_other_is_returned():
    """B = A + a PSD term: B (either order); one covariance: the same array."""
    rng = np.random.default_rng(3)
    root = rng.standard_normal((3, 3))
    a = root @ root.T
    extra = np.outer([1.0, -2.0, 0.5], [1.0, -2.0, 0.5])
    b = a + extra
    np.testing.assert_allclose(dominating_covariance([a, b]), b, rtol=1e-12)
    np.testing.assert_allclose(dominating_covariance([b, a]), b, rtol=1e-12)
    assert dominating_covariance([a]) is a
    with pytest.raises(ValueError, match='at least one'):
        dominating_covariance([])


def test_crossing_ellipses_are_both_held_and_the_radius_grows():
    """Two 10:1 ellipses at right angles: the bound is the circle of the major axis."""
    a = np.diag([100.0, 1.0])
    rot = np.array([[0.0, -1.0], [1.0, 0.0]])
    b = rot @ a @ rot.T
    bound = dominating_covariance([a, b])
    np.testing.assert_allclose(bound, np.diag([100.0, 100.0]), rtol=1e-13)
    assert horizontal_radius(bound) > horizontal_radius(a) * 1.2


@st.composite
def _covariances(draw):
    n = draw(st.sampled_from([2, 3, 6]))
    count = draw(st.integers(2, 4))
    seed = draw(st.integers(0, 2 ** 32 - 1))
    rng = np.random.default_rng(seed)
    covs = []
    for _ in range(count):
        root = rng.standard_normal((n, n)) * 10.0 ** rng.uniform(-3, 3, size=n)
        rank = draw(st.integers(1, n))  # singular ones too (a fix's zero variances)
        covs.append(root[:, :rank] @ root[:, :rank].T)
    return covs


@settings(max_examples=200, deadline=None)
@given(_covariances())
def test_the_bound_holds_each_covariance_in_every_direction(covs):
    """L - C PSD for each C (to 1e-12 of L's scale); trace at most the sum; radii held."""
    bound = dominating_covariance(covs)
    np.testing.assert_allclose(bound, bound.T, rtol=0, atol=1e-12 * np.abs(bound).max())
    for cov in covs:
        assert _min_excess(bound, cov) > -1e-12
    assert np.trace(bound) <= sum(np.trace(c) for c in covs) * (1 + 1e-12)
    radius = horizontal_radius(bound[:2, :2])
    assert radius >= max(horizontal_radius(c[:2, :2]) for c in covs) * (1 - 1e-9)
