# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The budget engine: inputs, the propagation grid, forecast, bound, alert, results."""

__all__ = [
    'alert', 'batch', 'bound', 'budget', 'config', 'forecast', 'grid', 'held_motion',
    'handover', 'imu_hold', 'inputs', 'interleave', 'results',
]
