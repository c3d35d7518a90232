# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Benchmark of the full model's propagation step.

``python bench/propagation.py`` measures, in one run:

1. the per-step cost of one full-model step (0.1 s, kinematics changing
   every step, so no cache hit) with 6, 12 and 24 sources against a bare
   ``P = F P F^T + Q`` of the same size in numpy;
2. the share of one core the full model needs at 100 Hz input;
3. a 24-h budget with constant heading and speed (no IMU) by exact 600-s
   steps over the constant stretch.

``python bench/propagation.py --pyins PYTHON`` (``make bench-pyins``) instead
compares the full model with pyins' ``run_feedforward_filter``
(``python-ins`` 1.0.1, run by the interpreter ``PYTHON`` of a bench-only
venv: pyins is never a dependency of the package) on one free-inertial
scenario, both measured in the same run:

- 1 h of straight and level flight, 40 m/s at heading 17 deg from 45 deg N,
  WGS-84; pyins generates the trajectory and its 10-Hz IMU increments
  (``sim.generate_imu``), and the full model is fed the same IMU samples
  (FRD converted to FLU), one propagation step of 0.1 s per sample in both.
  Every sample differs, so the full model's transition cache never hits.
- The same sources in both: 30 arcsec initial attitude error on each axis
  (pyins ``level_sd``, ``azimuth_sd``), 50 ug accelerometer bias,
  0.01 deg/h gyro bias, 0.005 deg/sqrt(h) angle random walk, 0.02
  (m/s)/sqrt(h) velocity random walk; no initial position or velocity error;
  vertical channel removed in both (pyins ``with_altitude=False``, ours
  ``vertical_mode='ignore'``). The full model is linearised at one latitude
  (the route's mid latitude, as ``set_position`` would be), pyins follows the
  latitude along the route.
- pyins' filters fail with no measurement at all, so one dummy position fix
  is given one step after the end: pyins drops it (it only keeps measurement
  times inside the trajectory), so nothing is ever applied.
- pyins' ``time_step`` is 1.5 grid intervals, so each of its steps is exactly
  one 0.1-s interval. With ``time_step=0.1`` on a 0.1-s grid pyins never
  finishes: ``searchsorted(times, t + 0.1, 'right') - 1`` returns the current
  index wherever ``t + 0.1`` rounds below the next grid time (at t = 0.5 s
  already), the step is 0 s and the loop never advances.

Timed: pyins, the whole ``run_feedforward_filter`` call (trajectory and IMU
generation excluded): per step the nominal state interpolation, the system
matrices, the Van Loan matrix exponential, ``P = Phi P Phi^T + Qd``, and the
result tables at the end. Also pyins' numerical core alone: its
``kalman.compute_process_matrices`` (Van Loan) and the covariance update,
replayed on the ``F``, ``Q`` recorded from that run: a lower bound on any
pyins propagation. Ours: building the model and ``FullModel.propagate`` for
every step (system matrix, discretisation, the update of every part); the
``Kinematics`` are built before, as pyins' trajectory is. The full model
applies the steps it was given when its state is next read, many at once
(:mod:`navprop_ros.core.models.step_chain`): here at the 10-min checkpoints and
every 256 steps (``_MAX_PENDING``); a further run reads the position
covariance at every 1-s tick (10 steps), as the budget engine does, and is
printed beside it (the target is on the first). Both wall and CPU
time (``time.process_time``) are printed: the machine is shared, and CPU time
does not count waiting for a core. pyins runs with one BLAS thread (its small
matrix products gain nothing from more, the extra threads only spin and add
CPU time); ``make bench-pyins`` sets the same for ours. Ours runs twice
before pyins and once after, and the slowest run counts; each run prints its
user and system CPU, minor page faults and maximum resident set.
``--span`` measures pyins on a shorter span and extrapolates linearly to the
duration (printed as such).

Both modes also measure the interval budget's cost (issue 29) in the same
run: the full model built by ``pipeline.params.full_model_config`` from a
point parameter set (the pyins comparison's sources plus a Gauss-Markov gyro
bias in ``--pyins`` mode; the 24 sources in the default mode) and from the
same set with intervals (:data:`INTERVAL_UPPER_ENDS`: a random constant, a
white noise, a Gauss-Markov sigma and its correlation time, the noise and
Gauss-Markov terms on at the lower ends in both, so both have the same
terms), each over the same steps, alternated twice (point, interval, point,
interval). ``interval_cost_ratio`` is the CPU time of the two interval runs
over that of the two point runs (target <= 2). Each mode ends with one
machine-readable line: ``step_us_6=... step_us_12=... step_us_24=...
interval_cost_ratio=...`` by default, ``filter_ratio_wall=...
filter_ratio_cpu=... core_ratio=... tick_core_ratio=... agreement=...
interval_cost_ratio=... met=...`` with ``--pyins``.

Why the run after pyins was slower (264 against 199 us per step, main
7953faf, 2026-12-17): not our process. Nothing of a run outlives it (the
model and its transition cache are local to ``_run_ours``; only the
checkpoint rows, a few numbers, are kept), and under valgrind callgrind
with its cache simulation a second run in the same process, after a first
has freed its model, executes the same instructions (+0.5 %) with the same
L1 instruction and data misses (25.9M and 10.7M against 25.8M and 11.0M
over 1500 steps) and fewer last-level misses (the first run touches fresh
memory): no heap or cache effect. Timed back to back on the shared machine,
identical runs differ by 20-40 % in CPU time in either order, with or
without a CPU-bound process between them. Yet in three runs of this bench
the run after pyins was the slowest (+9 to +33 %, most after the whole
hour of pyins), with the same page faults and resident set: the machine
after minutes of full load on a core (e.g. the host's clock; no frequency
or hardware counters in this VM to confirm it), not our process. The two
runs before pyins show how much is the order alone.

The exit status is 1 unless the ratio is at least 10 (wall and CPU), the
horizontal position sigma of the two agrees within ``--tolerance`` at every
10-min checkpoint and at the end, and ``interval_cost_ratio`` is at most 2.
"""

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np

from navprop_ros.core.sensors.triad import simplex_triad
from navprop_ros.core.models.full_model import FullModel, FullModelConfig
from navprop_ros.pipeline import params as params_mod
from navprop_ros.core.models.model import Kinematics
from navprop_ros.core.frames.rotations import mat_lb_from_heading
from navprop_ros.core.sensors.units import ARCSEC, DEG, DEG_PER_SQRT_H, DPH, MICRO_G, MPS_PER_SQRT_H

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

#: the pyins comparison: sources both models have (datasheet units, every axis)
COMMON_SOURCES = dict(misalignment_arcsec=30.0, accel_bias_ug=50.0, gyro_bias_dph=0.01,
                      angle_random_walk_deg_per_sqrt_h=0.005,
                      velocity_random_walk_mps_per_sqrt_h=0.02)
#: the interval comparison: the Gauss-Markov gyro bias added to COMMON_SOURCES in both
#: budgets in ``--pyins`` mode (its lower ends; the 24 sources have it already)
INTERVAL_GAUSS_MARKOV = dict(gyro_bias_instability_dph=0.005)
#: the interval comparison's correlation time, lower end (s), in both budgets
INTERVAL_TAU_LO_S = 1800.0
#: the upper ends of the interval budget: a random constant, a white noise, a Gauss-Markov
#: sigma and its correlation time (``sources.<name>_max``, datasheet units, every axis)
INTERVAL_UPPER_ENDS = {'gyro_bias_dph': 0.02, 'angle_random_walk_deg_per_sqrt_h': 0.01,
                       'gyro_bias_instability_dph': 0.01, 'gyro_bias_correlation_time_s': 7200.0}
#: steps between reads in the engine's pattern: a publish tick each second at 0.1-s steps
TICK_STEPS = 10
#: the pyins comparison's route: start latitude (deg), speed (m/s), heading (deg), step (s)
ROUTE = dict(lat_deg=45.0, speed_mps=40.0, heading_deg=17.0, dt_s=0.1)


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


def interval_configs(sources, lat_deg):
    """Return the point and the interval ``FullModelConfig`` of the interval comparison.

    Both are built from parameters by ``pipeline.params.full_model_config``
    (the node's path: an interval becomes the point that overbounds it).
    ``sources``: the point's sources (datasheet units, every axis); every
    other source is 0, the vertical channel off.
    """
    # the sources whose parameter defaults are not 0
    point = {name: [0.0] * 3 for name in ('sources.misalignment_arcsec', 'sources.accel_bias_ug',
                                          'sources.accel_scale_factor_ppm',
                                          'sources.gyro_bias_dph')}
    point.update({f'sources.{name}': [float(value)] * 3 for name, value in sources.items()})
    point['sources.gyro_bias_correlation_time_s'] = [INTERVAL_TAU_LO_S] * 3
    point['position.latitude_deg'] = lat_deg
    interval = dict(point)
    interval.update({f'sources.{name}_max': [value] * 3
                     for name, value in INTERVAL_UPPER_ENDS.items()})
    return tuple(params_mod.full_model_config(params_mod.validate(values))
                 for values in (point, interval))


def _active_terms(cfg, kin):
    """Return the number of terms with a non-zero covariance after a minute."""
    model = FullModel(cfg, np.eye(3), kin)
    model.propagate(60.0, kin)
    return int(np.count_nonzero(np.trace(model.term_covariances(), axis1=1, axis2=2) > 0))


def interval_cost(configs, kins, dt, read_every=None):
    """Time the point and the interval model alternated twice; print and return the CPU ratio.

    Each run builds its model and propagates it over ``kins`` by ``dt``
    (reading the position covariance every ``read_every`` steps and at the
    end); the CPU time of the two interval runs over that of the two point
    runs is returned.
    """
    totals = {'point': 0.0, 'interval': 0.0}
    for label in ('point', 'interval') * 2:
        cfg = configs[0] if label == 'point' else configs[1]
        start = time.process_time()
        model = FullModel(cfg, np.eye(3), kins[0])
        for k, kin in enumerate(kins, start=1):
            model.propagate(dt, kin)
            if read_every and k % read_every == 0:
                model.position_covariance()
        model.position_covariance()
        cpu = time.process_time() - start
        totals[label] += cpu
        print(f'  {label:8s}: {cpu:.2f} s CPU ({cpu / len(kins) * 1e6:.0f} us/step)')
    terms = [_active_terms(cfg, kins[0]) for cfg in configs]
    ratio = totals['interval'] / totals['point']
    print(f'intervals {INTERVAL_UPPER_ENDS} (lower: the point\'s, correlation time '
          f'{INTERVAL_TAU_LO_S:.0f} s); terms point {terms[0]}, interval {terms[1]}')
    print(f'interval / point budget, full model: x{ratio:.3f} CPU (target <= 2: '
          f'{"met" if ratio <= 2.0 else "NOT met"})')
    assert terms[0] == terms[1], terms
    return ratio


def steps_main():
    """Print the figures of the full model alone (items 1-3)."""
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
    print(f'1-h scenario at 0.1 s, full model (24 sources): '
          f'{time.perf_counter() - start:.2f} s')
    kin = Kinematics(heading_rad=0.3, speed_mps=40.0, mat_lb=mat)
    start = time.perf_counter()
    model = FullModel(FullModelConfig(**SOURCES[24], latitude_deg=45.0), simplex_triad(), kin)
    for _ in range(36000):
        model.propagate(0.1, kin)
    print(f'1-h scenario at 0.1 s, constant kinematics (cached transition): '
          f'{time.perf_counter() - start:.2f} s')
    print('interval budget against the point budget, 24 sources, 5000 steps of 0.1 s '
          '(new kinematics every step, read every 1-s tick):')
    ratio = interval_cost(interval_configs(SOURCES[24], 45.0), _kinematics(5000), 0.1,
                          read_every=TICK_STEPS)
    print('pyins comparison: python bench/propagation.py --pyins PYTHON (make bench-pyins)')
    print(f'step_us_6={results[6] * 1e6:.1f} step_us_12={results[12] * 1e6:.1f} '
          f'step_us_24={results[24] * 1e6:.1f} interval_cost_ratio={ratio:.3f}', flush=True)


# Run by the bench venv's interpreter: argv[1] is the JSON of _pyins_args. Prints one JSON line.
PYINS_SCRIPT = r'''
import json, sys, time
import numpy as np
from pyins import filters, inertial_sensor, kalman, measurements, sim
arg = json.loads(sys.argv[1])
dt, n = arg['dt'], arg['n_total']
t = np.arange(n + 1) * dt
vel = np.tile([arg['vn'], arg['ve'], 0.0], (n + 1, 1))
rph = np.zeros((n + 1, 3))
rph[:, 2] = arg['heading_deg']
traj, imu = sim.generate_imu(t, [arg['lat_deg'], 0.0, 0.0], rph, vel, sensor_type='increment')
# row i is the increment over (t[i-1], t[i]]: step k uses row k + 1
np.savez(arg['imu_out'], gyro=imu[['gyro_x', 'gyro_y', 'gyro_z']].to_numpy()[1:] / dt,
         accel=imu[['accel_x', 'accel_y', 'accel_z']].to_numpy()[1:] / dt,
         lat_deg=traj['lat'].to_numpy())
if arg['imu_only']:
    sys.exit(0)
gyro = inertial_sensor.EstimationModel(bias_sd=arg['gyro_bias'], noise=arg['arw'])
accel = inertial_sensor.EstimationModel(bias_sd=arg['accel_bias'], noise=arg['vrw'])
traj = traj.iloc[:arg['n_span'] + 1]
fix = traj.iloc[[-1]].copy()
fix.index = [traj.index[-1] + dt]
dummy = measurements.Position(fix, 1.0)
recorded = []
van_loan = kalman.compute_process_matrices


def recording(f, q, step):
    recorded.append((f, q, step))
    return van_loan(f, q, step)


kalman.compute_process_matrices = recording
start, cpu = time.perf_counter(), time.process_time()
out = filters.run_feedforward_filter(
    traj, traj, 0.0, 0.0, arg['level_deg'], arg['azimuth_deg'], gyro_model=gyro,
    accel_model=accel, measurements=[dummy], time_step=1.5 * dt, with_altitude=False)
t_filter = [time.perf_counter() - start, time.process_time() - cpu]
kalman.compute_process_matrices = van_loan
p = np.eye(len(recorded[0][0]))
start, cpu = time.perf_counter(), time.process_time()
for f, q, step in recorded:
    phi, qd = van_loan(f, q, step)
    p = phi @ p @ phi.T + qd
t_core = [time.perf_counter() - start, time.process_time() - cpu]
sd = out.trajectory_sd
rows = {str(k): [float(sd['east'].iloc[k]), float(sd['north'].iloc[k])]
        for k in arg['checkpoints']}
print(json.dumps(dict(t_filter=t_filter, t_core=t_core, n_steps=len(recorded),
                      n_rows=len(sd), last_time=float(sd.index[-1]), rows=rows,
                      innovations=sum(len(v) for v in out.innovations.values()))))
'''


def _pyins_args(n_total, n_span, checkpoints, imu_out):
    heading = ROUTE['heading_deg'] * DEG
    return dict(
        dt=ROUTE['dt_s'], n_total=n_total, n_span=n_span, lat_deg=ROUTE['lat_deg'],
        heading_deg=ROUTE['heading_deg'],
        vn=ROUTE['speed_mps'] * math.cos(heading), ve=ROUTE['speed_mps'] * math.sin(heading),
        gyro_bias=COMMON_SOURCES['gyro_bias_dph'] * DPH,
        arw=COMMON_SOURCES['angle_random_walk_deg_per_sqrt_h'] * DEG_PER_SQRT_H,
        accel_bias=COMMON_SOURCES['accel_bias_ug'] * MICRO_G,
        vrw=COMMON_SOURCES['velocity_random_walk_mps_per_sqrt_h'] * MPS_PER_SQRT_H,
        level_deg=COMMON_SOURCES['misalignment_arcsec'] * ARCSEC / DEG,
        azimuth_deg=COMMON_SOURCES['misalignment_arcsec'] * ARCSEC / DEG,
        checkpoints=list(checkpoints), imu_out=imu_out, imu_only=False)


#: BLAS thread variables: one thread in both (for 13x13 matrices more threads only spin)
THREAD_VARS = ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS')


def _one_thread_env():
    env = dict(os.environ)
    for var in THREAD_VARS:
        env.setdefault(var, '1')
    return env


def _run_pyins(python, args, timeout_s):
    """Run the pyins side; return its JSON result."""
    try:
        out = subprocess.run([python, '-c', PYINS_SCRIPT, json.dumps(args)], capture_output=True,
                             text=True, timeout=timeout_s, check=True, env=_one_thread_env())
    except subprocess.TimeoutExpired:
        sys.exit(f'pyins did not finish within {timeout_s:.0f} s: measure a shorter span with '
                 '--span and extrapolate')
    except subprocess.CalledProcessError as exc:
        sys.exit(f'pyins run failed:\n{exc.stderr.strip()}')
    return json.loads(out.stdout.strip().splitlines()[-1]) if out.stdout.strip() else None


def _our_kinematics(imu):
    """One Kinematics per step from pyins' IMU samples (FRD body to FLU)."""
    heading = ROUTE['heading_deg'] * DEG
    mat = mat_lb_from_heading(heading)
    frd_to_flu = np.array([1.0, -1.0, -1.0])
    return [Kinematics(heading_rad=heading, speed_mps=ROUTE['speed_mps'], mat_lb=mat,
                       omega_ib_b=w * frd_to_flu, f_ib_b=f * frd_to_flu)
            for w, f in zip(imu['gyro'], imu['accel'])]


def _run_ours(cfg, kins, checkpoints, label=None, read_every=None):
    """Time the full model over kins; return ((wall, CPU) s, {step: (east, north) sigma, m}).

    With ``label``, also print the run's user and system CPU, minor page
    faults and resident set (what differs between runs, if anything). With
    ``read_every``, the position covariance is also read every that many
    steps (as the budget engine reads it at each publish tick), which
    applies the steps taken so far.
    """
    wanted = set(checkpoints)
    rows = {}
    dt = ROUTE['dt_s']
    usage = resource.getrusage(resource.RUSAGE_SELF)
    start, cpu = time.perf_counter(), time.process_time()
    model = FullModel(cfg, np.eye(3), kins[0])
    for k, kin in enumerate(kins, start=1):
        model.propagate(dt, kin)
        if k in wanted:
            rows[k] = np.sqrt(np.diag(model.position_covariance())[:2])
        elif read_every and k % read_every == 0:
            model.position_covariance()
    out = np.array([time.perf_counter() - start, time.process_time() - cpu])
    if label is not None:
        end = resource.getrusage(resource.RUSAGE_SELF)
        print(f'  {label}: {out[0]:.2f} s wall, {out[1]:.2f} s CPU '
              f'({out[1] / len(kins) * 1e6:.0f} us/step; user {end.ru_utime - usage.ru_utime:.2f}'
              f', system {end.ru_stime - usage.ru_stime:.2f}), '
              f'{end.ru_minflt - usage.ru_minflt} minor faults, '
              f'max RSS {end.ru_maxrss / 1024:.0f} MB')
    return out, rows


def pyins_main(python, duration_s, span_s, timeout_s, tolerance):
    """Run the comparison with pyins; return 0 if the 10x target and the agreement hold."""
    dt = ROUTE['dt_s']
    n_total = int(round(duration_s / dt))
    n_span = int(round(min(span_s, duration_s) / dt))
    # pyins outputs P before each step: row k is after k steps, for k < n_span
    every = int(round(600.0 / dt))
    checkpoints = sorted(set(range(every, n_span, every)) | {n_span - 1})
    print(f'pyins: {python}')
    print(f'scenario: {duration_s:.0f} s, {dt} s steps, {ROUTE["speed_mps"]} m/s at '
          f'{ROUTE["heading_deg"]} deg from {ROUTE["lat_deg"]} deg N, free inertial')
    print(f'sources: {COMMON_SOURCES}')
    print('BLAS threads: ' + ', '.join(f'{v}={os.environ.get(v, "unset")}' for v in THREAD_VARS)
          + ' here, 1 unless set for pyins')
    with tempfile.TemporaryDirectory() as tmp:
        args = _pyins_args(n_total, n_span, checkpoints, os.path.join(tmp, 'imu.npz'))
        # the trajectory and IMU first (not timed), so that ours runs before and after pyins
        _run_pyins(python, dict(args, imu_only=True), timeout_s)
        imu = dict(np.load(args['imu_out']))
        lat_mid = 0.5 * (imu['lat_deg'][0] + imu['lat_deg'][-1])
        kins = _our_kinematics(imu)
        print('full model runs (same sources):')
        common = FullModelConfig(**COMMON_SOURCES, latitude_deg=lat_mid)
        t_first, _ = _run_ours(common, kins, checkpoints, 'before pyins, 1')
        t_before, ours = _run_ours(common, kins, checkpoints, 'before pyins, 2')
        pyins = _run_pyins(python, args, timeout_s)
    t_after, _ = _run_ours(common, kins, checkpoints, 'after pyins')
    t_tick, _ = _run_ours(common, kins, checkpoints, 'read at every 1-s tick',
                          read_every=TICK_STEPS)
    t_24, _ = _run_ours(FullModelConfig(**SOURCES[24], latitude_deg=lat_mid), kins, [])
    print('interval budget against the point budget (the same sources plus a Gauss-Markov '
          'gyro bias; the same steps, read at every 1-s tick):')
    interval_ratio = interval_cost(
        interval_configs(COMMON_SOURCES | INTERVAL_GAUSS_MARKOV, lat_mid), kins, dt,
        read_every=TICK_STEPS)
    assert len(kins) == n_total and pyins['n_steps'] == n_span, (len(kins), pyins['n_steps'])
    assert pyins['innovations'] == 0, 'the dummy fix was applied'
    t_ours = np.maximum(np.maximum(t_first, t_before), t_after)
    scale = n_total / n_span
    t_filter = np.array(pyins['t_filter']) * scale
    t_core = np.array(pyins['t_core']) * scale
    if n_span < n_total:
        print(f'pyins measured over {n_span * dt:.0f} s ({n_span} steps) in '
              f'{pyins["t_filter"][0]:.1f} s wall, {pyins["t_filter"][1]:.1f} s CPU; '
              f'extrapolated linearly x{scale:.2f} to {duration_s:.0f} s')
    print(f'{"seconds for the scenario":37} {"wall":>8} {"CPU":>8} {"CPU us/step":>12}')
    for label, sec in (('pyins run_feedforward_filter', t_filter),
                       ('pyins core: Van Loan expm + P update', t_core),
                       ('full model, same sources', t_ours),
                       ('  same, read at every 1-s tick', t_tick),
                       ('full model, 24 sources', t_24)):
        print(f'{label:37} {sec[0]:8.2f} {sec[1]:8.2f} {sec[1] / n_total * 1e6:12.0f}')
    print(f'full model wall/CPU: {t_first[0]:.2f}/{t_first[1]:.2f} and '
          f'{t_before[0]:.2f}/{t_before[1]:.2f} s before pyins, '
          f'{t_after[0]:.2f}/{t_after[1]:.2f} s after (the slowest counts)')
    ratio = t_filter / t_ours
    met = min(ratio) >= 10.0
    print(f'pyins run_feedforward_filter / full model: x{ratio[0]:.1f} wall, x{ratio[1]:.1f} CPU '
          f'(target >= 10: {"met" if met else "NOT met"}); with 24 sources '
          f'x{t_filter[1] / t_24[1]:.1f} CPU')
    core_ratio = t_ours[1] / t_core[1]
    print(f'full model / pyins core alone: x{core_ratio:.2f} CPU (target <= 1: '
          f'{"met" if core_ratio <= 1.0 else "NOT met"}); pyins propagates one 13-state '
          f'covariance, the full model every source\'s part apart')
    print(f'  read at every 1-s tick (the budget engine\'s pattern): x{t_tick[1] / t_core[1]:.2f} '
          f'CPU')

    print(f'horizontal position sigma, m (full model at {lat_mid:.2f} deg N, pyins along the '
          f'route; pyins row k is after k steps):')
    print(f'{"t s":>8} {"pyins E":>9} {"pyins N":>9} {"ours E":>9} {"ours N":>9} '
          f'{"pyins r":>9} {"ours r":>9} {"diff":>7}')
    worst = 0.0
    for k in checkpoints:
        pe, pn = pyins['rows'][str(k)]
        oe, on = ours[k]
        rp, ro = math.hypot(pe, pn), math.hypot(oe, on)
        diff = ro / rp - 1.0
        worst = max(worst, abs(diff))
        print(f'{k * dt:8.1f} {pe:9.1f} {pn:9.1f} {oe:9.1f} {on:9.1f} {rp:9.1f} {ro:9.1f} '
              f'{diff * 100:+6.1f}%')
    agree = worst <= tolerance
    print(f'agreement: largest radius difference {worst * 100:.1f} % '
          f'(tolerance {tolerance * 100:.0f} %: {"ok" if agree else "NOT ok"})')
    ok = met and agree and interval_ratio <= 2.0
    print(f'filter_ratio_wall={ratio[0]:.2f} filter_ratio_cpu={ratio[1]:.2f} '
          f'core_ratio={core_ratio:.3f} tick_core_ratio={t_tick[1] / t_core[1]:.3f} '
          f'agreement={worst:.4f} interval_cost_ratio={interval_ratio:.3f} '
          f'met={str(ok).lower()}', flush=True)
    return 0 if ok else 1


def main(argv=None):
    """Print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--pyins', metavar='PYTHON',
                        help='compare with pyins, run by this interpreter (a bench-only venv)')
    parser.add_argument('--duration', type=float, default=3600.0, help='scenario length, s')
    parser.add_argument('--span', type=float, default=None,
                        help='measure pyins over this span only and extrapolate linearly')
    parser.add_argument('--timeout', type=float, default=1800.0, help='pyins time limit, s')
    parser.add_argument('--tolerance', type=float, default=0.2,
                        help='allowed relative difference of the horizontal sigma')
    opts = parser.parse_args(argv)
    if opts.pyins is None:
        steps_main()
        return 0
    span = opts.duration if opts.span is None else opts.span
    return pyins_main(opts.pyins, opts.duration, span, opts.timeout, opts.tolerance)


if __name__ == '__main__':
    sys.exit(main())
