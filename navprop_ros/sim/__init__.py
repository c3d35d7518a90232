# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Simulated recordings: scenarios, trajectories, sensor errors, bags."""

__all__ = [
    'report_model_ins', 'scenario', 'sensor_errors', 'sim_bag', 'simulate', 'simulate_static',
    'strapdown_ins', 'trajectory',
]
