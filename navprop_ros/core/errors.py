# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Errors raised by the pure-numpy core."""

__all__ = ['NavpropError', 'ConfigError']


class NavpropError(Exception):
    """Base class of every error the core raises."""


class ConfigError(NavpropError, ValueError):
    """A coefficient, matrix or option is out of range or inconsistent."""
