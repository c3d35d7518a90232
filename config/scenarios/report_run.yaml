# The report's run: aligned at rest on a true heading of 50 deg, accelerating
# along track at 0.5 m/s^2 to 80 kt (82 s), then 80 kt to 95 minutes from
# alignment, free-inertial, with the report's test values as 1-sigma
# coefficients (one realisation). A single reference fix at the end gives the
# final error; the survey and fixes bags carry the periodic fixes for the
# consistency statistics.
name: report_run
seed: 50
start: {lat_deg: 37.4, lon_deg: -122.0, alt_m: 300.0, time_s: 1700000000.0}
# the IMU of the report's test values: the four random constants below and no white
# noise (the report's Table 1 has none), so the default parameters describe it
imu: {gyro_noise_rps: 0.0, accel_noise_mps2: 0.0}
rates: {imu_hz: 10.0, heading_hz: 2.0, speed_hz: 2.0, temperature_hz: 0.2, ins_hz: 1.0}
trajectory:
  turn_rate_dps: 3.0
  accel_mps2: 0.5
  legs:
    - {heading_deg: 50.0, speed_kt: 0.0, duration_s: 10.0}
    - {heading_deg: 50.0, speed_kt: 80.0, duration_s: 5607.7}
coefficients:
  misalignment_arcsec: [30.0, 30.0, 30.0]
  accel_bias_ug: [50.0, 50.0, 50.0]
  accel_scale_factor_ppm: [60.0, 60.0, 60.0]
  gyro_bias_dph: [0.01, 0.01, 0.01]
realisation: constant
fixes: {times_s: [5640.0], sigma_m: 0.5, sigma_up_m: 1.0, outages: []}
