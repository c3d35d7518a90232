# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Pure-numpy core: earth, units, triad geometry, sources and propagators.

Nothing here imports rclpy or rosbags; the node and the tools call into it.
"""

from navprop_ros.core.calibration import derive_triad, parse_run, simplex_triad
from navprop_ros.core.earth import G0, R0, SCHULER_FREQUENCY, SCHULER_PERIOD
from navprop_ros.core.errors import ConfigError, NavpropError
from navprop_ros.core.report_closed_form import report_position_error, report_sensitivity
from navprop_ros.core.sources import REPORT_TEST_VALUES, SourceCoefficients, TERM_NAMES

__all__ = [
    'ConfigError', 'G0', 'NavpropError', 'R0', 'REPORT_TEST_VALUES',
    'SCHULER_FREQUENCY', 'SCHULER_PERIOD', 'SourceCoefficients', 'TERM_NAMES',
    'derive_triad', 'parse_run', 'report_position_error', 'report_sensitivity',
    'simplex_triad',
]
