# A starting parameter file for the rover recording (test/data/rover_slice and
# ../shared/bags/rover_imu_gnss), from typical consumer-MEMS datasheet values,
# not from the recording: levelling from the accelerometers (0.1 deg) and a
# reference heading good to 0.5 deg; 2 mg accelerometer and 500 deg/h gyro
# turn-on biases; the outage's initial velocity (odom's twist, or the reference
# differenced over 1 s) good to 0.1 m/s per axis. navprop-tune --outages fits
# these to half the outages. Heading and speed come from /odom (the rover's
# reference heading and ground velocity); the IMU is on /imu/data_raw, so every
# tool takes --remap imu:=/imu/data_raw.
navprop:
  ros__parameters:
    model: full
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
      latitude_deg: 45.52
      altitude_m: 25.0
    heading:
      source: odom
    speed:
      source: odom
      max_mps: 5.0
