# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Parameters to engine and input routing: the one builder every entry point uses."""

__all__ = ['build', 'params', 'position', 'reference', 'routing']
