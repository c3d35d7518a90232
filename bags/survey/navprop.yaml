# The IMU that navprop-simulate simulated (scenario 'survey', seed 7):
# every error source of the budget, zeros stated. Replay the bag with it:
#   navprop-replay BAG --params BAG/navprop.yaml
navprop:
  ros__parameters:
    sources:
      misalignment_arcsec: [30.0, 30.0, 30.0]
      initial_velocity_mps: [0.0, 0.0, 0.0]
      accel_bias_ug: [50.0, 50.0, 50.0]
      accel_scale_factor_ppm: [60.0, 60.0, 60.0]
      gyro_bias_dph: [0.01, 0.01, 0.01]
      gyro_scale_factor_ppm: [0.0, 0.0, 0.0]
      angle_random_walk_deg_per_sqrt_h: [0.0, 0.0, 0.0]
      velocity_random_walk_mps_per_sqrt_h: [0.0, 0.0, 0.0]
      gyro_bias_instability_dph: [0.0, 0.0, 0.0]
      accel_bias_instability_ug: [0.0, 0.0, 0.0]
      rate_random_walk_dph_per_sqrt_h: [0.0, 0.0, 0.0]
      accel_bias_random_walk_ug_per_sqrt_h: [0.0, 0.0, 0.0]
      accel_bias_temp_coeff_ug_per_degc: [0.0, 0.0, 0.0]
      gyro_bias_temp_coeff_dph_per_degc: [0.0, 0.0, 0.0]
    model: full
    triad:
      matrix: [0.823839498133296, -0.0008754924186279444, 0.5668224720567309, -0.40153466238234564, 0.7049139965777872, 0.5846932292529367, -0.4000729886170452, -0.709292246497702, 0.5803844526150479]
    imu:
      mounting_rpy_deg: [0.0, 0.0, 0.0]
    position:
      latitude_deg: 52.0
      altitude_m: 150.0
    propagation_substeps: 10
    fix:
      mode: reset
