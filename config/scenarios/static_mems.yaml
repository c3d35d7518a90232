# A MEMS IMU at rest for two hours at 100 Hz, level, heading 30 deg, with
# every stochastic error per axis (IMU axes, FLU): white noise (angle and
# velocity random walk), flicker noise (bias instability, IEEE Std 952 B) and
# a random walk of the bias (rate random walk and its accelerometer twin),
# plus constant turn-on biases. navprop-allan recovers these values
# (test/cli/test_allan.py).
name: static_mems
seed: 952
start: {lat_deg: 45.5, lon_deg: -73.6, alt_m: 50.0, time_s: 1700300000.0}
static:
  duration_s: 7200.0
  imu_hz: 100.0
  heading_deg: 30.0
  gyro:
    bias_dph: [20.0, -15.0, 10.0]
    angle_random_walk_deg_per_sqrt_h: [0.10, 0.12, 0.15]
    bias_instability_dph: [3.0, 4.0, 5.0]
    rate_random_walk_dph_per_sqrt_h: [50.0, 55.0, 60.0]
  accel:
    bias_ug: [300.0, -200.0, 150.0]
    velocity_random_walk_mps_per_sqrt_h: [0.024, 0.029, 0.035]
    bias_instability_ug: [20.0, 27.0, 33.0]
    bias_random_walk_ug_per_sqrt_h: [330.0, 370.0, 400.0]
