# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Launch the navprop node with its parameter file (for full ROS 2 installs).

Usage: ``ros2 launch navprop_ros navprop.launch.py [namespace:=robot1]
[params_file:=my.yaml] [use_sim_time:=true] [imu_topic:=/robot1/imu/data] ...``
(``ros2 launch navprop_ros navprop.launch.py --show-args`` lists them all).
The input topics default to relative names, so they resolve in ``namespace``:
``imu/data`` is ``/imu/data`` without a namespace and ``/robot1/imu/data`` with
``namespace:=robot1``. The node is then ``/robot1/navprop``: its parameter
file needs a ``/robot1/navprop:`` (or ``/**:``) section; the bundled
``config/navprop.yaml`` has ``navprop:``, which is ``/navprop`` only.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

#: the node's inputs (remapped from its own relative names): launch argument ``<name>_topic``,
#: default topic, and what it carries
INPUTS = (
    ('imu', 'imu/data', 'sensor_msgs/Imu input'),
    ('heading', 'heading', 'std_msgs/Float64 true heading, deg (heading.source: topic)'),
    ('speed', 'speed', 'std_msgs/Float64 speed, m/s (speed.source: topic)'),
    ('twist', 'twist', 'geometry_msgs/TwistStamped (speed.source: twist)'),
    ('odom', 'odom', 'nav_msgs/Odometry (speed.source or heading.source: odom)'),
    ('temperature', 'temperature', 'sensor_msgs/Temperature (optional)'),
    ('fix', 'fix', 'sensor_msgs/NavSatFix position updates (optional)'),
)


def generate_launch_description():
    """Return the launch description: its arguments and one navprop node."""
    default_params = os.path.join(get_package_share_directory('navprop_ros'), 'config',
                                  'navprop.yaml')
    arguments = [
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of the node (e.g. robot1: /robot1/navprop)'),
        DeclareLaunchArgument('params_file', default_value=default_params,
                              description='navprop ros__parameters YAML (its section must '
                                          'match the node: navprop, /<namespace>/navprop or /**)'),
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              description='follow /clock (bag replay, simulation)'),
    ]
    arguments += [DeclareLaunchArgument(f'{name}_topic', default_value=topic,
                                        description=f'{what}; relative names resolve in '
                                                    'the namespace')
                  for name, topic, what in INPUTS]
    node = Node(
        package='navprop_ros',
        executable='navprop_node',
        name='navprop',
        namespace=LaunchConfiguration('namespace'),
        output='screen',
        parameters=[LaunchConfiguration('params_file'),
                    {'use_sim_time': LaunchConfiguration('use_sim_time')}],
        remappings=[(name, LaunchConfiguration(f'{name}_topic')) for name, _, _ in INPUTS],
    )
    return LaunchDescription([*arguments, node])
