# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``navprop-replay --live``: publish bags on ROS 2 with ``/clock`` for a live node.

The topics published are the ones the offline replay would read: each input
role's topic after ``--remap`` (run the node with the same remaps), plus the
INS output topic, all under their names in the bag, with the bag's message
types. Messages go out in log-time order at ``--rate`` times real time, each
preceded by ``/clock`` (``rosgraph_msgs/msg/Clock``) at its log time, so a
node with ``use_sim_time`` follows the bag. QoS is reliable with a deep
history (10000) so a consumer that keeps up loses nothing. ROS 2 bags are
published as their raw CDR; ROS 1 messages are converted field by field to
the ROS 2 Jazzy definitions (``header.seq`` is dropped).
"""

import importlib
import sys
import time
from pathlib import Path
from typing import Any, TYPE_CHECKING

from navprop_ros.bags.bagio import Bag, check_roles, EXTRA_NAMES, role_topics, TYPESTORE
from navprop_ros.pipeline.build import tool_pipeline

if TYPE_CHECKING:  # rclpy is imported when publishing starts
    from rclpy.node import Node
    from rclpy.publisher import Publisher
    from rclpy.qos import QoSProfile

__all__ = ['publish_bags', 'to_ros2']


def to_ros2(obj: Any) -> Any:
    """Return a rosbags message rebuilt with the ROS 2 Jazzy type of the same name."""
    msgtype = getattr(obj, '__msgtype__', None)
    if msgtype is None:
        if isinstance(obj, list):
            return [to_ros2(x) for x in obj]
        return obj
    cls = TYPESTORE.types[msgtype]
    # rosbags' types are dataclasses; its MsgType protocol does not declare the fields
    names = cls.__dataclass_fields__  # type: ignore[attr-defined]
    return cls(**{name: to_ros2(getattr(obj, name)) for name in names if name != '__msgtype__'})


def _msg_class(msgtype: str) -> type:
    package, _, name = msgtype.split('/')
    cls: type = getattr(importlib.import_module(f'{package}.msg'), name)
    return cls


def _wait_acked(publishers: list['Publisher'], timeout_s: float) -> None:
    """Wait until every reliable subscriber has acknowledged all that was published.

    A subscriber that lags (a loaded machine) would otherwise lose the tail
    of the bag when the publishers are destroyed; ``timeout_s`` in all.
    """
    from rclpy.duration import Duration
    deadline = time.monotonic() + timeout_s
    for pub in publishers:
        left = max(deadline - time.monotonic(), 0.0)
        pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))
    time.sleep(0.1)


def _wait_for_subscribers(pubs: dict[str, 'Publisher'], wait_s: float) -> None:
    """Wait up to ``wait_s`` for a subscriber on any of ``pubs``, then 0.2 s for the rest."""
    deadline = time.monotonic() + wait_s
    while time.monotonic() < deadline and not any(
            p.get_subscription_count() for p in pubs.values()):
        time.sleep(0.05)
    time.sleep(0.2)


def _publish_messages(bag: Bag, names: set[str], pubs: dict[str, 'Publisher'],
                      clock_pub: 'Publisher', rate: float) -> int:
    """Publish the bag's messages on ``names`` in log-time order with /clock; return the count."""
    from rosgraph_msgs.msg import Clock  # type: ignore[import-untyped]
    start_wall: float | None = None
    start_log = 0
    last_clock = None
    count = 0
    for topic, msgtype, t_ns, raw in bag.raw_messages(names):
        if start_wall is None:
            start_wall, start_log = time.monotonic(), t_ns
        delay = start_wall + (t_ns - start_log) * 1e-9 / rate - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        if last_clock is None or t_ns - last_clock >= 10_000_000:
            clock = Clock()
            clock.clock.sec, clock.clock.nanosec = divmod(t_ns, 1_000_000_000)
            clock_pub.publish(clock)
            last_clock = t_ns
        if bag.is_ros1:
            raw = bytes(TYPESTORE.serialize_cdr(to_ros2(bag.deserialize(raw, msgtype)), msgtype))
        pubs[topic].publish(bytes(raw))
        count += 1
    return count


def _publish_bag(node: 'Node', path: Path, remaps: dict[str, str], params: dict[str, Any],
                 clock_pub: 'Publisher', qos: 'QoSProfile', *, rate: float, wait_s: float) -> int:
    """Publish one bag; return 0, or 2 for a truncated one (the prefix is published)."""
    router = tool_pipeline(params).router
    status = 0
    with Bag(path) as bag:
        topics = role_topics(router.roles(), remaps)
        check_roles(bag, topics, remapped=set(remaps) & set(topics))
        names = {t for t in topics.values() if t in bag.topics}
        ins = remaps.get('ins', EXTRA_NAMES['ins'])
        if ins in bag.topics:
            names.add(ins)
        pubs = {t: node.create_publisher(_msg_class(bag.topics[t].msgtype), t, qos)
                for t in sorted(names)}
        _wait_for_subscribers(pubs, wait_s)
        count = _publish_messages(bag, names, pubs, clock_pub, rate)
        print(f'{path}: published {count} messages on {len(pubs)} topics with /clock')
        if bag.stopped is not None:
            print(f'navprop-replay: error: {path}: truncated or corrupt bag: '
                  f'{bag.stopped.describe()}', file=sys.stderr)
            status = 2
        _wait_acked([*pubs.values(), clock_pub], wait_s)
        for pub in pubs.values():
            node.destroy_publisher(pub)
    return status


def publish_bags(bags: list[Path], remaps: dict[str, str], params: dict[str, Any], *,
                 rate: float, wait_s: float = 5.0, ros_args: list[str] | None = None) -> int:
    """Publish each bag in turn; return the exit status (130 after Ctrl-C).

    ``ros_args`` (``--ros-args ...``) are the only arguments rclpy sees: the
    tool's own (``--remap imu:=/imu/data``) are not ROS remap rules.
    """
    import rclpy
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.utilities import try_shutdown
    from rosgraph_msgs.msg import Clock

    try:
        rclpy.init(args=['navprop-replay', *(ros_args or [])])
    except RuntimeError as exc:  # rclpy's RCLError and UnknownROSArgsError, both RuntimeError
        print(f'navprop-replay: error: --ros-args: {exc}', file=sys.stderr)
        return 2
    node = rclpy.create_node('navprop_replay')
    qos = QoSProfile(depth=10000, history=HistoryPolicy.KEEP_LAST,  # type: ignore[no-untyped-call]
                     reliability=ReliabilityPolicy.RELIABLE)
    clock_pub = node.create_publisher(Clock, '/clock', qos)
    status = 0
    try:
        for path in bags:
            status = max(status, _publish_bag(node, path, remaps, params, clock_pub, qos,
                                              rate=rate, wait_s=wait_s))
    except KeyboardInterrupt:
        status = 130
    finally:
        node.destroy_node()  # type: ignore[no-untyped-call]
        try_shutdown()
    return status
