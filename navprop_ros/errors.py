# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Errors of the tools; each names the offending path, topic, type or key.

Every class derives from :class:`ToolError`, whose ``exit_status`` (2) the
command-line tools return after printing the message. The errors of reading
a bag are in :mod:`navprop_ros.bags.errors`.
"""

__all__ = ['ToolError', 'RemapError', 'ParamsError', 'OutputPathError', 'ScenarioError',
           'NoReferenceError']


class ToolError(Exception):
    """A bad input to a tool: the message says what and where; exit status 2."""

    exit_status = 2


class RemapError(ToolError):
    """A ``--remap`` argument is not ``role:=topic`` for a known role."""


class ParamsError(ToolError):
    """The parameters file has an unknown or out-of-range key."""


class OutputPathError(ToolError):
    """An output path escapes the output directory or cannot be written."""


class ScenarioError(ToolError):
    """A simulation scenario file has a missing, unknown or out-of-range key."""


class NoReferenceError(ToolError):
    """The bag has no usable reference (fix and INS output) for consistency or tuning."""
