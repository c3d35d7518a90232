# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Unit conversions: datasheet units to SI.

Every quantity inside the core is SI (m, s, rad, m/s^2, rad/s). Parameter
names carry the datasheet unit (``_arcsec``, ``_ug``, ``_ppm``, ``_dph``) and
are converted once, at the boundary, with the factors below: multiply a
datasheet value by the factor to get SI.
"""

import math

from navprop_ros.core.frames.earth import G0

__all__ = [
    'ARCSEC', 'DEG', 'DPH', 'DEG_PER_SQRT_H', 'FOOT', 'KNOT', 'MICRO_G',
    'MPS_PER_SQRT_H', 'NMI', 'PPM', 'DEG_F', 'MINUTE', 'HOUR',
]

#: one degree in rad
DEG = math.pi / 180.0
#: one arc second in rad
ARCSEC = DEG / 3600.0
#: one micro-g in m/s^2 (standard gravity, as datasheets use)
MICRO_G = 1e-6 * G0
#: one part per million (dimensionless)
PPM = 1e-6
#: one degree per hour in rad/s
DPH = DEG / 3600.0
#: one deg/sqrt(h) (angle random walk) in rad/sqrt(s)
DEG_PER_SQRT_H = DEG / 60.0
#: one (m/s)/sqrt(h) (velocity random walk) in m/s/sqrt(s)
MPS_PER_SQRT_H = 1.0 / 60.0
#: one international foot in m
FOOT = 0.3048
#: one knot in m/s
KNOT = 1852.0 / 3600.0
#: one nautical mile in m
NMI = 1852.0
#: one degree Fahrenheit step in degC (a temperature difference)
DEG_F = 5.0 / 9.0
#: one minute in s
MINUTE = 60.0
#: one hour in s
HOUR = 3600.0
