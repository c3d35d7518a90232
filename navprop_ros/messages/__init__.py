# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""ROS messages as plain values: CDR encoding and decoding, conversion, diagnostics."""

__all__ = ['cdr', 'diagnostics', 'msgconv', 'roles']
