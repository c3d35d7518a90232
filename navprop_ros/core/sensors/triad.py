# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The report's simplex sensor triad, ``mat_bs``, as a literal.

The report does not print its triad matrix; it follows from its Table 2
(:func:`navprop_ros.core.models.calibration.derive_triad` over the bundled
rows, a test checks that the two agree). The literal here is that derived
matrix, each float64 written with ``repr`` so that it round-trips bit for
bit: the default of ``triad.matrix`` and of the engine's ``mat_bs``.
"""

import numpy as np
from numpy.typing import NDArray

__all__ = ['SIMPLEX_TRIAD', 'simplex_triad', 'simplex_triad_rows']

#: ``mat_bs`` of the simplex triad: column ``i`` is sensor axis ``i`` in the FLU body
#: frame (read-only)
SIMPLEX_TRIAD: NDArray[np.float64] = np.array([
    [0.823839498133296, -0.40153466238234564, -0.4000729886170452],
    [-0.0008754924186279444, 0.7049139965777872, -0.709292246497702],
    [0.5668224720567309, 0.5846932292529367, 0.5803844526150479],
], dtype=np.float64)
SIMPLEX_TRIAD.setflags(write=False)


def simplex_triad() -> NDArray[np.float64]:
    """Return a copy of :data:`SIMPLEX_TRIAD`.

    Returns
    -------
    ndarray, shape (3, 3)
        Column ``i`` is sensor axis ``i`` in the FLU body frame (writable).
    """
    return SIMPLEX_TRIAD.copy()


def simplex_triad_rows() -> list[float]:
    """Return the triad as the parameter ``triad.matrix`` holds it: column-major, 9 floats.

    Returns
    -------
    list of float
        The columns of :data:`SIMPLEX_TRIAD` one after another (sensor x, y, z axes).
    """
    return [float(x) for x in SIMPLEX_TRIAD.T.reshape(-1)]
