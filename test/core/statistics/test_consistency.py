# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Containment and NEES: one implementation for the consistency check and the outage test."""

import math

import numpy as np
import pytest

from navprop_ros.core.statistics.consistency import Epoch, error_statistics, evaluate
from navprop_ros.core.statistics.probability import horizontal_radius


def _draws(shape, seed=3):
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(*shape, 2, 2))
    cov = a @ np.swapaxes(a, -1, -2) + 0.05 * np.eye(2)
    error = np.einsum('...ij,...j->...i', np.linalg.cholesky(cov), rng.normal(size=(*shape, 2)))
    return error, cov


def test_error_statistics_per_element():
    """Each error's radius, containment and NEES, over any leading shape."""
    error, cov = _draws((4, 3))
    stats = error_statistics(error, cov, 0.9)
    assert stats.nees.shape == stats.radius_m.shape == stats.inside.shape == (4, 3)
    for idx in np.ndindex(4, 3):
        e, c = error[idx], cov[idx]
        assert stats.radius_m[idx] == horizontal_radius(c, 0.9)
        assert stats.error_m[idx] == math.hypot(*e)
        assert stats.nees[idx] == pytest.approx(e @ np.linalg.inv(c) @ e, rel=1e-12)
        assert stats.inside[idx] == (math.hypot(*e) <= horizontal_radius(c, 0.9))


def test_evaluate_counts_what_error_statistics_finds():
    """The containment and mean NEES of evaluate are those of error_statistics."""
    error, cov = _draws((400,))
    result = evaluate([Epoch(float(k), e, c) for k, (e, c) in enumerate(zip(error, cov))], 0.95)
    stats = error_statistics(error, cov, 0.95)
    assert result.epochs == 400
    assert result.inside == int(stats.inside.sum())
    assert result.mean_nees == float(np.mean(stats.nees))
    # errors drawn from the covariances: a consistent prediction
    lo, hi = result.nees_interval
    assert lo <= result.mean_nees <= hi
    assert 'consistent' in result.describe()


def test_no_epochs():
    """Without epochs: NaN statistics and a line that says so."""
    result = evaluate([], 0.95)
    assert result.epochs == 0 and math.isnan(result.containment)
    assert result.describe() == 'consistency: no reference epochs'
