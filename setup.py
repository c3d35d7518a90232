# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Install navprop_ros (ament_python)."""

from glob import glob

from setuptools import find_packages, setup

package_name = 'navprop_ros'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*', 'bench']),
    package_data={'navprop_ros.data': ['*.csv']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml', 'README.md']),
        ('share/' + package_name + '/config',
         glob('config/*.yaml') + glob('config/*.json') + glob('config/*.rviz')),
        ('share/' + package_name + '/config/scenarios', glob('config/scenarios/*.yaml')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools', 'numpy', 'scipy', 'PyYAML', 'matplotlib', 'rosbags', 'tqdm'],
    zip_safe=True,
    maintainer='navprop_ros developers',
    maintainer_email='navprop@example.com',
    description='Online inertial-navigation error budgeting for ROS 2',
    license='Apache-2.0',
    extras_require={'test': ['pytest', 'hypothesis', 'mpmath', 'mcap', 'mcap-ros2-support']},
    entry_points={
        'console_scripts': [
            'navprop-table = navprop_ros.cli.table:main_exit',
            'navprop-demo = navprop_ros.cli.demo:main_exit',
            'navprop-node = navprop_ros.node.main:main_exit',
            'navprop_node = navprop_ros.node.main:main_exit',
            'navprop-live-demo = navprop_ros.cli.live_demo:main_exit',
            'navprop-replay = navprop_ros.cli.replay:main_exit',
            'navprop-simulate = navprop_ros.cli.simulate:main_exit',
            'navprop-tune = navprop_ros.cli.tune:main_exit',
            'navprop-allan = navprop_ros.cli.allan:main_exit',
            'navprop-outages = navprop_ros.cli.outages:main_exit',
        ],
    },
)
