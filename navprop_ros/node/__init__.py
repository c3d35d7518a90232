# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The live node: a thin ROS shell around the pipeline."""

__all__ = ['descriptors', 'health', 'intake', 'main', 'navprop_node', 'rclpy_private']
