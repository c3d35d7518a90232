# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The exact discretisation of ``dx/dt = A x + w`` in 50-digit arithmetic (mpmath).

The truth for the float64 discretisations: with ``A = V diag(lam) V^-1``,

- ``Phi = V diag(exp(lam dt)) V^-1``,
- ``Psi = int_0^dt exp(A s) ds = V diag(expm1(lam dt) / lam) V^-1``,
- ``Q_d = int_0^dt exp(A s) Q exp(A^T s) ds = V [W_ij g(lam_i + lam_j)] V^T``
  with ``W = V^-1 Q V^-T`` and ``g(mu) = expm1(mu dt) / mu``.

No matrix exponential is formed, so there are no squarings whose growth could
eat the digits (the Van Loan block holds ``exp(-A dt)``). ``A`` must be
diagonalisable with no zero eigenvalue (a random matrix is).
"""

import mpmath as mp
import numpy as np

DIGITS = 50


def _g(mu, dt):
    return mp.expm1(mu * dt) / mu


def _real(m, n):
    return np.array([[float(mp.re(m[i, j])) for j in range(n)] for i in range(n)])


def exact_discretisation(a, q, dt):
    """Return ``(Phi, Psi, Q_d)`` of ``(a, q, dt)`` as float64 arrays, exact to 1e-40 or so.

    Parameters
    ----------
    a : ndarray, shape (n, n)
        System matrix, 1/s.
    q : ndarray, shape (n, n)
        White-noise PSD (symmetric).
    dt : float
        Step, s.
    """
    n = a.shape[0]
    with mp.workdps(DIGITS):
        lam, v = mp.eig(mp.matrix(a.tolist()))
        v_inv = v ** -1
        phi_d = mp.diag([mp.exp(x * dt) for x in lam])
        psi_d = mp.diag([_g(x, dt) for x in lam])
        w = v_inv * mp.matrix(q.tolist()) * v_inv.T
        for i in range(n):
            for j in range(n):
                w[i, j] *= _g(lam[i] + lam[j], dt)
        return (_real(v * phi_d * v_inv, n), _real(v * psi_d * v_inv, n),
                _real(v * w * v.T, n))
