# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Pure-numpy core: the physics and the budget engine.

Nothing here imports rclpy or rosbags. Subpackages, lowest first (each imports
only those before it): ``frames`` and ``statistics``, ``sensors``, ``models``,
then ``engine`` and ``truth``.
"""

__all__ = ['errors', 'engine', 'frames', 'models', 'sensors', 'statistics', 'truth']
