# navprop on a Clearpath Husky (bags/husky_test1.bag, robot_localization's
# test/test1.bag: 395 s driving at about 1 m/s, /imu/data at 30 Hz with
# orientation, wheel odometry at 10 Hz, SBAS GPS /fix at 2.5 Hz), for the
# GNSS-outage study of issue 25:
#
#   navprop-outages bags/husky_test1.bag --params config/husky.yaml \
#       --remap imu:=/imu/data --remap odom:=/husky_velocity_controller/odom \
#       --outage 10 30 60 [--start reference]
#
# Where each number comes from (none from the outage errors):
# - imu.mounting_rpy_deg [90, 0, -90]: the IMU's +y is up (mean specific force
#   at rest, 237.5-244 s: [-0.32, 9.79, 0.22] m/s^2 in the IMU frame), its -z
#   forward (its z force correlates -0.39 with the odometry's dv/dt) and its
#   -x left (the body lateral force follows v * yaw rate with slope 0.90); the
#   body z gyro (the IMU's y) follows the odometry's yaw rate with gain 0.99
#   (correlation 0.86). The 1-2 deg residual tilt at rest is left to the
#   filter (terrain or mounting; the recording cannot tell them apart).
# - sources.*: the static stretch of the recording (236.6-246.2 s, 9.6 s, and
#   0.4 s at the end) is too short for an Allan fit and lies inside judged
#   outages, so these are the project's consumer-MEMS datasheet values
#   (config/rover_datasheet.yaml: 2 mg and 500 deg/h turn-on biases, 0.3
#   deg/sqrt(h) ARW, 0.05 m/s/sqrt(h) VRW, 1000 ppm scale factors, levelling
#   to 0.1 deg and heading to 0.5 deg); the IMU's part is not in the bag.
# - fix: the reference and the filter take each NavSatFix's own covariance
#   (0.8 m 1-sigma per horizontal axis in the median, 0.8-1.7 m; SBAS status
#   1); fix.default_sigma_m applies only to a fix without one.
# - position: the first fix (42.3758 N, 7.3 m).
# - heading.source: imu (the orientation the IMU fills, as config/jackal.yaml;
#   its yaw is about 114 deg off the GPS course, same sense, so it is a
#   relative heading: the node's budget only uses its changes and tilt, and
#   navprop-outages takes the heading from odom turned onto the fixes);
#   speed.source: odom (the wheel odometry's twist), max 2 m/s (a Husky
#   tops out near 1 m/s).
navprop:
  ros__parameters:
    model: full
    imu:
      mounting_rpy_deg: [90.0, 0.0, -90.0]
    sources:
      misalignment_arcsec: [360.0, 360.0, 1800.0]
      initial_velocity_mps: [0.1, 0.1, 0.1]
      accel_bias_ug: [2000.0, 2000.0, 2000.0]
      accel_scale_factor_ppm: [1000.0, 1000.0, 1000.0]
      gyro_bias_dph: [500.0, 500.0, 500.0]
      angle_random_walk_deg_per_sqrt_h: [0.3, 0.3, 0.3]
      velocity_random_walk_mps_per_sqrt_h: [0.05, 0.05, 0.05]
    triad:
      matrix: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    position:
      latitude_deg: 42.3758
      altitude_m: 7.3
    fix:
      default_sigma_m: 1.0
    heading:
      source: imu
    speed:
      source: odom
      max_mps: 2.0
