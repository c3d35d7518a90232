# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The sliding-window verdict against the closed-form chi-square of 2N degrees of freedom.

For an even number ``2N`` of degrees of freedom the chi-square distribution
function has a closed form, ``P(X <= x) = 1 - exp(-x/2) sum_{k<N} (x/2)^k / k!``
(the Erlang distribution), so the interval and the verdicts are checked
without scipy.
"""

import math

import numpy as np
import pytest

from navprop_ros.core.statistics.consistency_window import (ConsistencyWindow, nees_interval,
                                                            radius_scale)
from navprop_ros.core.statistics.probability import horizontal_radius


def chi2_cdf_even(x: float, dof: int) -> float:
    """Return the chi-square distribution function of an even ``dof`` at ``x``, closed form."""
    half = x / 2.0
    term, total = 1.0, 1.0
    for k in range(1, dof // 2):
        term *= half / k
        total += term
    return 1.0 - math.exp(-half) * total


def _fill(window: ConsistencyWindow, nees: float, count: int, fix_sigma: float = 0.0) -> None:
    """Add ``count`` innovations of NEES ``nees`` (budget I, fix ``fix_sigma``^2 I)."""
    cov = np.eye(2)
    r = fix_sigma ** 2 * np.eye(2)
    for k in range(count):
        angle = 0.7 * k
        d = math.sqrt(nees * (1.0 + fix_sigma ** 2)) * np.array([math.cos(angle), math.sin(angle)])
        window.add(window.innovation(float(k), d, cov, r))


@pytest.mark.parametrize('n', [1, 2, 5, 20, 57, 200])
def test_interval_is_the_closed_form_chi_square_95_percent(n):
    """N * the interval's ends are the 2.5 % and 97.5 % points of chi-square with 2N dof."""
    lo, hi = nees_interval(n)
    assert chi2_cdf_even(n * lo, 2 * n) == pytest.approx(0.025, abs=1e-9)
    assert chi2_cdf_even(n * hi, 2 * n) == pytest.approx(0.975, abs=1e-9)
    assert lo < 2.0 < hi
    from scipy.stats import chi2
    assert (lo, hi) == pytest.approx(tuple(chi2.ppf([0.025, 0.975], 2 * n) / n), rel=1e-10)


@pytest.mark.parametrize('nees, verdict', [
    ('above', 'optimistic'), ('below', 'pessimistic'), (2.0, 'consistent'),
    ('just_inside_high', 'consistent'), ('just_inside_low', 'consistent')])
def test_verdict_of_a_full_window(nees, verdict):
    """The mean NEES of 20 fixes against the interval: above, below, inside."""
    lo, hi = nees_interval(20)
    value = {'above': hi * 1.001, 'below': lo * 0.999, 'just_inside_high': hi * 0.999,
             'just_inside_low': lo * 1.001}.get(nees, nees)
    window = ConsistencyWindow(20, 0.95)
    _fill(window, value, 20)
    result = window.verdict()
    assert result.verdict == verdict
    assert result.epochs == 20 and result.mean_nees == pytest.approx(value, rel=1e-12)
    assert result.interval == (lo, hi)
    assert not result.persistent


def test_unknown_until_the_window_is_full():
    """Without innovations, and with 19 of 20: unknown, whatever the NEES."""
    window = ConsistencyWindow(20, 0.95)
    assert window.verdict().verdict == 'unknown' and window.verdict().epochs == 0
    assert math.isnan(window.verdict().mean_nees)
    _fill(window, 100.0, 19)
    result = window.verdict()
    assert result.verdict == 'unknown' and result.epochs == 19
    assert result.mean_nees == pytest.approx(100.0)
    assert 'unknown: 19 of 20 fixes' in result.describe()
    _fill(window, 100.0, 1)
    assert window.verdict().verdict == 'optimistic'


def test_the_window_slides():
    """Only the last N innovations count: optimistic ones pushed out leave it consistent."""
    window = ConsistencyWindow(5, 0.95)
    _fill(window, 50.0, 5)
    assert window.verdict().verdict == 'optimistic'
    _fill(window, 2.0, 5)
    assert window.verdict().verdict == 'consistent'
    assert window.verdict().mean_nees == pytest.approx(2.0)


def test_two_windows_running_are_two_disjoint_windows():
    """Persistent (the ERROR) needs this window and the N before it both optimistic."""
    lo, hi = nees_interval(10)
    window = ConsistencyWindow(10, 0.95)
    _fill(window, 2.0, 10)
    _fill(window, 3 * hi, 10)
    assert window.verdict().verdict == 'optimistic' and not window.verdict().persistent
    _fill(window, 3 * hi, 1)  # the window before: 9 consistent, 1 optimistic: mean below hi
    assert not window.verdict().persistent
    _fill(window, 3 * hi, 9)
    assert window.verdict().persistent
    assert '(two windows running)' in window.verdict().describe()


def test_scale_without_fix_noise_is_the_root_of_the_mean_nees_over_two():
    """With R = 0 the NEES scales as 1/s^2: s = sqrt(mean NEES / 2), both ways."""
    for nees in (32.0, 2.0, 0.5):
        window = ConsistencyWindow(20, 0.95)
        _fill(window, nees, 20)
        assert window.verdict().scale == pytest.approx(math.sqrt(nees / 2.0), rel=1e-5)
    window = ConsistencyWindow(20, 0.95)
    _fill(window, 32.0, 20)
    assert 'the errors are 4.0x the predicted size over the last 20 fixes' in \
        window.verdict().describe()


def test_scale_with_fix_noise_brings_the_mean_nees_to_two():
    """With R the scale is on the budget alone: mean of d^T (s^2 P + R)^-1 d is 2."""
    rng = np.random.default_rng(5)
    window = ConsistencyWindow(20, 0.95)
    for k in range(20):
        a = rng.normal(size=(2, 2))
        p = a @ a.T + 0.1 * np.eye(2)
        r = 0.3 * np.eye(2)
        d = 3.0 * np.linalg.cholesky(p) @ rng.normal(size=2)
        window.add(window.innovation(float(k), d, p, r))
    s = window.verdict().scale
    means = np.mean([i.error_en @ np.linalg.solve(s * s * i.cov_budget + i.cov_fix, i.error_en)
                     for i in window.innovations])
    assert means == pytest.approx(2.0, rel=1e-5)
    assert 2.0 < s < 4.5
    assert radius_scale([]) != radius_scale([])  # NaN without innovations


def test_containment_and_nees_of_each_innovation():
    """Each innovation's NEES and inside flag are those of its covariance P + R."""
    window = ConsistencyWindow(3, 0.9)
    p = np.array([[4.0, 1.0], [1.0, 2.0]])
    r = 0.25 * np.eye(2)
    radius = horizontal_radius(p + r, 0.9)
    for k, size in enumerate((0.5, 0.999, 1.001)):
        d = np.array([size * radius, 0.0])
        inn = window.innovation(float(k), d, p, r)
        assert inn.nees == pytest.approx(d @ np.linalg.solve(p + r, d), rel=1e-12)
        assert inn.inside == (size <= 1.0)
        window.add(inn)
    assert window.verdict().containment == pytest.approx(2 / 3)
