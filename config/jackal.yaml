# navprop on a Clearpath Jackal (bags/jackal_imu_odom.bag): the heading comes
# from the IMU orientation and the speed from the wheel odometry. Every other
# parameter keeps its default (config/navprop.yaml, the README's table): put
# your IMU's datasheet 1-sigma values under sources.
#
#   navprop-replay bags/jackal_imu_odom.bag --params config/jackal.yaml \
#       --remap imu:=/imu/data --remap odom:=/jackal_velocity_controller/odom
#   navprop-node --ros-args --params-file config/jackal.yaml \
#       -r imu:=/imu/data -r odom:=/jackal_velocity_controller/odom
navprop:
  ros__parameters:
    heading:
      source: imu
    speed:
      source: odom
      max_mps: 2.0
