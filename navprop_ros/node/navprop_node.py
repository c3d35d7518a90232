# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The ``navprop`` node: a live inertial-navigation error budget.

A thin rclpy shell around :class:`navprop_ros.core.engine.budget.BudgetEngine` and
:class:`navprop_ros.pipeline.routing.InputRouter`, built by :mod:`navprop_ros.pipeline.build`
as the bag replay builds them, so live and replay give the same numbers from
the same inputs. The node adds what only a live process has: parameters
with descriptors, QoS, services, stale-input detection on the node's clock
(``use_sim_time`` honoured), a ``/clock`` reset detector, and ``/diagnostics``.
"""

import gc
import heapq
import math
import os
import signal
import sys
import time
from pathlib import Path
from collections import Counter, deque
from typing import Any

import numpy as np
import rclpy
from rclpy._rclpy_pybind11 import InvalidHandle, RCLError, UnknownROSArgsError
from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseWithCovarianceStamped, TwistStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, \
    SetParametersResult
from rclpy.callback_groups import CallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import Imu, NavSatFix, Temperature
from std_msgs.msg import Bool, Float64
from std_srvs.srv import Trigger

from navprop_ros import __version__
from navprop_ros.pipeline import params as params_mod
from navprop_ros.messages.cdr import (decode_imu_cdr, ImuBatch, encode_bool_cdr,
                                      encode_diagnostics_cdr, encode_float64_value_cdr,
                                      encode_pose_covariance_cdr)
from navprop_ros.core.errors import ConfigError
from navprop_ros.core.engine.interleave import Interleaved
from navprop_ros.core.sensors.parameters import Declaration
from navprop_ros.core.engine.results import FeedResult, Rejection, Snapshot
from navprop_ros.messages.diagnostics import budget_status, ERROR, latitude_text, WARN
from navprop_ros.messages.msgconv import pose_covariance36, time_msg
from navprop_ros.pipeline.build import build_pipeline
from navprop_ros.pipeline.position import VehiclePosition
from navprop_ros.pipeline.routing import Router

__all__ = ['NavpropNode', 'main']

_MSG_TYPES = {'imu': Imu, 'heading': Float64, 'speed': Float64, 'twist': TwistStamped,
              'odom': Odometry, 'temperature': Temperature, 'fix': NavSatFix}
_RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                       history=HistoryPolicy.KEEP_LAST)
_RELIABLE_INPUT = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                             history=HistoryPolicy.KEEP_LAST)
#: ``input_qos: sensor_data``: rclpy's sensor-data profile (best effort, volatile) with room
#: for what arrives while the inputs wait for the reorder timer (its depth 5 would drop)
_SENSOR_INPUT = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT,
                           history=HistoryPolicy.KEEP_LAST, durability=DurabilityPolicy.VOLATILE)
_LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                      history=HistoryPolicy.KEEP_LAST, durability=DurabilityPolicy.TRANSIENT_LOCAL)
_CLOCK_RESET_S = 1.0
#: one callback takes at most this many queued inputs ...
_BATCH_MAX = 200
#: ... and takes for at most this long, s: the executor's timers and services get their turn
_BATCH_S = 0.05
#: an input taken this long after its publication counts as late delivery, s
_LATE_DELIVERY_S = 1.0
#: the node clock's rate against the wall clock is measured over at least this long, s
_CLOCK_RATE_SPAN_S = 0.5
#: an input waits this long after it is taken, s: one published just before it on another
#: topic may still be in transit (each topic has its own DDS reader), and is handled first
_REORDER_S = 0.03
#: the first tick since alignment this close ahead of the engine's clock: prepare its
#: forecast (BudgetEngine.prepare_forecast) after the batch, s
_PREPARE_S = 3 * _REORDER_S
#: parameters that do not touch the error model: a change keeps the budget
KEEP_BUDGET_PREFIXES = ('alert.', 'imu_timeout_s', 'heading_timeout_s', 'speed_timeout_s',
                        'frame_id', 'publish_rate_hz', 'propagation_substeps', 'max_dt_s',
                        'max_future_s', 'input_qos', 'time_source', 'speed.', 'heading.source',
                        'fix.', 'imu.max_')
_DECLARED = {spec.name: spec for spec in params_mod.SCHEMA}
#: parameters read only by the node's health checks and outputs: a change keeps the budget
_NODE_ONLY = frozenset({'imu_timeout_s', 'heading_timeout_s', 'speed_timeout_s', 'frame_id'})
#: the alert settings: a change keeps the budget and judges it anew (BudgetEngine.set_alert)
_ALERT_ONLY = frozenset(spec.name for spec in params_mod.SCHEMA if spec.name.startswith('alert.'))


def _descriptor(spec: Declaration) -> ParameterDescriptor:
    """Return the ROS descriptor of a declared parameter: description, unit, range."""
    unit = f' [{spec.unit}]' if spec.unit else ''
    desc = ParameterDescriptor(description=spec.description + unit)
    if spec.choices:
        desc.additional_constraints = 'one of: ' + ', '.join(spec.choices)
    if spec.low is None or spec.high is None:
        return desc
    if spec.kind == 'int':
        desc.integer_range = [IntegerRange(from_value=int(spec.low), to_value=int(spec.high),
                                           step=1)]
    elif spec.kind == 'float':
        desc.floating_point_range = [FloatingPointRange(from_value=float(spec.low),
                                                        to_value=float(spec.high))]
    elif spec.kind == 'floats':
        desc.additional_constraints = (f'{spec.length} numbers, each in '
                                       f'[{spec.low:g}, {spec.high:g}]'
                                       + (' (a 1-sigma)' if spec.sigma else ''))
    return desc


def _plain(value: Any) -> Any:
    """Return a parameter value as plain Python (arrays as lists)."""
    if hasattr(value, 'tolist'):
        return value.tolist()
    return list(value) if isinstance(value, tuple) else value


def _as_declared(param: Parameter) -> Parameter:
    """Return ``param`` with an integer (or integer list) given for floats as floats.

    Lets ``ros2 param set /navprop alert.threshold_m 1000`` through to the
    range checks, as a parameter file with ``threshold_m: 1000`` is.
    """
    spec = _DECLARED.get(param.name)
    if spec is None:
        return param
    if spec.kind == 'float' and param.type_ == Parameter.Type.INTEGER:
        return Parameter(param.name, Parameter.Type.DOUBLE, float(param.value))
    if spec.kind == 'floats' and param.type_ == Parameter.Type.INTEGER_ARRAY:
        return Parameter(param.name, Parameter.Type.DOUBLE_ARRAY,
                         [float(v) for v in param.value])
    return param


#: seconds of one core a propagation step and a publish tick take, by model (measured on
#: a loaded 2-core machine, with margin): what the live node can do
STEP_COST_S = {'report': 2e-4, 'full': 5e-4}
TICK_COST_S = {'report': 3e-3, 'full': 5e-2}
#: the share of one core the budget may take at most, live
MAX_LOAD = 0.5


def check_real_time(values: dict[str, Any]) -> float:
    """Refuse parameters whose propagation the node cannot keep up with live.

    Returns the estimated share of one core the budget needs; raises
    ConfigError naming the parameters when it exceeds :data:`MAX_LOAD`.
    """
    model = values['model']
    rate = values['publish_rate_hz']
    substeps = values['propagation_substeps']
    load = rate * (TICK_COST_S[model] + substeps * STEP_COST_S[model])
    if load > MAX_LOAD:
        raise ConfigError(
            f'publish_rate_hz x propagation_substeps: {rate:g} Hz x {substeps} = '
            f'{rate * substeps:g} steps/s (model {model}) needs about {load:.2f} s of CPU per '
            f'second, more than the {MAX_LOAD:g} the node can give live; lower either')
    return load


class _Health:
    """What the node saw of its own load: batches, late or lost inputs, outputs, errors."""

    def __init__(self, clock_s: float) -> None:
        self.batches = 0
        self.cut = 0
        self.late = 0
        self.lost = 0
        self.internal_errors = 0
        self.last_internal = ('', -math.inf)
        self._period = self._marks()
        self._outputs = 0
        self._max_lag_s = 0.0
        self._mark_wall = time.monotonic()
        # the node clock at the start: a sim clock's first /clock then reads as a fast clock
        self._clock_mark = (clock_s, self._mark_wall)
        self._clock_rate_est: float | None = None

    def _marks(self) -> tuple[int, int, int]:
        return (self.cut, self.late, self.lost)

    def taken(self, count: int, late: int, cut: bool, lag_s: float) -> None:
        """Record one callback's batch of ``count`` inputs."""
        self.batches += 1
        self.late += late
        self.cut += int(cut)
        self._max_lag_s = max(self._max_lag_s, lag_s)

    def published(self, stamp_s: float) -> None:
        """Record one published snapshot."""
        self._outputs += 1

    def internal_error(self, what: str) -> None:
        """Record an internal error."""
        self.internal_errors += 1
        self.last_internal = (what, time.monotonic())

    def counters(self) -> dict[str, int]:
        """Return the overload and internal-error counters."""
        out = {'overload.callbacks_cut': self.cut, 'overload.inputs_late': self.late,
               'overload.inputs_lost': self.lost}
        if self.internal_errors:
            out['internal.errors'] = self.internal_errors
        return {k: v for k, v in out.items() if v}

    def _clock_rate(self, clock_s: float, wall_s: float) -> float:
        """Return the node clock's seconds per wall second, at least 1 (1 if unknown).

        Measured over :data:`_CLOCK_RATE_SPAN_S` of wall time or more: a report
        follows every output, and between two outputs of one batch a sim clock
        may not have moved. Until the first span is over, from the start.
        """
        mark_clock, mark_wall = self._clock_mark
        span = wall_s - mark_wall
        rate = (clock_s - mark_clock) / span if span > 0.0 else math.nan
        rate = rate if math.isfinite(rate) and rate > 1.0 else 1.0
        if span >= _CLOCK_RATE_SPAN_S:
            self._clock_mark = (clock_s, wall_s)
            self._clock_rate_est = rate
        return rate if self._clock_rate_est is None else self._clock_rate_est

    def report(self, publish_rate_hz: float, lag_s: float,
               clock_s: float) -> tuple[list[tuple[int, str]], list[tuple[str, str]]]:
        """Return the diagnostic conditions and values of the period since the last call.

        ``lag_s`` is the budget's lag behind the node clock (``clock_s``, s):
        besides two output periods it may hold a second of wall-time delays
        (reorder wait, batches), which a sim clock running N times real time
        makes N seconds of its own.
        """
        now = time.monotonic()
        period = max(now - self._mark_wall, 1e-3)
        cut, late, lost = (a - b for a, b in zip(self._marks(), self._period))
        rate = self._outputs / period
        extra = [('rate.outputs_hz', f'{rate:.2f}'), ('lag.input_s', f'{self._max_lag_s:.3f}'),
                 ('lag.budget_s', f'{lag_s:.3f}')]
        conditions: list[tuple[int, str]] = []
        allowed = 2.0 / publish_rate_hz + _LATE_DELIVERY_S * self._clock_rate(clock_s, now)
        behind = lag_s > allowed
        if cut or late or lost or self._max_lag_s > _LATE_DELIVERY_S or behind:
            conditions.append((WARN,
                               f'overloaded: behind by {max(lag_s, self._max_lag_s):.1f} s, '
                               f'{late} inputs late, {lost} lost, {cut} callbacks cut short '
                               f'in {period:.1f} s; outputs at {rate:.2f} Hz of '
                               f'{publish_rate_hz:g} Hz'))
        what, when = self.last_internal
        if now - when < 10.0:
            conditions.append((ERROR,
                               f'internal error ({self.internal_errors} so far): {what}; '
                               'budget restarted from alignment'))
        self._period = self._marks()
        self._outputs = 0
        self._max_lag_s = 0.0
        self._mark_wall = now
        return conditions, extra


#: the headerless inputs, taken at the IMU clock: they can ride in a batch of IMU messages
_HEADERLESS = ('heading', 'speed')


class _InputGroup(CallbackGroup):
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

    def can_execute(self, entity: Any) -> bool:
        """Return whether the executor may wait on and call ``entity`` now."""
        return self.open

    def beginning_execution(self, entity: Any) -> bool:
        """Let a callback run (its message is taken; the node orders it)."""
        return True

    def ending_execution(self, entity: Any) -> None:
        """Nothing to release."""


class _ImuRun:
    """Serialised IMU messages waiting to be fed as one batch, with the inputs among them."""

    def __init__(self) -> None:
        self.items: list[tuple[str, Any]] = []
        self.raws: list[bytes] = []
        self.interleaved: list[tuple[int, int, float]] = []

    def add(self, raw: bytes) -> None:
        """Add a serialised IMU message."""
        self.items.append(('imu', raw))
        self.raws.append(raw)

    def interleave(self, router: Router, role: str, msg: Any) -> None:
        """Add a headerless heading or speed after the IMU messages so far."""
        self.interleaved.append((len(self.raws), *router.interleaved_value(role, msg)))
        self.items.append((role, msg))

    def take(self) -> tuple[list[tuple[str, Any]], list[bytes], Interleaved]:
        """Return the inputs in order, the IMU messages, the interleaved ones; empty the run."""
        out = (self.items, self.raws, Interleaved.of(self.interleaved))
        self.items, self.raws, self.interleaved = [], [], []
        return out


class NavpropNode(Node):
    """Subscribe to IMU, heading and speed; publish the error budget."""

    #: the last snapshot published (None before the first)
    last_snapshot: Snapshot | None

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(params_mod.NODE_NAME, **kwargs)
        self.values = self._declare_parameters()
        check_real_time(self.values)
        self.add_pre_set_parameters_callback(
            lambda parameters: [_as_declared(p) for p in parameters])
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)

        #: where ~/covariance is drawn (navprop_ros.pipeline.position): odometry, else fixes
        self.position = VehiclePosition()
        # no default QoS-event handlers: each is one more waitable polled per message
        quiet = PublisherEventCallbacks(use_default_callbacks=False)
        self.pub_cov = self.create_publisher(PoseWithCovarianceStamped, '~/covariance',
                                             _RELIABLE, event_callbacks=quiet)
        self.pub_radius = self.create_publisher(Float64, '~/horizontal_error', _RELIABLE,
                                                event_callbacks=quiet)
        self.pub_bound = self.create_publisher(Float64, '~/error_bound', _RELIABLE,
                                               event_callbacks=quiet)
        self.pub_ttu = self.create_publisher(Float64, '~/time_to_update', _RELIABLE,
                                             event_callbacks=quiet)
        self.pub_alert = self.create_publisher(Bool, '~/update_needed', _LATCHED,
                                               event_callbacks=quiet)
        self.pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', _RELIABLE,
                                              event_callbacks=quiet)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.create_service(Trigger, '~/realign', self._on_realign)

        self.received: Counter[str] = Counter()
        # from taking the message that completes a tick to having published its budget
        # outputs (the /diagnostics after them not included)
        self.latencies_ms: deque[float] = deque(maxlen=1000)
        # the node thread's CPU time over each of those spans: what of it was work
        self.latencies_cpu_ms: deque[float] = deque(maxlen=1000)
        self._rate_marks: tuple[float, Counter[str]] = (time.monotonic(), Counter())
        self._subs: list = []
        self._pending: list = []
        # inputs published after this (ns) wait: an input's queue was not emptied
        self._horizon = math.inf
        self._seq = 0
        # bench/node_throughput.py --baseline-deserialize: the IMU deserialised by rclpy and
        # handled one by one, the path before the serialised batches (for comparison only)
        self._imu_raw = not os.environ.get('NAVPROP_IMU_DESERIALIZE')
        self._kick = self.create_guard_condition(self._on_kick)
        self._inputs_group = _InputGroup()
        self._reorder = self.create_timer(_REORDER_S, self._on_kick, autostart=False,
                                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._build()
        # health checks run on the steady clock: sim time may stop with a stale bag
        self.timer = self.create_timer(0.2, self._on_timer,
                                       clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f"model {self.values['model']}, heading from {self.values['heading.source']}, "
            f"speed from {self.values['speed.source']}, alert at "
            f"{self.values['alert.threshold_m']:g} m ({self.values['alert.probability']:g})")

    # -- parameters ------------------------------------------------------------------
    def _declare_parameters(self) -> dict[str, Any]:
        """Judge the start-up parameters as the replay does, then declare them.

        The overrides (``--params-file``, ``-p``, ``parameter_overrides``) are
        validated by :func:`navprop_ros.pipeline.params.validate`, the replay's check:
        an unknown key, a wrong type, a negative 1-sigma or a value out of
        range raises ConfigError naming the key. Integers given for floats
        are declared as floats.
        """
        # rclpy keeps the overrides rcl parsed for this node (file and -p) here only
        given = {name: _plain(p.value) for name, p in self._parameter_overrides.items()}
        values = params_mod.validate(given)
        for spec in params_mod.SCHEMA:
            self.declare_parameter(spec.name, values[spec.name], _descriptor(spec),
                                   ignore_override=True)
        return values

    def _current_values(self) -> dict[str, Any]:
        return {spec.name: _plain(self.get_parameter(spec.name).value)
                for spec in params_mod.SCHEMA}

    def _on_set_parameters(self, parameters) -> SetParametersResult:
        candidate = self._current_values()
        candidate.update({p.name: _plain(p.value) for p in parameters})
        try:
            check_real_time(params_mod.validate(candidate))
        except ConfigError as exc:
            self.get_logger().warn(f'parameter change rejected: {exc}')
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _after_set_parameters(self, parameters) -> None:
        names = {p.name for p in parameters} - params_mod.IGNORED
        if not names:
            return
        self.values = params_mod.validate(self._current_values())
        if names <= _NODE_ONLY | _ALERT_ONLY:
            if names & _ALERT_ONLY:
                self.engine.set_alert(params_mod.alert_config(self.values))
            self.get_logger().info(f'parameters changed ({", ".join(sorted(names))}): '
                                   'budget kept')
            return
        old_engine, old_snapshot = self.engine, self.last_snapshot
        self._build()
        same_model = all(name.startswith(KEEP_BUDGET_PREFIXES) for name in names)
        how = self.engine.carry_over(old_engine, same_model=same_model)
        if same_model:
            self.last_snapshot = old_snapshot
            self.get_logger().info(f'parameters changed ({", ".join(sorted(names))}): {how}')
        else:
            self.get_logger().warn(f'parameters changed ({", ".join(sorted(names))}): {how}')

    def _build(self) -> None:
        """(Re)create engine, router and subscriptions from the parameters."""
        values = self.values
        pipeline = build_pipeline(values)
        self.engine = pipeline.engine
        self.router = pipeline.router
        if self.get_parameter('use_sim_time').value:
            # /clock is read between callbacks, so the sim clock of a batch of inputs lags
            # their stamps: only the engine's max_future_s judges stamps ahead
            self.router.max_ahead_s = math.inf
        for sub in self._subs:
            self.destroy_subscription(sub)
        qos = _SENSOR_INPUT if values['input_qos'] == 'sensor_data' else _RELIABLE_INPUT
        self._subs = []
        for role in self.router.roles():
            events = SubscriptionEventCallbacks(use_default_callbacks=False,
                                                message_lost=self._lost_callback(role))
            # the IMU arrives serialised and is decoded by the replay's CDR decoder, in batches
            sub = self.create_subscription(_MSG_TYPES[role], role, self._callback(role), qos,
                                           event_callbacks=events,
                                           callback_group=self._inputs_group,
                                           raw=role == 'imu' and self._imu_raw)
            self._subs.append(sub)
        self._input_subs = list(zip(self.router.roles(), self._subs))
        self.last_snapshot = None
        self.last_receive: dict[str, float] = {}
        self.last_receive_wall: dict[str, float] = {}
        self._last_clock = -math.inf
        self._start_s = self._now_s()
        self._start_wall = time.monotonic()
        self._diag_wall = self._start_wall
        self._stale: dict[str, str] = {}
        self._log_marks: dict[str, float] = {}
        self._health = _Health(clock_s=self._now_s())

    # -- inputs -----------------------------------------------------------------------
    def _now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _callback(self, role: str):
        def on_message(msg, info) -> None:
            self._gather(role, msg, info)
        return on_message

    def _lost_callback(self, role: str):
        def on_lost(info) -> None:
            self._health.lost += int(info.total_count_change)
        return on_lost

    def _gather(self, role: str, msg, info) -> None:
        """Handle a message with the inputs already queued, in publication order.

        The executor serves ready subscriptions in creation order, not in
        arrival order, and a headerless heading or speed is taken at the IMU
        clock, so the order of handling matters: the inputs queued are taken
        and handled by DDS source timestamp (the order of publication, for one
        publisher such as a bag replay), which is also what makes ``--live``
        give the offline replay's numbers. After this callback the inputs'
        group (:class:`_InputGroup`) is closed until nothing waits: the
        reorder timer takes what is queued, so at high IMU rates the executor
        does not rebuild its wait set per message.

        The work per callback is bounded: at most :data:`_BATCH_MAX` messages
        are taken from each input, and handling stops after :data:`_BATCH_S`
        (the rest waits in order, handled by the drain guard condition), so
        under any input load the executor comes back to
        the timers (diagnostics, stale checks), the services and the signals,
        and memory stays bounded (DDS keeps, and drops, what is not taken).
        """
        self._collect([(info['source_timestamp'], role, msg)])
        # handled by the reorder timer, every _REORDER_S: what has waited by then goes as
        # one batch (at 1 kHz some 30 IMU messages), not one message per callback
        if self._reorder.is_canceled():
            self._reorder.reset()
        # until the inputs are drained, the reorder timer takes them from DDS
        self._inputs_group.open = False

    def _collect(self, taken: list) -> None:
        """Add ``taken`` and the inputs queued in DDS to the pending inputs."""
        horizon = math.inf
        if len(self._pending) < _BATCH_MAX * len(self._input_subs):
            horizon = self._take_queued(taken)
        elif taken:
            self._health.cut += 1
        self._horizon = horizon
        if not taken:
            return
        wall_ns = time.time_ns()
        late = sum(1 for item in taken if wall_ns - item[0] > _LATE_DELIVERY_S * 1e9)
        self._health.taken(len(taken), late, math.isfinite(horizon),
                           (wall_ns - min(item[0] for item in taken)) * 1e-9)
        taken_ns = time.monotonic_ns()
        for stamp_ns, item_role, item in taken:
            self._seq += 1
            heapq.heappush(self._pending, (stamp_ns, self._seq, taken_ns, item_role, item))

    def _take_queued(self, taken: list) -> float:
        """Take queued inputs, at most :data:`_BATCH_MAX` per input.

        Returns the publication time (ns) up to which every input has been
        taken: the last taken of an input that still has messages queued
        (+inf when all were emptied).
        """
        horizon = math.inf
        for sub_role, sub in self._input_subs:
            for _ in range(_BATCH_MAX):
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

    def _drain(self) -> None:
        """Handle pending inputs published up to the horizon, for at most _BATCH_S.

        An input is handled :data:`_REORDER_S` to twice that after it was
        taken, in order of publication: the reorder timer runs while inputs
        wait, and each of its calls handles what is ready as one batch.
        """
        pending, horizon = self._pending, self._horizon
        started = time.monotonic()
        ready_ns = time.monotonic_ns() - int(_REORDER_S * 1e9)
        run = _ImuRun()
        while pending and pending[0][0] <= horizon and pending[0][2] <= ready_ns:
            if time.monotonic() - started > _BATCH_S:
                self._feed_run(run)
                self._health.cut += 1
                self._kick.trigger()
                return
            item_role, item = heapq.heappop(pending)[3:]
            if item_role == 'imu' and self.router.use_header and self._imu_raw:
                run.add(item)
            elif run.raws and item_role in _HEADERLESS and math.isfinite(self.engine.now):
                run.interleave(self.router, item_role, item)
            else:
                self._feed_run(run)
                self._handle_serialised(item_role, item)
        self._feed_run(run)
        if pending and self._reorder.is_canceled():
            self._reorder.reset()
        elif not pending and not self._reorder.is_canceled():
            self._reorder.cancel()
        # the subscriptions call back again once nothing waits, or when an input's queue
        # was not emptied (more arrives than the timer takes)
        self._inputs_group.open = not pending or math.isfinite(self._horizon)

    def _on_kick(self) -> None:
        # take what is queued first: the executor serves timers before subscriptions, and an
        # input queued now was published before (or after) those waiting
        self._collect([])
        self._drain()

    def _check_clock(self, now: float) -> None:
        """Restart on a clock that went back (or jumped beyond max_future_s ahead)."""
        last = self._last_clock
        if now < last - _CLOCK_RESET_S:
            self._restart(f'clock went back from {last:.3f} s to {now:.3f} s '
                          '(bag loop or simulator restart)')
            self._last_clock = now
            return
        elif math.isfinite(last) and now - last > self.values['max_future_s']:
            self._restart(f'clock jumped ahead from {last:.3f} s to {now:.3f} s, more than '
                          f'max_future_s = {self.values["max_future_s"]:g} s')
        self._last_clock = max(last, now)

    def _restart(self, why: str) -> None:
        """Restart the budget (a clock reset), logged as ERROR with what is dropped."""
        snap = self.last_snapshot
        dropped = ('no budget yet' if snap is None else
                   f'dropped a budget of radius {snap.radius_m:.1f} m, bound {snap.bound_m:.1f} '
                   f'm, {snap.elapsed_s:.1f} s since the last alignment or fix')
        self.get_logger().error(f'{why}: budget restarted from the next heading; {dropped}')
        self.engine.restart()
        self.last_snapshot = None

    def _handle(self, role: str, msg) -> None:
        """Feed one input message to the engine and publish what it completes.

        An exception inside the engine is an internal error: logged, counted
        and recovered by restarting the budget from alignment; the node keeps
        running.
        """
        now = self._now_s()
        self._check_clock(now)
        self.received[role] += 1
        started = (time.perf_counter(), time.thread_time())
        try:
            result = self.router.feed(role, msg, now)
        except Exception as exc:  # an engine bug must not end the node
            self._internal_error(f'{type(exc).__name__}: {exc} (handling {role})')
            return
        if result.accepted:
            self.last_receive[role] = now
            self.last_receive_wall[role] = time.monotonic()
            self.position.take(role, msg)
        self._report(result, started)

    def _feed_run(self, run: _ImuRun) -> None:
        """Feed a run of serialised IMU messages (and the headings and speeds among them).

        Decoded at once (:func:`~navprop_ros.messages.cdr.decode_imu_cdr`) and fed
        through the router's batch path, which gives what :meth:`_handle`
        gives one by one (the replay feeds its bags the same way). Messages
        that do not share one CDR layout are handled one by one.
        """
        if not run.raws:
            return
        items, raws, interleaved = run.take()
        batch = decode_imu_cdr(raws)
        if batch is None:
            for role, item in items:
                self._handle_serialised(role, item)
            return
        now = self._now_s()
        self._check_clock(now)
        try:
            self._feed_parts(batch, interleaved, now, {role for role, _ in items})
        finally:
            # counted once handled: a reader of the counts sees the engine's state after them
            self.received.update(role for role, _ in items)

    def _feed_parts(self, batch: ImuBatch, interleaved: Interleaved, now: float,
                    roles: set[str]) -> None:
        """Feed a decoded run, publishing each tick's outputs as soon as it is complete.

        The run is fed in parts, each up to the sample that completes the next
        tick (:meth:`_tick_stop`): the tick's outputs go out before the rest of
        the run is fed, with the same numbers whatever the split. Each tick's
        latency runs from the start of feeding the run.
        """
        started = (time.perf_counter(), time.thread_time())
        receive_s = np.full(len(batch), now)
        start = 0
        while start < len(batch):
            stop = self._tick_stop(batch, start)
            try:
                result = self.router.feed_imu_batch(
                    batch.rows(start, stop), receive_s[start:stop],
                    interleaved.within(start, stop, last=stop == len(batch)))
            except Exception as exc:  # an engine bug must not end the node
                self._internal_error(f'{type(exc).__name__}: {exc} (handling imu)')
                return
            self._accepted(result, now, roles)
            self._report(result, started)
            start = stop
        if self.last_snapshot is None and self.engine.next_tick_s - self.engine.now < _PREPARE_S:
            # the first tick since alignment comes within the next batches: its forecast's
            # once-per-kinematics work now, not inside its latency (the same numbers)
            self.engine.prepare_forecast()

    def _tick_stop(self, batch: ImuBatch, start: int) -> int:
        """Return the end of the part of ``batch`` from ``start`` that completes the next tick.

        One past the first sample stamped at or after the engine's next tick
        (all of the batch if none is, or if the stamps are not the header's).
        """
        tick_s = self.engine.next_tick_s
        if not self.router.use_header or not math.isfinite(tick_s):
            return len(batch)
        return min(len(batch), start + 1 + int(np.searchsorted(batch.stamps[start:], tick_s)))

    def _accepted(self, result: FeedResult, now: float, roles: set[str]) -> None:
        """Note the receive time of each input ``result`` accepted."""
        for role in roles:  # each feeds the engine input of its name
            if result.counts.get(f'{role}.accepted', 0):
                self.last_receive[role] = now
                self.last_receive_wall[role] = time.monotonic()

    def _handle_serialised(self, role: str, msg: Any) -> None:
        """Handle one input; a serialised IMU message is deserialised first."""
        if role == 'imu' and self._imu_raw:
            try:
                msg = deserialize_message(msg, Imu)
            except RuntimeError as exc:  # rclpy's RMWError: Fast CDR refused the bytes
                self.received[role] += 1
                rejection = self.engine.reject(
                    'imu', 'conversion_error', f'imu message not a CDR sensor_msgs/msg/Imu: '
                    f'{exc}').rejection
                if rejection is not None:  # a rejection always carries one
                    self._log_rejection(rejection)
                return
        self._handle(role, msg)

    def _report(self, result: FeedResult, started: tuple[float, float]) -> None:
        """Log what the engine refused and publish the snapshots it completed.

        ``started``: the wall (``perf_counter``) and thread CPU (``thread_time``)
        times at which the feeding began, s.
        """
        if result.rejection is not None:
            self._log_rejection(result.rejection)
        if result.counts.get('aligned'):
            self.get_logger().info(f'budget aligned (model: {self.values["model"]}); latitude: '
                                   f'{latitude_text(result.aligned_at)}')
        last = len(result.snapshots) - 1
        for i, snapshot in enumerate(result.snapshots):
            stamp = self._publish(snapshot)
            if i == last:
                # the publish latency ends with the budget outputs of the batch's last tick;
                # its /diagnostics (a health report, ~0.5 ms more) follows at once
                self.latencies_ms.append(1e3 * (time.perf_counter() - started[0]))
                self.latencies_cpu_ms.append(1e3 * (time.thread_time() - started[1]))
            self._publish_diagnostics(stamp)

    def _internal_error(self, what: str) -> None:
        """Log, count and recover from an error inside the engine: restart from alignment."""
        self._health.internal_error(what)
        self.get_logger().error(f'internal error: {what}; budget restarts from alignment '
                                f'({self._health.internal_errors} so far)')
        self.engine.realign()
        self.last_snapshot = None

    def _log_rejection(self, rejection: Rejection) -> None:
        key = rejection.key
        self._warn_throttled(key, f'rejected {rejection.source} message ({rejection.reason}): '
                                  f'{rejection.detail}; {self.engine.tally[key]} so far')

    def _warn_throttled(self, key: str, message: str) -> None:
        now = time.monotonic()
        if now - self._log_marks.get(key, -math.inf) >= 5.0:  # once per 5 s per reason
            self._log_marks[key] = now
            self.get_logger().warn(message)

    # -- outputs ----------------------------------------------------------------------
    def _publish(self, snapshot: Snapshot) -> TimeMsg:
        """Publish the budget outputs of ``snapshot``; return its stamp (for /diagnostics)."""
        self.last_snapshot = snapshot
        self._health.published(snapshot.stamp_s)
        if 'internal_error' in snapshot.flags:
            self._health.internal_error('error-model covariance not finite')
            self.get_logger().error('internal error: the error-model covariance became '
                                    'non-finite; budget restarted from alignment')
        for flag in snapshot.flags:
            self._warn_throttled(flag, {
                'time_jump': f'input gap over max_dt_s = {self.values["max_dt_s"]:g} s: '
                             'propagated across it with the last inputs',
                'speed_assumed_max': f'no speed for speed.hold_s: assuming speed.max_mps = '
                                     f'{self.values["speed.max_mps"]:g} m/s (conservative)',
            }.get(flag, flag))
        stamp = time_msg(snapshot.stamp_s, TimeMsg)
        # serialised here (rclpy publishes the bytes as they are), the same bytes as the
        # messages rclpy would convert field by field: the ellipse around the vehicle at
        # odometry, else the last fix, else the origin
        self.pub_cov.publish(encode_pose_covariance_cdr(
            stamp.sec, stamp.nanosec, self.values['frame_id'],
            (*self.position.xyz(), 0.0, 0.0, 0.0, 1.0), pose_covariance36(snapshot)))
        self.pub_radius.publish(encode_float64_value_cdr(snapshot.radius_m))
        self.pub_bound.publish(encode_float64_value_cdr(snapshot.bound_m))
        self.pub_ttu.publish(encode_float64_value_cdr(snapshot.time_to_update_s))
        self._publish_alert(snapshot.update_needed or self._imu_stale())
        return stamp

    def _publish_alert(self, value: bool) -> None:
        if getattr(self, '_alert_value', None) is not value:
            self._alert_value = value
            self.get_logger().info(f'update_needed -> {str(value).lower()}')
        self.pub_alert.publish(encode_bool_cdr(value))

    def _imu_stale(self) -> bool:
        return self._stale.get('imu') == 'ERROR'

    def _rates(self) -> dict[str, float]:
        now = time.monotonic()
        then, counts = self._rate_marks
        if now - then < 1e-3:
            return {}
        rates = {role: (self.received[role] - counts[role]) / (now - then)
                 for role in self.received}
        self._rate_marks = (now, Counter(self.received))
        return rates

    def _publish_diagnostics(self, stamp: TimeMsg | None = None) -> None:
        self._diag_wall = time.monotonic()
        stamp = stamp if stamp is not None else self.get_clock().now().to_msg()
        counters = self.engine.counters
        counters.update(self._health.counters())
        conditions, extra = self._health.report(self.values['publish_rate_hz'],
                                                self._input_lag_s(), self._now_s())
        status = budget_status(
            self.last_snapshot, threshold_m=self.values['alert.threshold_m'],
            quantity=self.values['alert.quantity'], stale=dict(self._stale),
            counters=counters, rates=self._rates(), latencies_ms=self.latencies_ms,
            latencies_cpu_ms=self.latencies_cpu_ms,
            conditions=conditions, extra=extra)
        # serialised here (rclpy publishes the bytes as they are): the same message as a
        # DiagnosticArray of ~60 KeyValue objects, without converting each of them
        self.pub_diag.publish(encode_diagnostics_cdr(stamp.sec, stamp.nanosec, status))

    def _input_lag_s(self) -> float:
        """Return how far the budget's input time is behind the node's clock, s."""
        snap = self.last_snapshot
        if snap is None or self._stale:
            return 0.0
        return max(0.0, self._now_s() - snap.stamp_s)

    def _on_timer(self) -> None:
        # one wait with the inputs and their lost-message events, which the reorder timer
        # keeps out while inputs stream (an input ready closes the group again)
        self._inputs_group.open = True
        now = self._now_s()
        self._check_clock(now)
        timeouts = {'imu': self.values['imu_timeout_s'],
                    'heading': self.values['heading_timeout_s'],
                    'speed': self.values['speed_timeout_s'],
                    'twist': self.values['speed_timeout_s'],
                    'odom': self.values['speed_timeout_s']}
        stale: dict[str, str] = {}
        for role in self.router.roles():
            if role not in timeouts:
                continue
            # an input never seen counts as silent since the (re)start; the wall-clock
            # guard keeps a burst of /clock ahead of the data from looking like silence
            silent = now - self.last_receive.get(role, self._start_s)
            wall = time.monotonic() - self.last_receive_wall.get(role, self._start_wall)
            if silent > timeouts[role] and wall > min(timeouts[role], 0.1):
                stale[role] = 'ERROR' if role == 'imu' or silent > 5 * timeouts[role] else 'WARN'
        if stale != self._stale:
            for role, level in stale.items():
                if self._stale.get(role) != level:
                    self.get_logger().warn(f'{role} silent for more than '
                                           f'{timeouts[role]:g} s: {level}')
            self._stale = stale
            self._publish_alert(bool(self.last_snapshot and self.last_snapshot.update_needed)
                                or self._imu_stale())
        wall = time.monotonic()
        if stale or wall - self._diag_wall >= 1.0:
            self._diag_wall = wall
            self._publish_diagnostics()

    # -- services ---------------------------------------------------------------------
    def _on_reset(self, request, response):
        self.engine.reset()
        response.success = self.engine.started
        response.message = ('position budget restarted from the default fix covariance; '
                            'the clock restarts from the next input'
                            if self.engine.started else 'not aligned yet: nothing to reset')
        self.get_logger().info(f'~/reset: {response.message}')
        return response

    def _on_realign(self, request, response):
        self.engine.realign()
        response.success = self.engine.started or self.engine.restart_pending
        response.message = ('budget restarted from alignment at the next input (misalignment '
                            'terms apply again)' if response.success
                            else 'not aligned yet: nothing to realign')
        if response.success:
            self.last_snapshot = None
        self.get_logger().info(f'~/realign: {response.message}')
        return response


USAGE = """\
usage: navprop-node [-h] [--version] [--ros-args [--params-file FILE] [-p NAME:=VALUE]
                    [-r FROM:=TO] ...]

The navprop node: a live inertial-navigation error budget. Parameters (see the
README's table) come from a ros__parameters file (--params-file) or -p; an
unknown key, a wrong type, a negative 1-sigma or a value out of range is
refused at start, as navprop-replay refuses it.

example:
  navprop-node --ros-args --params-file config/jackal.yaml -r imu:=/imu/data

exit status: 0 after SIGINT or SIGTERM; 2 on a bad parameter or argument.
"""


def _ros_args(argv: list[str]) -> list[str]:
    """Return the arguments inside ``--ros-args ... [--]`` sections."""
    out: list[str] = []
    inside = False
    for arg in argv:
        if arg == '--ros-args':
            inside = True
        elif arg == '--':
            inside = False
        elif inside:
            out.append(arg)
    return out


def _params_files(ros_args: list[str]) -> list[str]:
    return [ros_args[i + 1] for i, arg in enumerate(ros_args[:-1]) if arg == '--params-file']


def check_arguments(argv: list[str]) -> None:
    """Judge the command line before rclpy sees it.

    Each ``--params-file`` is read with :func:`navprop_ros.pipeline.params.load_params_file`,
    the replay's reader, so a file is refused by the node with the replay's
    message (the file, the key, the reason). ``-p`` values are judged with the
    file's values when the node declares its parameters.

    Raises
    ------
    ConfigError
        ``"parameters: <file>: <key>: <reason>"``.
    """
    for path in _params_files(_ros_args(argv)):
        try:
            params_mod.load_params_file(Path(path))
        except ConfigError as exc:
            raise ConfigError(f'parameters: {exc}') from None


def main(args: list[str] | None = None) -> int:
    """Run the node until SIGINT or SIGTERM; exit status 2 on a bad parameter."""
    argv = list(sys.argv if args is None else args)
    plain = argv[1:argv.index('--ros-args')] if '--ros-args' in argv else argv[1:]
    if {'-h', '--help'} & set(plain):
        print(USAGE, end='')
        return 0
    if '--version' in plain:
        print(f'navprop-node (navprop_ros) {__version__}')
        return 0
    if {'-h', '--help'} & set(_ros_args(argv)):
        print(USAGE, end='', file=sys.stderr)
        return 2
    try:
        check_arguments(argv)
    except ConfigError as exc:
        print(f'navprop-node: error: {exc}', file=sys.stderr)
        return 2
    try:
        rclpy.init(args=argv)
    except (RCLError, UnknownROSArgsError) as exc:
        print(f'navprop-node: error: bad command-line arguments: {exc}\n{USAGE}',
              file=sys.stderr)
        return 2
    return _run()


def _run() -> int:
    """Spin the node on an initialised rclpy; return the exit status."""
    node = None
    status = 0
    previous = signal.signal(signal.SIGHUP, _on_hangup)
    try:
        executor = SingleThreadedExecutor()
        node = NavpropNode()
        executor.add_node(node)
        # the ~60 k objects of start-up (modules, rclpy, numpy) move out of the collector's
        # reach: a full collection scanning them took about 25 ms, inside a tick's latency
        gc.collect()
        gc.freeze()
        executor.spin()
    except (ConfigError, InvalidParameterValueException, InvalidParameterTypeException) as exc:
        print(f'navprop-node: error: parameters: {exc}', file=sys.stderr)
        status = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RCLError:
        # SIGINT/SIGTERM between start-up steps shuts the context down under the
        # executor or the node: that is a requested stop, not a failure
        if rclpy.ok():
            raise
    finally:
        signal.signal(signal.SIGHUP, previous)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return status


def _on_hangup(signum, frame) -> None:
    """SIGHUP (a closed terminal): shut down as on SIGTERM."""
    raise KeyboardInterrupt('SIGHUP')


def main_exit() -> None:
    """Console-script entry point."""
    sys.exit(main())


if __name__ == '__main__':
    main_exit()
