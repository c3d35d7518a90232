"""Benchmark of the full model's propagation step.

Measures, in one run:

1. the per-step cost of one full-model step (0.1 s, kinematics changing
   every step, so no cache hit) with 6, 12 and 24 sources against a bare
   ``P = F P F^T + Q`` of the same size in numpy;
2. the share of one core the full model needs at 100 Hz input;
3. a 24-h budget with constant heading and speed (no IMU) by exact 600-s
   steps over the constant stretch;
4. pyins' ``run_feedforward_filter`` (``python-ins`` 1.0.1) on the same 1-h
   scenario, if pyins can be imported here or by the interpreter in
   ``$PYINS_PYTHON`` (default ``/tmp/pyins-venv/bin/python``); skipped with
   a message otherwise. pyins needs a measurement, so a dummy position fix
   one step after the end is given.
"""

import math
import os
import subprocess
import sys
import time

import numpy as np

from navprop_ros.core.calibration import simplex_triad
from navprop_ros.core.full_model import FullModel, FullModelConfig
from navprop_ros.core.model import Kinematics
from navprop_ros.core.triad import mat_lb_from_heading

#: sources switched on for N = 6, 12, 24 (random constants count per axis)
SOURCES = {
    6: dict(accel_bias_ug=50, gyro_bias_dph=0.01),
    12: dict(misalignment_arcsec=30, accel_bias_ug=50, accel_scale_factor_ppm=60,
             gyro_bias_dph=0.01),
    24: dict(misalignment_arcsec=30, accel_bias_ug=50, accel_scale_factor_ppm=60,
             gyro_bias_dph=0.01, gyro_scale_factor_ppm=50, accel_bias_temp_coeff_ug_per_degc=5,
             angle_random_walk_deg_per_sqrt_h=0.005, velocity_random_walk_mps_per_sqrt_h=0.02,
             gyro_bias_instability_dph=0.005, accel_bias_instability_ug=20),
}


def _kinematics(n):
    out = []
    for i in range(n):
        heading = 0.3 + 1e-4 * i
        mat = mat_lb_from_heading(heading)
        out.append(Kinematics(heading_rad=heading, speed_mps=40.0, mat_lb=mat,
                              omega_ib_b=np.array([0.0, 0.0, -1e-3]),
                              f_ib_b=mat.T @ np.array([0.01, 0.0, 9.81]), temperature_c=22.0))
    return out


def _time_model(cfg, n_steps=2000, dt=0.1):
    kins = _kinematics(n_steps)
    model = FullModel(cfg, simplex_triad(), kins[0])
    start = time.perf_counter()
    for kin in kins:
        model.propagate(dt, kin)
    return (time.perf_counter() - start) / n_steps, model


def _time_bare(n, n_steps=2000):
    rng = np.random.default_rng(0)
    f = np.eye(n) + 1e-3 * rng.standard_normal((n, n))
    q = 1e-6 * np.eye(n)
    p = np.eye(n)
    start = time.perf_counter()
    for _ in range(n_steps):
        p = f @ p @ f.T + q
    return (time.perf_counter() - start) / n_steps


PYINS_SCRIPT = r'''
import time, numpy as np, pandas as pd
from pyins import filters, inertial_sensor, measurements, sim
dt, total = 0.1, 3600.0
t = np.arange(0.0, total + dt / 2, dt)
lat0, speed, heading = 45.0, 40.0, 17.0
vn, ve = speed * np.cos(np.radians(heading)), speed * np.sin(np.radians(heading))
lat = lat0 + np.degrees(vn * t / 6378137.0)
lon = np.degrees(ve * t / (6378137.0 * np.cos(np.radians(lat0))))
lla = np.column_stack([lat, lon, np.zeros_like(t)])
rph = np.column_stack([np.zeros_like(t), np.zeros_like(t), np.full_like(t, heading)])
traj, imu = sim.generate_imu(t, lla, rph, sensor_type='increment')
gyro = inertial_sensor.EstimationModel(bias_sd=[0.01 / 3600 * np.pi / 180] * 3,
                                       noise=[0.005 * np.pi / 180 / 60] * 3)
accel = inertial_sensor.EstimationModel(bias_sd=[50e-6 * 9.8] * 3, noise=[0.02 / 60] * 3)
fix = traj.iloc[[-1]].copy()
fix.index = [total + 2 * dt]
dummy = measurements.Position(fix, 10.0)
start = time.perf_counter()
filters.run_feedforward_filter(traj, traj, 1.0, 0.1, 30 / 3600, 30 / 3600, gyro_model=gyro,
                               accel_model=accel, measurements=[dummy], time_step=dt)
print(time.perf_counter() - start)
'''


def _pyins_seconds():
    try:
        import pyins  # noqa: F401
        python = sys.executable
    except ImportError:
        python = os.environ.get('PYINS_PYTHON', '/tmp/pyins-venv/bin/python')
        if not os.path.exists(python):
            return None, 'pyins not importable and no $PYINS_PYTHON interpreter'
    try:
        out = subprocess.run([python, '-c', PYINS_SCRIPT], capture_output=True, text=True,
                             timeout=600, check=True)
    except (subprocess.SubprocessError, OSError) as exc:
        detail = getattr(exc, 'stderr', '') or str(exc)
        return None, f'pyins run failed: {detail.strip().splitlines()[-1:]}'
    return float(out.stdout.strip().splitlines()[-1]), python


def main():
    """Print the figures."""
    print('full-model propagation step (0.1 s, new kinematics every step)')
    print(f'{"N":>4} {"states":>7} {"full us":>9} {"bare us":>9} {"ratio":>7}')
    results = {}
    for n, params in SOURCES.items():
        cfg = FullModelConfig(**params, latitude_deg=45.0)
        t_full, model = _time_model(cfg)
        n_states = 9 + model.sens.shape[1] + 3 * len(model.active_noise)
        t_bare = _time_bare(n_states)
        results[n] = t_full
        print(f'{n:4d} {n_states:7d} {t_full * 1e6:9.1f} {t_bare * 1e6:9.1f} '
              f'{t_full / t_bare:7.1f}')
    print(f'growth 6 -> 24 sources: x{results[24] / results[6]:.2f}')
    print(f'CPU share at 100 Hz (24 sources): {results[24] * 100 * 100:.1f} % of one core')

    cfg = FullModelConfig(**SOURCES[24], latitude_deg=45.0)
    mat = mat_lb_from_heading(0.3)
    kin = Kinematics(heading_rad=0.3, speed_mps=40.0, mat_lb=mat)
    start = time.perf_counter()
    model = FullModel(cfg, simplex_triad(), kin)
    for _ in range(24 * 6):
        model.propagate(600.0, kin)
    t_24h = time.perf_counter() - start
    radius = math.sqrt(np.trace(model.position_covariance()))
    print(f'24-h budget, constant heading/speed, 600-s exact steps: {t_24h * 1e3:.1f} ms '
          f'(1-sigma radius {radius / 1852:.1f} nmi)')

    kins = _kinematics(36000)
    start = time.perf_counter()
    model = FullModel(FullModelConfig(**SOURCES[24], latitude_deg=45.0), simplex_triad(), kins[0])
    for kin in kins:
        model.propagate(0.1, kin)
    t_ours = time.perf_counter() - start
    print(f'1-h scenario at 0.1 s, full model (24 sources): {t_ours:.2f} s')
    seconds, how = _pyins_seconds()
    if seconds is None:
        print(f'pyins comparison skipped: {how}')
    else:
        print(f'1-h scenario at 0.1 s, pyins run_feedforward_filter: {seconds:.2f} s '
              f'({how}); full model is x{seconds / t_ours:.1f} faster')
    kin = Kinematics(heading_rad=0.3, speed_mps=40.0, mat_lb=mat)
    start = time.perf_counter()
    model = FullModel(FullModelConfig(**SOURCES[24], latitude_deg=45.0), simplex_triad(), kin)
    for _ in range(36000):
        model.propagate(0.1, kin)
    print(f'1-h scenario at 0.1 s, constant kinematics (cached transition): '
          f'{time.perf_counter() - start:.2f} s')


if __name__ == '__main__':
    main()
