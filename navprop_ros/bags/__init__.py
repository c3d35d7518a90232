# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Reading bags: formats, indexed and damaged files, IMU series."""

__all__ = ['bagio', 'formats', 'imu_read', 'mcap_chunks', 'salvage']
