# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The IMU run: serialised IMU messages waiting to be fed as one batch.

The node and the replay both gather consecutive CDR IMU messages into an
:class:`ImuRun`, with the headerless headings and speeds that arrived among
them (taken at the engine's clock, so their place in the run matters), and
feed it through :meth:`~navprop_ros.pipeline.routing.Router.feed_imu_batch`.
Pure Python: no rclpy, no rosbags.
"""

from dataclasses import dataclass
from typing import Any, Iterator

from navprop_ros.core.engine.interleave import Interleaved
from navprop_ros.pipeline.routing import Router

__all__ = ['ImuRun', 'RunContents']


@dataclass(frozen=True)
class RunContents:
    """What an :class:`ImuRun` held when it was taken.

    Attributes
    ----------
    raws : list of bytes
        The serialised IMU messages, in arrival order.
    log_ns : list of int
        Their log (receive) times, ns; 0 where the caller gave none (the node
        feeds a run at its clock).
    interleaved : Interleaved
        The headerless inputs among them, by position.
    messages : list of tuple
        ``(position, role, message)`` of each interleaved input: it arrived
        after ``raws[:position]``.
    """

    raws: list[bytes]
    log_ns: list[int]
    interleaved: Interleaved
    messages: list[tuple[int, str, Any]]

    def in_order(self) -> Iterator[tuple[str, Any]]:
        """Yield ``(role, message)`` of every input in arrival order, the IMU as bytes."""
        messages = iter(self.messages)
        upcoming = next(messages, None)
        for k, raw in enumerate(self.raws):
            while upcoming is not None and upcoming[0] <= k:
                yield upcoming[1], upcoming[2]
                upcoming = next(messages, None)
            yield 'imu', raw
        while upcoming is not None:
            yield upcoming[1], upcoming[2]
            upcoming = next(messages, None)


class ImuRun:
    """Serialised IMU messages waiting to be fed as one batch, with the headerless inputs."""

    def __init__(self) -> None:
        self.raws: list[bytes] = []
        self.log_ns: list[int] = []
        self.interleaved: list[tuple[int, int, float]] = []
        self.messages: list[tuple[int, str, Any]] = []

    def __len__(self) -> int:
        """Return the number of IMU messages."""
        return len(self.raws)

    def add(self, raw: bytes, log_ns: int = 0) -> None:
        """Add a serialised IMU message logged (received) at ``log_ns``."""
        self.raws.append(raw)
        self.log_ns.append(log_ns)

    def extend(self, raws: list[bytes], log_ns: list[int]) -> None:
        """Add serialised IMU messages and their log times."""
        self.raws += raws
        self.log_ns += log_ns

    def interleave(self, router: Router, role: str, msg: Any) -> None:
        """Add a headerless heading or speed after the IMU messages so far.

        What converting it raises (:meth:`Router.interleaved_value`) is passed
        on, with nothing added.
        """
        kind, value = router.interleaved_value(role, msg)
        position = len(self.raws)
        self.interleaved.append((position, kind, value))
        self.messages.append((position, role, msg))

    def take(self) -> RunContents:
        """Return what the run holds and empty it."""
        out = RunContents(self.raws, self.log_ns, Interleaved.of(self.interleaved),
                          self.messages)
        self.raws, self.log_ns, self.interleaved, self.messages = [], [], [], []
        return out
