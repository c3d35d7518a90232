# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Taking the node's queued input: in publication order, IMU runs fed as one batch.

The executor serves ready subscriptions in creation order, not in arrival
order, and a headerless heading or speed is taken at the IMU clock, so the
order of handling matters. :class:`Intake` keeps what was taken in a heap by
DDS source timestamp (the order of publication, for one publisher such as a
bag replay) and hands each input on :data:`REORDER_S` after it was taken (one
published just before it on another topic may still be in transit); runs of
serialised IMU messages go as one :class:`~navprop_ros.pipeline.imu_run.ImuRun`,
with the headings and speeds among them. :class:`InputGroup` keeps the
executor off the inputs while the node takes them itself.
"""

import heapq
import math
import time
from typing import Any, Protocol

from rclpy.callback_groups import CallbackGroup
from rclpy.subscription import Subscription

from navprop_ros.core.engine.budget import BudgetEngine
from navprop_ros.node.health import Health, LATE_DELIVERY_S
from navprop_ros.node.rclpy_private import RclpyAccess, Taken
from navprop_ros.pipeline.imu_run import ImuRun
from navprop_ros.pipeline.routing import Router

__all__ = ['BATCH_MAX', 'BATCH_S', 'REORDER_S', 'HEADERLESS', 'BESIDE', 'InputGroup', 'Feeder',
           'Intake']

#: one callback takes at most this many queued inputs of each subscription (the input
#: queue's depth: at 200 per reorder period the intake, not the work, capped the node at
#: some 7k IMU messages/s; a 200-Hz IMU replayed at 60x is 12k) ...
BATCH_MAX = 1000
#: ... and handles for at most this long, s: the executor's timers and services get their turn
BATCH_S = 0.05
#: an input waits this long after it is taken, s: one published just before it on another
#: topic may still be in transit (each topic has its own DDS reader), and is handled first
REORDER_S = 0.03
#: the headerless inputs, taken at the IMU clock: they can ride in a batch of IMU messages
HEADERLESS = ('heading', 'speed')
#: inputs that do not feed the engine (the consistency monitor's navigator): handled where
#: they come without ending the IMU run around them (the monitor orders them by stamp)
BESIDE = ('navigator',)


class InputGroup(CallbackGroup):
    """The inputs' callback group: the executor waits on their subscriptions only when open.

    Closed while inputs wait for the reorder timer, which takes what is queued
    in DDS itself: at 1 kHz the executor then wakes once per timer period, not
    once per message (each wake-up rebuilds rclpy's wait set, which cost more
    than the node's own work). The subscriptions' event handlers (lost
    messages) are in the group too: with Fast DDS an event in the wait set
    wakes it at every message of its subscription. The health timer opens the
    group every 0.2 s, so lost messages are still counted while inputs stream.
    """

    def __init__(self) -> None:
        super().__init__()
        self.open = True

    def can_execute(self, entity: object) -> bool:
        """Return whether the executor may wait on and call ``entity`` now."""
        return self.open

    def beginning_execution(self, entity: object) -> bool:
        """Let a callback run (its message is taken; the node orders it)."""
        return True

    def ending_execution(self, entity: object) -> None:
        """Nothing to release."""


class Feeder(Protocol):
    """Where :meth:`Intake.drain` hands the inputs: the node."""

    def feed_run(self, run: ImuRun) -> None:
        """Feed a run of serialised IMU messages (and the inputs among them); empty it."""

    def handle_one(self, role: str, msg: Any) -> None:
        """Handle one input (a serialised IMU message is deserialised first)."""


class Intake:
    """The inputs taken and waiting, in publication order.

    Parameters
    ----------
    access : RclpyAccess
        How queued messages are taken (:mod:`navprop_ros.node.rclpy_private`).
    imu_batches : bool
        The IMU arrives serialised and runs of it are fed as one batch (False:
        rclpy deserialises each message and it is handled one by one, the
        path before the batches, for ``bench/node_throughput.py
        --baseline-deserialize``).
    """

    def __init__(self, access: RclpyAccess, imu_batches: bool) -> None:
        self.access = access
        self.imu_batches = imu_batches
        #: ``(source stamp ns, sequence, taken ns, role, message)``, a heap
        self.pending: list[tuple[int, int, int, str, Any]] = []
        #: inputs published after this (ns) wait: an input's queue was not emptied
        self.horizon = math.inf
        #: the input subscriptions, by role
        self.subs: list[tuple[str, Subscription]] = []
        self._seq = 0

    def collect(self, taken: list[Taken], health: Health) -> None:
        """Add ``taken`` and the inputs queued in DDS to the pending inputs."""
        horizon = math.inf
        if len(self.pending) < BATCH_MAX * len(self.subs):
            horizon = self.access.take_queued(self.subs, BATCH_MAX, taken)
        elif taken:
            health.cut += 1
        self.horizon = horizon
        if not taken:
            return
        wall_ns = time.time_ns()
        late = sum(1 for item in taken if wall_ns - item[0] > LATE_DELIVERY_S * 1e9)
        health.taken(len(taken), late, math.isfinite(horizon),
                     (wall_ns - min(item[0] for item in taken)) * 1e-9)
        taken_ns = time.monotonic_ns()
        pending = self.pending
        for stamp_ns, item_role, item in taken:
            self._seq += 1
            heapq.heappush(pending, (stamp_ns, self._seq, taken_ns, item_role, item))

    def drain(self, router: Router, engine: BudgetEngine, feeder: Feeder) -> bool:
        """Hand on pending inputs published up to the horizon, for at most :data:`BATCH_S`.

        An input goes :data:`REORDER_S` to twice that after it was taken, in
        order of publication: the reorder timer runs while inputs wait, and
        each of its calls hands on what is ready, IMU runs as one batch.
        Returns True when cut short (the rest waits, in order).
        """
        pending, horizon = self.pending, self.horizon
        started = time.monotonic()
        ready_ns = time.monotonic_ns() - int(REORDER_S * 1e9)
        batch_imu = router.use_header and self.imu_batches
        run = ImuRun()
        while pending and pending[0][0] <= horizon and pending[0][2] <= ready_ns:
            if time.monotonic() - started > BATCH_S:
                feeder.feed_run(run)
                return True
            item_role, item = heapq.heappop(pending)[3:]
            if item_role == 'imu' and batch_imu:
                run.add(item)
            elif item_role in BESIDE:
                feeder.handle_one(item_role, item)
            elif len(run) and item_role in HEADERLESS and math.isfinite(engine.now):
                run.interleave(router, item_role, item)
            else:
                feeder.feed_run(run)
                feeder.handle_one(item_role, item)
        feeder.feed_run(run)
        return False

    def closes(self) -> bool:
        """Return whether the inputs' group may close while inputs wait (the node takes them)."""
        return self.access.takes_queued
