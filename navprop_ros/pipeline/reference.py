# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Reference pairing: each fix with the INS output at its time, for the replay and tune.

A bag with reference fixes (``sensor_msgs/msg/NavSatFix`` on the fix role's
topic) and the INS output (``/ins/fix`` or ``--remap ins:=TOPIC``) gives,
per fix, the observed INS error: INS minus fix, east and north (m). The INS
output nearest the fix's stamp (header stamp, else its receive time) within
:data:`PAIR_TOLERANCE_NS` is taken; a fix without one is left out.
"""

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from navprop_ros.messages.msgconv import stamp_seconds
from navprop_ros.core.frames.geodesy import enu_offset

__all__ = ['FixRecord', 'fix_record', 'InsTrack', 'PAIR_TOLERANCE_NS']

#: a fix and an INS output this close in time (ns) are one epoch
PAIR_TOLERANCE_NS = 50_000_000


@dataclass(frozen=True, kw_only=True)
class FixRecord:
    """One reference fix.

    Attributes
    ----------
    stamp_s : float
        Header stamp (the receive time when the message has no header), s.
    lat_deg, lon_deg : float
        Position, deg.
    cov_m2 : ndarray, shape (3, 3)
        Position covariance, ENU, m^2: the message's, or ``default_sigma_m``
        squared on the diagonal when its covariance type is unknown (0).
    """

    stamp_s: float
    lat_deg: float
    lon_deg: float
    cov_m2: NDArray[np.float64]


def fix_record(msg: Any, receive_s: float, default_sigma_m: float) -> FixRecord:
    """Return the record of a NavSatFix message received at ``receive_s``."""
    cov = np.array(msg.position_covariance, dtype=float).reshape(3, 3) \
        if int(msg.position_covariance_type) != 0 else np.eye(3) * default_sigma_m ** 2
    try:
        stamp = stamp_seconds(msg)
    except AttributeError:
        stamp = receive_s
    return FixRecord(stamp_s=stamp, lat_deg=float(msg.latitude), lon_deg=float(msg.longitude),
                     cov_m2=cov)


class InsTrack:
    """The INS output's positions by log time."""

    def __init__(self) -> None:
        self._by_ns: dict[int, tuple[float, float]] = {}
        self._times: NDArray[np.int64] | None = None

    def __len__(self) -> int:
        """Return the number of INS outputs."""
        return len(self._by_ns)

    def add(self, t_ns: int, msg: Any) -> None:
        """Record an INS output (NavSatFix) logged at ``t_ns``."""
        self._by_ns[t_ns] = (float(msg.latitude), float(msg.longitude))
        self._times = None

    def _nearest(self, ns: int) -> int | None:
        if self._times is None:
            self._times = np.array(sorted(self._by_ns), dtype=np.int64)
        times = self._times
        j = int(np.searchsorted(times, ns))
        best = min((k for k in (j - 1, j) if 0 <= k < times.size),
                   key=lambda k: abs(int(times[k]) - ns), default=None)
        if best is None or abs(int(times[best]) - ns) > PAIR_TOLERANCE_NS:
            return None
        return int(times[best])

    def error_at(self, fix: FixRecord) -> NDArray[np.float64] | None:
        """Return INS minus fix (east, north), m, at the fix's time; None without an INS output.

        The INS output nearest the fix's stamp within :data:`PAIR_TOLERANCE_NS` is used.
        """
        if not self._by_ns:
            return None
        t_ns = self._nearest(int(round(fix.stamp_s * 1e9)))
        if t_ns is None:
            return None
        ins_lat, ins_lon = self._by_ns[t_ns]
        return enu_offset(ins_lat, ins_lon, fix.lat_deg, fix.lon_deg)
