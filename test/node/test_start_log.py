# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The node says at start which error sources are not in its budget (issue 24.13)."""

from rcl_interfaces.msg import Log
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

#: rcl's /rosout QoS keeps the start-up lines for a late subscriber
ROSOUT = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.TRANSIENT_LOCAL)


def test_start_log_names_the_zero_error_sources(make_harness):
    """The defaults but a random walk given: every other full-model source is named as zero."""
    h = make_harness({'sources.angle_random_walk_deg_per_sqrt_h': [0.02, 0.02, 0.02],
                      'sources.gyro_bias_dph': [0.0, 0.0, 0.0]})
    logs = []
    h.helper.create_subscription(Log, '/rosout', logs.append, ROSOUT)
    h.wait_for(lambda: any('not in the budget' in m.msg for m in logs), what='the start log')
    line = next(m for m in logs if 'not in the budget' in m.msg)
    assert line.level == Log.INFO and line.name == 'navprop'
    zero = line.msg.removeprefix('not in the budget: ').removesuffix(' (zero)').split(', ')
    assert zero == ['sources.initial_velocity_mps', 'sources.gyro_bias_dph',
                    'sources.gyro_scale_factor_ppm', 'sources.velocity_random_walk_mps_per_sqrt_h',
                    'sources.gyro_bias_instability_dph', 'sources.accel_bias_instability_ug',
                    'sources.rate_random_walk_dph_per_sqrt_h',
                    'sources.accel_bias_random_walk_ug_per_sqrt_h',
                    'sources.accel_bias_temp_coeff_ug_per_degc',
                    'sources.gyro_bias_temp_coeff_dph_per_degc']
