# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The Taylor discretisation, and the Van Loan reference (scipy expm), against the exact one.

The truth is :func:`exact_support.exact_discretisation` (50 digits, no
squarings). The tolerance is float64 rounding: ``16 n eps max(1, |lam| dt)``,
the usual ``n eps`` of an n-term product grown with the norm the series and
the squarings work through. Measured here, both methods stay within 0.1 to 3
``n eps`` per unit of that norm; scipy's Van Loan differs from the series by
up to 1e-13 at ``|lam| dt = 19``, which is why neither is the other's truth.
"""

import numpy as np
import pytest
from exact_support import exact_discretisation

from navprop_ros.core.models.stochastic import phi_and_integral, taylor_discretise, van_loan


def _system(rng, n, rate):
    """Return a stable (n, n) system of rates ~``rate`` (1/s) and a symmetric PSD."""
    a = rate * (rng.standard_normal((n, n)) - 1.5 * np.eye(n))
    g = rng.standard_normal((n, n))
    return a, g @ g.T


def _rel(x, y):
    return np.abs(x - y).max() / np.abs(y).max()


def _rounding(n, norm):
    """Float64 rounding of an n-state discretisation over ``|lam| dt = norm``."""
    return 16 * n * np.finfo(float).eps * max(1.0, norm)


@pytest.mark.parametrize('dt', [0.01, 0.1, 3.0, 60.0])
def test_taylor_and_van_loan_equal_the_exact_to_rounding(dt):
    """Phi, Psi and Q_d of the series and of the block exponentials equal the exact ones."""
    rng = np.random.default_rng(3)
    for n, rate in ((3, 0.02), (9, 0.1), (12, 0.5)):
        a, q = _system(rng, n, rate)
        phi, psi, q_d = taylor_discretise(a, q, dt)
        bound = float(np.abs(np.linalg.eigvals(a)).max())
        phi_vl, q_vl = van_loan(a, q, dt, rate_bound=bound)
        _, psi_vl = phi_and_integral(a, dt, rate_bound=bound)
        phi_x, psi_x, q_x = exact_discretisation(a, q, dt)
        tol = _rounding(n, bound * dt)
        for got, want in ((phi, phi_x), (psi, psi_x), (q_d, q_x),
                          (phi_vl, phi_x), (psi_vl, psi_x), (q_vl, q_x)):
            assert _rel(got, want) < tol
        assert np.array_equal(q_d, q_d.T)


def test_shared_system_and_batches_equal_single_calls():
    """Several PSDs on one system, or a batch of systems, equal one call each (to rounding)."""
    rng = np.random.default_rng(4)
    a, q1 = _system(rng, 9, 0.05)
    _, q2 = _system(rng, 9, 0.05)
    b, q3 = _system(rng, 9, 0.2)
    phi, psi, q_d = taylor_discretise(a, np.stack([q1, q2]), 0.5)
    phi_b, psi_b, q_b = taylor_discretise(np.stack([a, b]), np.stack([q1, q3]), 0.5)
    for i, (sys_a, psd) in enumerate(((a, q1), (a, q2))):
        one = taylor_discretise(sys_a, psd, 0.5)
        assert _rel(q_d[i], one[2]) < 1e-14
        assert _rel(phi, one[0]) < 1e-14 and _rel(psi, one[1]) < 1e-14
    for i, (sys_a, psd) in enumerate(((a, q1), (b, q3))):
        one = taylor_discretise(sys_a, psd, 0.5)
        assert _rel(phi_b[i], one[0]) < 1e-14
        assert _rel(psi_b[i], one[1]) < 1e-14
        assert _rel(q_b[i], one[2]) < 1e-14


def test_scale_only_chooses_the_base_step():
    """Badly scaled states with their scaling: the well-scaled system's result, to rounding."""
    rng = np.random.default_rng(5)
    a, q = _system(rng, 6, 0.01)
    d = np.array([1.0, 1.0, 1e3, 1e3, 1e-2, 1e-2])
    ratio = d[:, None] / d[None, :]
    # x = D^-1 x' for the well-scaled a: A = D^-1 a D, Q = D^-1 q D^-1
    phi, psi, q_d = taylor_discretise(a / ratio, q / np.outer(d, d), 30.0, scale=ratio)
    bound = float(np.abs(np.linalg.eigvals(a)).max())
    phi_x, psi_x, q_x = exact_discretisation(a, q, 30.0)
    tol = _rounding(6, bound * 30.0)
    assert _rel(phi * ratio, phi_x) < tol
    assert _rel(psi * ratio, psi_x) < tol
    assert _rel(q_d * np.outer(d, d), q_x) < tol
