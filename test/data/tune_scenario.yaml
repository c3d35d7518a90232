# Known coefficients (realisation: nominal) for navprop-tune: 9 hours of
# survey lines in 16 directions; fixes at irregular intervals (15 to 45 min,
# so that the t, t^2 and t^3 drift shapes of the sources separate) with 0.2 m
# noise. Low message rates keep the bag small and the test fast.
name: tune
seed: 5
start: {lat_deg: 37.4, lon_deg: -122.0, alt_m: 300.0, time_s: 1700000000.0}
rates: {imu_hz: 0.5, heading_hz: 0.5, speed_hz: 0.5, temperature_hz: 0.01, ins_hz: 0.1}
trajectory:
  turn_rate_dps: 3.0
  legs:
    - {heading_deg: 0.0, speed_kt: 80.0, duration_s: 2000.0}
    - {heading_deg: 90.0, speed_kt: 80.0, duration_s: 2000.0}
    - {heading_deg: 180.0, speed_kt: 80.0, duration_s: 2000.0}
    - {heading_deg: 270.0, speed_kt: 80.0, duration_s: 2000.0}
    - {heading_deg: 45.0, speed_kt: 80.0, duration_s: 2000.0}
    - {heading_deg: 135.0, speed_kt: 80.0, duration_s: 2000.0}
    - {heading_deg: 225.0, speed_kt: 80.0, duration_s: 2000.0}
    - {heading_deg: 315.0, speed_kt: 80.0, duration_s: 2000.0}
    - {heading_deg: 20.0, speed_kt: 80.0, duration_s: 2000.0}
    - {heading_deg: 110.0, speed_kt: 80.0, duration_s: 2000.0}
    - {heading_deg: 200.0, speed_kt: 80.0, duration_s: 2000.0}
    - {heading_deg: 290.0, speed_kt: 80.0, duration_s: 2000.0}
    - {heading_deg: 65.0, speed_kt: 80.0, duration_s: 2000.0}
    - {heading_deg: 155.0, speed_kt: 80.0, duration_s: 2000.0}
    - {heading_deg: 245.0, speed_kt: 80.0, duration_s: 2000.0}
    - {heading_deg: 335.0, speed_kt: 80.0, duration_s: 2000.0}
coefficients:
  misalignment_arcsec: [40.0, -25.0, 35.0]
  accel_bias_ug: [60.0, -45.0, 30.0]
  accel_scale_factor_ppm: [60.0, 60.0, 60.0]
  gyro_bias_dph: [0.05, -0.03, 0.04]
realisation: nominal
model_step_s: 1.0  # the test's parameters give the engine a 1-s step too
fixes:
  sigma_m: 0.2
  sigma_up_m: 0.5
  times_s: [900, 3000, 4500, 7200, 8400, 10800, 12600, 13600, 16200, 17600, 19800, 21500, 24000, 25100, 27000, 29300]
ins_truth: report_model  # the tuner fits the report model: its INS is the report model's (circular)
