# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Command-line tools: thin callers of :mod:`navprop_ros.core`."""
