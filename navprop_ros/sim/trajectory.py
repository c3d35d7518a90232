# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The simulator's true trajectory and message times (level legs joined by turns)."""

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from navprop_ros.core.frames.earth import radii_of_curvature
from navprop_ros.core.sensors.units import DEG
from navprop_ros.sim.scenario import FixSpec, Route, Scenario, Start

__all__ = ['Trajectory', 'MessageTimes', 'build_trajectory', 'profile', 'route_pieces',
           'positions',
           'sample_times_ns', 'message_times', 'TICK_OFFSET_S']

#: fixes and INS outputs come this long after the node's 1-s publish ticks, s
TICK_OFFSET_S = 0.01


@dataclass(frozen=True, kw_only=True)
class Trajectory:
    """The true trajectory on the model grid.

    Attributes
    ----------
    t_s : ndarray, shape (N,)
        Time since start, s, every ``model_step_s``.
    heading_rad : ndarray, shape (N,)
        Heading, rad clockwise from north, in [0, 2 pi).
    speed_mps : ndarray, shape (N,)
        Ground speed, m/s.
    lat_rad, lon_rad : ndarray, shape (N,)
        Geodetic position, rad.
    alt_m : float
        Altitude (constant), m.
    """

    t_s: NDArray[np.float64]
    heading_rad: NDArray[np.float64]
    speed_mps: NDArray[np.float64]
    lat_rad: NDArray[np.float64]
    lon_rad: NDArray[np.float64]
    alt_m: float

    @property
    def duration_s(self) -> float:
        """Return the last grid time, s."""
        return float(self.t_s[-1])


@dataclass(frozen=True, kw_only=True)
class MessageTimes:
    """Message times, ns since the start, per topic role (sorted)."""

    imu: NDArray[np.int64]
    heading: NDArray[np.int64]
    speed: NDArray[np.int64]
    temperature: NDArray[np.int64]
    ins: NDArray[np.int64]
    fix: NDArray[np.int64]


def route_pieces(route: Route) -> list[tuple[float, float, float, float, float]]:
    """Return ``(duration, h0, dh/dt, v0, dv/dt)`` of each leg and turn (rad, m/s)."""
    rate = route.turn_rate_dps * DEG
    pieces = []
    heading = speed = None
    for leg in route.legs:
        h = leg.heading_deg * DEG
        v = leg.speed_mps
        if heading is not None and speed is not None:
            turn = (h - heading + math.pi) % (2 * math.pi) - math.pi
            if abs(turn) > 1e-12:
                duration = abs(turn) / rate
                pieces.append((duration, heading, math.copysign(rate, turn), speed,
                               (v - speed) / duration))
            elif abs(v - speed) > 1e-12:  # along track, at the route's acceleration
                duration = abs(v - speed) / route.accel_mps2
                pieces.append((duration, heading, 0.0, speed,
                               math.copysign(route.accel_mps2, v - speed)))
        pieces.append((leg.duration_s, h, 0.0, v, 0.0))
        heading, speed = h, v
    return pieces


_Arrays3 = tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]


def profile(route: Route, step_s: float) -> _Arrays3:
    """Return ``(t, heading_rad, speed_mps)`` sampled every ``step_s`` along the route."""
    pieces = route_pieces(route)
    total = sum(p[0] for p in pieces)
    t = np.arange(0.0, total + 1e-9, step_s)
    hdg = np.zeros_like(t)
    spd = np.zeros_like(t)
    start = 0.0
    for duration, h0, hr, v0, vr in pieces:
        sel = (t >= start - 1e-12) & (t <= start + duration + 1e-12)
        tau = t[sel] - start
        hdg[sel] = (h0 + hr * tau) % (2 * math.pi)
        spd[sel] = v0 + vr * tau
        start += duration
    return t, hdg, spd


def positions(start: Start, t: NDArray[np.float64], hdg: NDArray[np.float64],
              spd: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Return ``(lat, lon)``, rad: the velocity integrated (Euler) from the start point."""
    alt = start.alt_m
    dt = np.diff(t, prepend=t[0])
    ve = spd * np.sin(hdg)
    vn = spd * np.cos(hdg)
    lat = np.empty_like(t)
    lon = np.empty_like(t)
    la, lo = start.lat_deg * DEG, start.lon_deg * DEG
    for k in range(t.size):
        if k:
            r_n, r_e = radii_of_curvature(la)
            la += vn[k - 1] * dt[k] / (r_n + alt)
            lo += ve[k - 1] * dt[k] / ((r_e + alt) * math.cos(la))
        lat[k], lon[k] = la, lo
    return lat, lon


def build_trajectory(sc: Scenario) -> Trajectory:
    """Return the scenario's true trajectory on its model grid."""
    t, hdg, spd = profile(sc.route, sc.model_step_s)
    lat, lon = positions(sc.start, t, hdg, spd)
    return Trajectory(t_s=t, heading_rad=hdg, speed_mps=spd, lat_rad=lat, lon_rad=lon,
                      alt_m=sc.start.alt_m)


def sample_times_ns(duration_s: float, rate_hz: float) -> NDArray[np.int64]:
    """Return ``0, 1/rate, ...`` up to ``duration_s``, ns (whole-ns period)."""
    n = int(math.floor(duration_s * rate_hz + 1e-9)) + 1
    return (np.arange(n) * round(1e9 / rate_hz)).astype(np.int64)


def _fix_times_ns(fixes: FixSpec | None, duration_s: float) -> NDArray[np.int64]:
    """Fix times on the node's 1-s publish ticks plus the offset, none inside an outage."""
    if fixes is None:
        return np.zeros(0, dtype=np.int64)
    period = fixes.period_s
    wanted = list(fixes.times_s) if fixes.times_s else \
        [k * period for k in range(1, int((duration_s - TICK_OFFSET_S) // period) + 1)]
    out = []
    for tk in wanted:
        tk = round(tk)  # on the node's 1-s publish ticks
        if 0 < tk <= duration_s - TICK_OFFSET_S and \
                not any(a <= tk <= b for a, b in fixes.outages):
            out.append(int(round(tk * 1e9)) + int(TICK_OFFSET_S * 1e9))
    return np.array(out, dtype=np.int64)


def message_times(sc: Scenario, duration_s: float) -> MessageTimes:
    """Return the scenario's message times over ``duration_s`` (INS and fixes if it has fixes)."""
    rates = sc.rates
    ins = sample_times_ns(duration_s, rates.ins_hz) + int(TICK_OFFSET_S * 1e9)
    ins = ins[ins <= int(duration_s * 1e9)]
    return MessageTimes(
        imu=sample_times_ns(duration_s, rates.imu_hz),
        heading=sample_times_ns(duration_s, rates.heading_hz),
        speed=sample_times_ns(duration_s, rates.speed_hz),
        temperature=sample_times_ns(duration_s, rates.temperature_hz),
        ins=ins if sc.fixes is not None else np.zeros(0, dtype=np.int64),
        fix=_fix_times_ns(sc.fixes, duration_s))
