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

import functools
import math

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import expm  # type: ignore[import-untyped]

__all__ = [
    'doublings', 'van_loan', 'phi_and_integral', 'gauss_markov_psd',
    'gauss_markov_discrete', 'taylor_discretise', 'taylor_terms',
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


@functools.lru_cache(maxsize=64)
def _coefficients(terms: int) -> NDArray[np.float64]:
    """Return the series' coefficients of the powers ``(Ah)^i``, ``i = 0 .. terms``, cached.

    Shape (terms + 3, terms + 1): row 0 ``1 / i!`` (``Phi``), row 1
    ``1 / (i + 1)!`` (``Psi / h``) and rows ``2 + i``, column ``j``,
    ``1 / (2 i! j! (i + j + 1))`` for ``i + j <= terms``, else 0: half the
    coefficient of ``(Ah)^i Q ((Ah)^j)^T`` in ``Q_d / h``. Read-only.
    """
    fact = np.array([math.factorial(i) for i in range(terms + 2)], dtype=float)
    i, j = np.indices((terms + 1, terms + 1))
    half = np.where(i + j <= terms, 0.5 / (fact[i] * fact[j] * (i + j + 1)), 0.0)
    out = np.concatenate([1.0 / fact[None, :-1], 1.0 / fact[None, 1:], half])
    out.setflags(write=False)
    return out


def _powers(a_t: NDArray[np.float64], h: float, terms: int) -> NDArray[np.float64]:
    """Return ``U_i = (A^T h)^i`` for ``i = 0 .. terms``: (terms + 1, ...) of ``a_t``'s shape.

    ``a_t`` is ``A^T`` (any view). By doubling the known powers,
    ``U_(m+i) = U_i U_m`` for ``i = 1 .. m``: ``ceil(log2(terms))`` products
    instead of ``terms - 1`` (for one system each a single 2-D product of
    the powers stacked as rows).
    """
    n = a_t.shape[-1]
    pw = np.empty((terms + 1,) + a_t.shape)
    pw[0] = _eye(n)
    np.multiply(a_t, h, out=pw[1])
    rows = pw.reshape(-1, n) if a_t.ndim == 2 else None
    m = 1
    while m < terms:
        top = min(2 * m, terms)
        if rows is None:
            np.matmul(pw[1:top - m + 1], pw[m], out=pw[m + 1:top + 1])
        else:
            np.dot(rows[n:(top - m + 1) * n], pw[m], out=rows[(m + 1) * n:(top + 1) * n])
        m = top
    return pw


def _series(a: NDArray[np.float64], h: float, q: NDArray[np.float64] | None, terms: int
            ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64] | None]:
    """Return ``Phi``, ``Psi`` and ``Q_d`` of the base step ``h`` from the powers of ``A^T h``.

    With ``P_i = (Ah)^i`` and ``U_i = P_i^T``: ``Phi^T = sum_i U_i / i!``,
    ``Psi^T = h sum_i U_i / (i+1)!`` and ``R_i^T = sum_j c_ij U_j`` come from
    one product of the coefficients (:func:`_coefficients`) with the stacked
    ``U_i``; ``Q_d = h sum_(i+j <= terms) P_i Q P_j^T / (i! j! (i+j+1))`` is
    summed as ``S + S^T`` with ``S = sum_i P_i (Q R_i^T)``, one product of the
    ``U_i`` side by side (transposed) with the ``Q R_i^T`` stacked: exactly
    symmetric, no copies, in a fixed number of batched calls. ``q`` (..., n, n)
    holds one PSD per system of ``a``, or several for a single ``a`` (n, n).
    ``Phi`` and ``Psi`` are transposed views.
    """
    pw = _powers(a.mT, h, terms)
    coeffs = _coefficients(terms)
    if q is None:
        coeffs = coeffs[:2]
    combined = np.dot(coeffs, pw.reshape(terms + 1, -1)).reshape((-1,) + a.shape)
    combined[1:] *= h
    phi, psi = combined[0].mT, combined[1].mT
    if q is None:
        return phi, psi, None
    n = a.shape[-1]
    width = (terms + 1) * n
    # the power index next to the matrix axes: (..., terms + 1, n, n)
    order = tuple(range(1, a.ndim - 1)) + (0, a.ndim - 1, a.ndim)
    q_r = q[..., None, :, :] @ combined[2:].transpose(order)
    u_side = pw.transpose(order).reshape(a.shape[:-2] + (width, n)).mT
    half = u_side @ q_r.reshape(q.shape[:-2] + (width, n))
    q_d: NDArray[np.float64] = half + half.mT
    return phi, psi, q_d


def _norm(a: NDArray[np.float64], scale: NDArray[np.float64] | None) -> float:
    """Return ``||D A D^-1||_inf`` (the largest row sum of magnitudes) over every system.

    The row sums of these small matrices in Python (a few microseconds less
    than three numpy reductions).
    """
    if not a.size:
        return 0.0
    mag = np.abs(a) if scale is None else np.abs(a) * scale
    return float(max(map(sum, mag.reshape(-1, a.shape[-1]).tolist())))


def _terms(x: float, tol: float, with_q: bool) -> int:
    """Return the highest power of ``A h`` to sum: the first one left out is below ``tol``.

    ``x`` bounds ``||A h||``. Relative to the first term, the power ``p``
    of ``Phi`` is at most ``x^p / p!`` (of ``Psi / h`` less) and that of
    ``Q_d / h``, the sum over ``i + j = p`` of ``x^p / (i! j! (p + 1))``, at
    most ``(2 x)^p / (p + 1)!``; the series stops before the first power
    whose bound (of ``Q_d`` if it is wanted, else of ``Phi``) is below
    ``tol``. At least the first power, at most 60.
    """
    rate, shift = (2.0 * x, 2) if with_q else (x, 1)
    terms, term = 0, 1.0
    while terms < 60:
        term *= rate / (terms + shift)
        if term <= tol:
            break
        terms += 1
    return max(terms, 1)


def taylor_terms(x: float, *, tol: float = 1e-17, with_q: bool = True) -> int:
    """Return how many powers of ``A h`` :func:`taylor_discretise` sums for ``||A h|| <= x``.

    The same rule (the first power left out is below ``tol`` relative to
    the first term, of ``Q_d`` if ``with_q``, else of ``Phi``), for callers
    that run the series themselves (:mod:`navprop_ros.core.models.step_chain`).
    """
    return _terms(x, tol, with_q)


def taylor_discretise(a: NDArray[np.float64], q: NDArray[np.float64] | None, dt_s: float,
                      *, tol: float = 1e-17, max_norm: float = 0.5,
                      scale: NDArray[np.float64] | None = None, norm: float | None = None
                      ) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                 NDArray[np.float64] | None]:
    """Return ``(Phi, Psi, Q_d)`` by Taylor series with doubling; batched and exact.

    For a well scaled system matrix (or with the scaling given, ``scale``)
    the step is halved ``k`` times until ``||A h||_inf <= max_norm``; then::

        Psi(h) = sum_j A^j h^(j+1) / (j+1)!,   Phi(h) = sum_j A^j h^j / j!
        Q_d(h) = sum_j M_j h^(j+1) / (j+1)!,   M_0 = Q, M_j = A M_(j-1) + M_(j-1) A^T

    are summed until the next term is below ``tol`` relative to the first
    (truncation error below rounding, :func:`_terms`), from the powers of ``A h``
    (:func:`_series`: ``M_j = sum_i binom(j, i) A^i Q (A^(j-i))^T``), and the
    step is doubled back up with ``Phi(2h) = Phi^2``,
    ``Psi(2h) = Psi + Phi Psi`` and ``Q_d(2h) = Phi Q_d Phi^T + Q_d``. This is
    the same ``Phi`` and ``Q_d`` as :func:`van_loan` (to rounding) at a
    fraction of the cost for the small matrices of an error model, provided
    the norm reflects the physical rates: of ``A`` itself, or of
    ``D A D^-1`` for the diagonal state scaling ``D`` given as
    ``scale = d_i / d_j``. The scaling only chooses ``k`` and the number of
    terms: the series and the doubling are the same in any diagonal scaling
    (each product's rounding error scales with its operands), so they run
    on ``A`` and ``Q`` as given. ``Q_d`` is exactly symmetric (that of the
    symmetric part of ``Q``).

    Parameters
    ----------
    a : ndarray, shape (..., n, n)
        System matrices, 1/s.
    q : ndarray, shape (..., n, n) or (w, n, n) or None
        White-noise PSDs: one per system, or ``w`` sharing the one system
        ``a`` (n, n) (None: no ``Q_d``).
    dt_s : float
        Step, s.
    tol : float
        Relative truncation tolerance.
    max_norm : float
        Largest ``||A h||_inf`` of the base step.
    scale : ndarray, shape (..., n, n), optional
        ``d_i / d_j`` of a diagonal state scaling ``D`` in which to take the
        norm, ``||D A D^-1||_inf`` (default: none, the norm of ``A``).
    norm : float, optional
        That norm if the caller knows it (the same number; default: computed).

    Returns
    -------
    phi, psi : ndarray, shape (..., n, n)
        Transition and its integral over the step.
    q_d : ndarray, shape of ``q``, or None
        Discrete noise covariance.
    """
    a = np.asarray(a, dtype=float)
    if norm is None:
        norm = _norm(a, scale)
    k = 0 if norm * dt_s <= max_norm else int(math.ceil(math.log2(norm * dt_s / max_norm)))
    h = dt_s / 2 ** k
    terms = _terms(norm * h, tol, q is not None)
    phi, psi, q_d = _series(a, h, None if q is None else np.asarray(q, dtype=float), terms)
    for _ in range(k):
        if q_d is not None:
            q_d = phi @ q_d @ phi.mT + q_d
        psi = psi + phi @ psi
        phi = phi @ phi
    if q_d is not None and k:
        q_d = 0.5 * (q_d + q_d.mT)
    return phi, psi, q_d
