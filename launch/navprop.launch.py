# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Launch the navprop node with its parameter file (for full ROS 2 installs).

Usage: ``ros2 launch navprop_ros navprop.launch.py [params_file:=...] [use_sim_time:=true]``
with remappings such as ``imu:=/imu/data`` added below for your robot.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    """Return the launch description: one navprop node."""
    default_params = os.path.join(get_package_share_directory('navprop_ros'), 'config',
                                  'navprop.yaml')
    return LaunchDescription([
        DeclareLaunchArgument('params_file', default_value=default_params,
                              description='navprop ros__parameters YAML'),
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              description='follow /clock (bag replay, simulation)'),
        Node(
            package='navprop_ros',
            executable='navprop_node',
            name='navprop',
            output='screen',
            parameters=[LaunchConfiguration('params_file'),
                        {'use_sim_time': LaunchConfiguration('use_sim_time')}],
            remappings=[
                ('imu', '/imu/data'),
                ('heading', '/heading'),
                ('speed', '/speed'),
                ('odom', '/odom'),
                ('fix', '/fix'),
            ],
        ),
    ])
