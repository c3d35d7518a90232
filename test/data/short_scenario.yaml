# A 12-minute scenario for the tool tests: two legs with a turn, fixes every
# 30 s with one outage.
name: short
seed: 3
start: {lat_deg: 37.4, lon_deg: -122.0, alt_m: 300.0, time_s: 1700000000.0}
rates: {imu_hz: 10.0, heading_hz: 2.0, speed_hz: 2.0, temperature_hz: 0.2, ins_hz: 1.0}
trajectory:
  turn_rate_dps: 3.0
  legs:
    - {heading_deg: 30.0, speed_kt: 80.0, duration_s: 330.0}
    - {heading_deg: 120.0, speed_kt: 60.0, duration_s: 360.0}
realisation: per_segment
fixes: {period_s: 30.0, sigma_m: 0.5, sigma_up_m: 1.0, outages: [[200.0, 320.0]]}
