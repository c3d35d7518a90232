# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The navprop node on real rclpy and DDS: budget, alerts, services, parameters."""

import math

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseWithCovarianceStamped
from rcl_interfaces.msg import Log
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

from navprop_ros.core.models.calibration import calibration_rows, parse_run
from navprop_ros.core.sensors.triad import simplex_triad
from navprop_ros.core.frames.earth import R0, SCHULER_FREQUENCY
from navprop_ros.core.statistics.probability import horizontal_radius
from navprop_ros.core.models.report_closed_form import report_sensitivity
from navprop_ros.core.sensors.sources import REPORT_TEST_VALUES, TERM_NAMES
from navprop_ros.core.frames.rotations import mat_lb_from_heading
from navprop_ros.core.sensors.units import ARCSEC, DEG, KNOT

from feeder import Feeder

V80 = 80 * KNOT


class Recorder:
    """Collect the node's outputs by stamp."""

    def __init__(self, harness):
        helper = harness.helper
        self.cov = {}
        self.diag = []
        self._by_stamp = {}
        self._indexed = 0
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        helper.create_subscription(PoseWithCovarianceStamped, '/navprop/covariance',
                                   self._on_cov, qos)
        helper.create_subscription(DiagnosticArray, '/diagnostics', self.diag.append, qos)
        harness.wait_for(lambda: harness.node.pub_cov.get_subscription_count() > 0,
                         what='output discovery')

    def _on_cov(self, msg):
        t = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        self.cov[round(t, 3)] = np.array(msg.pose.covariance).reshape(6, 6)

    def has_values(self, t):
        """Return True once the diagnostics of the tick stamped ``t`` arrived."""
        try:
            self.values_at(t)
        except KeyError:
            return False
        return True

    def values_at(self, t):
        """Return the diagnostic key-values of the status stamped ``t``."""
        if self._indexed < len(self.diag):  # index new arrays once, the latest wins
            for array in self.diag[self._indexed:]:
                values = {kv.key: kv.value for kv in array.status[0].values}
                if 'budget_stamp_s' in values:
                    self._by_stamp[round(float(values['budget_stamp_s']), 3)] = values
            self._indexed = len(self.diag)
        return self._by_stamp[round(t, 3)]


def _closed_form_cov(t, heading_deg):
    az = heading_deg * DEG
    sens = report_sensitivity(t, az, V80, mat_lb_from_heading(az) @ simplex_triad())[0]
    scaled = sens * np.abs(REPORT_TEST_VALUES.as_vector())[None, :]
    return scaled @ scaled.T


def _flying(make_harness, heading_deg, params=None):
    """Start a sim-time node, its recorder and an 80-kt feeder at /clock 0; return all three."""
    h = make_harness({'use_sim_time': True, 'input_qos': 'reliable', **(params or {})})
    rec = Recorder(h)
    feed = Feeder(h, lambda t: (heading_deg, V80), rate_hz=2.0)
    feed.clock(0.0)
    return h, rec, feed


def test_report_run_matches_closed_form_and_alert_fires_on_time(make_harness):
    """95 min at 80 kt through /clock: covariance, per-row budget and alert timing."""
    # the report's own closed form and Table 2: the report model (not the default)
    h, rec, feed = _flying(make_harness, 5.0, {'alert.warn_before_s': 0.0,
                                               'alert.threshold_m': 4000.0, 'model': 'report'})
    feed.run_until(95 * 60 + 1)
    h.wait_for(lambda: 5700.0 in rec.cov, what='covariance at 95 min')
    rows = {r['run']: parse_run(r) for r in calibration_rows() if r['azimuth_deg'] == '5'}
    for minute in (42, 95):
        t = minute * 60.0
        expected = _closed_form_cov(t, 5.0)
        got = rec.cov[t][:2, :2]
        np.testing.assert_allclose(got, expected, rtol=5e-3, atol=1e-6 * np.abs(expected).max())
        values = rec.values_at(t)
        for run in rows.values():
            k = int(np.flatnonzero(run.coefficients.as_vector())[0])
            if run.time_s != t:
                continue
            sens = report_sensitivity(t, run.heading_rad, run.speed_mps,
                                      run.mat_ls(simplex_triad()))[0][:, k]
            rss = abs(run.coefficients.as_vector()[k]) * np.hypot(*sens)
            assert float(values[f'term.{TERM_NAMES[k]}_m']) == pytest.approx(rss, rel=5e-3)
    # the alert: the elapsed bound (the hull of the closed-form radius) crosses the threshold
    ts = np.arange(0.0, 5701.0, 1.0)
    bound = np.maximum.accumulate([horizontal_radius(_closed_form_cov(max(t, 1e-3), 5.0), 0.95)
                                   for t in ts])
    crossing = ts[np.argmax(bound >= 4000.0)]
    assert 1000 < crossing < 5000
    fired = min(t for t in rec.cov if rec.values_at(t)['update_needed'] == 'true')
    assert abs(fired - crossing) <= 1.0 + 1e-6
    # the forecast made 10 min before the crossing points at it
    early = crossing - 600.0
    ttu = float(rec.values_at(early)['time_to_update_s'])
    assert early + ttu == pytest.approx(crossing, abs=10.0)
    # each tick's latency comes with the node thread's CPU time over the same span, not more.
    # The thread CPU clock and perf_counter are two kernel clocks: on this VM they disagree by
    # up to 0.6 % over 0.16-ms spans, and under CI load one sub-ms tick in ~1000 read 60 us
    # more CPU than wall. So each tick may exceed its wall time by a scheduler slice (0.1 ms),
    # and the sum over all ticks (where that noise averages out) by 2 %: a CPU clock taken over
    # a wider span or over every thread of the process (DDS runs several) breaks the sum.
    node = h.node
    assert len(node.latencies_cpu_ms) == len(node.latencies_ms) > 0
    cpu_ms = np.asarray(node.latencies_cpu_ms)
    wall_ms = np.asarray(node.latencies_ms)
    bad = [(cpu, wall) for cpu, wall in zip(cpu_ms, wall_ms) if not 0.0 < cpu <= wall + 0.1]
    assert not bad, (len(bad), bad[:10])
    assert cpu_ms.sum() <= 1.02 * wall_ms.sum()


def test_alignment_logs_and_diagnoses_the_latitude_of_the_first_fix(make_harness):
    """A fix before alignment: the model aligns at its latitude; the log and diagnostics say so."""
    h, rec, feed = _flying(make_harness, 50.0)
    logs = []
    h.helper.create_subscription(Log, '/rosout', logs.append,
                                 QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    h.wait_for(lambda: h.node.count_publishers('fix') > 0 and
               h.helper.count_subscribers('/rosout') > 0, what='fix and rosout discovery')
    feed.fix(sigma_m=3.0, latitude_deg=60.0)
    feed.run_until(3.0)
    h.wait_for(lambda: 3.0 in rec.cov, what='covariance at 3 s')
    assert rec.values_at(3.0)['latitude'] == '60.000 deg (first fix)'
    h.wait_for(lambda: any('budget aligned' in m.msg for m in logs), what='the alignment log')
    line = next(m for m in logs if 'budget aligned' in m.msg)
    assert line.level == Log.INFO
    assert line.msg == 'budget aligned (model: full); latitude: 60.000 deg (first fix)'
    assert h.node.engine.model.lat == pytest.approx(math.radians(60.0))


def test_fix_reset_realign_and_rejected_parameter(make_harness):
    """A fix resets position; the services work; a bad parameter keeps old values."""
    h, rec, feed = _flying(make_harness, 50.0)
    feed.run_until(600.0)
    h.wait_for(lambda: 600.0 in rec.cov, what='covariance at 10 min')
    before = rec.cov[600.0][0, 0]
    assert before > 1e4
    fix_time = feed.t
    feed.fix(sigma_m=3.0)
    feed.run_until(602.0)
    h.wait_for(lambda: 602.0 in rec.cov, what='covariance after the fix')
    after = rec.cov[602.0]
    # fix.mode reset: position error becomes the fix's own (its term is exactly 3 m per
    # axis), while velocity and tilt errors stay and regrow position from there
    fix_term = float(rec.values_at(602.0)['term.position_update_m'])
    assert fix_term == pytest.approx(math.sqrt(2 * 9.0), abs=5e-4)  # printed to 1 mm
    assert 9.0 < after[0, 0] < before / 100.0
    assert float(rec.values_at(602.0)['elapsed_s']) == pytest.approx(602.0 - fix_time)

    client = h.helper.create_client(Trigger, '/navprop/reset')
    assert client.wait_for_service(timeout_sec=5.0)
    result = client.call(Trigger.Request(), timeout_sec=5.0)
    assert result.success and 'restarted' in result.message
    realign = h.helper.create_client(Trigger, '/navprop/realign')
    assert realign.wait_for_service(timeout_sec=5.0)
    assert realign.call(Trigger.Request(), timeout_sec=5.0).success
    feed.run_until(900.0)
    # realign restarts from the next good input, so the new grid need not fall on 900 s
    h.wait_for(lambda: max(rec.cov) >= 899.0, what='covariance after realign')
    last = max(rec.cov)
    # the diagnostics of a tick follow its covariance
    h.wait_for(lambda: rec.has_values(last), what='diagnostics of the last tick')
    # after realign the misalignment terms apply again, from the realign time on
    since = last - h.node.engine.grid.update_time
    assert 0.0 < since < 900.0 - fix_time
    level = R0 * 30 * ARCSEC * (1 - math.cos(SCHULER_FREQUENCY * since))
    assert float(rec.values_at(last)['term.misalignment_x_m']) == pytest.approx(level, rel=1e-3)

    setter = h.helper.create_client(SetParameters, '/navprop/set_parameters')
    assert setter.wait_for_service(timeout_sec=5.0)
    bad = [Parameter('triad.matrix',
                     value=[1.0, 0.1, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]).to_parameter_msg()]
    result = setter.call(SetParameters.Request(parameters=bad), timeout_sec=5.0)
    assert not result.results[0].successful
    assert 'not orthonormal' in result.results[0].reason
    too_low = [Parameter('alert.threshold_m', value=-1.0).to_parameter_msg()]
    result = setter.call(SetParameters.Request(parameters=too_low), timeout_sec=5.0)
    assert not result.results[0].successful
    assert h.node.get_parameter('alert.threshold_m').value == 5556.0
    assert h.node.values['triad.matrix'] == pytest.approx(
        list(simplex_triad().T.reshape(-1)))


def test_stale_imu_gives_error_and_update_needed(make_harness):
    """No IMU for imu_timeout_s: diagnostics ERROR and update_needed latched true."""
    h, rec, feed = _flying(make_harness, 50.0, {'imu_timeout_s': 0.5, 'alert.threshold_m': 1e6})
    feed.run_until(60.0)
    # the covariance and the diagnostics of a tick are separate topics: wait for both
    h.wait_for(lambda: 60.0 in rec.cov and rec.has_values(60.0), what='tick at 60 s')
    assert rec.values_at(60.0)['update_needed'] == 'false'
    feed.run_until(62.0, imu=False)
    h.wait_for(lambda: any(s.level == DiagnosticStatus.ERROR and 'imu stale' in s.message
                           for a in rec.diag for s in a.status), what='stale-IMU ERROR')
    got = []
    late = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
    h.helper.create_subscription(Bool, '/navprop/update_needed', got.append, late)
    h.wait_for(lambda: got and got[-1].data, what='latched update_needed true')
    assert h.node.executor is not None  # still spinning


@pytest.mark.parametrize('change', [('publish_rate_hz', 2.0),
                                    ('sources.gyro_bias_dph', [0.02, 0.02, 0.02])])
def test_parameter_change_keeps_the_stale_imu_error(make_harness, change):
    """A rebuild of the engine (same model, or a new one) while the IMU is silent.

    The silence did not end: ``update_needed`` stays true on every message
    after the change, ``/diagnostics`` keep the ERROR, the input
    subscriptions (same topics) and the node's counters are kept.
    """
    h, rec, feed = _flying(make_harness, 50.0, {'imu_timeout_s': 0.5, 'alert.threshold_m': 1e6})
    feed.run_until(60.0)
    h.wait_for(lambda: 60.0 in rec.cov and rec.has_values(60.0), what='tick at 60 s')
    assert rec.values_at(60.0)['update_needed'] == 'false'
    feed.run_until(62.0, imu=False)
    h.wait_for(lambda: h.node._stale.get('imu') == 'ERROR', what='stale-IMU ERROR')
    got = []
    h.helper.create_subscription(Bool, '/navprop/update_needed', got.append,
                                 QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                                            durability=DurabilityPolicy.TRANSIENT_LOCAL))
    h.wait_for(lambda: got and got[-1].data, what='latched update_needed true')
    subs, health = list(h.node._subs), h.node._health
    (result,) = h.node.set_parameters([Parameter(change[0], value=change[1])])
    assert result.successful, result.reason
    assert h.node._subs == subs and h.node._health is health
    assert h.node._stale.get('imu') == 'ERROR' and h.node._alert_now()
    diag_before = len(rec.diag)
    h.wait_for(lambda: len(rec.diag) > diag_before + 2, what='diagnostics after the change')
    for array in rec.diag[diag_before:]:
        assert any(s.level == DiagnosticStatus.ERROR and 'imu stale' in s.message
                   for s in array.status), array
    assert all(m.data for m in got), [m.data for m in got]


def test_behind_allows_the_wall_delays_at_the_sim_clock_rate():
    """At 60x a budget 3.5 s behind its sim clock is 58 ms of wall delay: not overloaded.

    At real time the same lag is (two 1-Hz periods plus 1 s allowed), and so is
    70 s at 60x (more than the 62 s that two periods and a wall second make).
    The rate is measured over half a second or more, so a report that follows
    another at once (two outputs of one batch, the sim clock not moved) keeps it.
    ``make demo-live`` (60x) said overloaded every ~15 min with nothing late or lost.
    """
    import time
    from navprop_ros.node.health import Health
    health = Health(clock_s=100.0)

    def overloaded(lag_s, clock_s):
        conditions, _ = health.report(1.0, lag_s, clock_s)
        return any('overloaded' in text for _, text in conditions)

    assert overloaded(3.5, 100.0)  # the clock has not moved: real time assumed
    time.sleep(0.6)
    assert not overloaded(3.5, 136.0)  # 36 s of sim clock in 0.6 s: 60x
    time.sleep(0.05)
    assert not overloaded(3.5, 136.0)  # at once after it, the clock not moved
    assert overloaded(70.0, 136.0)
    time.sleep(0.6)
    assert overloaded(3.5, 136.6)  # real time again
