# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Errors of reading bags; each names the offending path, topic or type.

Every class derives from :class:`~navprop_ros.errors.ToolError`, whose
``exit_status`` (2) the command-line tools return after printing the message.
"""

from navprop_ros.errors import ToolError

__all__ = [
    'BagNotFoundError', 'EmptyBagError', 'BagFormatError', 'StoragePluginError',
    'RenamedBagError', 'TopicMissingError', 'NoImuError', 'NoHeadingError', 'NoBudgetError',
    'UnknownMessageTypeError', 'TopicTypeError',
]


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


class NoBudgetError(ToolError):
    """The bag's inputs gave no budget, for a known cause (an IMU without orientation)."""


class UnknownMessageTypeError(ToolError):
    """A needed topic's message type has no definition to deserialise it."""


class TopicTypeError(ToolError):
    """A role's topic carries another message type than the role expects."""
