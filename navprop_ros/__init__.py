"""navprop_ros: online inertial-navigation error budgeting for ROS 2."""

__version__ = '0.1.0'
