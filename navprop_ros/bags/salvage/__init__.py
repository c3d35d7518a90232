# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Read what a damaged bag still holds, without the index it lost.

One module per storage format, each a scanner with the same small interface
(``connections``, ``counts``, ``messages(ids)``, ``error``, ``offset``,
``ending``, ``known_type``, ``deserialize``, ``close``) that
:class:`navprop_ros.bags.bagio.Bag` falls back on:

- :mod:`.mcap`: every complete record of an MCAP file without its footer;
- :mod:`.db3`: the ``messages`` rows in the complete b-tree leaf pages of a
  rosbag2 SQLite file, up to the first missing row id;
- :mod:`.ros1`: the chunks of a ROS 1 bag in file order, the complete records
  of a cut chunk included.
"""

from navprop_ros.bags.salvage.db3 import sqlite_is_cut, Sqlite3Scan
from navprop_ros.bags.salvage.mcap import McapScan
from navprop_ros.bags.salvage.ros1 import Ros1Scan

__all__ = ['McapScan', 'Sqlite3Scan', 'Ros1Scan', 'sqlite_is_cut']
