# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""navprop-outages: the mechanisation against an exact trajectory, the real rover, refusals."""

import contextlib
import io
import math
from pathlib import Path

import numpy as np
import pytest

from navprop_ros.core.frames.geodesy import local_east_north_m
from navprop_ros.core.truth.strapdown import generate_trajectory, Leg
from navprop_ros.bags.imu_read import ImuSeries
from navprop_ros.cli.outages import main as outages_main
from navprop_ros.core.frames.rotations import mat_from_rpy
from navprop_ros.evaluation.outages import (clopper_pearson, levelled_attitude, load_run,
                                            mechanise, nees_interval, odom_frame_yaw, predict,
                                            Reference, run_study, summarise, TransitionPool)
from navprop_ros.pipeline.build import load_params
from navprop_ros.cli.simulate import main as simulate_main

from cli_support import run_main

ROOT = Path(__file__).resolve().parents[2]
ROVER = ROOT / 'test' / 'data' / 'rover_slice'
PARAMS = ROOT / 'config' / 'rover_datasheet.yaml'
STATIC = ROOT / 'config' / 'scenarios' / 'static_mems.yaml'
RATE = 100.0


def _run(argv):
    return run_main(outages_main, argv)


def _exact(with_orientation: bool):
    """Return an exact level trajectory (straight, a turn, an acceleration) and its IMU."""
    traj = generate_trajectory([Leg(12.0), Leg(10.0, turn_rate_dps=4.0),
                                Leg(8.0, accel_mps2=0.2)], dt_s=1.0 / RATE, lat_deg=45.5,
                               heading_deg=30.0, speed_mps=5.0)
    n = traj.dtheta_b.shape[0]
    yaw = 0.5 * math.pi - traj.heading_rad[:n]
    quat = np.stack([np.zeros(n), np.zeros(n), np.sin(yaw / 2), np.cos(yaw / 2)], axis=1)
    imu = ImuSeries(t=traj.time_s[:n], omega=traj.dtheta_b * RATE, force=traj.dv_b * RATE,
                    quaternion=quat, has_quaternion=np.full(n, with_orientation), topic='/imu')
    en = local_east_north_m(traj.lat - traj.lat[0], traj.lon - traj.lon[0], float(traj.lat[0]))
    pos = np.column_stack([en, traj.alt - traj.alt[0]])
    ref = Reference(t=traj.time_s, pos=pos, cov=np.zeros((traj.time_s.size, 2, 2)),
                    vel=traj.vel, heading=traj.heading_rad % (2 * math.pi),
                    lat0_rad=float(traj.lat[0]), lon0_rad=float(traj.lon[0]),
                    alt0_m=float(traj.alt[0]), kind='odom', topic='/odom')
    return imu, ref


def test_mechanisation_reproduces_an_exact_trajectory():
    """With the true orientation the navigator follows the exact trajectory to 1 mm."""
    imu, ref = _exact(with_orientation=True)
    errors = mechanise(imu, ref, np.array([1.0, 9.0, 15.0]), 10.0, np.eye(3))
    assert np.max(np.abs(errors)) < 1e-3


def test_levelling_alone_errs_only_by_what_it_reads_as_tilt():
    """Levelled from the accelerometers the only error is Coriolis read as tilt (< 5 cm)."""
    imu, ref = _exact(with_orientation=False)
    errors = mechanise(imu, ref, np.array([1.0, 9.0, 15.0]), 10.0, np.eye(3))
    assert np.max(np.hypot(errors[..., 0], errors[..., 1])) < 0.05


def test_prediction_carries_the_parameter_files_initial_velocity_error():
    """sources.initial_velocity_mps adds (dv sin(ws t) / ws)^2 per level axis to the budget.

    The navigator starts each outage with the reference's velocity, whose
    error is the parameter file's 1-sigma; the difference of two predictions
    is that term alone (east 0.2, north 0.1 m/s; ``ws`` written out).
    """
    imu, ref = _exact(with_orientation=True)
    params = load_params(PARAMS)
    base = predict({**params, 'sources.initial_velocity_mps': [0.0, 0.0, 0.0]}, imu, ref,
                   9.0, 10.0)
    moved = predict({**params, 'sources.initial_velocity_mps': [0.2, 0.1, 0.0]}, imu, ref,
                    9.0, 10.0)
    t = np.arange(1.0, 11.0)
    ws = math.sqrt(9.80665 / 6.371e6)
    grow = (np.sin(ws * t) / ws) ** 2
    diff = moved - base
    np.testing.assert_allclose(diff[:, 0, 0], 0.04 * grow, rtol=1e-3)
    np.testing.assert_allclose(diff[:, 1, 1], 0.01 * grow, rtol=1e-3)
    # Coriolis turns the velocity error by 2 Omega sin(lat) t: a small correlation
    assert np.all(np.abs(diff[:, 0, 1]) < 1e-3 * (diff[:, 0, 0] + diff[:, 1, 1]))


def test_overlapping_outages_share_transitions_and_predict_the_same():
    """A pool of shared transitions changes no number; later outages use the first's cache."""
    imu, ref = _exact(with_orientation=True)
    params = load_params(PARAMS)
    alone = [predict(params, imu, ref, s, 10.0) for s in (1.0, 2.0, 3.0)]
    pool = TransitionPool()
    pooled = [predict(params, imu, ref, s, 10.0, pool=pool) for s in (1.0, 2.0, 3.0)]
    for a, b in zip(alone, pooled):
        np.testing.assert_array_equal(a, b)
    assert pool.shared == 2  # the second and third outage used the first one's cache
    other = TransitionPool()
    predict({**params, 'sources.gyro_bias_dph': [1.0, 1.0, 1.0]}, imu, ref, 2.0, 10.0,
            pool=other)
    assert not other.donor.share_transitions(pool.donor)  # another system: not shared


@pytest.fixture(scope='module')
def rover_run(tmp_path_factory):
    """navprop-outages on the real rover slice: 10-s outages every 10 s from the reference."""
    out = tmp_path_factory.mktemp('outages') / 'out'
    status, stdout, err = _run([ROVER, '--params', PARAMS, '--remap', 'imu:=/imu/data_raw',
                                '--outage', 10, '--every', 10, '--start', 'reference',
                                '--out', out])
    assert status == 0, err
    return out, stdout


def test_real_rover_outputs(rover_run):
    """CSV rows per outage and second; radius holds the reference; summary and picture."""
    out, stdout = rover_run
    csv = np.genfromtxt(out / 'outages.csv', delimiter=',', names=True)
    starts = np.unique(csv['start_s'])
    assert starts.size >= 12 and np.allclose(np.diff(starts), 10.0, atol=0.01)
    assert csv.size == starts.size * 10
    assert np.all(csv['radius_m'] > csv['reference_radius_m'])
    assert np.allclose(np.hypot(csv['error_east_m'], csv['error_north_m']), csv['error_m'],
                       atol=2e-4)
    # free-inertial MEMS on rough terrain: metres within 10 s, growing
    ends = csv['error_m'][csv['outage_s'] == 10]
    firsts = csv['error_m'][csv['outage_s'] == 1]
    assert np.median(ends) > 10 * np.median(firsts)
    assert 'containment at 0.95' in stdout and 'reference covariance is' in stdout
    assert (out / 'summary.txt').read_text() == stdout
    assert (out / 'outages.png').read_bytes()[:4] == b'\x89PNG'


def test_levelling_is_at_the_window_centre_and_carried_to_the_start():
    """A body rolling at 3 deg/s at rest: the levelled attitude is the one at the outage start.

    The mean specific force over the second before the start is the attitude
    at the window's centre; levelled there and carried forward with the gyros,
    the tilt at the start is right to 0.02 deg although the roll changes by
    3 deg over the window (labelled at the start, it errs by 1.5 deg).
    """
    rate, heading = 200.0, math.radians(30.0)
    t = np.arange(0.0, 6.0, 1.0 / rate)
    roll = math.radians(-8.0) + math.radians(3.0) * t
    yaw = 0.5 * math.pi - heading
    mats = [mat_from_rpy(float(r), 0.0, yaw) for r in roll]
    # the rate over each sample's interval (the rectangle rule the levelling integrates)
    omega = np.zeros((t.size, 3))
    omega[:-1, 0] = np.diff(roll) * rate
    force = np.stack([m.T @ np.array([0.0, 0.0, 9.81]) for m in mats])
    imu = ImuSeries(t=t, omega=omega, force=force, quaternion=np.zeros((t.size, 4)),
                    has_quaternion=np.zeros(t.size, bool), topic='/imu')
    ref = Reference(t=t, pos=np.zeros((t.size, 3)), cov=np.zeros((t.size, 2, 2)),
                    vel=np.zeros((t.size, 3)), heading=np.full(t.size, heading),
                    lat0_rad=0.8, lon0_rad=0.0, alt0_m=0.0, kind='odom', topic='/odom')
    for t0 in (2.0, 3.0, 4.5):
        i0 = int(np.searchsorted(t, t0))
        got = levelled_attitude(imu, i0, ref, np.eye(3))
        err = got @ mats[i0].T
        tilt = math.degrees(math.hypot(err[2, 1], err[2, 0]))
        window = math.degrees(np.ptp(roll[i0 - 200:i0]))
        assert window > 2.9 and tilt < 0.02, (t0, tilt, window)


def test_filter_start_drifts_less_than_the_reference_start():
    """On the real rover slice the same outages drift less from the INS/GNSS filter.

    Both modes coast the same 10-s outages (every 30 s, the first 20 s after
    the filter starts) with the same strapdown; only the start differs.
    """
    params = load_params(PARAMS)
    imu, ref = load_run([ROVER], {'imu': '/imu/data_raw'}, params, reference=None)
    rms = {}
    for mode in ('filter', 'reference'):
        run, = run_study(imu, ref, params, lengths=[10.0], every_s=[30.0], start=mode,
                         settle_s=20.0)
        summary = summarise(run, 0.95)
        rms[mode] = float(np.sqrt(np.mean(summary.error[:, 9] ** 2)))
        starts = run.starts
    assert starts.size >= 4
    assert rms['filter'] < 0.75 * rms['reference'], rms


def test_intervals_are_clopper_pearson_and_chi_square():
    """Exact binomial and chi-square bounds, against known values."""
    assert clopper_pearson(10, 10)[1] == 1.0 and clopper_pearson(0, 10)[0] == 0.0
    low, high = clopper_pearson(5, 10)
    assert low == pytest.approx(0.18709, abs=1e-5) and high == pytest.approx(0.81291, abs=1e-5)
    low, high = nees_interval(10)   # chi-square with 20 dof, divided by 10
    assert low == pytest.approx(0.95908, abs=1e-5) and high == pytest.approx(3.41696, abs=1e-5)


def test_summary_has_intervals_at_fixed_times(tmp_path):
    """The default (filter) start, two lengths at once: a row per length and fixed time."""
    out = tmp_path / 'o'
    status, stdout, err = _run([ROVER, '--params', PARAMS, '--remap', 'imu:=/imu/data_raw',
                                '--outage', 10, 30, '--out', out])
    assert status == 0, err
    assert (out / 'summary.txt').read_text() == stdout
    csv = np.genfromtxt(out / 'outages.csv', delimiter=',', names=True)
    rows = [line.split() for line in stdout.splitlines() if line.startswith('filter ')]
    assert [(r[1], r[2]) for r in rows] == [('10', '10'), ('30', '10'), ('30', '30')]
    for r in rows:
        length, at = float(r[1]), float(r[2])
        sel = (csv['length_s'] == length) & (csv['outage_s'] == at)
        n = int(sel.sum())
        k = int(np.sum(csv['error_m'][sel] <= csv['radius_m'][sel]))
        low, high = clopper_pearson(k, n)
        assert int(r[3]) == n and f'[{low:.3f},' == r[5] and f'{high:.3f}]' == r[6]
        starts = np.unique(csv['start_s'][csv['length_s'] == length])
        assert np.all(np.diff(starts) >= length + 20.0 - 0.01)   # never overlapping
        nees_low, nees_high = nees_interval(n)
        assert f'[{nees_low:.2f},' == r[8] and f'{nees_high:.2f}]' == r[9]


def test_exit_2_on_overlapping_outages(tmp_path):
    """From the filter, outages need --reconverge between them: --every shorter is refused."""
    status, _, err = _run([ROVER, '--params', PARAMS, '--remap', 'imu:=/imu/data_raw',
                           '--outage', 10, '--every', 15, '--out', tmp_path / 'o'])
    assert status == 2 and 'would overlap' in err and '30 s' in err
    assert not (tmp_path / 'o').exists()


def test_exit_2_for_the_filter_start_with_the_report_model(tmp_path):
    """The report model cannot start from a covariance: refused, named, nothing written."""
    params = tmp_path / 'report.yaml'
    params.write_text(PARAMS.read_text().replace('model: full', 'model: report'))
    status, _, err = _run([ROVER, '--params', params, '--remap', 'imu:=/imu/data_raw',
                           '--out', tmp_path / 'o'])
    assert status == 2 and '--start filter needs model: full' in err


def test_exit_2_without_imu(tmp_path):
    """A missing IMU topic is named."""
    status, _, err = _run([ROVER, '--params', PARAMS, '--remap', 'imu:=/none',
                           '--out', tmp_path / 'o'])
    assert status == 2 and 'no IMU' in err and '/none' in err


def test_exit_2_without_outage_window(tmp_path):
    """A 200-s outage does not fit a 150-s recording."""
    status, _, err = _run([ROVER, '--params', PARAMS, '--remap', 'imu:=/imu/data_raw',
                           '--outage', 200, '--out', tmp_path / 'o'])
    assert status == 2 and 'no outage window fits' in err
    assert not (tmp_path / 'o').exists()


def test_exit_2_without_reference(tmp_path):
    """An IMU-only bag (a static simulation) has no fix and no odom."""
    bag = tmp_path / 'imu_only'
    with contextlib.redirect_stdout(io.StringIO()):
        assert simulate_main([str(STATIC), '--out', str(bag), '--duration-scale', '0.005']) == 0
    status, _, err = _run([bag, '--params', PARAMS, '--out', tmp_path / 'o'])
    assert status == 2 and 'no reference' in err and '/fix' in err


def test_odom_frame_is_turned_onto_the_fixes():
    """An odom frame turned by 125 deg is found from noisy fixes (1 m) within 1 deg.

    Mutant: without the turn (yaw 0) the angle between odom's velocity and
    the fixes' track is the whole 125 deg.
    """
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 300.0, 0.4)
    course = 0.02 * t + 0.3 * np.sin(0.05 * t)  # rad CCW from east, a wandering course
    vel_enu = np.stack([np.cos(course), np.sin(course), 0.0 * t], axis=-1)
    pos = np.concatenate([[[0.0, 0.0, 0.0]], np.cumsum(vel_enu[:-1] * 0.4, axis=0)])
    fixes = pos + rng.normal(0.0, 1.0, pos.shape)
    turn = math.radians(125.0)  # ENU = R(turn) odom
    c, s = math.cos(-turn), math.sin(-turn)
    vel_odom = vel_enu @ np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    assert abs(math.degrees(odom_frame_yaw(t, fixes, t, vel_odom)) - 125.0) < 1.0
    assert abs(math.degrees(odom_frame_yaw(t, fixes, t, vel_enu))) < 1.0
