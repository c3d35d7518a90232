# A lawn-mower survey at 60 kt: 10-minute north and south lines joined by
# 1-minute east legs, turns at 3 deg/s, fixes every 40 s, independent error
# realisations per segment.
name: survey
seed: 7
start: {lat_deg: 52.0, lon_deg: 4.4, alt_m: 150.0, time_s: 1700100000.0}
# the IMU of the report's test values: the four random constants below and no white
# noise (the report's Table 1 has none), so the default parameters describe it
imu: {gyro_noise_rps: 0.0, accel_noise_mps2: 0.0}
rates: {imu_hz: 10.0, heading_hz: 2.0, speed_hz: 2.0, temperature_hz: 0.2, ins_hz: 1.0}
trajectory:
  turn_rate_dps: 3.0
  legs:
    - {heading_deg: 0.0, speed_kt: 60.0, duration_s: 600.0}
    - {heading_deg: 90.0, speed_kt: 60.0, duration_s: 60.0}
    - {heading_deg: 180.0, speed_kt: 60.0, duration_s: 600.0}
    - {heading_deg: 90.0, speed_kt: 60.0, duration_s: 60.0}
    - {heading_deg: 0.0, speed_kt: 60.0, duration_s: 600.0}
    - {heading_deg: 90.0, speed_kt: 60.0, duration_s: 60.0}
    - {heading_deg: 180.0, speed_kt: 60.0, duration_s: 600.0}
    - {heading_deg: 90.0, speed_kt: 60.0, duration_s: 60.0}
    - {heading_deg: 0.0, speed_kt: 60.0, duration_s: 600.0}
    - {heading_deg: 90.0, speed_kt: 60.0, duration_s: 60.0}
    - {heading_deg: 180.0, speed_kt: 60.0, duration_s: 600.0}
coefficients:
  misalignment_arcsec: [30.0, 30.0, 30.0]
  accel_bias_ug: [50.0, 50.0, 50.0]
  accel_scale_factor_ppm: [60.0, 60.0, 60.0]
  gyro_bias_dph: [0.01, 0.01, 0.01]
realisation: per_segment
fixes: {period_s: 40.0, sigma_m: 0.5, sigma_up_m: 1.0, outages: []}
