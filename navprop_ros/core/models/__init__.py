# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Error models: the report's Table 1 model and closed form, the full INS error model."""

__all__ = [
    'calibration', 'full_forecast', 'full_model', 'model', 'report_closed_form',
    'report_model', 'step_chain', 'stochastic',
]
