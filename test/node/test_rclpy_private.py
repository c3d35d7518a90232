# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""rclpy's private API: pinned to the rclpy it was written against, and its public fallback.

:mod:`navprop_ros.node.rclpy_private` is the only module that reaches into
rclpy. The pin below fails on another rclpy: check the private calls
against it (``Subscription.handle.take_message``, ``Node._parameter_overrides``,
the exception types of ``rclpy._rclpy_pybind11``), then move
``WRITTEN_FOR``. Until then the node runs on the public API, which the tests
below run for real beside the private one.
"""

import pytest
from builtin_interfaces.msg import Time
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu
from std_msgs.msg import Float64

from navprop_ros.core.errors import ConfigError
from navprop_ros.messages.msgconv import time_msg
from navprop_ros.node.rclpy_private import (default_access, installed_version, PRIVATE, PUBLIC,
                                            WRITTEN_FOR)

QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)


def test_written_for_the_installed_rclpy():
    """The installed rclpy (distribution ros-jazzy-rclpy) is the one the private API fits."""
    assert installed_version() == WRITTEN_FOR, (
        f'rclpy {installed_version()} installed, navprop_ros.node.rclpy_private written for '
        f'{WRITTEN_FOR}: the node runs on the public API; check the private calls, then pin')


def test_the_private_api_only_on_the_pinned_version():
    """Any other version, or none found, gives the public API."""
    assert default_access(WRITTEN_FOR) is PRIVATE
    assert default_access('7.1.7') is PUBLIC
    assert default_access('0.0.0') is PUBLIC
    assert default_access() is (PRIVATE if installed_version() == WRITTEN_FOR else PUBLIC)


_NODES = [pytest.param({'access': PRIVATE}, id='private'),
          pytest.param({'access': PUBLIC}, id='public'),
          pytest.param({'access': PRIVATE, 'imu_batches': False}, id='deserialised')]


@pytest.mark.parametrize('node_options', _NODES)
def test_overrides_judged_and_inputs_handled_in_order(make_harness, node_options):
    """Either API: overrides judged and declared as the replay judges them, every input fed.

    The integer override of a float is declared a float; a heading
    published among the IMU messages goes at its place (each one accepted);
    the IMU messages of a burst are all accepted, in one batch or one by one.
    """
    h = make_harness({'input_qos': 'reliable', 'alert.threshold_m': 3000}, **node_options)
    node = h.node
    param = node.get_parameter('alert.threshold_m')
    assert param.type_ == Parameter.Type.DOUBLE and param.value == 3000.0
    assert node.values['input_qos'] == 'reliable'
    pub_imu = h.helper.create_publisher(Imu, 'imu', QOS)
    pub_heading = h.helper.create_publisher(Float64, 'heading', QOS)
    h.wait_for(lambda: pub_imu.get_subscription_count() > 0
               and pub_heading.get_subscription_count() > 0, what='discovery')
    pub_heading.publish(Float64(data=50.0))
    h.wait_for(lambda: node.engine.counters['heading.accepted'] == 1, what='heading')
    start = node.get_clock().now().nanoseconds * 1e-9
    for k in range(60):
        msg = Imu()
        msg.header.stamp = time_msg(start + 0.01 * k, Time)
        msg.orientation.w = 1.0
        msg.linear_acceleration.z = 9.80665
        pub_imu.publish(msg)
        if k == 30:
            pub_heading.publish(Float64(data=51.0))
    h.wait_for(lambda: node.engine.counters['imu.accepted'] == 60
               and node.engine.counters['heading.accepted'] == 2, what='60 IMU, 2 headings')
    assert node.received['imu'] == 60 and node.received['heading'] == 2
    refused = {key: n for key, n in node.engine.counters.items()
               if key.startswith(('imu.', 'heading.')) and not key.endswith('.accepted')}
    assert not refused, refused


@pytest.mark.parametrize('access', [PRIVATE, PUBLIC], ids=['private', 'public'])
def test_an_unknown_override_is_refused_by_name(make_harness, access):
    """Either API sees every override, so an unknown key is refused as the replay refuses it."""
    with pytest.raises(ConfigError, match='no_such_parameter'):
        make_harness({'no_such_parameter': 1.0}, access=access)
