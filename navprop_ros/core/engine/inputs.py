# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The engine's input checks, per sample and vectorised over an IMU batch.

Each check names the rule an input broke (the ``<reason>`` of its counter):

- a non-finite value or stamp: ``non_finite``;
- a stamp older than or equal to the input's previous one: ``time_backwards``
  or ``time_repeat``;
- an orientation whose norm is off 1 by more than
  :data:`QUATERNION_TOLERANCE`: ``non_unit_quaternion``;
- an angular rate or specific force beyond the plausibility limits
  (:class:`ImuLimits`): ``out_of_range``;
- a stamp further ahead of the engine's clock than ``max_future_s``:
  ``future_stamp``, an auxiliary one that far behind the IMU time base
  ``stale_stamp`` (checked by the engine);
- a fix covariance that is not a finite, sane PSD matrix: ``bad_covariance``.
"""

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from numpy.typing import NDArray

__all__ = ['QUATERNION_TOLERANCE', 'BATCH_REASONS', 'StampGuard', 'ImuLimits',
           'imu_sample_problem', 'batch_all_valid', 'batch_plainly_valid', 'batch_reason_codes',
           'fix_covariance', 'NO_LIMITS', 'floor_covariance']

#: a quaternion whose norm differs from 1 by more than this is rejected
QUATERNION_TOLERANCE = 1e-2

#: the reason codes of :func:`batch_reason_codes` (0: accepted)
BATCH_REASONS = {1: 'non_finite', 2: 'non_unit_quaternion', 3: 'time_repeat',
                 4: 'time_backwards', 5: 'out_of_range'}

#: the largest finite float64
_LARGEST_FLOAT = float(np.finfo(np.float64).max)

#: a fix variance beyond this (a 1e6 m sigma) is not a position update
_MAX_FIX_VARIANCE_M2 = 1e12

Rows = NDArray[np.float64] | None


@dataclass(frozen=True, kw_only=True)
class ImuLimits:
    """Plausibility limits of an IMU sample, per component, IMU frame.

    Attributes
    ----------
    max_rate_rps : float
        Largest plausible angular rate component, rad/s.
    max_force_mps2 : float
        Largest plausible specific-force component, m/s^2.
    """

    max_rate_rps: float = math.inf
    max_force_mps2: float = math.inf


#: no plausibility limit (finite values only)
NO_LIMITS = ImuLimits()


class StampGuard:
    """The newest accepted stamp of each input, and the order rule.

    Attributes
    ----------
    time_base : float
        The newest accepted IMU stamp, s (-inf before the first): the
        engine's time base, kept by :meth:`forget`.
    """

    def __init__(self) -> None:
        self._last: dict[str, float] = {}
        self.time_base = -math.inf

    def forget(self) -> 'StampGuard':
        """Return a guard that has seen no stamp but keeps :attr:`time_base`."""
        guard = StampGuard()
        guard.time_base = self.time_base
        return guard

    def last(self, source: str, default: float = -math.inf) -> float:
        """Return the newest accepted stamp of ``source``, s (``default`` if none)."""
        return self._last.get(source, default)

    def problem(self, source: str, stamp: float) -> str | None:
        """Check a stamp; accept it (remember it) or return the broken rule."""
        if not math.isfinite(stamp):
            return 'non_finite'
        last = self._last.get(source)
        if last is not None and stamp <= last:
            return 'time_repeat' if stamp == last else 'time_backwards'
        self.accept(source, stamp)
        return None

    def accept(self, source: str, stamp: float) -> None:
        """Remember ``stamp`` as the newest accepted of ``source`` (checked already)."""
        self._last[source] = stamp
        if source == 'imu':
            self.time_base = stamp

    def describe(self, source: str, stamp: float) -> str:
        """Return the detail of a stamp rejection."""
        return f'{source} stamp {stamp!r} not after {self._last.get(source)!r}'


def imu_sample_problem(quaternion: Sequence[float] | None, omega: Sequence[float] | None,
                       force: Sequence[float] | None,
                       limits: ImuLimits = NO_LIMITS) -> tuple[str, str] | None:
    """Check one IMU sample's values; return ``(reason, detail)`` or None if usable."""
    isfinite = math.isfinite
    for group in (quaternion, omega, force):
        if group is not None and not all(isfinite(v) for v in group):
            return 'non_finite', 'IMU value is NaN or Inf'
    for group, limit, what, unit in ((omega, limits.max_rate_rps, 'angular rate', 'rad/s'),
                                     (force, limits.max_force_mps2, 'specific force', 'm/s^2')):
        if group is not None and max(abs(v) for v in group) > limit:
            return 'out_of_range', (f'IMU {what} {max(abs(v) for v in group):g} {unit} beyond '
                                    f'the plausible {limit:g} {unit}')
    if quaternion is not None:
        norm = math.sqrt(sum(v * v for v in quaternion))
        if abs(norm - 1.0) > QUATERNION_TOLERANCE:
            return 'non_unit_quaternion', f'IMU quaternion norm {norm:.4f} is not 1'
    return None


def batch_all_valid(stamps: NDArray[np.float64], last: float, quaternion: Rows,
                    omega: Rows, force: Rows, limits: ImuLimits = NO_LIMITS) -> bool:
    """Return True if every sample of a batch passes the per-sample checks.

    Parameters
    ----------
    stamps : ndarray, shape (N,)
        Times, s (N >= 1).
    last : float
        The newest accepted IMU stamp before the batch, s.
    quaternion : ndarray, shape (N, 4), or None
        Orientations.
    omega, force : ndarray, shape (N, 3), or None
        Rates and specific forces.
    """
    if not stamps[0] > last or (stamps.size > 1 and not np.all(stamps[1:] > stamps[:-1])):
        return False
    # a sum is finite only if every term is (an overflow just takes the slow path)
    for group in (quaternion, omega, force):
        if group is not None and not math.isfinite(float(np.add.reduce(group, None))):
            return False
    if quaternion is not None:
        norm = np.sqrt(np.einsum('ij,ij->i', quaternion, quaternion))
        if not np.all(np.abs(norm - 1.0) <= QUATERNION_TOLERANCE):
            return False
    for group, limit in ((omega, limits.max_rate_rps), (force, limits.max_force_mps2)):
        if group is not None and group.size and not float(np.max(np.abs(group))) <= limit:
            return False
    return bool(math.isfinite(stamps[-1]))


def batch_plainly_valid(stamps: NDArray[np.float64], last: float, quaternion: Rows,
                        omega: Rows, force: Rows,
                        limits: ImuLimits = NO_LIMITS) -> float | None:
    """Return the largest step between samples if every one plainly passes, else None.

    The fast path's check, a few reductions over the whole batch: a float
    only where every sample passes the per-sample checks (where
    :func:`batch_all_valid` is True, unless one of its sums overflows), and
    None also where it cannot tell at once (a sum or a step that
    overflows). The arguments are those of :func:`batch_all_valid`.

    Returns
    -------
    float or None
        ``max(diff(stamps))``, s (0 for one sample); None: judge the batch
        with :func:`batch_all_valid` or :func:`batch_reason_codes`.
    """
    first = float(stamps[0])
    # a sum is finite only if every term is; the steps between finite stamps raise nothing
    if not first > last or not math.isfinite(float(np.add.reduce(stamps))):
        return None
    largest = 0.0
    if stamps.size > 1:
        steps = stamps[1:] - stamps[:-1]
        if not float(np.minimum.reduce(steps)) > 0.0:
            return None
        largest = float(np.maximum.reduce(steps))
    for group, limit in ((omega, limits.max_rate_rps), (force, limits.max_force_mps2)):
        # NaN propagates to the maximum and fails the comparison
        if group is not None and not float(np.maximum.reduce(np.abs(group), None)) <= \
                min(limit, _LARGEST_FLOAT):
            return None
    if quaternion is not None and not _norms_plain(quaternion):
        return None
    return largest if math.isfinite(largest) else None


def _norms_plain(quaternion: NDArray[np.float64]) -> bool:
    """Return True if every row's norm is within :data:`QUATERNION_TOLERANCE` of 1.

    ``|sqrt(x) - 1|`` rounds monotonically on each side of 1, so the
    smallest and largest squared norms decide for every row (the same
    numbers as :func:`batch_all_valid`'s).
    """
    squares = np.einsum('ij,ij->i', quaternion, quaternion)
    return abs(math.sqrt(float(np.minimum.reduce(squares))) - 1.0) <= QUATERNION_TOLERANCE \
        and abs(math.sqrt(float(np.maximum.reduce(squares))) - 1.0) <= QUATERNION_TOLERANCE


def batch_reason_codes(stamps: NDArray[np.float64], last: float, quaternion: Rows,
                       omega: Rows, force: Rows,
                       limits: ImuLimits = NO_LIMITS) -> NDArray[np.int8]:
    """Apply the per-sample rules to a batch; return each sample's reason code.

    The codes are those of :data:`BATCH_REASONS`, 0 for an accepted sample,
    in the per-sample order of the checks: values, plausibility, quaternion
    norm, stamp, stamp order. The arguments are those of
    :func:`batch_all_valid`.
    """
    n = stamps.size
    reason = np.zeros(n, dtype=np.int8)
    finite = np.ones(n, dtype=bool)
    for group in (quaternion, omega, force):
        if group is not None:
            finite &= np.isfinite(group).all(axis=1)
    reason[~finite] = 1
    for group, limit in ((omega, limits.max_rate_rps), (force, limits.max_force_mps2)):
        if group is not None:
            with np.errstate(invalid='ignore'):
                beyond = np.any(np.abs(group) > limit, axis=1)
            reason[(reason == 0) & beyond] = 5
    if quaternion is not None:
        with np.errstate(invalid='ignore'):
            norm = np.sqrt(np.sum(quaternion * quaternion, axis=1))
        reason[(reason == 0) & (np.abs(norm - 1.0) > QUATERNION_TOLERANCE)] = 2
    reason[(reason == 0) & ~np.isfinite(stamps)] = 1
    # accepted stamps rise strictly, so "after the last accepted" is "after the
    # running maximum" of every earlier sample that passed the value checks
    valid = reason == 0
    running = np.maximum.accumulate(np.where(valid, stamps, -math.inf))
    previous = np.concatenate([[last], np.maximum(running[:-1], last)])
    reason[valid & (stamps == previous)] = 3
    reason[valid & (stamps < previous)] = 4
    return reason


def fix_covariance(cov: NDArray[np.float64] | None, default_sigma_m: float,
                   min_sigma_m: float = 0.0) -> NDArray[np.float64] | None:
    """Return a usable fix covariance, or None if it is not finite, PSD and sane.

    Parameters
    ----------
    cov : ndarray, shape (3, 3), or None
        Position covariance, ENU, m^2; None for the default.
    default_sigma_m : float
        1-sigma per axis of a fix without covariance, m.
    min_sigma_m : float
        Floor of the 1-sigma along every principal axis, m: a smaller
        eigenvalue is raised to ``min_sigma_m ** 2`` (:func:`floor_covariance`).

    Returns
    -------
    ndarray, shape (3, 3), or None
        The symmetrised (and floored) covariance, m^2.
    """
    if cov is None:
        return np.eye(3) * default_sigma_m ** 2
    cov = np.asarray(cov, dtype=np.float64)
    if cov.shape != (3, 3) or not np.all(np.isfinite(cov)) \
            or np.max(np.abs(cov)) > _MAX_FIX_VARIANCE_M2:
        return None
    cov = 0.5 * (cov + cov.T)
    try:
        smallest = float(np.min(np.linalg.eigvalsh(cov)))
    except np.linalg.LinAlgError:
        return None
    if smallest < -1e-9 * max(1.0, float(np.max(np.abs(cov)))):
        return None
    return floor_covariance(cov, min_sigma_m)


def floor_covariance(cov: NDArray[np.float64], min_sigma_m: float) -> NDArray[np.float64]:
    """Raise every eigenvalue of a symmetric (3, 3) covariance to ``min_sigma_m ** 2``.

    Parameters
    ----------
    cov : ndarray, shape (3, 3)
        Symmetric PSD covariance, m^2.
    min_sigma_m : float
        Smallest 1-sigma along any principal axis, m.

    Returns
    -------
    ndarray, shape (3, 3)
        ``cov`` itself when no eigenvalue is below the floor, else the floored
        matrix, m^2.
    """
    floor = min_sigma_m ** 2
    values, vectors = np.linalg.eigh(cov)
    if floor <= 0.0 or float(values.min()) >= floor:
        return cov
    raised = (vectors * np.maximum(values, floor)) @ vectors.T
    return np.asarray(0.5 * (raised + raised.T), dtype=np.float64)
