# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Headerless inputs that arrived among the samples of an IMU batch.

A heading or speed without a header (``std_msgs/Float64``) is taken at the
engine's clock, so where it arrived among the IMU samples matters. An
:class:`Interleaved` records that explicitly, as data: for each input its
position in the batch, its kind and its value. The engine applies them itself
(:meth:`~navprop_ros.core.engine.budget.BudgetEngine.on_imu_batch`), on the
vectorised path and sample by sample alike (:meth:`Interleaved.arrival`).
"""

from dataclasses import dataclass
from typing import Any, Iterator, Sequence

import numpy as np
from numpy.typing import NDArray

__all__ = ['HEADING', 'SPEED', 'KIND_NAMES', 'Interleaved']

#: kind code of a heading (value: rad, clockwise from north)
HEADING = 0
#: kind code of a ground speed (value: m/s)
SPEED = 1
#: input name of each kind code
KIND_NAMES = {HEADING: 'heading', SPEED: 'speed'}


@dataclass(frozen=True, kw_only=True)
class Interleaved:
    """Headerless inputs inside an IMU batch, in arrival order.

    Attributes
    ----------
    index : ndarray of int64, shape (M,)
        Input ``j`` arrived after batch sample ``index[j] - 1`` and before
        sample ``index[j]``; non-decreasing, in [0, N] for a batch of N.
    kind : ndarray of int8, shape (M,)
        :data:`HEADING` or :data:`SPEED`.
    value : ndarray of float64, shape (M,)
        Heading, rad, clockwise from north; or speed, m/s.
    """

    index: NDArray[np.int64]
    kind: NDArray[np.int8]
    value: NDArray[np.float64]

    def __post_init__(self) -> None:
        if not self.index.shape == self.kind.shape == self.value.shape:
            raise ValueError('Interleaved: index, kind and value differ in length')
        if self.index.size > 1 and np.any(np.diff(self.index) < 0):
            raise ValueError('Interleaved: index must not decrease')

    @classmethod
    def empty(cls) -> 'Interleaved':
        """Return no interleaved inputs (one shared, read-only instance)."""
        return _EMPTY

    @classmethod
    def of(cls, items: Sequence[tuple[int, int, float]]) -> 'Interleaved':
        """Build from ``(index, kind, value)`` tuples in arrival order."""
        if not items:
            return _EMPTY
        return cls(index=np.array([i[0] for i in items], dtype=np.int64),
                   kind=np.array([i[1] for i in items], dtype=np.int8),
                   value=np.array([i[2] for i in items], dtype=np.float64))

    def __len__(self) -> int:
        """Return the number of inputs."""
        return int(self.index.size)

    def within(self, start: int, stop: int, *, last: bool) -> 'Interleaved':
        """Return the inputs of samples ``[start, stop)``, positions relative to ``start``.

        An input at ``stop`` belongs to the next run (before its first
        sample), unless this run is the ``last``.
        """
        if not self.index.size:
            return _EMPTY
        lo = int(np.searchsorted(self.index, start, side='left'))
        hi = self.index.size if last else int(np.searchsorted(self.index, stop, side='left'))
        return Interleaved(index=self.index[lo:hi] - start, kind=self.kind[lo:hi],
                           value=self.value[lo:hi])

    def arrival(self, n: int) -> Iterator[tuple[bool, int]]:
        """Yield the batch of ``n`` samples and these inputs in arrival order.

        Yields
        ------
        is_sample : bool
            True for batch sample ``k``, False for interleaved input ``k``.
        k : int
            Its position in the batch or among these inputs.
        """
        j = 0
        size = self.index.size
        positions = self.index.tolist()
        for k in range(n):
            while j < size and positions[j] <= k:
                yield False, j
                j += 1
            yield True, k
        for rest in range(j, size):
            yield False, rest


def _read_only(values: NDArray[Any]) -> NDArray[Any]:
    """Return ``values`` made read-only (shared by every caller)."""
    values.flags.writeable = False
    return values


#: no interleaved inputs (what :meth:`Interleaved.empty` returns)
_EMPTY = Interleaved(index=_read_only(np.zeros(0, dtype=np.int64)),
                     kind=_read_only(np.zeros(0, dtype=np.int8)),
                     value=_read_only(np.zeros(0, dtype=np.float64)))
