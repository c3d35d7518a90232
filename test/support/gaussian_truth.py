# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""An independent 2-D Gaussian quantile: the truth of the protection-level tests.

The probability outside a disc is the bivariate normal density integrated in
polar coordinates: the radial integral is closed, ``int_r^inf rho
exp(-rho^2 q / 2) d rho = exp(-r^2 q / 2) / q`` with ``q(t) = cos^2 t / s1^2 +
sin^2 t / s2^2``, and the angle is left to adaptive quadrature
(scipy.integrate.quad); the quantile is Brent's root of its logarithm. No
part of it is the package's formula (an erf integral along the major axis).
"""

import math

import numpy as np
from scipy import integrate, optimize

__all__ = ['principal_sigmas', 'tail', 'quantile', 'level_of']


def principal_sigmas(cov):
    """Return the major and minor 1-sigma (m) of the horizontal block of ``cov``."""
    low, high = np.linalg.eigvalsh(np.asarray(cov)[:2, :2])
    return math.sqrt(high), math.sqrt(max(low, 0.0))


def tail(s1, s2, r):
    """Return P(|x| > r) for x ~ N(0, diag(s1^2, s2^2)), by polar integration."""
    def outside(t):
        q = math.cos(t) ** 2 / s1 ** 2 + math.sin(t) ** 2 / s2 ** 2
        return math.exp(-0.5 * r * r * q) / q
    # symmetric: twice the half turn about the major axis, the peak at t = 0
    value, _ = integrate.quad(outside, -0.5 * math.pi, 0.5 * math.pi, epsabs=0.0,
                              epsrel=1e-13, limit=1000, points=[0.0])
    return value / (math.pi * s1 * s2)


def quantile(s1, s2, risk, *, xtol=1e-12, rtol=1e-14):
    """Return the radius (m) with ``tail(s1, s2, r) = risk``, by Brent's root."""
    return optimize.brentq(lambda r: math.log(tail(s1, s2, r)) - math.log(risk),
                           0.5 * s1, 12.0 * s1, xtol=xtol, rtol=rtol)


def level_of(cov, risk):
    """Return the radius holding the error with probability 1 - risk (m) for ``cov``."""
    s1, s2 = principal_sigmas(cov)
    return quantile(s1, s2, risk)
