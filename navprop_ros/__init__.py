# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""navprop_ros: online inertial-navigation error budgeting for ROS 2."""

__version__ = '0.1.0'
