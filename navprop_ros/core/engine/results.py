# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""What feeding the engine returns: snapshots, results, and their tally.

Data flows one way: every input method of
:class:`~navprop_ros.core.engine.budget.BudgetEngine` returns a :class:`FeedResult`
and one :class:`Tally` reads those results into the counters, so nothing
outside the engine writes its state.
"""

import math
from collections import Counter
from dataclasses import dataclass, field
from typing import Iterable, Mapping

import numpy as np
from numpy.typing import NDArray

from navprop_ros.core.sensors.sources import group_of

__all__ = ['Linearisation', 'Snapshot', 'Rejection', 'FeedResult', 'ResultBuilder', 'combine',
           'Tally', 'PARAMETER_SOURCE', 'FIRST_FIX_SOURCE']

#: where the linearisation point came from: the parameters, or the first fix before alignment
PARAMETER_SOURCE, FIRST_FIX_SOURCE = 'position.latitude_deg', 'first fix'


@dataclass(frozen=True, kw_only=True)
class Linearisation:
    """Where an error model is linearised (the full model's latitude and altitude).

    Attributes
    ----------
    latitude_deg : float
        Geodetic latitude, deg.
    altitude_m : float
        Height above the ellipsoid, m.
    source : str
        :data:`PARAMETER_SOURCE` (``position.latitude_deg`` and
        ``position.altitude_m``) or :data:`FIRST_FIX_SOURCE` (the first
        valid fix before alignment).
    """

    latitude_deg: float
    altitude_m: float
    source: str = PARAMETER_SOURCE

    def describe(self) -> str:
        """Return the latitude and its source, e.g. ``45.000 deg (position.latitude_deg)``."""
        return f'{self.latitude_deg:.3f} deg ({self.source})'


@dataclass(frozen=True, kw_only=True)
class Snapshot:
    """The budget at one publish tick.

    Attributes
    ----------
    stamp_s : float
        Input time of the tick, s.
    elapsed_s : float
        Time since the last alignment, fix or reset, s.
    cov_pos : ndarray, shape (3, 3)
        Position-error covariance, ENU, m^2.
    cov_att : ndarray, shape (3, 3)
        Attitude-error covariance about E, N, U, rad^2.
    radius_m : float
        Horizontal radius at the alert probability, m.
    bound_m : float
        The elapsed bound: the largest ``radius_m`` since the last
        alignment, fix or reset (:mod:`navprop_ros.core.engine.bound`), m.
    time_to_update_s : float
        Forecast time until the alert quantity reaches the threshold, s
        (0 once exceeded, +inf beyond the lookahead).
    update_needed : bool
        The latched alert.
    terms : dict of str to float
        Each term's 1-sigma horizontal contribution ``sqrt(trace)``, m.
    heading_rad, speed_mps : float
        Kinematics used for the step that ended here.
    flags : tuple of str
        Conditions such as ``speed_assumed_max`` or ``time_jump``.
    linearisation : Linearisation or None
        Where the model is linearised since its alignment; None for a model
        that uses no position (the report model).
    protection_level_m : float
        Horizontal radius holding the error with probability ``1 - risk``
        (``integrity.risk``), the largest of the model and its shadows, m;
        NaN when the risk is 0 (off).
    """

    stamp_s: float
    elapsed_s: float
    cov_pos: NDArray[np.float64]
    cov_att: NDArray[np.float64]
    radius_m: float
    bound_m: float
    time_to_update_s: float
    update_needed: bool
    terms: dict[str, float]
    heading_rad: float
    speed_mps: float
    flags: tuple[str, ...] = ()
    linearisation: Linearisation | None = None
    protection_level_m: float = math.nan

    @property
    def groups(self) -> dict[str, float]:
        """Per source group 1-sigma contribution (root of summed variances), m."""
        out: dict[str, float] = {}
        for name, value in self.terms.items():
            group = group_of(name)
            out[group] = out.get(group, 0.0) + value ** 2
        return {k: math.sqrt(v) for k, v in out.items()}


@dataclass(frozen=True, kw_only=True)
class Rejection:
    """Why an input was refused.

    Attributes
    ----------
    source : str
        The input (``imu``, ``heading``, ``speed``, ``fix``, ...).
    reason : str
        The rule it broke (``non_finite``, ``time_backwards``, ...).
    detail : str
        A message naming the value.
    """

    source: str
    reason: str
    detail: str

    @property
    def key(self) -> str:
        """Return the counter name ``<source>.<reason>``."""
        return f'{self.source}.{self.reason}'


@dataclass(frozen=True, kw_only=True)
class FeedResult:
    """What one call into the engine did.

    Attributes
    ----------
    snapshots : tuple of Snapshot
        The publish ticks it completed, in order.
    accepted : int
        Inputs accepted (0 or 1 for one input; up to N for a batch).
    rejected : mapping of str to int
        Inputs refused, by ``<source>.<reason>``.
    rejection : Rejection or None
        The last rejection or warning raised (what a log names).
    counts : mapping of str to int
        Every counter increment, including ``accepted``, ``rejected`` and
        events such as ``time_jump``, ``late`` or ``aligned``.
    aligned_at : Linearisation or None
        Set when the call aligned a model that uses a position: where it is
        linearised (the last alignment of the call).
    """

    snapshots: tuple[Snapshot, ...] = ()
    accepted: int = 0
    rejected: Mapping[str, int] = field(default_factory=dict)
    rejection: Rejection | None = None
    counts: Mapping[str, int] = field(default_factory=dict)
    aligned_at: Linearisation | None = None


def combine(results: Iterable[FeedResult]) -> FeedResult:
    """Return the results of consecutive calls as one (in their order)."""
    snapshots: list[Snapshot] = []
    accepted = 0
    rejected: dict[str, int] = {}
    counts: dict[str, int] = {}
    rejection: Rejection | None = None
    aligned_at: Linearisation | None = None
    for result in results:
        aligned_at = result.aligned_at or aligned_at
        snapshots += result.snapshots
        accepted += result.accepted
        _add_counts(rejected, result.rejected)
        _add_counts(counts, result.counts)
        rejection = result.rejection or rejection
    return FeedResult(snapshots=tuple(snapshots), accepted=accepted, rejected=rejected,
                      rejection=rejection, counts=counts, aligned_at=aligned_at)


def _add_counts(total: dict[str, int], counts: Mapping[str, int]) -> None:
    """Add ``counts`` into ``total`` key by key (a Counter's ``update``, first keys first)."""
    get = total.get
    for key, n in counts.items():
        total[key] = get(key, 0) + n


class ResultBuilder:
    """Collects what one call into the engine does, then builds its :class:`FeedResult`."""

    __slots__ = ('snapshots', 'accepted', 'rejected', 'rejection', 'counts', 'aligned_at')

    def __init__(self) -> None:
        self.snapshots: list[Snapshot] = []
        self.accepted = 0
        self.rejected: dict[str, int] = {}
        self.rejection: Rejection | None = None
        self.counts: dict[str, int] = {}
        self.aligned_at: Linearisation | None = None

    def count(self, key: str, n: int = 1) -> None:
        """Count ``n`` of an event (kept even when ``n`` is 0, as a Counter's ``+=``)."""
        self.counts[key] = self.counts.get(key, 0) + n

    def accept(self, source: str, n: int = 1) -> None:
        """Count ``n`` accepted inputs of ``source``."""
        self.accepted += n
        self.count(f'{source}.accepted', n)

    def refuse(self, source: str, reason: str, detail: str, n: int = 1) -> None:
        """Count ``n`` inputs of ``source`` refused for ``reason``."""
        self.rejection = Rejection(source=source, reason=reason, detail=detail)
        key = self.rejection.key
        self.rejected[key] = self.rejected.get(key, 0) + n
        self.count(key, n)

    def warn(self, source: str, reason: str, detail: str, n: int = 1) -> None:
        """Count a warning about ``n`` inputs handled anyway (nothing refused)."""
        self.rejection = Rejection(source=source, reason=reason, detail=detail)
        self.count(self.rejection.key, n)

    def build(self) -> FeedResult:
        """Return the result."""
        return FeedResult(snapshots=tuple(self.snapshots), accepted=self.accepted,
                          rejected=self.rejected, rejection=self.rejection,
                          counts=self.counts, aligned_at=self.aligned_at)


class Tally:
    """The counters: the one place that reads every :class:`FeedResult`.

    Attributes
    ----------
    last_rejection : Rejection or None
        The latest rejection or warning seen.
    """

    def __init__(self) -> None:
        self._counters: dict[str, int] = {}
        self.last_rejection: Rejection | None = None

    def add(self, result: FeedResult) -> FeedResult:
        """Count a result; return it unchanged."""
        _add_counts(self._counters, result.counts)
        if result.rejection is not None:
            self.last_rejection = result.rejection
        return result

    @property
    def counters(self) -> Counter[str]:
        """Return a copy of the counters, ``<input>.<outcome>`` or event name to count."""
        return Counter(self._counters)

    def __getitem__(self, key: str) -> int:
        """Return one counter (0 if never counted)."""
        return self._counters.get(key, 0)
