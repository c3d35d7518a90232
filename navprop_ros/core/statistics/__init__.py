# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Statistics of a horizontal error: containment radii and probabilities, NEES."""

__all__ = ['consistency', 'consistency_window', 'dominance', 'probability']
