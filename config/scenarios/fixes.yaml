# Periodic fixes every 30 s with a 20-minute outage: the budget grows through
# the outage (update_needed is raised with a 200 m threshold in the test
# parameters) and restarts at the first fix after it.
name: fixes
seed: 11
start: {lat_deg: 45.0, lon_deg: 7.6, alt_m: 500.0, time_s: 1700200000.0}
# the IMU of the report's test values: the four random constants below and no white
# noise (the report's Table 1 has none), so the default parameters describe it
imu: {gyro_noise_rps: 0.0, accel_noise_mps2: 0.0}
rates: {imu_hz: 10.0, heading_hz: 2.0, speed_hz: 2.0, temperature_hz: 0.2, ins_hz: 1.0}
trajectory:
  turn_rate_dps: 3.0
  legs:
    - {heading_deg: 120.0, speed_kt: 80.0, duration_s: 2400.0}
    - {heading_deg: 300.0, speed_kt: 80.0, duration_s: 2400.0}
coefficients:
  misalignment_arcsec: [30.0, 30.0, 30.0]
  accel_bias_ug: [50.0, 50.0, 50.0]
  accel_scale_factor_ppm: [60.0, 60.0, 60.0]
  gyro_bias_dph: [0.01, 0.01, 0.01]
realisation: per_segment
fixes: {period_s: 30.0, sigma_m: 0.5, sigma_up_m: 1.0, outages: [[1500.0, 2700.0]]}
