# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The command-line programs: one module per program, its parser and ``main``."""

__all__ = [
    'allan', 'common', 'demo', 'live_demo', 'outages', 'replay', 'simulate', 'table', 'tune',
]
