# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Exact discretisation of linear time-invariant stochastic systems.

For ``dx/dt = A x + w`` with white noise of power spectral density ``Q``
held constant over a step ``dt``, the exact discrete model is
``x+ = Phi x + w_d`` with ``Phi = exp(A dt)`` and
``Q_d = int_0^dt exp(A s) Q exp(A s)^T ds`` (Van Loan, "Computing integrals
involving the matrix exponential", IEEE TAC 23(3), 1978).

Long steps are computed by doubling: a base step ``dt / 2^k`` short against
the fastest rate of the system is discretised by one matrix exponential and
then squared ``k`` times with ``Phi(2h) = Phi(h)^2`` and
``Q_d(2h) = Phi(h) Q_d(h) Phi(h)^T + Q_d(h)``. This avoids the overflow of
``exp(-A dt)`` that the plain Van Loan block suffers for decaying modes
(Gauss-Markov states) over hours, and is still exact.

Everything is batched: matrices may carry leading axes.
"""

import math

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import expm  # type: ignore[import-untyped]

__all__ = [
    'doublings', 'van_loan', 'phi_and_integral', 'gauss_markov_psd',
    'gauss_markov_discrete', 'taylor_discretise',
]


def doublings(dt_s: float, rate_bound: float, *, max_phase: float = 0.5) -> int:
    """Return how many doublings keep ``rate_bound * dt / 2^k <= max_phase``.

    Parameters
    ----------
    dt_s : float
        Step length, s.
    rate_bound : float
        Upper bound of the magnitude of the system's eigenvalues, 1/s.
    max_phase : float
        Largest ``|lambda| h`` allowed for the base step.

    Returns
    -------
    int
        ``k >= 0``.
    """
    x = dt_s * rate_bound / max_phase
    return 0 if x <= 1.0 else int(math.ceil(math.log2(x)))


def van_loan(a: NDArray[np.float64], q: NDArray[np.float64], dt_s: float,
             rate_bound: float = 0.0) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Return ``(Phi, Q_d)`` of ``dx/dt = A x + w``, ``E[w w^T] = Q delta``.

    Parameters
    ----------
    a : ndarray, shape (..., n, n)
        System matrices (SI, 1/s).
    q : ndarray, shape (..., n, n)
        White-noise power spectral densities (state unit^2 / s).
    dt_s : float
        Step, s (>= 0).
    rate_bound : float
        Bound of ``|eigenvalue(A)|``, 1/s, used to pick the doublings.

    Returns
    -------
    phi : ndarray, shape (..., n, n)
        Transition matrices.
    q_d : ndarray, shape (..., n, n)
        Discrete process-noise covariances (symmetric).
    """
    a = np.asarray(a, dtype=float)
    q = np.asarray(q, dtype=float)
    n = a.shape[-1]
    k = doublings(dt_s, rate_bound)
    h = dt_s / 2 ** k
    big = np.zeros(a.shape[:-2] + (2 * n, 2 * n))
    big[..., :n, :n] = -a * h
    big[..., :n, n:] = q * h
    big[..., n:, n:] = np.swapaxes(a, -1, -2) * h
    e = expm(big)
    phi = np.swapaxes(e[..., n:, n:], -1, -2)
    q_d = phi @ e[..., :n, n:]
    q_d = 0.5 * (q_d + np.swapaxes(q_d, -1, -2))
    for _ in range(k):
        q_d = phi @ q_d @ np.swapaxes(phi, -1, -2) + q_d
        q_d = 0.5 * (q_d + np.swapaxes(q_d, -1, -2))
        phi = phi @ phi
    return phi, q_d


def phi_and_integral(a: NDArray[np.float64], dt_s: float, rate_bound: float = 0.0
                     ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Return ``Phi = exp(A dt)`` and ``Psi = int_0^dt exp(A s) ds``.

    ``Psi B`` is the exact response to an input ``B u`` held constant over
    the step.

    Parameters
    ----------
    a : ndarray, shape (..., n, n)
        System matrices, 1/s.
    dt_s : float
        Step, s.
    rate_bound : float
        Bound of ``|eigenvalue(A)|``, 1/s.

    Returns
    -------
    phi, psi : ndarray, shape (..., n, n)
        Transition and its integral (s).
    """
    a = np.asarray(a, dtype=float)
    n = a.shape[-1]
    k = doublings(dt_s, rate_bound)
    h = dt_s / 2 ** k
    big = np.zeros(a.shape[:-2] + (2 * n, 2 * n))
    big[..., :n, :n] = a * h
    big[..., :n, n:] = np.eye(n) * h
    e = expm(big)
    phi, psi = e[..., :n, :n], e[..., :n, n:]
    for _ in range(k):
        psi = psi + phi @ psi
        phi = phi @ phi
    return phi, psi


def gauss_markov_psd(sigma: NDArray[np.float64] | float,
                     tau_s: NDArray[np.float64] | float) -> NDArray[np.float64]:
    """Return the driving-noise PSD ``2 sigma^2 / tau`` of a first-order Gauss-Markov process.

    Parameters
    ----------
    sigma : float or ndarray
        Steady-state standard deviation (any unit ``u``).
    tau_s : float or ndarray
        Correlation time, s (> 0).

    Returns
    -------
    ndarray
        PSD, ``u^2 / s``.
    """
    psd: NDArray[np.float64] = 2.0 * np.asarray(sigma, float) ** 2 / np.asarray(tau_s, float)
    return psd


def gauss_markov_discrete(sigma: NDArray[np.float64] | float, tau_s: NDArray[np.float64] | float,
                          dt_s: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Return ``(a, s)`` of the exact AR(1) ``b+ = a b + s xi``, ``xi ~ N(0, 1)``.

    Parameters
    ----------
    sigma : float or ndarray
        Steady-state standard deviation.
    tau_s : float or ndarray
        Correlation time, s.
    dt_s : float
        Step, s.

    Returns
    -------
    a, s : ndarray
        Decay factor and innovation standard deviation.
    """
    a = np.exp(-dt_s / np.asarray(tau_s, float))
    return a, np.asarray(sigma, float) * np.sqrt(1.0 - a * a)


_EYES: dict[int, NDArray[np.float64]] = {}


def _eye(n: int) -> NDArray[np.float64]:
    """Return the (n, n) identity, read-only (shared by the series)."""
    eye = _EYES.get(n)
    if eye is None:
        eye = np.eye(n)
        eye.setflags(write=False)
        _EYES[n] = eye
    return eye


def _divided(ah: NDArray[np.float64], terms: int) -> NDArray[np.float64]:
    """Return ``Ah / j`` for ``j = terms + 1 .. 2``, stacked: (terms, ...) of ``ah``'s shape."""
    div = np.arange(terms + 1, 1, -1, dtype=float).reshape((terms,) + (1,) * ah.ndim)
    out: NDArray[np.float64] = ah[None] / div
    return out


def _horner_with_noise(ah: NDArray[np.float64], eye: NDArray[np.float64],
                       q: NDArray[np.float64], terms: int
                       ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Return ``Psi / h`` and ``Q_d / h`` of :func:`taylor_discretise` by one stacked Horner.

    ``Psi / h = sum_i (Ah)^i / (i+1)!`` and ``Q_d / h = sum_i L^i(Q) / (i+1)!``
    with ``L(X) = Ah X + X (Ah)^T``: the same recursion ``X <- C + op(X) / j``
    (``C`` = I or Q), so both go through one product with ``Ah / j`` per term
    (the divisions done at once beforehand), the transposed half added to the
    noise part only, in place in one preallocated stack.
    """
    if ah.ndim == 2:  # one system for all the noise terms: psi once, then each Q
        acc = np.empty((1 + q.size // eye.size,) + eye.shape)
    else:  # one system per noise term
        acc = np.empty((2,) + ah.shape)
    acc[0] = eye
    noise = acc[1:]
    noise[...] = q.reshape(noise.shape)
    start = noise.copy()
    for ah_j in _divided(ah, terms):
        prod = ah_j @ acc
        np.add(eye, prod[0], out=acc[0])
        np.add(prod[1:], prod[1:].mT, out=noise)
        noise += start
    return acc[0], noise.reshape(q.shape)


def taylor_discretise(a: NDArray[np.float64], q: NDArray[np.float64] | None, dt_s: float,
                      *, tol: float = 1e-17, max_norm: float = 0.5, q_symmetric: bool = False
                      ) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                 NDArray[np.float64] | None]:
    """Return ``(Phi, Psi, Q_d)`` by Taylor series with doubling; batched and exact.

    For a (well scaled) system matrix the step is halved ``k`` times until
    ``||A h||_inf <= max_norm``; then::

        Psi(h) = sum_j A^j h^(j+1) / (j+1)!,   Phi(h) = I + A Psi(h)
        Q_d(h) = sum_j M_j h^(j+1) / (j+1)!,   M_0 = Q, M_j = A M_(j-1) + M_(j-1) A^T

    are summed until the next term is below ``tol`` relative to the first
    (truncation error below rounding), and the step is doubled back up with
    ``Phi(2h) = Phi^2``, ``Psi(2h) = Psi + Phi Psi`` and
    ``Q_d(2h) = Phi Q_d Phi^T + Q_d``. This is the same ``Phi`` and ``Q_d`` as
    :func:`van_loan` (to rounding) at a fraction of the cost for the small
    matrices of an error model, provided the states are scaled so that the
    norm reflects the physical rates.

    Parameters
    ----------
    a : ndarray, shape (..., n, n)
        System matrices, 1/s.
    q : ndarray, shape (..., n, n) or None
        White-noise PSDs (None: no ``Q_d``).
    dt_s : float
        Step, s.
    tol : float
        Relative truncation tolerance.
    max_norm : float
        Largest ``||A h||_inf`` of the base step.
    q_symmetric : bool
        The caller's ``Q`` is exactly symmetric: then without doubling the
        series' ``Q_d`` is too (each term adds a matrix and its transpose), and
        the final symmetrisation, which would return it unchanged, is skipped.

    Returns
    -------
    phi, psi : ndarray, shape (..., n, n)
        Transition and its integral over the step.
    q_d : ndarray, shape (..., n, n) or None
        Discrete noise covariance.
    """
    a = np.asarray(a, dtype=float)
    n = a.shape[-1]
    norm = float(np.abs(a).sum(axis=-1).max()) if a.size else 0.0
    k = 0 if norm * dt_s <= max_norm else int(math.ceil(math.log2(norm * dt_s / max_norm)))
    h = dt_s / 2 ** k
    x = norm * h
    terms = 1
    bound = 1.0
    while bound > tol and terms < 60:
        terms += 1
        bound *= x / terms
    ah = a * h
    eye = _eye(n)
    if q is None:
        # Horner: Psi / h = I + Ah/2 (I + Ah/3 (...))
        acc = eye + ah / (terms + 1)
        for j in range(terms, 1, -1):
            acc = eye + (ah @ acc) / j
        psi = acc * h
        q_d = None
    else:
        psi, q_d = _horner_with_noise(ah, eye, np.asarray(q, dtype=float), terms)
        psi = psi * h
        q_d = q_d * h
    phi = eye + a @ psi
    for _ in range(k):
        if q_d is not None:
            q_d = phi @ q_d @ phi.mT + q_d
        psi = psi + phi @ psi
        phi = phi @ phi
    if q_d is not None and (k or not q_symmetric):
        q_d = 0.5 * (q_d + q_d.mT)
    return phi, psi, q_d
