# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Checks of the budget against real drift and fits of its coefficients."""

__all__ = ['outage_fit']
