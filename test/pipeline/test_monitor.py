# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The consistency monitor: navigator positions at a fix's stamp, innovations, inflation."""

import math

import numpy as np
import pytest
from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import NavSatFix

from navprop_ros.core.engine.config import AlertConfig
from navprop_ros.core.engine.results import Snapshot
from navprop_ros.core.frames.earth import radii_of_curvature
from navprop_ros.core.statistics.probability import protection_level
from navprop_ros.pipeline.monitor import (ConsistencyMonitor, HISTORY_S, inflated,
                                          inflated_alert)
from navprop_ros.pipeline.params import validate

LAT, LON = 45.0, 7.0
T0 = 1_700_000_000.0


def _stamp(msg, t):
    sec = int(t)
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, int(round((t - sec) * 1e9))


def _north_east_deg(north_m: float, east_m: float) -> tuple[float, float]:
    """Return the point ``north_m``, ``east_m`` from (LAT, LON), by the radii of curvature."""
    r_n, r_e = radii_of_curvature(math.radians(LAT))
    return (LAT + math.degrees(north_m / r_n),
            LON + math.degrees(east_m / (r_e * math.cos(math.radians(LAT)))))


def navsatfix(t, north_m=0.0, east_m=0.0, sigma=0.5):
    """Return a NavSatFix at ``t`` ``north_m``, ``east_m`` from (LAT, LON) with a covariance."""
    msg = NavSatFix()
    _stamp(msg, t)
    msg.status.status = msg.status.STATUS_FIX
    msg.latitude, msg.longitude = _north_east_deg(north_m, east_m)
    msg.position_covariance = [sigma ** 2, 0.0, 0.0, 0.0, sigma ** 2, 0.0, 0.0, 0.0, 1.0]
    msg.position_covariance_type = NavSatFix.COVARIANCE_TYPE_DIAGONAL_KNOWN
    return msg


def _monitor(kind='navsatfix', **values):
    params = validate({'consistency.window': 3, **values})
    return ConsistencyMonitor(params, kind, keep_all=True)


def _prior(t, var=4.0):
    return (t, np.diag([var, var, 1.0]))


def test_position_interpolated_between_the_messages_around_the_fix():
    """The fix between two navigator messages: the innovation is the linear interpolation."""
    monitor = _monitor()
    monitor.take_navigator(navsatfix(T0 + 10.0, north_m=3.0, east_m=0.0), 0.0)
    monitor.take_fix(navsatfix(T0 + 10.25), 0.0, _prior(T0 + 10.25))
    assert monitor.counts['consistency.accepted'] == 0  # waits for the message after it
    done = monitor.take_navigator(navsatfix(T0 + 10.5, north_m=5.0, east_m=-2.0), 0.0)
    assert done == 1
    (innovation,) = monitor.all_innovations
    assert innovation.error_en == pytest.approx([-1.0, 4.0], abs=2e-4)  # half-way
    assert innovation.cov_budget == pytest.approx(4.0 * np.eye(2))
    assert innovation.cov_fix == pytest.approx(0.25 * np.eye(2))
    assert innovation.nees == pytest.approx(17.0 / 4.25, rel=1e-3)
    assert innovation.stamp_s == T0 + 10.25


def test_a_message_at_the_stamp_is_taken_alone_and_the_history_serves_late_fixes():
    """An exact stamp needs no message after it; a fix handled later finds its messages."""
    monitor = _monitor()
    for k in range(30):
        monitor.take_navigator(navsatfix(T0 + k, north_m=float(k)), 0.0)
    assert monitor.take_fix(navsatfix(T0 + 12.0), 0.0, _prior(T0 + 12.0)) == 1
    assert monitor.all_innovations[-1].error_en == pytest.approx([0.0, 12.0], abs=1e-4)
    assert monitor.take_fix(navsatfix(T0 + 29.0, north_m=1.0), 0.0, _prior(T0 + 29.0)) == 1
    assert monitor.all_innovations[-1].error_en == pytest.approx([0.0, 28.0], abs=1e-4)


def test_a_fix_without_a_navigator_close_enough_is_refused_and_counted():
    """Messages 2 s apart with a 0.5-s tolerance: the fix between them is not compared."""
    monitor = _monitor(**{'navigator.tolerance_s': 0.5})
    monitor.take_navigator(navsatfix(T0), 0.0)
    monitor.take_fix(navsatfix(T0 + 1.0), 0.0, _prior(T0 + 1.0))
    monitor.take_navigator(navsatfix(T0 + 2.0), 0.0)
    assert monitor.counts['consistency.no_navigator'] == 1
    assert monitor.counts['consistency.accepted'] == 0
    # a fix long before anything the track holds
    monitor.take_fix(navsatfix(T0 - 100.0), 0.0, _prior(T0 - 100.0))
    assert monitor.counts['consistency.no_navigator'] == 2
    # a fix before alignment has no prior: counted, not compared
    monitor.take_fix(navsatfix(T0 + 2.0), 0.0, None)
    assert monitor.counts['consistency.no_budget'] == 1
    # a navigator message without a fix is counted, not kept
    bad = navsatfix(T0 + 3.0)
    bad.latitude = math.nan
    monitor.take_navigator(bad, 0.0)
    assert monitor.counts['navigator.bad_position'] == 1 and len(monitor.track) == 2


@pytest.mark.parametrize('kind', ['odometry', 'pose'])
def test_local_navigator_is_east_north_of_the_first_fix(kind):
    """Odometry and pose: x east, y north of the first accepted fix (the covariance pose's)."""
    monitor = _monitor(kind)
    monitor.take_fix(navsatfix(T0), 0.0, _prior(T0))
    msg = Odometry() if kind == 'odometry' else PoseWithCovarianceStamped()
    _stamp(msg, T0 + 30.0)
    msg.pose.pose.position.x, msg.pose.pose.position.y = 105.0, -47.0
    monitor.take_fix(navsatfix(T0 + 30.0, north_m=-50.0, east_m=100.0), 0.0, _prior(T0 + 30.0))
    assert monitor.take_navigator(msg, 0.0) == 1
    assert monitor.all_innovations[-1].error_en == pytest.approx([5.0, 3.0], abs=1e-3)
    assert monitor.counts['consistency.no_navigator'] == 1  # the first fix had no navigator


def test_without_a_navigator_the_monitor_is_off():
    """No navigator type: nothing compared, verdict unknown, navigator.type off."""
    monitor = _monitor(None)
    assert monitor.take_fix(navsatfix(T0), 0.0, _prior(T0)) == 0
    values = dict(monitor.values())
    assert values['navigator.type'] == 'off' and values['consistency.verdict'] == 'unknown'
    assert monitor.conditions() == [] and monitor.inflation() == 1.0


def test_verdict_conditions_and_inflation():
    """Four times the predicted errors: optimistic WARN, then ERROR; inflate by the scale."""
    monitor = _monitor(**{'consistency.inflate': True})
    assert monitor.inflation() == 1.0
    for k in range(6):
        t = T0 + 30.0 * k
        monitor.take_navigator(navsatfix(t, north_m=4.0 * math.sqrt(2.0 * 4.25)), 0.0)
        monitor.take_fix(navsatfix(t), 0.0, _prior(t))
        if k == 2:
            (level, text), = monitor.conditions()
            assert level == 1 and text.startswith('budget optimistic: the errors are')
    (level, text), = monitor.conditions()
    assert level == 2 and 'two windows running' in text and 'inflated' in text
    verdict = monitor.verdict()
    # |d|^2 = 16 * 2 * 4.25 = 136 in each axis' variance units: 136 / (4 s^2 + 0.25) = 2
    assert verdict.scale == pytest.approx(math.sqrt((68.0 - 0.25) / 4.0), rel=1e-5)
    assert monitor.inflation() == verdict.scale
    assert monitor.verdicts == {'unknown': 2, 'optimistic': 4}


def test_track_history_is_bounded_and_survives_a_clock_going_back():
    """Old messages are dropped; a clock that went back starts the track again."""
    monitor = _monitor()
    for k in range(0, 2000, 2):
        monitor.take_navigator(navsatfix(T0 + k), 0.0)
    assert len(monitor.track) <= HISTORY_S / 2 + 70
    monitor.take_navigator(navsatfix(T0 - 5000.0), 0.0)
    assert len(monitor.track) == 1


def _snapshot() -> Snapshot:
    return Snapshot(stamp_s=1.0, elapsed_s=1.0, cov_pos=np.diag([4.0, 9.0, 1.0]),
                    cov_att=np.eye(3), radius_m=10.0, bound_m=12.0, time_to_update_s=50.0,
                    update_needed=False, terms={'a': 1.0, 'b': 2.0}, heading_rad=0.0,
                    speed_mps=0.0,
                    protection_level_m=protection_level(np.diag([4.0, 9.0, 1.0]), 1e-7))


def test_inflated_is_never_smaller():
    """Factor 2: radius, bound and terms x2, covariance x4; a factor below 1 changes nothing."""
    snap = _snapshot()
    big = inflated(snap, 2.0)
    assert (big.radius_m, big.bound_m) == (20.0, 24.0)
    assert big.cov_pos == pytest.approx(4.0 * snap.cov_pos)
    assert big.terms == {'a': 2.0, 'b': 4.0} and big.cov_att is snap.cov_att
    # the level stays the radius at 1 - 1e-7 of the published (inflated) covariance
    assert big.protection_level_m == pytest.approx(protection_level(big.cov_pos, 1e-7),
                                                   rel=1e-12)
    assert inflated(snap, 0.5) is snap
    alert = AlertConfig(threshold_m=100.0)
    assert inflated_alert(alert, 4.0).threshold_m == 25.0
    assert inflated_alert(alert, 0.5) is alert
