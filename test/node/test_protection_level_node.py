# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""~/protection_level over DDS: the 2-D Gaussian quantile of ~/covariance, as diagnosed.

A real node on a real rclpy context is fed through ``/clock`` (as the other
node tests do) and its outputs are read back over DDS. Independent truths:

- a stationary vehicle with the same 1-sigma on every axis has a circular
  horizontal covariance; there the protection level at risk ``p`` over the
  95 % radius is the Rayleigh ratio ``sqrt(ln(1/p) / ln(20))``;
- an elliptical budget (a 0.5 deg azimuth misalignment at 80 kt): the
  protection level is the quantile of the published ~/covariance's 2x2
  block, by polar quadrature and Brent's root (no part of it the package's);
- ``/diagnostics`` carries the same number (``protection_level_m``, 3
  decimals) at the tick's stamp, and ``intervals`` names the sources given as
  intervals, ``none`` for a point budget;
- ``integrity.risk: 0`` turns the topic off: no message while every other
  output gets one per tick.
"""

import math
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseWithCovarianceStamped
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64

from navprop_ros.core.sensors.units import KNOT

from feeder import Feeder, record_outputs, stamp_ns
from gaussian_truth import level_of

QOS = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
TOPICS = {'/navprop/protection_level': Float64, '/navprop/horizontal_error': Float64,
          '/navprop/covariance': PoseWithCovarianceStamped, '/diagnostics': DiagnosticArray}
#: simulated seconds per run (a tick a second): 120 ticks, a few seconds of wall time each
RUN_S = 120.0


def _fly(make_harness, params, speed_mps):
    """Run the node RUN_S s at heading 50 deg; return its outputs by topic, and the node."""
    h = make_harness({'use_sim_time': True, 'input_qos': 'reliable', 'model': 'report',
                      **params})
    got = record_outputs(h, TOPICS, QOS, h.node.pub_level, h.node.pub_radius)
    feed = Feeder(h, lambda t: (50.0, speed_mps), rate_hz=2.0)
    feed.clock(0.0)
    feed.run_until(RUN_S)
    ticks = round(RUN_S * h.node.values['publish_rate_hz'])
    h.wait_for(lambda: len(got['/navprop/covariance']) >= ticks
               and len(got['/navprop/horizontal_error']) >= ticks, what='every tick')
    return got, h


def _diagnosed(got):
    """Return {stamp ns: [values dict, ...]} of the node's budget status."""
    by_stamp = {}
    for array in got['/diagnostics']:
        for status in array.status:
            values = {kv.key: kv.value for kv in status.values}
            if 'radius_m' in values:
                by_stamp.setdefault(stamp_ns(array), []).append(values)
    return by_stamp


def _check_level_against_diagnostics(got, intervals):
    """Each tick: one level, above the radius, the diagnostics' protection_level_m."""
    levels = [m.data for m in got['/navprop/protection_level']]
    radii = [m.data for m in got['/navprop/horizontal_error']]
    covs = got['/navprop/covariance']
    assert len(levels) == len(radii) == len(covs)
    assert all(level > radius > 0.0 for level, radius in zip(levels, radii))
    diagnosed = _diagnosed(got)
    for level, cov in zip(levels, covs):
        values = diagnosed[stamp_ns(cov)]
        assert f'{level:.3f}' in [v['protection_level_m'] for v in values], stamp_ns(cov)
        assert {v['intervals'] for v in values} == {intervals}
    return levels, radii, covs


@pytest.mark.parametrize('risk', [1e-7])
def test_circular_level_is_the_rayleigh_multiple_of_the_95_percent_radius(make_harness, risk):
    """Standing still, equal sigmas: PL / R95 = sqrt(ln(1/risk) / ln 20) at every tick.

    Measured: 2.3195586857 against 2.3195586882 (within 1.2e-9 at all 120 ticks); the
    published ~/covariance's axes agree to 2.6e-15. Tolerance 1e-8.
    """
    got, _ = _fly(make_harness, {'integrity.risk': risk}, 0.0)
    levels, radii, covs = _check_level_against_diagnostics(got, 'none')
    assert len(levels) >= RUN_S
    ratio = math.sqrt(math.log(1.0 / risk) / math.log(20.0))
    for level, radius, cov in zip(levels, radii, covs):
        block = np.array(cov.pose.covariance).reshape(6, 6)[:2, :2]
        low, high = np.linalg.eigvalsh(block)
        assert low == pytest.approx(high, rel=1e-9)  # circular, as the premise says
        assert level / radius == pytest.approx(ratio, rel=1e-8)


def test_elliptical_level_is_the_quadrature_quantile_of_the_covariance(make_harness):
    """At 80 kt with a 0.5 deg azimuth misalignment and a gyro-bias interval, risk 1e-5.

    The level at 12 ticks is the quadrature quantile of ~/covariance's 2x2 block
    (axis ratio 0.013 to 0.24), to 1e-7 (measured: within 9.5e-9); the diagnostics
    name the interval. Mutant: the quantile at the default risk 1e-7 is 20.5 % larger.
    """
    params = {'integrity.risk': 1e-5, 'sources.misalignment_arcsec': [30.0, 30.0, 1800.0],
              'sources.gyro_bias_dph_max': [0.05, 0.05, 0.05]}
    got, _ = _fly(make_harness, params, 80.0 * KNOT)
    levels, _, covs = _check_level_against_diagnostics(got, 'sources.gyro_bias_dph')
    ratios = []
    for k in np.linspace(5, len(levels) - 1, 12).astype(int):
        block = np.array(covs[k].pose.covariance).reshape(6, 6)[:2, :2]
        low, high = np.linalg.eigvalsh(block)
        ratios.append(math.sqrt(low / high))
        assert levels[k] == pytest.approx(level_of(block, 1e-5), rel=1e-7), k
        assert level_of(block, 1e-7) > 1.15 * levels[k]
    assert max(ratios) < 0.5  # elliptical throughout


def test_risk_zero_publishes_no_protection_level(make_harness):
    """integrity.risk 0: ~/protection_level gets nothing; the diagnostics drop the key."""
    got, h = _fly(make_harness, {'integrity.risk': 0.0}, 80.0 * KNOT)
    assert h.node.pub_level.get_subscription_count() > 0  # a message would have arrived
    time.sleep(0.5)  # the last tick's outputs in flight
    assert len(got['/navprop/horizontal_error']) >= RUN_S
    assert got['/navprop/protection_level'] == []
    diagnosed = _diagnosed(got)
    assert diagnosed
    assert all('protection_level_m' not in v for values in diagnosed.values() for v in values)


def test_a_new_risk_keeps_the_budget_and_moves_the_level(make_harness):
    """set_parameters integrity.risk 1e-7 -> 1e-5 at run time: accepted, the budget kept.

    The same engine runs on (a model change would restart or re-propagate it, and is
    refused once the history no longer reaches the alignment); the next ticks' level
    is the Rayleigh multiple at 1e-5 of the same radius.
    """
    from rclpy.parameter import Parameter
    h = make_harness({'use_sim_time': True, 'input_qos': 'reliable', 'model': 'report'})
    got = record_outputs(h, TOPICS, QOS, h.node.pub_level)
    feed = Feeder(h, lambda t: (50.0, 0.0), rate_hz=2.0)
    feed.clock(0.0)
    feed.run_until(30.0)
    h.wait_for(lambda: len(got['/navprop/protection_level']) >= 30, what='30 ticks')
    engine = h.node.engine
    (result,) = h.node.set_parameters([Parameter('integrity.risk', value=1e-5)])
    assert result.successful, result.reason
    assert h.node.engine is engine
    before = len(got['/navprop/protection_level'])
    feed.run_until(60.0)
    h.wait_for(lambda: len(got['/navprop/protection_level']) >= 60, what='60 ticks')
    levels = [m.data for m in got['/navprop/protection_level']]
    radii = [m.data for m in got['/navprop/horizontal_error']]
    old, new = (math.sqrt(math.log(1.0 / risk) / math.log(20.0)) for risk in (1e-7, 1e-5))
    assert levels[before - 1] / radii[before - 1] == pytest.approx(old, rel=1e-8)
    assert levels[-1] / radii[-1] == pytest.approx(new, rel=1e-8)
