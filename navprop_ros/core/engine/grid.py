# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The engine's time grid: fixed propagation steps from alignment.

The grid starts at alignment (the first heading): ``substeps`` exact steps
per publish period; every ``substeps``-th point is a publish tick.
"""

__all__ = ['TimeGrid']


class TimeGrid:
    """Grid points ``t0 + k * step_s`` and the model's time on them.

    Parameters
    ----------
    step_s : float
        Propagation step, s.
    substeps : int
        Steps per publish period.

    Attributes
    ----------
    t0 : float
        Alignment time, s.
    index : int
        The last grid point reached.
    model_time : float
        Time the model has been propagated to, s.
    update_time : float
        Time of the last alignment, fix or reset, s.
    """

    def __init__(self, step_s: float, substeps: int) -> None:
        self.step_s = step_s
        self.substeps = substeps
        self.t0 = 0.0
        self.index = 0
        self.model_time = 0.0
        self.update_time = 0.0

    def start(self, stamp: float) -> None:
        """Start the grid at ``stamp`` (alignment), s."""
        self.t0 = stamp
        self.index = 0
        self.model_time = stamp
        self.update_time = stamp

    def point(self, index: int) -> float:
        """Return grid point ``index``, s."""
        return self.t0 + index * self.step_s

    def next_point(self) -> float:
        """Return the grid point after the last one reached, s."""
        return self.point(self.index + 1)

    def next_step(self) -> tuple[float, float, bool]:
        """Move the index to the next grid point; return its time, the step and if a tick.

        Returns
        -------
        target : float
            The grid point, s (the caller propagates to it and sets
            :attr:`model_time`).
        step : float
            The cached exact ``step_s``, or the shorter rest of a step a fix
            split, s.
        tick : bool
            The point is a publish tick.
        """
        self.index += 1
        target = self.point(self.index)
        dt = target - self.model_time
        step = self.step_s if abs(dt - self.step_s) < 1e-9 else dt
        return target, step, self.index % self.substeps == 0
