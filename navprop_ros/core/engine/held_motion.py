# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The forecast's held kinematics: unaccelerated motion at the held heading and speed.

The forecast answers "when is the threshold reached if the vehicle holds its
heading and speed". Holding the newest raw IMU sample over the look-ahead
would describe a vehicle that keeps the sample's vibration (say 0.5 m/s^2
sideways) for hours, which contradicts a held heading and speed. A vehicle
that holds heading, speed and attitude over the rotating earth measures, in
the level frame (ENU),

- specific force ``f_l = (2 Omega_ie + omega_en) x v_l + (0, 0, g)``,
- angular rate ``omega_il = Omega_ie + omega_en``,

with the earth rate ``Omega_ie = W (0, cos L, sin L)``, the transport rate
``omega_en = (-v_N / R_N, v_E / R_E, v_E tan L / R_E)`` (WGS-84 radii at
the linearisation latitude ``L`` and altitude) and normal gravity ``g``;
in the body frame ``f_b = mat_lb^T f_l``, ``omega_b = mat_lb^T omega_il``.

The heading, speed, roll, pitch and temperature are first rounded onto fixed
steps (:class:`HoldSteps`), so that measurement noise does not change the
forecast's kinematics and the full model's cached forecast plan is reused.
The rounding is a pure function of the inputs (no history), so live and
replay give identical numbers from identical inputs. The propagation keeps
using the measured samples; only the forecast reads these.
"""

from dataclasses import dataclass
import functools
import math

import numpy as np
from numpy.typing import NDArray

from navprop_ros.core.frames.earth import OMEGA_IE, gravity_wgs84, radii_of_curvature
from navprop_ros.core.models.model import Kinematics
from navprop_ros.core.frames.rotations import level_tilt, mat_lb_from_euler, rot_y

__all__ = ['HoldSteps', 'DEFAULT_HOLD_STEPS', 'EXACT', 'held_kinematics', 'quantise', 'tilt_angles',
           'unaccelerated_motion']


@dataclass(frozen=True, kw_only=True)
class HoldSteps:
    """The steps the held kinematics are rounded onto (0: not rounded).

    Attributes
    ----------
    heading_rad : float
        Heading step, rad.
    speed_mps : float
        Speed step, m/s.
    tilt_rad : float
        Roll and pitch step, rad.
    temperature_c : float
        Temperature step, degC.
    """

    heading_rad: float
    speed_mps: float
    tilt_rad: float
    temperature_c: float


#: the default steps: heading 0.2 deg, speed 0.2 m/s, roll and pitch 0.1 deg; at a bin
#: edge the crossing time differs from the unrounded one by at most 0.11 s with the
#: default sources and 0.06 s with config/rover_datasheet.yaml (docs/physics.md, tested).
#: The temperature is not rounded: with a 10 ug/degC accelerometer coefficient 2 degC
#: from calibration, a 0.1 degC step already moves the crossing by 7.6 s
DEFAULT_HOLD_STEPS = HoldSteps(heading_rad=math.radians(0.2), speed_mps=0.2,
                               tilt_rad=math.radians(0.1), temperature_c=0.0)
#: no rounding: the held kinematics of the exact inputs
EXACT = HoldSteps(heading_rad=0.0, speed_mps=0.0, tilt_rad=0.0, temperature_c=0.0)


def quantise(value: float, step: float) -> float:
    """Return ``value`` rounded to the nearest multiple of ``step`` (``value`` if step is 0)."""
    if step <= 0.0:
        return float(value)
    return step * round(value / step)


def tilt_angles(mat_lb: NDArray[np.float64]) -> tuple[float, float]:
    """Return the off-level angles ``(beta, theta)`` of an attitude, rad.

    Parameters
    ----------
    mat_lb : ndarray, shape (3, 3)
        FLU body to ENU level.

    Returns
    -------
    tuple of float
        ``beta`` (roll, about forward, right side down positive) and
        ``theta`` (pitch, nose up positive), rad, such that
        ``mat_lb = mat_lb_from_heading(h) @ tilt_matrix(beta, theta)`` for the
        heading ``h`` of the forward axis (:func:`~navprop_ros.core.frames.rotations.tilt_matrix`).
    """
    tilt = level_tilt(mat_lb)
    theta = math.atan2(tilt[2, 0], tilt[0, 0])
    rolled = rot_y(theta) @ tilt
    return math.atan2(rolled[2, 1], rolled[1, 1]), theta


def unaccelerated_motion(heading_rad: float, speed_mps: float, lat_rad: float, alt_m: float
                         ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Return what a vehicle holding heading, speed and attitude measures, level frame.

    Parameters
    ----------
    heading_rad : float
        True heading, rad, clockwise from north.
    speed_mps : float
        Ground speed along the heading, m/s (level, no vertical velocity).
    lat_rad, alt_m : float
        Geodetic latitude, rad, and height above the WGS-84 ellipsoid, m.

    Returns
    -------
    f_l : ndarray, shape (3,)
        Specific force ``(2 Omega_ie + omega_en) x v_l + (0, 0, g)``, ENU, m/s^2.
    omega_il : ndarray, shape (3,)
        Angular rate of the level frame ``Omega_ie + omega_en``, ENU, rad/s.
    """
    r_m, r_t = radii_of_curvature(lat_rad)
    r_n, r_e = r_m + alt_m, r_t + alt_m
    v_l = speed_mps * np.array([math.sin(heading_rad), math.cos(heading_rad), 0.0])
    omega_ie = OMEGA_IE * np.array([0.0, math.cos(lat_rad), math.sin(lat_rad)])
    omega_en = np.array([-v_l[1] / r_n, v_l[0] / r_e, v_l[0] * math.tan(lat_rad) / r_e])
    f_l = np.cross(2.0 * omega_ie + omega_en, v_l)
    f_l[2] += gravity_wgs84(lat_rad, alt_m)
    return f_l, omega_ie + omega_en


def held_kinematics(kin: Kinematics, *, lat_rad: float, alt_m: float,
                    steps: HoldSteps = DEFAULT_HOLD_STEPS) -> Kinematics:
    """Return the forecast's kinematics: ``kin``'s heading, speed and tilt held, unaccelerated.

    Parameters
    ----------
    kin : Kinematics
        The tick's kinematics (their raw IMU sample is not used).
    lat_rad, alt_m : float
        Where the motion is held: latitude, rad, and altitude, m (the
        model's linearisation point).
    steps : HoldSteps
        Rounding of heading, speed, roll, pitch and temperature.

    Returns
    -------
    Kinematics
        Rounded heading and speed, the attitude of the rounded heading, roll
        and pitch, and the body-frame specific force and rate of
        :func:`unaccelerated_motion`; the rounded temperature (None stays None).
    """
    heading = quantise(kin.heading_rad, steps.heading_rad) % (2.0 * math.pi)
    speed = max(0.0, quantise(kin.speed_mps, steps.speed_mps))
    beta, theta = tilt_angles(np.asarray(kin.mat_lb, dtype=np.float64))
    temp = kin.temperature_c
    return _held_motion(heading, speed, quantise(beta, steps.tilt_rad),
                        quantise(theta, steps.tilt_rad),
                        None if temp is None else quantise(temp, steps.temperature_c),
                        float(lat_rad), float(alt_m))


@functools.lru_cache(maxsize=64)
def _held_motion(heading: float, speed: float, beta: float, theta: float,
                 temperature_c: float | None, lat_rad: float, alt_m: float) -> Kinematics:
    """Return the held kinematics of rounded inputs, cached (read-only arrays).

    A pure function of its arguments: within a bin every tick gets the same
    object, so the forecast does not redo the earth-rate and transport-rate
    algebra at each tick.
    """
    mat_lb = mat_lb_from_euler(heading, beta, theta)
    f_l, omega_l = unaccelerated_motion(heading, speed, lat_rad, alt_m)
    out = Kinematics(heading_rad=heading, speed_mps=speed, mat_lb=mat_lb,
                     omega_ib_b=mat_lb.T @ omega_l, f_ib_b=mat_lb.T @ f_l,
                     temperature_c=temperature_c)
    for arr in (out.mat_lb, out.omega_ib_b, out.f_ib_b):
        arr.setflags(write=False)
    return out
