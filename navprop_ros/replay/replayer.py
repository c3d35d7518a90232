# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The offline replay of one bag: its messages through the node's pipeline, in log-time order.

:class:`Replayer` feeds every message of a routed input topic to
:class:`~navprop_ros.pipeline.routing.InputRouter` (the node's router and engine,
built by :mod:`navprop_ros.pipeline.build` as the node builds them) with the bag's
log time as the receive time,
accounts for each message from the :class:`~navprop_ros.core.engine.results.FeedResult`
it gets back, pairs reference fixes with the INS output
(the node's consistency monitor, :mod:`navprop_ros.pipeline.monitor`) and hands
every snapshot to its sinks (the output writers of :mod:`navprop_ros.replay.outputs`).

Consecutive CDR IMU messages are decoded and fed as arrays: the same numbers
as one by one (test_replay checks), several times faster. Inputs without a
header, taken at the engine's clock, go inside the run where they arrived
(:class:`~navprop_ros.core.engine.interleave.Interleaved`); any other input ends
the run.
"""

import math
import struct
import sys
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast, Protocol, Sequence, TextIO

import numpy as np
from numpy.typing import NDArray
from rosbags.highlevel import AnyReaderError
from rosbags.serde import SerdeError

from navprop_ros.messages.cdr import decode_float64_value_cdr, decode_imu_cdr, ImuBatch
from navprop_ros.core.engine.results import FeedResult, Snapshot
from navprop_ros.messages.diagnostics import latitude_text
from navprop_ros.messages.msgconv import imu_fields
from navprop_ros.pipeline.build import Pipeline
from navprop_ros.pipeline.imu_run import ImuRun, RunContents
from navprop_ros.pipeline.routing import no_budget_cause, Router
from navprop_ros.bags.bagio import (Bag, check_roles, EXTRA_NAMES, role_topics, roles_by_topic,
                                    TYPESTORE)
from navprop_ros.core.statistics.consistency import ConsistencyResult, Epoch, evaluate
from navprop_ros.core.statistics.consistency_window import WindowVerdict
from navprop_ros.bags.errors import NoBudgetError, NoHeadingError
from navprop_ros.messages.navigator import navigator_kind
from navprop_ros.messages.roles import NAVIGATOR_TYPES
from navprop_ros.pipeline.monitor import ConsistencyMonitor, inflated, judged_alert

__all__ = ['Replayer', 'ReplayResult', 'BagInputs', 'bag_inputs', 'SnapshotSink', 'BATCH',
           'ProgressLines']

#: IMU messages decoded and fed at once, at most
BATCH = 4096
#: what a message that cannot be converted raises
_CONVERSION_ERRORS = (ValueError, ArithmeticError, AttributeError)
#: what deserialising a message's bytes raises when they are not that message (rosbags'
#: AnyReaderError and SerdeError, or what its readers raise on a cut or crafted buffer)
_DESERIALISE_ERRORS = (AnyReaderError, SerdeError, ValueError, IndexError, TypeError,
                       UnicodeDecodeError, struct.error)
_FLOAT64 = 'std_msgs/msg/Float64'
_Float64 = TYPESTORE.types[_FLOAT64]


class SnapshotSink(Protocol):
    """Where the replay's snapshots go (a CSV series, an output bag)."""

    def write(self, snap: Snapshot) -> None:
        """Take one snapshot."""


@dataclass(frozen=True, kw_only=True)
class ReplayResult:
    """What a replay of one bag did (picklable, for the process pool).

    Attributes
    ----------
    bag : str
        Bag path.
    out_dir : str
        Output directory.
    read : int
        Input messages read (routed topics).
    processed : int
        Messages the engine accepted.
    rejected : Counter
        Rejected messages by ``<input>.<reason>``.
    snapshots : int
        Snapshots (publish ticks) written.
    counters : dict
        The engine's counters.
    consistency : ConsistencyResult or None
        When the bag has a reference.
    window : WindowVerdict or None
        When the bag has a reference: the consistency window's verdict at the
        end (what the node's ``/diagnostics`` would say).
    verdicts : dict
        With a reference: how often each verdict was given, one per innovation.
    stopped : str or None
        Where a truncated or corrupt bag stopped.
    interrupted : bool
        Ctrl-C stopped the replay.
    line : str
        The one-line summary.
    reference_read : int
        INS output messages read.
    model : str
        The ``model`` parameter.
    latitude : str
        Where the model was linearised at the last alignment
        (:func:`~navprop_ros.messages.diagnostics.latitude_text`); empty if it never
        aligned.
    inflation : float
        ``consistency.inflate``: the factor on the budget written at the end
        (1 without it, or while the window was not judged optimistic).
    """

    bag: str
    out_dir: str
    read: int = 0
    processed: int = 0
    rejected: Counter[str] = field(default_factory=Counter)
    snapshots: int = 0
    counters: dict[str, int] = field(default_factory=dict)
    consistency: ConsistencyResult | None = None
    window: WindowVerdict | None = None
    verdicts: dict[str, int] = field(default_factory=dict)
    stopped: str | None = None
    interrupted: bool = False
    line: str = ''
    reference_read: int = 0
    model: str = ''
    latitude: str = ''
    inflation: float = 1.0


@dataclass(frozen=True, kw_only=True)
class BagInputs:
    """The bag's topics for the router's roles.

    Attributes
    ----------
    topics : dict
        Role to topic (after remapping), present in the bag or not.
    by_topic : dict
        Topic in the bag to the roles it feeds.
    ins_topic : str
        The INS output's topic (the navigator: ``--remap navigator:=`` or ``ins:=``).
    with_reference : bool
        The bag has reference fixes and the INS output.
    ins_kind : str or None
        The INS output's ``navigator.type`` (with a reference).
    """

    topics: dict[str, str]
    by_topic: dict[str, list[str]]
    ins_topic: str
    with_reference: bool
    ins_kind: str | None = None

    @property
    def read_topics(self) -> set[str]:
        """Return the topics read: the routed ones and the INS output with a reference."""
        return set(self.by_topic) | ({self.ins_topic} if self.with_reference else set())


def _imu_has_orientation(bag: Bag, topic: str) -> bool | None:
    """Return whether the bag's first IMU message has an orientation (None: unknown).

    REP-145 as the router reads it (:func:`~navprop_ros.messages.msgconv.imu_fields`):
    ``orientation_covariance[0] = -1`` marks it absent.
    """
    for _, msgtype, _, raw in bag.raw_messages({topic}):  # the first one only
        try:
            return imu_fields(bag.deserialize(raw, msgtype))[0] is not None
        except _DESERIALISE_ERRORS + _CONVERSION_ERRORS:
            return None
    return None


def _check_heading(bag: Bag, topics: dict[str, str], source: str) -> None:
    if source not in ('topic', 'odom'):
        return
    role = 'heading' if source == 'topic' else 'odom'
    if topics[role] not in bag.topics:
        other = 'odom' if source == 'topic' else 'topic'
        if _imu_has_orientation(bag, topics['imu']) is False:
            fix = (f'--remap {role}:=TOPIC or set heading.source: {other} (not imu: the IMU '
                   f'on {topics["imu"]} has no orientation, orientation_covariance[0] = -1)')
        else:
            fix = f'set heading.source: imu (IMU orientation) or --remap {role}:=TOPIC'
        raise NoHeadingError(
            f'{bag.path}: no heading: heading.source is {source} but topic '
            f'{topics[role]} is not in the bag; {fix}')


def bag_inputs(bag: Bag, router: Router, params: dict[str, Any],
               remaps: dict[str, str]) -> BagInputs:
    """Check the bag against the router's roles; return its topics.

    Raises
    ------
    ToolError
        A remapped topic missing, a type mismatch, no IMU, no heading.
    """
    roles = router.roles()
    topics = role_topics(roles, remaps)
    check_roles(bag, topics, remapped=set(remaps) & set(roles))
    _check_heading(bag, topics, params['heading.source'])
    ins_topic = remaps.get('navigator', remaps.get('ins', EXTRA_NAMES['ins']))
    with_reference = ins_topic in bag.topics and topics['fix'] in bag.topics
    kind = None
    if with_reference:
        chosen = params.get('navigator.type', 'auto')
        accepted = '|'.join(NAVIGATOR_TYPES.values()) if chosen == 'auto' \
            else NAVIGATOR_TYPES[chosen]
        check_roles(bag, {'ins': ins_topic}, remapped=(), expected={'ins': accepted})
        kind = navigator_kind(bag.topics[ins_topic].msgtype)
    return BagInputs(topics=topics, by_topic=roles_by_topic(topics, bag.topics),
                     ins_topic=ins_topic, with_reference=with_reference, ins_kind=kind)


class ProgressLines:
    """Progress as a line on a stream every ``every_s`` seconds (where no bar is drawn).

    Parameters
    ----------
    name : str
        What is read (the bag's name), first on each line.
    total : int
        Messages to read.
    every_s : float
        Seconds between lines (wall clock).
    stream : TextIO, optional
        Where the lines go (stderr, as tqdm's bar).
    """

    def __init__(self, name: str, total: int, *, every_s: float,
                 stream: TextIO | None = None) -> None:
        self.name, self.total, self.every_s = name, total, every_s
        self.stream = sys.stderr if stream is None else stream
        self.n = 0
        self.started = self.last = time.monotonic()

    def update(self, count: int) -> None:
        """Count ``count`` more messages; print a line when ``every_s`` has passed."""
        self.n += count
        now = time.monotonic()
        if now - self.last >= self.every_s:
            self.last = now
            share = 100.0 * self.n / self.total if self.total else 100.0
            print(f'{self.name}: {self.n} of {self.total} messages ({share:.0f} %) after '
                  f'{now - self.started:.0f} s', file=self.stream, flush=True)

    def close(self) -> None:
        """End the progress (nothing to clear: the lines stay in the log)."""


class Replayer:
    """Feed one open bag through the node's pipeline.

    Parameters
    ----------
    bag : Bag
        The open bag.
    pipeline : Pipeline
        The engine, its router and the validated parameters they were built
        from (:func:`~navprop_ros.pipeline.build.tool_pipeline`).
    remaps : dict
        Name to topic (:func:`navprop_ros.bags.bagio.parse_remaps`).
    sinks : sequence of SnapshotSink
        Every snapshot is written to each, in order.
    batch_imu : bool
        Decode and feed runs of IMU messages as arrays (False: one by one,
        as the node does; the results are identical).
    router : Router, optional
        Feed through this router instead of the pipeline's (the replay's
        :class:`~navprop_ros.pipeline.position.PositionTap` wraps the pipeline's).

    Raises
    ------
    ToolError
        For a bad topic or type (before anything is fed).
    """

    def __init__(self, bag: Bag, pipeline: Pipeline, remaps: dict[str, str],
                 sinks: Sequence[SnapshotSink], *, batch_imu: bool = True,
                 router: Router | None = None) -> None:
        self.bag = bag
        self.engine = pipeline.engine
        self.router: Router = pipeline.router if router is None else router
        self.params = pipeline.params
        self.inputs = bag_inputs(bag, self.router, self.params, remaps)
        self.sinks = list(sinks)
        self.read = self.processed = self.reference_read = 0
        self.rejected: Counter[str] = Counter()
        self.fix_times: list[float] = []
        #: the node's consistency monitor, fed the bag's INS output as the navigator
        self.monitor = ConsistencyMonitor(self.params, self.inputs.ins_kind,
                                          use_header=self.router.use_header, keep_all=True)
        #: ``consistency.inflate``: the factor on what the sinks get, and the engine's alert
        #: judged at it, as the node publishes (1 until the monitor's window is full)
        self.inflation = 1.0
        self.last_snap: Snapshot | None = None
        by_topic = self.inputs.by_topic
        self.imu_topic = self.inputs.topics['imu']
        self.fast_imu = batch_imu and not bag.is_ros1 and by_topic.get(self.imu_topic) == ['imu']
        self.headerless = {t for t, roles in by_topic.items()
                           if self.router.use_header and roles and all(
                               r in ('heading', 'speed') for r in roles)}
        self._run = ImuRun()

    @property
    def total(self) -> int:
        """Return the number of messages on the routed topics."""
        return sum(self.bag.topics[t].count for t in self.inputs.by_topic)

    # -- feeding ---------------------------------------------------------------------
    def _emit(self, snaps: Sequence[Snapshot]) -> None:
        for snap in snaps:
            snap = inflated(snap, self.inflation)  # consistency.inflate, as the node publishes
            for sink in self.sinks:
                sink.write(snap)
            self.last_snap = snap

    def _judged(self) -> None:
        """Take the monitor's inflation; re-judge the engine's alert when it changed."""
        factor = self.monitor.inflation()
        if factor != self.inflation:
            self.inflation = factor
            self.engine.set_alert(judged_alert(self.params, factor))

    def _account(self, fed: FeedResult, inputs: int) -> None:
        self.read += inputs
        self.processed += fed.accepted
        self.rejected.update(fed.rejected)
        priors = self.engine.take_fix_priors()  # a waiting fix is applied by a later feed
        if priors and self.inputs.with_reference and self.monitor.take_priors(priors):
            self._judged()

    def _feed(self, role: str, msg: object, receive: float) -> FeedResult:
        try:
            return self.router.feed(role, msg, receive)
        except _CONVERSION_ERRORS as exc:
            return self.engine.reject(role, 'conversion_error', str(exc))

    def _handle(self, topic: str, t_ns: int, msg: object) -> list[Snapshot]:
        """Feed one message to each role its topic has; return the snapshots."""
        if topic == self.inputs.ins_topic and topic not in self.inputs.by_topic:
            if self.monitor.take_navigator(msg, t_ns * 1e-9):
                self._judged()
            self.reference_read += 1
            return []
        receive = t_ns * 1e-9
        out: list[Snapshot] = []
        for role in self.inputs.by_topic[topic]:
            fed = self._feed(role, msg, receive)
            if fed.accepted and role == 'fix':
                self._on_fix(msg, receive)
            self._account(fed, 1)
            out += fed.snapshots
        return out

    def _on_fix(self, msg: object, receive: float) -> None:
        """Record an accepted fix; with a reference, the monitor waits for its prior."""
        self.fix_times.append(receive)
        if self.inputs.with_reference:
            self.monitor.note_fix(msg, receive)

    def _interleave(self, topic: str, msg: object) -> None:
        for role in self.inputs.by_topic[topic]:
            try:
                self._run.interleave(self.router, role, msg)
            except _CONVERSION_ERRORS as exc:
                self._account(self.engine.reject(role, 'conversion_error', str(exc)), 1)

    def _float64(self, raw: bytes, topic: str) -> Any:
        """Deserialise a ``Float64``: its double read directly from little-endian CDR.

        None when the bytes are no ``Float64`` (counted for the topic's roles).
        """
        value = decode_float64_value_cdr(raw)
        if value is None:
            return self._deserialised(raw, _FLOAT64, self.inputs.by_topic.get(topic, ()))
        return _Float64(data=value)

    def flush(self) -> None:
        """Feed the pending IMU run, with the headerless inputs among it."""
        if not len(self._run):
            return
        run = self._run.take()
        batch = decode_imu_cdr(run.raws)
        if batch is None:  # not one CDR layout: deserialised one by one
            try:
                batch = ImuBatch.from_messages(
                    [self.bag.deserialize(raw, 'sensor_msgs/msg/Imu') for raw in run.raws])
            except _DESERIALISE_ERRORS:
                self._feed_in_order(run)
                return
        receive_s = cast(NDArray[np.float64], np.array(run.log_ns, dtype=np.int64) * 1e-9)
        fed = self.router.feed_imu_batch(batch, receive_s, run.interleaved)
        self._account(fed, len(batch) + len(run.interleaved))
        self._emit(fed.snapshots)

    def _feed_in_order(self, run: RunContents) -> None:
        """Feed a run with a message that is not an Imu one input at a time, in order.

        The bad message is counted as ``imu.conversion_error`` (as the node
        counts it); a headerless input among them takes the log time of the
        IMU message before it.
        """
        log_ns = iter(run.log_ns)
        t_ns = run.log_ns[0] if run.log_ns else 0
        for role, item in run.in_order():
            if role == 'imu':
                t_ns = next(log_ns)
                msg = self._deserialised(item, 'sensor_msgs/msg/Imu', ('imu',))
                if msg is None:
                    continue
            else:
                msg = item
            fed = self._feed(role, msg, t_ns * 1e-9)
            self._account(fed, 1)
            self._emit(fed.snapshots)

    def _deserialised(self, raw: bytes, msgtype: str, roles: Sequence[str]) -> Any:
        """Return the message, or None counted as each role's ``conversion_error``."""
        try:
            return self.bag.deserialize(raw, msgtype)
        except _DESERIALISE_ERRORS as exc:
            for role in roles:
                self._account(self.engine.reject(
                    role, 'conversion_error', f'not a CDR {msgtype}: {exc}'), 1)
            return None

    def step(self, topic: str, msgtype: str, t_ns: int, raw: bytes) -> None:
        """Take one raw message of the bag, in log-time order."""
        if self.fast_imu and topic == self.imu_topic:
            self._run.add(raw, t_ns)
            if len(self._run) >= BATCH:
                self.flush()
        elif len(self._run) and topic in self.headerless and \
                msgtype == _FLOAT64 and math.isfinite(self.engine.now):
            msg = self._float64(raw, topic)
            if msg is not None:
                self._interleave(topic, msg)
        else:
            self.flush()
            msg = self._deserialised(raw, msgtype, self.inputs.by_topic.get(topic, ()))
            if msg is not None:
                self._emit(self._handle(topic, t_ns, msg))

    def run(self, *, progress: bool = False, progress_lines_s: float | None = None) -> bool:
        """Feed the whole bag; return False when Ctrl-C stopped it (what was fed counts).

        Parameters
        ----------
        progress : bool
            Draw a tqdm bar (on a terminal).
        progress_lines_s : float, optional
            Without the bar: print a progress line on stderr every this
            many seconds (for a log, where a bar cannot be drawn).
        """
        bar: Any = None
        name = Path(self.bag.path).name
        if progress:
            from tqdm import tqdm  # type: ignore[import-untyped]
            bar = tqdm(total=self.total, unit='msg', desc=name, leave=False)
        elif progress_lines_s is not None:
            bar = ProgressLines(name, self.total, every_s=progress_lines_s)
        try:
            self._feed_all(bar)
            self.flush()
        except KeyboardInterrupt:
            return False
        finally:
            if bar is not None:
                bar.close()
        return True

    def _feed_all(self, bar: Any) -> None:
        """Take every message of the bag, as :meth:`step` does; IMU runs are gathered by part."""
        imu_topic = self.imu_topic if self.fast_imu else None
        step = self.step
        for part in self.bag.raw_parts(self.inputs.read_topics, imu_topic):
            start = 0
            for k, (topic, msgtype, t_ns, raw) in part.others:
                if k > start:
                    self._gather(part.raws, part.times, start, k)
                    start = k
                step(topic, msgtype, t_ns, raw)
            self._gather(part.raws, part.times, start, len(part.raws))
            if bar is not None:
                bar.update(self.read - bar.n)

    def _gather(self, raws: list[bytes], times: list[int], start: int, stop: int) -> None:
        """Add IMU messages ``[start, stop)`` to the run, fed every :data:`BATCH` messages."""
        run = self._run
        while start < stop:
            take = min(stop, start + BATCH - len(run))
            run.extend(raws[start:take], times[start:take])
            start = take
            if len(run) >= BATCH:
                self.flush()

    # -- results -----------------------------------------------------------------------
    def check_budget(self) -> None:
        """Refuse a replay that gave no budget for a known cause (the node's judgement).

        Raises
        ------
        NoBudgetError
            No snapshot and :func:`~navprop_ros.pipeline.routing.no_budget_cause`
            names why (with ``heading.source: imu``, an IMU without orientation).
        """
        if self.last_snap is not None:
            return
        cause = no_budget_cause(self.params['heading.source'], self.engine)
        if cause is not None:
            count = self.engine.counters['heading.no_orientation']
            raise NoBudgetError(f'{self.bag.path}: no budget: {cause} ({count} messages on '
                                f'{self.imu_topic} without orientation)')

    def epochs(self) -> list[Epoch]:
        """Return each fix's innovation against the INS output (the monitor's).

        The INS output at the fix's stamp (interpolated as the node's monitor
        does) minus the fix, with the budget's covariance at that stamp before
        the fix plus the fix's.
        """
        return self.monitor.epochs()

    def result(self, bag_path: Path, out_dir: Path, snapshots: int, *,
               interrupted: bool) -> ReplayResult:
        """Return the accounting (``line`` is left to the caller)."""
        stopped = self.bag.stopped
        latitude = '' if self.last_snap is None else latitude_text(self.last_snap.linearisation)
        reference = self.inputs.with_reference
        consistency = evaluate(self.epochs(), self.params['alert.probability']) \
            if reference else None
        return ReplayResult(bag=str(bag_path), out_dir=str(out_dir), read=self.read,
                            processed=self.processed, rejected=Counter(self.rejected),
                            snapshots=snapshots,
                            counters=dict(sorted(self.engine.counters.items())),
                            consistency=consistency,
                            window=self.monitor.verdict() if reference else None,
                            verdicts=dict(self.monitor.verdicts) if reference else {},
                            stopped=None if stopped is None else stopped.describe(),
                            interrupted=interrupted, reference_read=self.reference_read,
                            model=self.params['model'], latitude=latitude,
                            inflation=self.inflation)
