# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Errors of the bag tools; each names the offending path, topic, type or key.

Every class derives from :class:`ToolError`, whose ``exit_status`` (2) the
command-line tools return after printing the message.
"""

__all__ = [
    'ToolError', 'BagNotFoundError', 'EmptyBagError', 'BagFormatError', 'StoragePluginError',
    'RenamedBagError', 'TopicMissingError', 'NoImuError', 'NoHeadingError',
    'UnknownMessageTypeError', 'TopicTypeError', 'RemapError', 'ParamsError',
    'OutputPathError', 'ScenarioError', 'NoReferenceError',
]


class ToolError(Exception):
    """A bad input to a tool: the message says what and where; exit status 2."""

    exit_status = 2


class BagNotFoundError(ToolError):
    """The bag path does not exist."""


class EmptyBagError(ToolError):
    """The bag file has zero length."""


class BagFormatError(ToolError):
    """The file is not a readable bag (corrupt, truncated header, unknown format)."""


class StoragePluginError(BagFormatError):
    """The storage plugin the bag claims does not match its content."""


class RenamedBagError(BagFormatError):
    """The file's content is another bag format than its name says (e.g. ROS 1 as .mcap)."""


class TopicMissingError(ToolError):
    """A topic asked for (by a remap or a reference option) is not in the bag."""


class NoImuError(TopicMissingError):
    """The bag has no IMU messages on the IMU role's topic."""


class NoHeadingError(TopicMissingError):
    """The parameters take heading from a topic the bag does not have."""


class UnknownMessageTypeError(ToolError):
    """A needed topic's message type has no definition to deserialise it."""


class TopicTypeError(ToolError):
    """A role's topic carries another message type than the role expects."""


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
