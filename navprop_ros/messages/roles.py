# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The input roles and the ROS message type each one takes.

One table for the router (:mod:`navprop_ros.pipeline.routing`, which
converts these messages) and the bag readers (:mod:`navprop_ros.bags.bagio`,
which check a bag's topics against it); neither imports the other.
"""

__all__ = ['ROLES', 'NAVIGATOR_TYPES']

#: input roles and their ROS message types
ROLES = {
    'imu': 'sensor_msgs/msg/Imu',
    'heading': 'std_msgs/msg/Float64',
    'speed': 'std_msgs/msg/Float64',
    'twist': 'geometry_msgs/msg/TwistStamped',
    'odom': 'nav_msgs/msg/Odometry',
    'temperature': 'sensor_msgs/msg/Temperature',
    'fix': 'sensor_msgs/msg/NavSatFix',
}

#: the navigator role (the navigation stack's own position, for the consistency monitor):
#: ``navigator.type`` to the ROS message type it takes (``auto``: whichever the topic has)
NAVIGATOR_TYPES = {
    'navsatfix': 'sensor_msgs/msg/NavSatFix',
    'odometry': 'nav_msgs/msg/Odometry',
    'pose': 'geometry_msgs/msg/PoseWithCovarianceStamped',
}
