# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The alert latch: *update needed* stays raised until a fix clears it."""

from navprop_ros.core.engine.config import AlertConfig

__all__ = ['AlertLatch']


class AlertLatch:
    """Raise on a hot budget; clear only after an update, with hysteresis.

    Parameters
    ----------
    config : AlertConfig
        Threshold, warning time and hysteresis.
    """

    def __init__(self, config: AlertConfig) -> None:
        self.config = config
        self.raised = False
        self.clear_pending = False
        #: why the alert is held raised whatever the budget (None: not held)
        self.fault: str | None = None

    def updated(self) -> None:
        """Record a position update: the next tick may clear the alert (and a held one)."""
        self.clear_pending = True
        self.fault = None

    def hold(self, cause: str) -> None:
        """Raise the alert and keep it raised until the next update, saying ``cause``."""
        self.raised = True
        self.clear_pending = False
        self.fault = cause

    def judge(self, quantity_m: float, time_to_update_s: float) -> bool:
        """Return the latched alert after a tick.

        Parameters
        ----------
        quantity_m : float
            The alert quantity (bound or radius), m.
        time_to_update_s : float
            The forecast time until it reaches the threshold, s.
        """
        alert = self.config
        hot = quantity_m >= alert.threshold_m or time_to_update_s <= alert.warn_before_s
        if self.clear_pending:
            cool = (quantity_m < (1 - alert.hysteresis) * alert.threshold_m
                    and time_to_update_s > (1 + alert.hysteresis) * alert.warn_before_s)
            if cool:
                self.raised = False
            self.clear_pending = False
        if hot:
            self.raised = True
        return self.raised
