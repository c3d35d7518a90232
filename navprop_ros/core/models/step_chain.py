# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Many exact propagation steps at once: discretised together, composed by a tree.

One step of the full model (:mod:`navprop_ros.core.models.full_model`) maps its
error state linearly: the sensitivity ``G`` to the random constants by
``G <- Phi G + Gamma``, and each noise term's covariance by
``P <- Phi P Phi^T + Q``. A step is kept as one row block (a *step row*)::

    W = [Phi | Gamma | Q_1 | ... | Q_c]        (n, n + g + c n)

and two steps, ``a`` then ``b``, compose into one by the same rule::

    W = [Phi_b Phi_a | Phi_b Gamma_a + Gamma_b | Phi_b Q_ja Phi_b^T + Q_jb]

that is, one product ``Phi_b W_a``, and one more ``Phi_b (Phi_b Q_ja)^T``
for the covariance blocks (:func:`compose`). The state itself is a row
with ``Phi = 0``: put first, the composed chain is the state after every
step. ``m`` steps then cost ``ceil(log2 m)`` rounds of two batched
products over pairs, instead of ``m`` sequential updates of a few calls
each; the arithmetic is the same kind and amount, the number of calls is
not. The result equals the sequential one to rounding (the same sums of
products, grouped differently); every ``Q`` block is exactly symmetric.

:func:`discretise` gives each step's ``Phi``, ``Psi = int Phi`` and the
``Q_d`` of several white-noise PSDs by one Taylor recursion on all of them
side by side, ``[A^p | N_p^1 | ... ]`` with
``N_p = A N_(p-1) + (A N_(p-1))^T`` (``M_p`` of
:func:`~navprop_ros.core.models.stochastic.taylor_discretise`, times ``h^p``):
one batched product per power.
"""

import numpy as np
from numpy.typing import NDArray

__all__ = ['block_transpose', 'discretise', 'compose']


def block_transpose(rows: NDArray[np.float64], n: int) -> NDArray[np.float64]:
    """Return ``[B_1^T | ... | B_c^T]`` of ``rows = [B_1 | ... | B_c]``, a new array.

    Parameters
    ----------
    rows : ndarray, shape (..., n, c n)
        Square blocks side by side.
    n : int
        Block size.

    Returns
    -------
    ndarray, shape of ``rows``
        Each block transposed in place of itself.
    """
    lead, width = rows.shape[:-2], rows.shape[-1]
    c = width // n
    split = rows.reshape(lead + (n, c, n))
    nd = split.ndim
    order = tuple(range(nd - 3)) + (nd - 1, nd - 2, nd - 3)
    out: NDArray[np.float64] = split.transpose(order).reshape(lead + (n, width))
    return out


def discretise(a: NDArray[np.float64], q: NDArray[np.float64] | None,
               dt_s: NDArray[np.float64], terms: int
               ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64] | None]:
    """Return ``Phi``, ``Psi`` and ``Q_d`` of every step by one Taylor recursion.

    ``Phi = sum_p (A h)^p / p!``, ``Psi = h sum_p (A h)^p / (p + 1)!`` and
    ``Q_d = h sum_p N_p / (p + 1)!`` with ``N_0 = Q``,
    ``N_p = (A h) N_(p-1) + N_(p-1) (A h)^T``, for ``p`` up to ``terms``
    (the rule of :func:`~navprop_ros.core.models.stochastic._terms` for ``Q_d``
    bounds ``Phi``'s truncation too): the series of
    :func:`~navprop_ros.core.models.stochastic.taylor_discretise` without halving,
    so ``||A h||`` must be small (the caller checks it and picks ``terms``).

    Parameters
    ----------
    a : ndarray, shape (m, ..., n, n)
        System matrices, 1/s.
    q : ndarray, shape (m, ..., n, c n), or None
        ``c`` white-noise PSDs of each system, side by side.
    dt_s : ndarray, shape (m,)
        Each step, s.
    terms : int
        Highest power of ``A h`` summed (>= 1).

    Returns
    -------
    phi, psi : ndarray, shape of ``a``
        Transitions and their integrals over the step.
    q_d : ndarray, shape of ``q``, or None
        Discrete noise covariances, side by side, exactly symmetric.
    """
    n = a.shape[-1]
    h = dt_s.reshape(dt_s.shape + (1,) * (a.ndim - 1))
    a_h = a * h
    eye = np.eye(n)
    # z = [(A h)^p | N_p h] and total = [Psi / h | Q_d]: both sums have the weights 1/(p + 1)!
    z = np.empty(a.shape[:-1] + (n if q is None else n + q.shape[-1],))
    z[..., :n] = eye
    if q is not None:
        np.multiply(q, h, out=z[..., n:])
    total = z.copy()
    for p in range(1, terms + 1):
        z = np.matmul(a_h, z)
        if q is not None:
            z[..., n:] += block_transpose(z[..., n:], n)
        z *= 1.0 / (p + 1)   # the weight 1/(p + 1)! carried along: z holds it from here on
        total += z
    psi_h = total[..., :n]
    phi = np.matmul(a_h, psi_h)   # Phi = I + A Psi
    phi += eye
    q_d = None if q is None else total[..., n:]
    return phi, psi_h * h, q_d


def _pairs(rows: NDArray[np.float64], n: int, n_cov: int) -> NDArray[np.float64]:
    """Return the chain of step rows with each pair of neighbours composed.

    An odd last row is kept as it is, after the composed ones.
    """
    m = rows.shape[0]
    half = m // 2
    first, second = rows[0:2 * half:2], rows[1:2 * half:2]
    out = np.empty((half + m % 2,) + rows.shape[1:])
    t = second[..., :n]
    head = out[:half]
    np.matmul(t, first, out=head)
    width = rows.shape[-1]
    start = width - n * n_cov
    head[..., n:start] += second[..., n:start]
    if n_cov:
        cov = np.matmul(t, block_transpose(head[..., start:], n))  # Phi_b (Phi_b Q_a)^T
        np.add(cov, second[..., start:], out=head[..., start:])
    if m % 2:
        out[half] = rows[m - 1]
    return out


def compose(rows: NDArray[np.float64], n: int, n_cov: int) -> NDArray[np.float64]:
    """Return the single step row equal to the whole chain of step rows.

    Parameters
    ----------
    rows : ndarray, shape (m, ..., n, n + g + n_cov n)
        Step rows ``[Phi | Gamma | Q_1 | ...]`` in time order (the first
        applies first), ``m >= 1``; a first row with ``Phi = 0`` is a state.
    n : int
        State size.
    n_cov : int
        Number of covariance blocks (the last ``n_cov n`` columns).

    Returns
    -------
    ndarray, shape (..., n, n + g + n_cov n)
        One step row: applying it equals applying every step in order (to
        rounding); after a state row, the state after the chain.
    """
    if rows.shape[0] < 1:
        raise ValueError('compose: an empty chain')
    while rows.shape[0] > 1:
        rows = _pairs(rows, n, n_cov)
    out: NDArray[np.float64] = rows[0]
    if n_cov:
        # each product is symmetric to rounding: the mean with the transpose, exactly
        cov = out[..., out.shape[-1] - n * n_cov:]
        cov += block_transpose(cov, n)
        cov *= 0.5
    return out
