# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The node's parameters on real rclpy: descriptors from the declarations, runtime changes."""

from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import DescribeParameters, SetParameters
from rclpy.parameter import Parameter

from navprop_ros.core.sensors.parameters import DECLARATIONS


def _call(h, srv, name, request):
    client = h.helper.create_client(srv, f'/navprop/{name}')
    assert client.wait_for_service(timeout_sec=5.0)
    return client.call(request, timeout_sec=5.0)


def test_descriptors_carry_the_declared_description_unit_and_range(make_harness):
    """describe_parameters returns each declaration's description, unit and range."""
    h = make_harness()
    names = [d.name for d in DECLARATIONS]
    result = _call(h, DescribeParameters, 'describe_parameters',
                   DescribeParameters.Request(names=names))
    got = {d.name: d for d in result.descriptors}
    assert set(got) == set(names)
    for decl in DECLARATIONS:
        desc = got[decl.name]
        assert desc.description.startswith(decl.description), decl.name
        if decl.unit:
            assert desc.description.endswith(f'[{decl.unit}]'), decl.name
    threshold = got['alert.threshold_m']
    assert threshold.type == ParameterType.PARAMETER_DOUBLE
    assert (threshold.floating_point_range[0].from_value,
            threshold.floating_point_range[0].to_value) == (1e-3, 1e8)
    assert got['publish_rate_hz'].floating_point_range[0].to_value == 100.0
    assert got['propagation_substeps'].integer_range[0].to_value == 1000
    assert '3 numbers, each in [0, 3600] (a 1-sigma)' in \
        got['sources.gyro_bias_dph'].additional_constraints


def _set(h, name, value):
    msg = Parameter(name, value=value).to_parameter_msg()
    return _call(h, SetParameters, 'set_parameters',
                 SetParameters.Request(parameters=[msg])).results[0]


def test_runtime_integers_negative_sigmas_and_which_changes_restart(make_harness):
    """An integer sets a float; a negative sigma is refused; only model settings restart."""
    h = make_harness({'alert.threshold_m': 3000})  # an integer override, as with -p
    assert h.node.get_parameter('alert.threshold_m').value == 3000.0
    engine = h.node.engine
    result = _set(h, 'imu_timeout_s', 3)
    assert result.successful, result.reason
    assert h.node.values['imu_timeout_s'] == 3.0
    assert h.node.engine is engine  # a health-check setting keeps the budget
    result = _set(h, 'sources.gyro_bias_dph', [-0.01, 0.01, 0.01])
    assert not result.successful
    assert result.reason == 'sources.gyro_bias_dph[0]: -0.01 is negative; a 1-sigma must be >= 0'
    assert h.node.engine is engine
    result = _set(h, 'alert.threshold_m', 1000)
    assert result.successful, result.reason
    param = h.node.get_parameter('alert.threshold_m')
    assert param.type_ == Parameter.Type.DOUBLE and param.value == 1000.0
    assert h.node.engine is engine  # an alert setting keeps the budget, judged anew
    assert h.node.engine.config.alert.threshold_m == 1000.0
    result = _set(h, 'sources.accel_bias_ug', [10, 20, 30])
    assert result.successful, result.reason
    assert h.node.values['sources.accel_bias_ug'] == [10.0, 20.0, 30.0]
    assert h.node.engine is not engine  # the error model's settings restart it
    assert h.node.engine.config.alert.threshold_m == 1000.0
