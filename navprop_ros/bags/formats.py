# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Bag file formats: their magic numbers and the ROS 2 typestore the tools use."""

from rosbags.typesys import get_typestore, Stores

__all__ = ['TYPESTORE', 'MCAP_MAGIC', 'ROS1_MAGIC', 'SQLITE_MAGIC']

#: the ROS 2 Jazzy message definitions (serialisation and bags without definitions)
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
MCAP_MAGIC = b'\x89MCAP0\r\n'
ROS1_MAGIC = b'#ROSBAG V2.0'
SQLITE_MAGIC = b'SQLite format 3\x00'
