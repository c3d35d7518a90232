# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The node's consistency monitor: the ``navigator`` input and what it changes in the outputs.

The ``navigator`` topic (relative, remappable: ``-r navigator:=/ins/fix``) is
subscribed with the type ``navigator.type`` names; with ``auto`` (the
default) the type is taken from the ROS graph, as ``ros2 topic echo`` does:
every :data:`GRAPH_POLL_S` the node looks for a publisher of the resolved
topic name and subscribes once it has one of the accepted types
(:data:`~navprop_ros.messages.roles.NAVIGATOR_TYPES`). Until then the
monitor is off (``navigator.type: off`` in ``/diagnostics``); a topic of
another type is reported there (``navigator.problem``) and logged once.

Each navigator message and each accepted fix (with the engine's prior) goes
to :class:`~navprop_ros.pipeline.monitor.ConsistencyMonitor`, the replay's
monitor. With ``consistency.inflate`` the snapshots published are
:func:`~navprop_ros.pipeline.monitor.inflated` and the engine judges its
alert and forecast at :func:`~navprop_ros.pipeline.monitor.judged_alert`.
"""

import time
from typing import Any, Callable, Protocol

from geometry_msgs.msg import PoseWithCovarianceStamped  # type: ignore[import-untyped]
from nav_msgs.msg import Odometry  # type: ignore[import-untyped]
from rclpy.node import Node
from sensor_msgs.msg import NavSatFix  # type: ignore[import-untyped]

from navprop_ros.core.engine.budget import BudgetEngine
from navprop_ros.core.engine.results import Snapshot
from navprop_ros.messages.navigator import navigator_kind
from navprop_ros.messages.roles import NAVIGATOR_TYPES
from navprop_ros.pipeline.monitor import (ConsistencyMonitor, inflated, judged_alert,
                                          MONITOR_PARAMETERS)

__all__ = ['NavigatorLink', 'GRAPH_POLL_S', 'ROLE', 'MONITOR_PARAMETERS']

#: the input's name (relative: remap it)
ROLE = 'navigator'
#: how often the graph is looked at for the navigator's type, s (wall time)
GRAPH_POLL_S = 0.5
_MSG_TYPES = {'navsatfix': NavSatFix, 'odometry': Odometry, 'pose': PoseWithCovarianceStamped}


class _Logger(Protocol):
    def info(self, message: str) -> object:
        """Log at INFO."""

    def warn(self, message: str) -> object:
        """Log at WARN."""


class NavigatorLink:
    """The navigator subscription, the monitor, and the inflation of the outputs.

    Parameters
    ----------
    node : Node
        The node (subscriptions and the graph).
    values : dict
        Its validated parameters.
    use_header : bool
        ``time_source: header``.
    subscribe : callable
        Subscribes ``navigator`` with a message class, as the node's other
        inputs (taken with them, in publication order); returns the subscription.
    log : logger
        The node's logger.
    now_s : callable
        The node's clock, s.
    changed : callable
        Called when the inflation factor changed (the node re-judges its alert).
    """

    def __init__(self, node: Node, values: dict[str, Any], *, use_header: bool,
                 subscribe: Callable[[type], Any], log: _Logger,
                 changed: Callable[[], None]) -> None:
        self.node = node
        self.subscribe = subscribe
        self.log = log
        self.changed = changed
        self.topic = node.resolve_topic_name(ROLE)
        self.problem = ''
        self.monitor = ConsistencyMonitor(values, None, use_header=use_header)
        self.subscription: Any = None
        self._factor = 1.0
        self._verdict = 'unknown'
        self._polled = -float('inf')
        chosen = values['navigator.type']
        if chosen != 'auto':
            self._subscribe(chosen)

    # -- the input ---------------------------------------------------------------------
    def poll(self) -> None:
        """Subscribe once the graph has a publisher of the topic (``navigator.type: auto``)."""
        now = time.monotonic()
        if self.subscription is not None or now - self._polled < GRAPH_POLL_S:
            return
        self._polled = now
        types = dict(self.node.get_topic_names_and_types()).get(self.topic, [])
        kinds = {navigator_kind(t) for t in types} - {None}
        if len(kinds) == 1:
            kind = kinds.pop()
            assert kind is not None
            self._subscribe(kind)
            self.log.info(f'navigator: {self.topic} is {NAVIGATOR_TYPES[kind]} (from the '
                          'graph): consistency monitor on')
        elif types:
            problem = (f'{self.topic} has type {", ".join(types)}; navigator.type accepts '
                       f'{", ".join(NAVIGATOR_TYPES.values())}')
            if problem != self.problem:
                self.log.warn(f'navigator: {problem}: consistency monitor off')
            self.problem = problem

    def _subscribe(self, kind: str) -> None:
        self.problem = ''
        self.monitor.kind = kind
        self.subscription = self.subscribe(_MSG_TYPES[kind])

    def take(self, msg: Any, now_s: float) -> None:
        """Take a navigator message (handled with the inputs, in publication order)."""
        if self.monitor.take_navigator(msg, now_s):
            self._judged()

    def note_fix(self, msg: Any, now_s: float) -> None:
        """Keep a fix the engine accepted until the engine applies it."""
        self.monitor.note_fix(msg, now_s)

    def take_priors(self, engine: BudgetEngine) -> None:
        """Judge the fixes the engine applied since the last call, with their priors."""
        if self.monitor.take_priors(engine.take_fix_priors()):
            self._judged()

    def _judged(self) -> None:
        """Log a new verdict; re-judge the alert when the inflation changed."""
        verdict = self.monitor.verdict()
        if verdict.verdict != self._verdict:
            self._verdict = verdict.verdict
            say = self.log.warn if verdict.verdict == 'optimistic' else self.log.info
            say(f'consistency: {verdict.describe()}')
        factor = self.monitor.inflation()
        if factor != self._factor:
            if factor > self._factor or factor == 1.0:
                self.log.info(f'consistency.inflate: published budget x{factor:.3f}')
            self._factor = factor
            self.changed()

    # -- outputs -------------------------------------------------------------------------
    @property
    def factor(self) -> float:
        """Return the inflation of the published budget (1 without ``consistency.inflate``)."""
        return self._factor

    def publishable(self, snapshot: Snapshot) -> Snapshot:
        """Return the snapshot to publish (inflated by :attr:`factor`)."""
        return inflated(snapshot, self._factor)

    def judge_alert(self, engine: BudgetEngine, values: dict[str, Any]) -> None:
        """Set the engine's alert to the parameters' at the current inflation."""
        alert = judged_alert(values, self._factor)
        if engine.config.alert != alert:
            engine.set_alert(alert)

    def diagnostics(self) -> tuple[list[tuple[int, str]], list[tuple[str, str]]]:
        """Return the monitor's conditions and key-values (with its counters)."""
        problem = [('navigator.problem', self.problem)] if self.problem else []
        return self.monitor.diagnostics(problem)
