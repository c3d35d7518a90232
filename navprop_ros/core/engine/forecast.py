# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The forecast: how long until the alert quantity reaches the threshold."""

import math

import numpy as np
from numpy.typing import NDArray

from navprop_ros.core.engine.config import AlertConfig
from navprop_ros.core.models.model import ErrorModel, Kinematics
from navprop_ros.core.statistics.probability import horizontal_radii

__all__ = ['crossing_time', 'forecast_horizons', 'horizon_covariances', 'stepped_covariances',
           'time_to_threshold']


def forecast_horizons(lookahead_s: float) -> tuple[float, ...]:
    """Return the forecast's sample times: 5 s to 10 min, then 60 s steps."""
    fine = np.arange(5.0, min(600.0, lookahead_s) + 1e-9, 5.0)
    coarse = np.arange(660.0, lookahead_s + 1e-9, 60.0)
    out = np.concatenate([fine, coarse])
    if out.size == 0 or out[-1] < lookahead_s:
        out = np.append(out, lookahead_s)
    return tuple(float(x) for x in out)


def horizon_covariances(model: ErrorModel, kin: Kinematics,
                        horizons: tuple[float, ...]) -> NDArray[np.float64]:
    """Return the horizontal position covariance at each horizon.

    The model's own ``forecast_covariances`` if it has one, else
    :func:`stepped_covariances`.

    Parameters
    ----------
    model : ErrorModel
        The model now (not changed).
    kin : Kinematics
        Held over the forecast.
    horizons : tuple of float
        Times ahead, s, rising.

    Returns
    -------
    ndarray, shape (len(horizons), 2, 2)
        East-north covariances, m^2.
    """
    forecast = getattr(model, 'forecast_covariances', None)
    if forecast is not None:
        return np.asarray(forecast(kin, horizons), dtype=np.float64)
    return stepped_covariances(model, kin, horizons)


def stepped_covariances(model: ErrorModel, kin: Kinematics,
                        horizons: tuple[float, ...]) -> NDArray[np.float64]:
    """Return :func:`horizon_covariances` by propagating a copy from horizon to horizon.

    Any model's forecast, one step per horizon; a model's own
    ``forecast_covariances`` gives the same (the full model's to rounding,
    tested against this).
    """
    covs = []
    twin = model.copy()
    previous = 0.0
    for horizon in horizons:
        twin.propagate(horizon - previous, kin)
        previous = horizon
        covs.append(twin.position_covariance()[:2, :2])
    return np.array(covs)


def time_to_threshold(model: ErrorModel, kin: Kinematics, horizons: tuple[float, ...],
                      alert: AlertConfig, quantity_m: float) -> float:
    """Return the time (s) until the alert quantity reaches the threshold.

    The alert quantity is the radius or the elapsed bound (its monotone hull
    since the last update): while it is below the threshold both first reach
    it when the forecast radius does, so the forecast is of the radius (at
    ``1 - risk`` for the protection level).
    The radius at each forecast horizon comes from the interpolated table
    (relative error below 1e-5), and the crossing is interpolated linearly
    between the horizons that bracket it: 0 once exceeded, +inf beyond the
    last horizon.
    """
    if quantity_m >= alert.threshold_m:
        return 0.0
    covs = horizon_covariances(model, kin, horizons)
    return crossing_time(horizontal_radii(covs, alert.forecast_probability), horizons,
                         alert.threshold_m, quantity_m)


def crossing_time(radii: NDArray[np.float64], horizons: tuple[float, ...],
                  threshold_m: float, quantity_m: float) -> float:
    """Return the time (s) at which ``radii`` (m, one per horizon) first reach the threshold.

    Linear between the bracketing horizons (from ``quantity_m`` now at 0 s);
    0 if ``quantity_m`` is already there, +inf if no horizon reaches it.
    """
    if quantity_m >= threshold_m:
        return 0.0
    above = np.flatnonzero(radii >= threshold_m)
    if above.size == 0:
        return math.inf
    j = int(above[0])
    t_hi, r_hi = horizons[j], float(radii[j])
    t_lo, r_lo = (0.0, quantity_m) if j == 0 else (horizons[j - 1], float(radii[j - 1]))
    if r_hi <= r_lo:
        return t_hi
    return t_lo + (t_hi - t_lo) * (threshold_m - r_lo) / (r_hi - r_lo)
