# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""One covariance at least as large as each of several, in every direction.

After a change of the error model the engine runs the old models beside the
new one and must publish a budget no model exceeds. A radius is a scalar, so
the largest radius does it; a covariance is not: two error ellipses may
cross, and the one of the larger radius is then narrower than the other in
some direction. :func:`dominating_covariance` returns ``L`` with
``L - C_k`` positive semidefinite for every ``C_k`` (the Loewner order): each
``v' L v >= v' C_k v``, so every radius, protection level and ellipse drawn
from ``L`` holds each model's, and so does every principal block (the
horizontal one).

For two, ``L = A + (B - A)+``, where ``(X)+`` keeps the positive eigenvalues
of the symmetric ``X``: ``L - A = (B - A)+`` and ``L - B = (B - A)-`` (the
magnitude of the negative part), both PSD; ``L = B`` when ``B >= A`` and
``L = A`` when ``A >= B``, so it adds nothing when one model holds the other.
More are folded in turn (``L`` grows monotonically in the Loewner order).
It is a bound, not the least one (that does not exist in general; the
minimal ones form a family); its excess over the larger of two is the
positive part of their difference.
"""

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

__all__ = ['dominating_covariance']


def _positive_part(sym: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return the symmetric ``sym`` with its negative eigenvalues set to 0."""
    values, vectors = np.linalg.eigh(0.5 * (sym + sym.T))
    return np.asarray((vectors * np.maximum(values, 0.0)) @ vectors.T, dtype=np.float64)


def dominating_covariance(covs: Sequence[NDArray[np.float64]]) -> NDArray[np.float64]:
    """Return a covariance at least each of ``covs`` in the Loewner order.

    Parameters
    ----------
    covs : sequence of ndarray, each shape (n, n)
        Symmetric positive semidefinite covariances, one frame and unit
        (m^2 for positions, rad^2 for attitudes); at least one. Non-finite
        entries are not handled here (the engine checks first).

    Returns
    -------
    ndarray, shape (n, n)
        ``L`` with ``L - C`` PSD for each ``C`` in ``covs`` (to rounding,
        about 1e-15 of the largest eigenvalue); the first covariance itself
        (the same array) when there is one.
    """
    if not covs:
        raise ValueError('dominating_covariance needs at least one covariance')
    bound = covs[0]
    for cov in covs[1:]:
        bound = bound + _positive_part(cov - bound)
    return bound
