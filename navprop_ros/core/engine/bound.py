# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The elapsed bound: the monotone hull of the radius since the last update.

``~/error_bound`` is the largest horizontal radius published since the last
alignment, fix or reset. It never falls back as the Schuler cycle comes
round (the radius does), and it never shows what has not happened yet: the
look ahead is the forecast's (:mod:`navprop_ros.core.engine.forecast`). The hull
is taken over the publish ticks; across a time jump (one snapshot at the
end of the gap) it sees the radius at the end of the gap only.
"""

import numpy as np
from numpy.typing import NDArray

from navprop_ros.core.statistics.probability import horizontal_radius

__all__ = ['ElapsedBound']


class ElapsedBound:
    """Hold the largest radius since the last update and the covariance it came from.

    Attributes
    ----------
    bound_m : float
        The hull, m (0 before the first tick after an update).
    cov_en : ndarray, shape (2, 2) or None
        The east-north position covariance at the tick of the hull, m^2
        (to re-evaluate the hull at another probability).
    """

    def __init__(self) -> None:
        self.bound_m = 0.0
        self.cov_en: NDArray[np.float64] | None = None

    def restart(self) -> None:
        """Forget the history: an alignment, fix or reset happened."""
        self.bound_m = 0.0
        self.cov_en = None

    def take(self, cov_en: NDArray[np.float64], radius_m: float) -> float:
        """Take the radius of one tick; return the bound, m.

        Parameters
        ----------
        cov_en : ndarray, shape (2, 2)
            East-north position covariance of the tick, m^2.
        radius_m : float
            Its horizontal radius at the alert probability, m.
        """
        if radius_m >= self.bound_m:
            self.bound_m = radius_m
            self.cov_en = np.array(cov_en, dtype=np.float64)
        return self.bound_m

    def at_probability(self, probability: float) -> None:
        """Re-evaluate the hull at a new alert probability.

        The hull becomes the radius, at ``probability``, of the covariance
        that set it (the largest radius at the old probability).
        """
        if self.cov_en is not None:
            self.bound_m = horizontal_radius(self.cov_en, probability)
