# navprop node parameters (ros__parameters): every parameter at its default
# (navprop_ros/core/sensors/parameters.py; the README's table). Defaults: the report's
# test values and its simplex triad (triad.matrix left out); datasheet units in
# the names; sources are 1-sigma values per sensor axis.
navprop:
  ros__parameters:
    model: full
    sources:
      misalignment_arcsec: [30.0, 30.0, 30.0]
      initial_velocity_mps: [0.0, 0.0, 0.0]
      accel_bias_ug: [50.0, 50.0, 50.0]
      accel_scale_factor_ppm: [60.0, 60.0, 60.0]
      gyro_bias_dph: [0.01, 0.01, 0.01]
      # model: full only
      gyro_scale_factor_ppm: [0.0, 0.0, 0.0]
      angle_random_walk_deg_per_sqrt_h: [0.0, 0.0, 0.0]
      velocity_random_walk_mps_per_sqrt_h: [0.0, 0.0, 0.0]
      gyro_bias_instability_dph: [0.0, 0.0, 0.0]
      gyro_bias_correlation_time_s: [3600.0, 3600.0, 3600.0]
      accel_bias_instability_ug: [0.0, 0.0, 0.0]
      accel_bias_correlation_time_s: [3600.0, 3600.0, 3600.0]
      rate_random_walk_dph_per_sqrt_h: [0.0, 0.0, 0.0]
      accel_bias_random_walk_ug_per_sqrt_h: [0.0, 0.0, 0.0]
      accel_bias_temp_coeff_ug_per_degc: [0.0, 0.0, 0.0]
      gyro_bias_temp_coeff_dph_per_degc: [0.0, 0.0, 0.0]
      # <name>_max: the upper end of an interval (the value above is its lower end);
      # 0 on every axis: a point. The budget overbounds the box (docs/physics.md).
      misalignment_arcsec_max: [0.0, 0.0, 0.0]
      initial_velocity_mps_max: [0.0, 0.0, 0.0]
      accel_bias_ug_max: [0.0, 0.0, 0.0]
      accel_scale_factor_ppm_max: [0.0, 0.0, 0.0]
      gyro_bias_dph_max: [0.0, 0.0, 0.0]
      gyro_scale_factor_ppm_max: [0.0, 0.0, 0.0]
      angle_random_walk_deg_per_sqrt_h_max: [0.0, 0.0, 0.0]
      velocity_random_walk_mps_per_sqrt_h_max: [0.0, 0.0, 0.0]
      gyro_bias_instability_dph_max: [0.0, 0.0, 0.0]
      gyro_bias_correlation_time_s_max: [0.0, 0.0, 0.0]
      accel_bias_instability_ug_max: [0.0, 0.0, 0.0]
      accel_bias_correlation_time_s_max: [0.0, 0.0, 0.0]
      rate_random_walk_dph_per_sqrt_h_max: [0.0, 0.0, 0.0]
      accel_bias_random_walk_ug_per_sqrt_h_max: [0.0, 0.0, 0.0]
      accel_bias_temp_coeff_ug_per_degc_max: [0.0, 0.0, 0.0]
      gyro_bias_temp_coeff_dph_per_degc_max: [0.0, 0.0, 0.0]
    temperature:
      calibration_c: 20.0
      plausible_c: [-100.0, 200.0]
    alignment:
      mode: optical
    vertical:
      mode: ignore
      baro_sigma_m: 3.0
    position:
      latitude_deg: 45.0
      altitude_m: 0.0
    full:
      earth_rate: true
      coriolis: true
      transport_rate: true
    imu:
      mounting_rpy_deg: [0.0, 0.0, 0.0]
      max_rate_rps: 35.0
      max_force_mps2: 2000.0
    heading:
      source: topic
    speed:
      source: topic
      max_mps: 100.0
      hold_s: 2.0
    alert:
      threshold_m: 5556.0
      probability: 0.95
      lookahead_s: 7200.0
      warn_before_s: 600.0
      quantity: bound
      hysteresis: 0.05
    integrity:
      risk: 1.0e-7         # ~/protection_level at this integrity risk; 0: off
    fix:
      default_sigma_m: 5.0
      mode: reset          # reset: the navigator overwrites its position; filter: Kalman (full only)
      min_sigma_m: 0.1
      max_age_s: 30.0      # a late fix up to this old is applied at its stamp; older: refused
    imu_timeout_s: 1.0
    heading_timeout_s: 2.0
    speed_timeout_s: 2.0
    max_dt_s: 1.0
    max_future_s: 86400.0
    publish_rate_hz: 1.0
    propagation_substeps: 10
    time_source: header
    input_qos: sensor_data
    frame_id: map
    navigator:
      type: auto           # auto: the type of the navigator topic from the ROS graph
      tolerance_s: 0.5
    consistency:
      window: 20
      inflate: false       # true: publish the budget times max(1, consistency.scale)
