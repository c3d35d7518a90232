# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""A null rclpy subscriber to sensor_msgs/Imu: the baseline of the node benchmarks.

Prints ``count cpu_s`` on exit (SIGINT).
"""

import resource
import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu


def main() -> None:
    """Count Imu messages until interrupted."""
    rclpy.init()
    node = rclpy.create_node('null_subscriber')
    count = [0]

    def on_imu(msg):
        count[0] += 1

    reliability = ReliabilityPolicy.RELIABLE if 'reliable' in sys.argv else \
        ReliabilityPolicy.BEST_EFFORT
    node.create_subscription(Imu, 'imu', on_imu, QoSProfile(depth=1000, reliability=reliability))
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        usage = resource.getrusage(resource.RUSAGE_SELF)
        print(count[0], usage.ru_utime + usage.ru_stime, flush=True)
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
