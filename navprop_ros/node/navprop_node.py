# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The ``navprop`` node: a live inertial-navigation error budget.

A thin rclpy shell around :class:`navprop_ros.core.engine.budget.BudgetEngine` and
:class:`navprop_ros.pipeline.routing.InputRouter`, built by :mod:`navprop_ros.pipeline.build`
as the bag replay builds them, so live and replay give the same numbers from
the same inputs. The node adds what only a live process has: parameters
with descriptors, QoS, services, stale-input detection on the node's clock
(``use_sim_time`` honoured, set at start only; a step of that clock never
touches the budget, which follows the IMU stamps), and ``/diagnostics``.

Outputs, all published at each tick (reliable QoS), in the node's private namespace:

- ``~/covariance`` (``geometry_msgs/msg/PoseWithCovarianceStamped``): the
  position-error covariance (ENU, m^2; attitude rad^2), posed at the vehicle;
- ``~/budget`` (``geometry_msgs/msg/Vector3Stamped``): the three scalars
  below together, stamped with the budget's stamp and ``frame_id`` (the
  covariance's frame): ``x`` the horizontal radius (m), ``y`` the elapsed
  bound (m), ``z`` the time to update (s, ``+inf`` beyond the lookahead);
- ``~/horizontal_error``, ``~/error_bound``, ``~/time_to_update``
  (``std_msgs/msg/Float64``): the same three, unstamped (kept for existing
  subscribers);
- ``~/error_ellipse`` (``visualization_msgs/msg/Marker``): the ellipse that
  holds the horizontal error with ``alert.probability``, a flat CYLINDER
  scaled to its diameters and turned to its major axis, posed, framed and
  stamped as ``~/covariance`` (:mod:`navprop_ros.messages.ellipse`);
- ``~/update_needed`` (``std_msgs/msg/Bool``, transient-local) and
  ``/diagnostics``.
"""

import math
import time
from collections import Counter, deque
from typing import Any, Callable, Protocol

import numpy as np
from builtin_interfaces.msg import Time as TimeMsg  # type: ignore[import-untyped]
from diagnostic_msgs.msg import DiagnosticArray  # type: ignore[import-untyped]
from geometry_msgs.msg import (  # type: ignore[import-untyped]
    PoseWithCovarianceStamped, TwistStamped, Vector3Stamped)
from nav_msgs.msg import Odometry  # type: ignore[import-untyped]
from rcl_interfaces.msg import SetParametersResult  # type: ignore[import-untyped]
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rclpy.subscription import Subscription
from sensor_msgs.msg import Imu, NavSatFix, Temperature  # type: ignore[import-untyped]
from std_msgs.msg import Bool, Float64  # type: ignore[import-untyped]
from std_srvs.srv import Trigger  # type: ignore[import-untyped]
from visualization_msgs.msg import Marker  # type: ignore[import-untyped]

from navprop_ros.core.engine.interleave import Interleaved
from navprop_ros.core.engine.results import FeedResult, Rejection, Snapshot
from navprop_ros.core.errors import ConfigError
from navprop_ros.core.sensors.intervals import interval_sources
from navprop_ros.messages.cdr import (decode_imu_cdr, encode_bool_cdr, encode_diagnostics_cdr,
                                      encode_float64_value_cdr, encode_pose_covariance_cdr,
                                      encode_vector3_stamped_cdr, ImuBatch)
from navprop_ros.messages.diagnostics import budget_status, ERROR, latitude_text
from navprop_ros.messages.ellipse import encode_ellipse_marker_cdr, error_ellipse
from navprop_ros.messages.msgconv import pose_covariance36, time_msg
from navprop_ros.node.consistency import MONITOR_PARAMETERS, NavigatorLink, ROLE as NAVIGATOR
from navprop_ros.node.descriptors import as_declared, DECLARED, descriptor, plain
from navprop_ros.node.health import Health
from navprop_ros.node.intake import InputGroup, Intake, REORDER_S
from navprop_ros.node.rclpy_private import default_access, RclpyAccess
from navprop_ros.pipeline import params as params_mod
from navprop_ros.pipeline.build import build_pipeline
from navprop_ros.pipeline.imu_run import ImuRun
from navprop_ros.pipeline.position import VehiclePosition
from navprop_ros.pipeline.routing import no_budget_cause

__all__ = ['NavpropNode', 'check_real_time', 'KEEP_BUDGET_PREFIXES', 'STEP_COST_S',
           'TICK_COST_S', 'MAX_LOAD']

_MSG_TYPES = {'imu': Imu, 'heading': Float64, 'speed': Float64, 'twist': TwistStamped,
              'odom': Odometry, 'temperature': Temperature, 'fix': NavSatFix}


def _qos(depth: int, reliability: ReliabilityPolicy,
         durability: DurabilityPolicy | None = None) -> QoSProfile:
    """Return a keep-last QoS profile (rclpy's constructor has no annotations)."""
    extra = {} if durability is None else {'durability': durability}
    return QoSProfile(depth=depth, reliability=reliability,  # type: ignore[no-untyped-call]
                      history=HistoryPolicy.KEEP_LAST, **extra)


_RELIABLE = _qos(100, ReliabilityPolicy.RELIABLE)
_RELIABLE_INPUT = _qos(1000, ReliabilityPolicy.RELIABLE)
#: ``input_qos: sensor_data``: rclpy's sensor-data profile (best effort, volatile) with room
#: for what arrives while the inputs wait for the reorder timer (its depth 5 would drop)
_SENSOR_INPUT = _qos(1000, ReliabilityPolicy.BEST_EFFORT, DurabilityPolicy.VOLATILE)
_LATCHED = _qos(1, ReliabilityPolicy.RELIABLE, DurabilityPolicy.TRANSIENT_LOCAL)
_CLOCK_RESET_S = 1.0
#: the first tick since alignment this close ahead of the engine's clock: prepare its
#: forecast (BudgetEngine.prepare_forecast) after the batch, s
_PREPARE_S = 3 * REORDER_S
#: parameters that do not touch the error model: a change keeps the budget
KEEP_BUDGET_PREFIXES = ('alert.', 'imu_timeout_s', 'heading_timeout_s', 'speed_timeout_s',
                        'frame_id', 'publish_rate_hz', 'propagation_substeps', 'max_dt_s',
                        'max_future_s', 'input_qos', 'time_source', 'speed.', 'heading.source',
                        'fix.', 'imu.max_', 'integrity.')
#: parameters read only by the node's health checks and outputs: a change keeps the budget
_NODE_ONLY = frozenset({'imu_timeout_s', 'heading_timeout_s', 'speed_timeout_s', 'frame_id'})
#: the alert settings (the protection level's risk too): a change keeps the budget and judges
#: it anew (BudgetEngine.set_alert)
_ALERT_ONLY = frozenset(spec.name for spec in params_mod.SCHEMA
                        if spec.name.startswith(('alert.', 'integrity.')))


class _Logger(Protocol):
    """The node's logger, as the node calls it (rclpy's has no annotations)."""

    def info(self, message: str) -> object:
        """Log at INFO."""

    def warn(self, message: str) -> object:
        """Log at WARN."""

    def error(self, message: str) -> object:
        """Log at ERROR."""


class _Timer(Protocol):
    """A timer, as the node calls it (rclpy's methods have no annotations)."""

    def is_canceled(self) -> bool:
        """Return whether the timer is cancelled."""

    def reset(self) -> None:
        """Start the timer again."""

    def cancel(self) -> None:
        """Stop the timer."""


class _Trigger(Protocol):
    """A guard condition, as the node calls it."""

    def trigger(self) -> None:
        """Wake the executor for the guard condition's callback."""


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
    return float(load)


class _LostInfo(Protocol):
    """What a message-lost event reports."""

    total_count_change: int


class NavpropNode(Node):
    """Subscribe to IMU, heading and speed; publish the error budget.

    Parameters
    ----------
    access : RclpyAccess, optional
        How queued inputs and the parameter overrides are reached
        (:mod:`navprop_ros.node.rclpy_private`); default
        :func:`~navprop_ros.node.rclpy_private.default_access`.
    imu_batches : bool
        Take the IMU serialised and feed runs of it as one batch (False: rclpy
        deserialises each message, handled one by one: the path before the
        batches, for ``bench/node_throughput.py --baseline-deserialize``).
    **kwargs
        Passed to ``rclpy.node.Node`` (``context``, ``parameter_overrides``...).
    """

    #: the last snapshot published (None before the first)
    last_snapshot: Snapshot | None

    def __init__(self, *, access: RclpyAccess | None = None, imu_batches: bool = True,
                 **kwargs: Any) -> None:
        access = default_access() if access is None else access
        super().__init__(params_mod.NODE_NAME, automatically_declare_parameters_from_overrides=(
            access.declares_overrides), **kwargs)
        self.log: _Logger = self.get_logger()  # type: ignore[no-untyped-call]
        self.values = self._declare_parameters(access)
        check_real_time(self.values)
        self.add_pre_set_parameters_callback(
            lambda parameters: [as_declared(p) for p in parameters])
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
        self.pub_level = self.create_publisher(Float64, '~/protection_level', _RELIABLE,
                                               event_callbacks=quiet)
        self.pub_budget = self.create_publisher(Vector3Stamped, '~/budget', _RELIABLE,
                                                event_callbacks=quiet)
        self.pub_ellipse = self.create_publisher(Marker, '~/error_ellipse', _RELIABLE,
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
        self._subs: list[Subscription] = []
        #: the inputs subscribed: (roles, input_qos)
        self._inputs: tuple[tuple[str, ...], str] | None = None
        # the update_needed value last published (None before the first)
        self._alert_value: bool | None = None
        self._intake = Intake(access, imu_batches)
        # the IMU arrives serialised, decoded by the replay's CDR decoder in batches
        self._imu_raw = imu_batches
        # the inputs' group closes while inputs wait only when the node takes them itself
        self._group_closes = self._intake.closes()
        self._kick: _Trigger = self.create_guard_condition(self._on_kick)
        self._inputs_group = InputGroup()
        self._reorder: _Timer = self.create_timer(
            REORDER_S, self._on_kick, autostart=False,
            clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._build()
        self._start_watch()
        #: the consistency monitor and its navigator input (node/consistency.py)
        self.navigator = NavigatorLink(
            self, self.values, use_header=self.router.use_header,
            subscribe=self._subscribe_navigator, log=self.log,
            changed=lambda: self.navigator.judge_alert(self.engine, self.values))
        # health checks run on the steady clock: sim time may stop with a stale bag
        self.timer = self.create_timer(0.2, self._on_timer,
                                       clock=Clock(clock_type=ClockType.STEADY_TIME))
        # no budget yet: update_needed true (latched) until the first snapshot says otherwise
        self._publish_alert(self._alert_now())
        self.log.info(
            f"model {self.values['model']}, heading from {self.values['heading.source']}, "
            f"speed from {self.values['speed.source']}, alert at "
            f"{self.values['alert.threshold_m']:g} m ({self.values['alert.probability']:g})")
        for note in (params_mod.unbudgeted_text(self.values),
                     params_mod.interval_text(self.values)):
            if note:
                self.log.info(note)

    # -- parameters ------------------------------------------------------------------
    def _declare_parameters(self, access: RclpyAccess) -> dict[str, Any]:
        """Judge the start-up parameters as the replay does, then declare them.

        The overrides (``--params-file``, ``-p``, ``parameter_overrides``) are
        validated by :func:`navprop_ros.pipeline.params.validate`, the replay's check:
        an unknown key, a wrong type, a negative 1-sigma or a value out of
        range raises ConfigError naming the key. Integers given for floats
        are declared as floats.
        """
        overrides = access.parameter_overrides(self, DECLARED)
        given = {name: plain(p.value) for name, p in overrides.items()}
        values = params_mod.validate(given)
        for spec in params_mod.SCHEMA:
            self.declare_parameter(spec.name, values[spec.name], descriptor(spec),
                                   ignore_override=True)
        return values

    def _current_values(self) -> dict[str, Any]:
        return {spec.name: plain(self.get_parameter(spec.name).value)
                for spec in params_mod.SCHEMA}

    def _on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        for p in parameters:
            if p.name == 'use_sim_time' and p.value != self.get_parameter(p.name).value:
                reason = ('use_sim_time is set at start only: switching the clock at run time '
                          'would mix two time bases; restart the node with it')
                self.log.warn(f'parameter change rejected: {reason}')
                return SetParametersResult(successful=False, reason=reason)
        candidate = self._current_values()
        candidate.update({p.name: plain(p.value) for p in parameters})
        fixed = sorted(p.name for p in parameters if p.name in MONITOR_PARAMETERS
                       and plain(p.value) != self.values[p.name])
        if fixed:
            reason = (f'{", ".join(fixed)}: set at start only (the consistency window holds '
                      'the evidence of the budget; turning consistency.inflate off would '
                      'shrink an inflated budget)')
            self.log.warn(f'parameter change rejected: {reason}')
            return SetParametersResult(successful=False, reason=reason)
        try:
            check_real_time(params_mod.validate(candidate))
        except ConfigError as exc:
            self.log.warn(f'parameter change rejected: {exc}')
            return SetParametersResult(successful=False, reason=str(exc))
        refusal = self._model_change_refusal({p.name for p in parameters}, candidate)
        if refusal is not None:
            self.engine.reject('parameters', 'model_change_refused', refusal)
            self.log.warn(f'parameter change rejected: {refusal}')
            return SetParametersResult(successful=False, reason=refusal)
        return SetParametersResult(successful=True)

    def _model_change_refusal(self, names: set[str], candidate: dict[str, Any]) -> str | None:
        """Return why the engine cannot take this change of its error model now (None: it can).

        See :meth:`~navprop_ros.core.engine.budget.BudgetEngine.model_change_refusal`.
        """
        model_names = {n for n in names - params_mod.IGNORED
                       if not n.startswith(KEEP_BUDGET_PREFIXES)}
        if not model_names:
            return None
        coefficients_only = all(n.startswith('sources.') for n in model_names) \
            and candidate['model'] == self.values['model'] == 'report'
        return self.engine.model_change_refusal(coefficients_only)

    def _after_set_parameters(self, parameters: list[Parameter]) -> None:
        names = {p.name for p in parameters} - params_mod.IGNORED
        if not names:
            return
        self.values = params_mod.validate(self._current_values())
        if names <= _NODE_ONLY | _ALERT_ONLY:
            if names & _ALERT_ONLY:
                self.engine.set_alert(params_mod.alert_config(self.values))
                self.navigator.judge_alert(self.engine, self.values)
            self.log.info(f'parameters changed ({", ".join(sorted(names))}): budget kept')
            return
        old_engine, old_snapshot = self.engine, self.last_snapshot
        roles_before = set(self.router.roles())
        self._build()
        self._watch_new_inputs(roles_before)
        same_model = all(name.startswith(KEEP_BUDGET_PREFIXES) for name in names)
        how = self.engine.carry_over(old_engine, same_model=same_model)
        if old_engine.fault is not None and self.engine.fault is None:
            self.engine.hold_alert(old_engine.fault)  # held until a fix, whatever the change
        if same_model:
            self.last_snapshot = old_snapshot
            self.log.info(f'parameters changed ({", ".join(sorted(names))}): {how}')
        else:
            self.log.warn(f'parameters changed ({", ".join(sorted(names))}): {how}')

    def _build(self) -> None:
        """(Re)create engine and router from the parameters; resubscribe if the inputs changed."""
        values = self.values
        pipeline = build_pipeline(values)
        self.engine = pipeline.engine
        self.router = pipeline.router
        if self.get_parameter('use_sim_time').value:
            # /clock is read between callbacks, so the sim clock of a batch of inputs lags
            # their stamps: only the engine's max_future_s judges stamps ahead
            self.router.max_ahead_s = math.inf
        inputs = (tuple(self.router.roles()), values['input_qos'])
        if inputs != self._inputs:  # a subscription destroyed loses what DDS still holds
            self._subscribe_inputs()
            self._inputs = inputs
        self.last_snapshot = None
        if hasattr(self, 'navigator'):  # a rebuilt engine judges at the current inflation
            self.navigator.judge_alert(self.engine, self.values)

    def _subscribe_inputs(self) -> None:
        """Subscribe the router's inputs (the navigator's too), replacing the old ones."""
        for sub in self._subs:
            self.destroy_subscription(sub)
        qos = _SENSOR_INPUT if self.values['input_qos'] == 'sensor_data' else _RELIABLE_INPUT
        self._subs = []
        for role in self.router.roles():
            events = SubscriptionEventCallbacks(use_default_callbacks=False,
                                                message_lost=self._lost_callback(role))
            # the IMU arrives serialised and is decoded by the replay's CDR decoder, in batches
            # rclpy calls back with the message info too (it inspects the callback's
            # signature), which its annotation of the callback does not say
            sub = self.create_subscription(_MSG_TYPES[role], role,
                                           self._callback(role),  # type: ignore[arg-type]
                                           qos,
                                           event_callbacks=events,
                                           callback_group=self._inputs_group,
                                           raw=role == 'imu' and self._imu_raw)
            self._subs.append(sub)
        self._intake.subs = list(zip(self.router.roles(), self._subs))
        if hasattr(self, 'navigator') and self.navigator.subscription is not None:
            self._intake.subs.append((NAVIGATOR, self.navigator.subscription))

    def _start_watch(self) -> None:
        """Start the health checks: inputs silent, no budget, clock, load (once, at start).

        A parameter change keeps them: the silence of an input, an ERROR and
        the counters go on (an input new to the router counts from its
        subscription, :meth:`_watch_new_inputs`).
        """
        self.last_receive: dict[str, float] = {}
        self.last_receive_wall: dict[str, float] = {}
        self._last_clock = -math.inf
        self._clock_steps = 0
        self._start_s = self._now_s()
        self._start_wall = time.monotonic()
        self._diag_wall = self._start_wall
        self._stale: dict[str, str] = {}
        #: why there is no budget, once judged (no_budget_cause)
        self._no_budget: str | None = None
        self._log_marks: dict[str, float] = {}
        self._health = Health(clock_s=self._now_s())

    def _watch_new_inputs(self, before: set[str]) -> None:
        """Count the silence of inputs the router did not have before from now."""
        now, wall = self._now_s(), time.monotonic()
        for role in set(self.router.roles()) - before:
            self.last_receive.setdefault(role, now)
            self.last_receive_wall.setdefault(role, wall)

    def _subscribe_navigator(self, msg_type: type) -> Subscription:
        """Subscribe the navigator input, taken with the other inputs (node/consistency.py)."""
        qos = _SENSOR_INPUT if self.values['input_qos'] == 'sensor_data' else _RELIABLE_INPUT
        events = SubscriptionEventCallbacks(use_default_callbacks=False,
                                            message_lost=self._lost_callback(NAVIGATOR))
        sub = self.create_subscription(msg_type, NAVIGATOR,
                                       self._callback(NAVIGATOR),  # type: ignore[arg-type]
                                       qos, event_callbacks=events,
                                       callback_group=self._inputs_group)
        self._intake.subs.append((NAVIGATOR, sub))
        return sub

    # -- inputs -----------------------------------------------------------------------
    def _now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _callback(self, role: str) -> Callable[[Any, dict[str, int]], None]:
        def on_message(msg: Any, info: dict[str, int]) -> None:
            self._gather(role, msg, info)
        return on_message

    def _lost_callback(self, role: str) -> Callable[[_LostInfo], None]:
        def on_lost(info: _LostInfo) -> None:
            self._health.lost += int(info.total_count_change)
        return on_lost

    def _gather(self, role: str, msg: Any, info: dict[str, int]) -> None:
        """Handle a message with the inputs already queued, in publication order.

        The executor serves ready subscriptions in creation order, not in
        arrival order, and a headerless heading or speed is taken at the IMU
        clock, so the order of handling matters: the inputs queued are taken
        and handled by DDS source timestamp (the order of publication, for one
        publisher such as a bag replay), which is also what makes ``--live``
        give the offline replay's numbers. After this callback the inputs'
        group (:class:`~navprop_ros.node.intake.InputGroup`) is closed until
        nothing waits: the reorder timer takes what is queued, so at high IMU
        rates the executor does not rebuild its wait set per message (with
        rclpy's public API only, every message comes through this callback and
        the group stays open).

        The work per callback is bounded: at most
        :data:`~navprop_ros.node.intake.BATCH_MAX` messages are taken from each
        input, and handling stops after :data:`~navprop_ros.node.intake.BATCH_S`
        (the rest waits in order, handled by the drain guard condition), so
        under any input load the executor comes back to
        the timers (diagnostics, stale checks), the services and the signals,
        and memory stays bounded (DDS keeps, and drops, what is not taken).
        """
        self._intake.collect([(info['source_timestamp'], role, msg)], self._health)
        # handled by the reorder timer, every REORDER_S: what has waited by then goes as
        # one batch (at 1 kHz some 30 IMU messages), not one message per callback
        if self._reorder.is_canceled():
            self._reorder.reset()
        # until the inputs are drained, the reorder timer takes them from DDS
        if self._group_closes:
            self._inputs_group.open = False

    def _drain(self) -> None:
        """Handle the pending inputs that are ready (:meth:`Intake.drain`), as one batch."""
        intake = self._intake
        if intake.drain(self.router, self.engine, self):
            self._health.cut += 1
            self._kick.trigger()
            return
        pending = intake.pending
        if pending and self._reorder.is_canceled():
            self._reorder.reset()
        elif not pending and not self._reorder.is_canceled():
            self._reorder.cancel()
        # the subscriptions call back again once nothing waits, or when an input's queue
        # was not emptied (more arrives than the timer takes)
        self._inputs_group.open = (not pending or math.isfinite(intake.horizon)
                                   or not self._group_closes)

    def _on_kick(self) -> None:
        # take what is queued first: the executor serves timers before subscriptions, and an
        # input queued now was published before (or after) those waiting
        self._intake.collect([], self._health)
        self._drain()

    def _check_clock(self, now: float) -> None:
        """Follow a step of the node's clock; the budget never restarts on one (issue 24).

        The budget runs on the input stamps (the IMU's time base, see
        :class:`~navprop_ros.core.engine.budget.BudgetEngine`): a ``/clock``
        from a second source, a restarted player or an NTP step changes only
        what the node clock is used for, the silence of the inputs. After a
        step back of more than a second, the inputs' last receive times are
        brought back to the clock (logged), so that a silence is still seen
        after ``*_timeout_s``. A real discontinuity of the IMU stamps (a new
        bag) is the engine's: a new time base, ERROR until a fix.

        The first reading of a set clock is where it starts, not a jump: a
        sim-time clock reads 0 until its first ``/clock`` message, and the
        silence of the inputs is counted from that message on.
        """
        last = self._last_clock
        if not math.isfinite(last):
            if now <= 0.0:
                return  # use_sim_time before the first /clock: the clock is not set yet
            if self._start_s <= 0.0:
                self._start_s = now
                self._start_wall = time.monotonic()
        elif now < last - _CLOCK_RESET_S:
            self._warn_throttled('clock.back', f'node clock went back from {last:.3f} s to '
                                               f'{now:.3f} s: the budget is kept (it follows '
                                               'the input stamps)')
            self.last_receive = {role: min(t, now) for role, t in self.last_receive.items()}
            self._start_s = min(self._start_s, now)
            self._clock_steps += 1
            self._last_clock = now
            return
        self._last_clock = max(last, now)

    def _handle(self, role: str, msg: Any) -> None:
        """Feed one input message to the engine and publish what it completes.

        An exception inside the engine is an internal error: logged, counted,
        and ``update_needed`` held until a fix or ``~/realign`` (the budget is
        kept, never restarted); the node keeps running.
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
            if role == 'fix':
                self.navigator.note_fix(msg, now)
        self.navigator.take_priors(self.engine)
        self._report(result, started)

    def feed_run(self, run: ImuRun) -> None:
        """Feed a run of serialised IMU messages (and the headings and speeds among them).

        Decoded at once (:func:`~navprop_ros.messages.cdr.decode_imu_cdr`) and fed
        through the router's batch path, which gives what :meth:`_handle`
        gives one by one (the replay feeds its bags the same way). Messages
        that do not share one CDR layout are handled one by one. The run is
        emptied.
        """
        if not len(run):
            return
        taken = run.take()
        batch = decode_imu_cdr(taken.raws)
        if batch is None:
            for role, item in taken.in_order():
                self.handle_one(role, item)
            return
        now = self._now_s()
        self._check_clock(now)
        try:
            self._feed_parts(batch, taken.interleaved, now,
                             {'imu', *(role for _, role, _ in taken.messages)})
        finally:
            # counted once handled: a reader of the counts sees the engine's state after them
            self.received['imu'] += len(taken.raws)
            self.received.update(role for _, role, _ in taken.messages)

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
            self.navigator.take_priors(self.engine)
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

    def handle_one(self, role: str, msg: Any) -> None:
        """Handle one input; a serialised IMU message is deserialised first."""
        if role == NAVIGATOR:  # the consistency monitor's input, not the engine's
            self.received[role] += 1
            self.navigator.take(msg, self._now_s())
            return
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
        if result.counts.get('time_base.discontinuity'):
            self.log.error(str(self.engine.fault))
        if result.counts.get('aligned'):
            self.log.info(f'budget aligned (model: {self.values["model"]}); latitude: '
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
        """Log and count an error inside the engine; hold update_needed, keep the budget."""
        self._health.internal_error(what)
        self.log.error(f'internal error: {what}; the budget is kept, update needed until a '
                       f'fix or ~/realign ({self._health.internal_errors} so far)')
        self.engine.hold_alert(f'internal error: {what}; update needed until a fix or '
                               '~/realign')
        self._publish_alert(True)

    def _log_rejection(self, rejection: Rejection) -> None:
        key = rejection.key
        self._warn_throttled(key, f'rejected {rejection.source} message ({rejection.reason}): '
                                  f'{rejection.detail}; {self.engine.tally[key]} so far')

    def _warn_throttled(self, key: str, message: str) -> None:
        now = time.monotonic()
        if now - self._log_marks.get(key, -math.inf) >= 5.0:  # once per 5 s per reason
            self._log_marks[key] = now
            self.log.warn(message)

    # -- outputs ----------------------------------------------------------------------
    def _publish(self, snapshot: Snapshot) -> TimeMsg:
        """Publish the budget outputs of ``snapshot``; return its stamp (for /diagnostics)."""
        snapshot = self.navigator.publishable(snapshot)  # consistency.inflate
        self.last_snapshot = snapshot
        self._health.published(snapshot.stamp_s)
        if 'internal_error' in snapshot.flags:
            self._health.internal_error('error-model covariance not finite')
            self.log.error('internal error: the error-model covariance became '
                           'non-finite; the last good budget is kept, update needed until a '
                           'fix or ~/realign')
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
        frame_id = self.values['frame_id']
        xyz = self.position.xyz()
        self.pub_cov.publish(encode_pose_covariance_cdr(
            stamp.sec, stamp.nanosec, frame_id, (*xyz, 0.0, 0.0, 0.0, 1.0),
            pose_covariance36(snapshot)))
        self.pub_budget.publish(encode_vector3_stamped_cdr(
            stamp.sec, stamp.nanosec, frame_id,
            (snapshot.radius_m, snapshot.bound_m, snapshot.time_to_update_s)))
        self.pub_radius.publish(encode_float64_value_cdr(snapshot.radius_m))
        self.pub_bound.publish(encode_float64_value_cdr(snapshot.bound_m))
        self.pub_ttu.publish(encode_float64_value_cdr(snapshot.time_to_update_s))
        if math.isfinite(snapshot.protection_level_m):  # NaN: integrity.risk 0, off
            self.pub_level.publish(encode_float64_value_cdr(snapshot.protection_level_m))
        self.pub_ellipse.publish(encode_ellipse_marker_cdr(
            stamp.sec, stamp.nanosec, frame_id, xyz,
            error_ellipse(snapshot.cov_pos, self.values['alert.probability'])))
        self._publish_alert(snapshot.update_needed or self._imu_stale())
        return stamp

    def _publish_alert(self, value: bool) -> None:
        if self._alert_value is not value:
            self._alert_value = value
            self.log.info(f'update_needed -> {str(value).lower()}')
        self.pub_alert.publish(encode_bool_cdr(value))

    def _imu_stale(self) -> bool:
        return self._stale.get('imu') == 'ERROR'

    def _alert_now(self) -> bool:
        """Return the ``update_needed`` the node stands by now: true without a budget."""
        snap = self.last_snapshot
        return bool(snap is None or snap.update_needed or self._imu_stale())

    def _check_no_budget(self, now: float) -> bool:
        """Judge, ``heading_timeout_s`` after the start, why there is no budget.

        :func:`~navprop_ros.pipeline.routing.no_budget_cause` (the replay's
        judgement too) names the cause; it becomes a diagnostic ERROR, logged
        once. Returns True when the cause changed.
        """
        cause = None
        timeout = self.values['heading_timeout_s']
        waited = time.monotonic() - self._start_wall
        if self.last_snapshot is None and now - self._start_s > timeout \
                and waited > min(timeout, 0.1):
            cause = no_budget_cause(self.values['heading.source'], self.engine)
        if cause == self._no_budget:
            return False
        self._no_budget = cause
        if cause is not None:
            self.log.error(f'no budget after heading_timeout_s = {timeout:g} s: {cause}')
        return True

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
        if self._clock_steps:
            counters['clock.steps_back'] = self._clock_steps
        conditions, extra = self._health.report(self.values['publish_rate_hz'],
                                                self._input_lag_s(), self._now_s())
        fault = self.engine.fault
        if fault is not None:
            conditions.append((ERROR, fault))
        if self._no_budget is not None:
            conditions.append((ERROR, f'no budget: {self._no_budget}'))
        monitor_conditions, monitor_values = self.navigator.diagnostics()
        conditions += monitor_conditions
        extra += monitor_values
        status = budget_status(
            self.last_snapshot, threshold_m=self.values['alert.threshold_m'],
            quantity=self.values['alert.quantity'], stale=dict(self._stale),
            counters=counters, rates=self._rates(), latencies_ms=self.latencies_ms,
            latencies_cpu_ms=self.latencies_cpu_ms,
            conditions=conditions, extra=extra, intervals=interval_sources(self.values))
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
        self.navigator.poll()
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
                    self.log.warn(f'{role} silent for more than '
                                  f'{timeouts[role]:g} s: {level}')
            self._stale = stale
        if self._alert_now() != self._alert_value:
            self._publish_alert(self._alert_now())
        wall = time.monotonic()
        if self._check_no_budget(now) or stale or wall - self._diag_wall >= 1.0:
            self._diag_wall = wall
            self._publish_diagnostics()

    # -- services ---------------------------------------------------------------------
    def _on_reset(self, request: Any, response: Any) -> Any:
        self.engine.reset()
        response.success = self.engine.started
        response.message = ('position budget restarted from the default fix covariance; '
                            'the clock restarts from the next input'
                            if self.engine.started else 'not aligned yet: nothing to reset')
        self.log.info(f'~/reset: {response.message}')
        return response

    def _on_realign(self, request: Any, response: Any) -> Any:
        self.engine.realign()
        response.success = self.engine.started or self.engine.restart_pending
        response.message = ('budget restarted from alignment at the next input (misalignment '
                            'terms apply again)' if response.success
                            else 'not aligned yet: nothing to realign')
        if response.success:
            self.last_snapshot = None
        self.log.info(f'~/realign: {response.message}')
        return response
