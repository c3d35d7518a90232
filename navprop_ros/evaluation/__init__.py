# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The budget against real drift, fits of its coefficients, Allan noise terms, Table 2."""

__all__ = ['allan', 'outage_fit', 'outages', 'report_table', 'tune']
