# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""rclpy's private API, in this one module, and the public API it falls back to.

The node uses two things rclpy does not offer publicly, both for speed or
for exactness:

- taking what is queued on a subscription itself
  (``Subscription.handle.take_message``): while inputs wait for the reorder
  timer the node takes them from DDS in one go, so at 1 kHz the executor
  wakes once per timer period, not once per message;
- the parameter overrides rcl parsed for the node (``Node._parameter_overrides``):
  judged as the replay judges a parameter file before anything is declared.

:data:`PRIVATE` does both, as written against rclpy :data:`WRITTEN_FOR`
(the ``ros-jazzy-rclpy`` distribution). :data:`PUBLIC` uses the public API
only: every message comes through its normal subscription callback (``raw=True``
for the IMU) and the overrides are read back from the parameters rclpy
declares from them (``automatically_declare_parameters_from_overrides``).
:func:`default_access` takes the private one only when the installed rclpy is
the one it was written against; ``test/node/test_rclpy_private.py`` pins that
version and runs the node on both.

rclpy's exception types (``RCLError``, ``UnknownROSArgsError``) are only in its
private binding module; they are re-exported from here.
"""

import math
from importlib import metadata
from typing import Any, Collection, Protocol, Sequence

from rclpy._rclpy_pybind11 import (  # type: ignore[import-not-found]
    InvalidHandle, RCLError, UnknownROSArgsError)
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.subscription import Subscription

__all__ = ['WRITTEN_FOR', 'DISTRIBUTIONS', 'Taken', 'RclpyAccess', 'PrivateAccess',
           'PublicAccess', 'PRIVATE', 'PUBLIC', 'installed_version', 'default_access',
           'RCLError', 'UnknownROSArgsError']

#: the rclpy version the private API use was written against (and tested with)
WRITTEN_FOR = '7.1.6'
#: the distributions rclpy is installed as: the PyPI wheels, then a source or apt install
DISTRIBUTIONS = ('ros-jazzy-rclpy', 'rclpy')

#: one taken input: ``(DDS source timestamp ns, role, message)``
Taken = tuple[int, str, Any]


class RclpyAccess(Protocol):
    """How the node reaches what rclpy does not hand out through callbacks."""

    #: the node takes queued messages itself (False: every message through its callback)
    takes_queued: bool
    #: rclpy declares every override (``Node(automatically_declare_parameters_from_overrides)``)
    declares_overrides: bool

    def parameter_overrides(self, node: Node, declared_later: Collection[str]) -> dict[
            str, Parameter]:
        """Return the node's parameter overrides by name (rclpy's own parameters may be in).

        ``declared_later``: the names the node then declares itself, with its
        descriptors (left undeclared here).
        """

    def take_queued(self, subs: Sequence[tuple[str, Subscription]], most: int,
                    taken: list[Taken]) -> float:
        """Append up to ``most`` queued inputs of each subscription to ``taken``.

        Returns the publication time (ns) up to which every input has been
        taken: the last taken of an input that still has messages queued
        (+inf when all were emptied, or nothing is taken this way).
        """


class PrivateAccess:
    """rclpy's private API: take queued messages, read the overrides rcl parsed."""

    takes_queued = True
    declares_overrides = False

    def parameter_overrides(self, node: Node, declared_later: Collection[str]) -> dict[
            str, Parameter]:
        """Return the overrides rclpy keeps for the node (file, ``-p``, ``parameter_overrides``)."""
        overrides: dict[str, Parameter] = node._parameter_overrides
        return dict(overrides)

    def take_queued(self, subs: Sequence[tuple[str, Subscription]], most: int,
                    taken: list[Taken]) -> float:
        """Take queued inputs from DDS, at most ``most`` per subscription."""
        horizon = math.inf
        for sub_role, sub in subs:
            for _ in range(most):
                try:
                    with sub.handle:
                        got = sub.handle.take_message(sub.msg_type, sub.raw)
                except InvalidHandle:  # destroyed by a parameter change: the executor takes over
                    break
                if got is None:
                    break
                taken.append((got[1]['source_timestamp'], sub_role, got[0]))
            else:
                horizon = min(horizon, taken[-1][0])
        return horizon


class PublicAccess:
    """rclpy's public API only: callbacks for every message, overrides declared by rclpy."""

    takes_queued = False
    declares_overrides = True

    def parameter_overrides(self, node: Node, declared_later: Collection[str]) -> dict[
            str, Parameter]:
        """Return the parameters rclpy declared (the overrides, use_sim_time, its own).

        Those the node declares later are undeclared again, so the node
        declares them with its descriptors.
        """
        names = list(node.list_parameters([], 0).names)
        out = {param.name: param for param in node.get_parameters(names)}
        for name in names:
            if name in declared_later:
                node.undeclare_parameter(name)
        return out

    def take_queued(self, subs: Sequence[tuple[str, Subscription]], most: int,
                    taken: list[Taken]) -> float:
        """Take nothing: the executor calls each subscription's callback."""
        return math.inf


PRIVATE = PrivateAccess()
PUBLIC = PublicAccess()


def installed_version() -> str | None:
    """Return the installed rclpy's version (None if no distribution says)."""
    for name in DISTRIBUTIONS:
        try:
            return metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    return None


def default_access(version: str | None = None) -> RclpyAccess:
    """Return :data:`PRIVATE` on the rclpy it was written against, else :data:`PUBLIC`.

    ``version`` defaults to :func:`installed_version`.
    """
    found = installed_version() if version is None else version
    return PRIVATE if found == WRITTEN_FOR else PUBLIC
