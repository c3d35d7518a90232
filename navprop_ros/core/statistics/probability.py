# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Probability of a 2-D Gaussian position error: exact horizontal radius.

The horizontal error at probability ``p`` (the ANP/EPU sense) is the radius
``r`` of the circle about the true position that holds the error with
probability ``p``. For ``x ~ N(0, diag(l1, l2))`` with ``l1 >= l2`` and
``x1 = r sin u``::

    P(|x| <= r) = int_{-pi/2}^{pi/2} r cos u  N(r sin u; 0, l1)
                  erf(r cos u / sqrt(2 l2)) du

which is smooth in ``u`` and integrated by Gauss-Legendre over the part of
``u`` where ``|x1| < 8.5 sqrt(l1)`` (the rest is below double precision). ``r``
follows from a table of ``r / sqrt(l1)`` against the axis ratio (regula falsi
between the 1-D and the circular radius) refined by Halley steps, whose
derivatives are the closed-form density of ``|x|``. No circular approximation
is made.
"""

import functools
import math

import numpy as np
from numpy.typing import NDArray
from scipy.special import erf, i0e, i1e, ndtri  # type: ignore[import-untyped]

from navprop_ros.core.errors import ConfigError

__all__ = ['containment_probability', 'horizontal_radius', 'horizontal_radii',
           'check_probability', 'protection_level', 'MIN_RISK']


@functools.lru_cache(maxsize=4)
def _quadrature(nodes: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Return Gauss-Legendre nodes and weights on [-1, 1]."""
    return np.polynomial.legendre.leggauss(nodes)


#: beyond this many major-axis sigmas the density is below double precision
_TAIL_SIGMAS = 8.5


def check_probability(p: float, *, name: str = 'probability') -> float:
    """Return ``p`` if it lies strictly between 0 and 1, else raise ConfigError."""
    if not (0.0 < p < 1.0) or not math.isfinite(p):
        raise ConfigError(f'{name}: {p} must lie strictly between 0 and 1')
    return float(p)


def _principal_sigmas(cov: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    cov = np.asarray(cov, dtype=float)[..., :2, :2]
    a, b, c = cov[..., 0, 0], 0.5 * (cov[..., 0, 1] + cov[..., 1, 0]), cov[..., 1, 1]
    mean = 0.5 * (a + c)
    half = np.sqrt(0.25 * (a - c) ** 2 + b * b)
    l1 = np.maximum(mean + half, 0.0)
    l2 = np.maximum(mean - half, 0.0)
    return np.sqrt(l1), np.sqrt(l2)


def containment_probability(cov: NDArray[np.float64], radius_m: float | NDArray[np.float64], *,
                            nodes: int = 96) -> NDArray[np.float64]:
    """Return ``P(|x| <= radius)`` for ``x ~ N(0, cov[:2, :2])``.

    Parameters
    ----------
    cov : ndarray, shape (..., 2, 2) or (..., 3, 3)
        Position covariance, m^2 (only the horizontal block is used).
    radius_m : float or ndarray broadcastable to ``cov.shape[:-2]``
        Radius, m.
    nodes : int
        Gauss-Legendre nodes (96: ~1e-12; 32: ~1e-7 at axis ratios above 0.01).

    Returns
    -------
    ndarray, shape ``cov.shape[:-2]``
        Probability in [0, 1].
    """
    s1, s2 = _principal_sigmas(cov)
    r = np.broadcast_to(np.asarray(radius_m, dtype=float), s1.shape)
    x, w = _quadrature(nodes)
    r_ = r[..., None]
    s1_ = np.maximum(s1[..., None], 1e-300)
    # integrate only where the major-axis density lives, so that a radius of
    # many sigmas does not leave the peak between two nodes
    with np.errstate(divide='ignore', invalid='ignore'):
        u_max = np.arcsin(np.clip(_TAIL_SIGMAS * s1_ / np.where(r_ > 0, r_, 1.0), 0.0, 1.0))
    u = u_max * x
    weights = u_max * w
    x1 = r_ * np.sin(u)
    x2 = r_ * np.cos(u)
    dens = np.exp(-0.5 * (x1 / s1_) ** 2) / (math.sqrt(2 * math.pi) * s1_)
    with np.errstate(divide='ignore', invalid='ignore'):
        inner = np.where(s2[..., None] > 0, erf(x2 / (math.sqrt(2.0) * s2[..., None])), 1.0)
    prob = np.sum(weights * x2 * dens * inner, axis=-1)
    prob = np.where(s1 > 0, prob, np.where(r >= 0, 1.0, 0.0))
    return np.clip(prob, 0.0, 1.0)


_RATIOS = np.linspace(0.0, 1.0, 257)


@functools.lru_cache(maxsize=16)
def _radius_table(p: float) -> NDArray[np.float64]:
    """Return ``r / s1`` at probability ``p`` for each ratio ``s2/s1`` of :data:`_RATIOS`.

    Regula falsi (Illinois) on the exact containment probability, all ratios
    at once, inside the bracket of the 1-D radius (ratio 0) and the circular
    one (ratio 1); it converges superlinearly to double precision.
    """
    lo_end = float(ndtri(0.5 * (1.0 + p)))
    hi_end = math.sqrt(-2.0 * math.log1p(-p))
    covs = np.zeros((_RATIOS.size - 2, 2, 2))
    covs[:, 0, 0] = 1.0
    covs[:, 1, 1] = _RATIOS[1:-1] ** 2

    def excess(r: NDArray[np.float64]) -> NDArray[np.float64]:
        return containment_probability(covs, r) - p

    lo = np.full(_RATIOS.size - 2, lo_end)
    hi = np.full(_RATIOS.size - 2, hi_end)
    f_lo, f_hi = excess(lo), excess(hi)
    side = np.zeros(lo.size)
    for _ in range(40):
        width = hi - lo
        if np.all(width <= 4e-16 * hi):
            break
        denom = f_hi - f_lo
        mid = np.where(denom > 0, hi - f_hi * width / np.where(denom > 0, denom, 1.0),
                       0.5 * (lo + hi))
        mid = np.clip(mid, lo, hi)
        f_mid = excess(mid)
        up = f_mid >= 0
        # Illinois: halve the stale end's value when the same end moves twice
        f_lo = np.where(up & (side == 1), 0.5 * f_lo, f_lo)
        f_hi = np.where(~up & (side == -1), 0.5 * f_hi, f_hi)
        hi, f_hi = np.where(up, mid, hi), np.where(up, f_mid, f_hi)
        lo, f_lo = np.where(up, lo, mid), np.where(up, f_lo, f_mid)
        side = np.where(up, 1, -1)
        done = f_mid == 0
        lo, hi = np.where(done, mid, lo), np.where(done, mid, hi)
    out = np.concatenate([[lo_end], 0.5 * (lo + hi), [hi_end]])
    out.setflags(write=False)
    return out


def horizontal_radius(cov: NDArray[np.float64], probability: float = 0.95) -> float:
    """Return the exact horizontal radius (m) holding the error with ``probability``.

    The radius scales with the major-axis sigma and depends otherwise only on
    the axis ratio, so a cached table per probability gives a starting value
    (:func:`_table_start`) that Halley steps on the exact containment
    probability refine (:func:`_halley_step`: the quadrature's value, the
    closed-form density of the radius and its slope). A step below
    :data:`_LAST_STEP` of the radius leaves an error of the order of its
    cube: the radius is then exact to rounding.

    Parameters
    ----------
    cov : ndarray, shape (2, 2) or (3, 3)
        Position covariance, ENU, m^2.
    probability : float
        In (0, 1), for example 0.95.

    Returns
    -------
    float
        Radius, m (0 for a zero covariance).
    """
    p = check_probability(probability)
    s1, s2 = _principal_sigmas_scalar(cov)
    if not math.isfinite(s1):
        raise ConfigError('covariance is not finite')
    if s1 == 0.0:
        return 0.0
    ratio = min(1.0, s2 / s1)
    if ratio < 1e-6:
        return s1 * float(ndtri(0.5 * (1.0 + p)))
    r = s1 * _table_start(_radius_table(p), ratio)
    for _ in range(8):
        step = _halley_step(s1, s2, r, p)
        r -= step
        if abs(step) <= _LAST_STEP * r:
            break
    return r


#: a Halley step below this fraction of the radius is the last: the error left is of the order
#: of its cube (times at most ~1e4, thin ellipses at low probability), below 1e-14
_LAST_STEP = 1e-6


def _principal_sigmas_scalar(cov: NDArray[np.float64]) -> tuple[float, float]:
    """Return :func:`_principal_sigmas` of one covariance, on plain floats (the same values)."""
    a, b, c = float(cov[0, 0]), 0.5 * (float(cov[0, 1]) + float(cov[1, 0])), float(cov[1, 1])
    mean = 0.5 * (a + c)
    d = a - c
    half = math.sqrt(0.25 * (d * d) + b * b)
    return math.sqrt(max(mean + half, 0.0)), math.sqrt(max(mean - half, 0.0))


def _table_start(table: NDArray[np.float64], ratio: float) -> float:
    """Return ``r / s1`` at ``ratio`` from :func:`_radius_table`, cubic in the four nearest rows.

    Lagrange through rows ``i .. i + 3`` around ``ratio`` (kept inside the
    table); within about 1e-7 of the exact value except for the thinnest
    ellipses at low probability, where the Halley steps of
    :func:`horizontal_radius` take one step more.
    """
    x = ratio * (_RATIOS.size - 1)
    i = min(max(int(x) - 1, 0), _RATIOS.size - 4)
    t = x - i
    y0, y1, y2, y3 = (float(v) for v in table[i:i + 4])
    return (-y0 * (t - 1.0) * (t - 2.0) * (t - 3.0) + 3.0 * y1 * t * (t - 2.0) * (t - 3.0)
            - 3.0 * y2 * t * (t - 1.0) * (t - 3.0) + y3 * t * (t - 1.0) * (t - 2.0)) / 6.0


def _halley_step(s1: float, s2: float, r: float, p: float) -> float:
    """Return the Halley step on ``P(|x| <= r) - p`` for principal sigmas ``s1 >= s2 > 0`` (m).

    The value is the exact quadrature (:func:`_containment_scalar`); the
    derivative is the density of the radius ``|x|``, in closed form::

        g(r) = r / (s1 s2) exp(-r^2 / (2 s1^2)) i0e(b r^2),
        b = (1 / s2^2 - 1 / s1^2) / 4

        g'(r) / g(r) = 1 / r - r / s1^2 + 2 b r (i1e(b r^2) / i0e(b r^2) - 1)

    (``i0e``, ``i1e``: the exponentially scaled modified Bessel functions).
    0 if the density is not positive and finite (the step cannot be taken).
    """
    f = _containment_scalar(s1, s2, r) - p
    beta = 0.25 * (1.0 / (s2 * s2) - 1.0 / (s1 * s1))
    x = beta * r * r
    i0, i1 = float(i0e(x)), float(i1e(x))
    density = r / (s1 * s2) * math.exp(-0.5 * (r / s1) ** 2) * i0
    if not 0.0 < density < math.inf:
        return 0.0
    newton = f / density
    slope = 1.0 / r - r / (s1 * s1) + 2.0 * beta * r * (i1 / i0 - 1.0)
    halley = 1.0 - 0.5 * newton * slope
    return newton / halley if halley > 0.5 else newton


_SQRT_2PI = math.sqrt(2.0 * math.pi)


def _containment_scalar(s1: float, s2: float, r: float) -> float:
    """Return :func:`containment_probability` (96 nodes) for one ``s1 > 0``, ``r > 0``.

    The same quadrature on plain floats: the Halley steps call it for every
    radius, where the broadcasting version's overhead dominates.
    """
    x, w = _quadrature(96)
    u_max = math.asin(min(1.0, _TAIL_SIGMAS * s1 / r))
    u = u_max * x
    x2 = r * np.cos(u)
    dens = np.exp(-0.5 * (r * np.sin(u) / s1) ** 2)
    if s2 > 0.0:
        dens *= erf(x2 / (math.sqrt(2.0) * s2))
    prob = u_max * float(np.dot(w, x2 * dens)) / (_SQRT_2PI * s1)
    return min(1.0, max(0.0, prob))


#: the smallest integrity risk accepted: below it ``1 - risk`` keeps too few digits of ``risk``
#: (at 1e-12 the radius is still exact to ~1e-6 of itself)
MIN_RISK = 1e-12


def protection_level(cov: NDArray[np.float64], risk: float) -> float:
    """Return the horizontal protection level (m) at integrity ``risk``.

    The radius of the circle about the true position that holds the error
    with probability ``1 - risk`` under ``x ~ N(0, cov[:2, :2])``: the exact
    2-D Gaussian of :func:`horizontal_radius`. For a circular covariance
    (equal principal sigmas ``s``) the closed form ``s sqrt(2 ln(1 / risk))``,
    which keeps full precision however small ``risk`` is; otherwise
    :func:`horizontal_radius` at ``1 - risk`` (its table is bracketed by the
    1-D and the circular radius at that probability, so a tail probability
    such as 1e-7 is found to ~1e-11 of the radius).

    Parameters
    ----------
    cov : ndarray, shape (2, 2) or (3, 3)
        Position covariance, ENU, m^2.
    risk : float
        Integrity risk, in [:data:`MIN_RISK`, 0.5).

    Returns
    -------
    float
        Protection level, m (0 for a zero covariance).

    Raises
    ------
    ConfigError
        For a risk outside [:data:`MIN_RISK`, 0.5) or a covariance that is not
        finite.
    """
    if not MIN_RISK <= risk < 0.5:
        raise ConfigError(f'integrity.risk: {risk} must lie in [{MIN_RISK:g}, 0.5)')
    s1, s2 = _principal_sigmas_scalar(cov)
    if not math.isfinite(s1):
        raise ConfigError('covariance is not finite')
    if s2 >= s1:
        return s1 * math.sqrt(-2.0 * math.log(risk))
    return horizontal_radius(cov, 1.0 - risk)


def horizontal_radii(cov: NDArray[np.float64], probability: float = 0.95) -> NDArray[np.float64]:
    """Return the horizontal radius of each covariance of a stack, from the table alone.

    The forecast's fast read-out: linear interpolation in the cached table of
    :func:`horizontal_radius` (257 axis ratios), without the secant steps;
    relative error below 1e-5.

    Parameters
    ----------
    cov : ndarray, shape (..., 2, 2) or (..., 3, 3)
        Position covariances, ENU, m^2.
    probability : float
        In (0, 1).

    Returns
    -------
    ndarray, shape ``cov.shape[:-2]``
        Radii, m.
    """
    p = check_probability(probability)
    s1, s2 = _principal_sigmas(cov)
    ratio = np.divide(s2, s1, out=np.zeros_like(s1), where=s1 > 0)
    return s1 * np.interp(np.minimum(ratio, 1.0), _RATIOS, _radius_table(p))
