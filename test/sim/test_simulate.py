# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""navprop-simulate: the bag's content against the scenario, and a fair consistency test."""

import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from navprop_ros.core.frames.earth import G0
from navprop_ros.core.frames.rotations import heading_from_mat_lb, mat_from_quaternion
from navprop_ros.cli.replay import main as replay_main
from navprop_ros.sim.simulate import load_scenario, simulate

ROOT = Path(__file__).resolve().parents[2]
SHORT = ROOT / 'test' / 'data' / 'short_scenario.yaml'


def _run(*args):
    return subprocess.run([sys.executable, '-m', 'navprop_ros.cli.simulate', *map(str, args)],
                          capture_output=True, text=True, timeout=120, cwd=ROOT)


@pytest.fixture(scope='module')
def short_bag(tmp_path_factory):
    """Simulate the short scenario with the command line."""
    out = tmp_path_factory.mktemp('sim') / 'short'
    proc = _run(SHORT, '--out', out)
    assert proc.returncode == 0, proc.stderr
    return out


def _messages(bag, topic):
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        return [(t, reader.deserialize(raw, c.msgtype)) for c, t, raw in
                reader.messages(connections=conns)]


def test_speed_at_rest_is_a_magnitude_and_the_demo_rejects_nothing(tmp_path):
    """A speed is a magnitude: the noisy speed at rest is never negative.

    The bundled ``bags/report_run`` (``make demo``) is what its scenario makes
    (bags/README.md), and its replay rejects no message (it rejected the eight
    negative speeds at rest, down to -0.009 m/s, as ``speed_out_of_range``).
    """
    bundled = ROOT / 'bags' / 'report_run'
    out = tmp_path / 'report_run'
    proc = _run(ROOT / 'config' / 'scenarios' / 'report_run.yaml', '--out', out)
    assert proc.returncode == 0, proc.stderr
    made = [m.data for _, m in _messages(out, '/speed')]
    speeds = [m.data for _, m in _messages(bundled, '/speed')]
    assert made == speeds
    assert min(speeds) >= 0.0
    assert min(speeds[:20]) < 0.005  # at rest: noise, folded to its magnitude
    assert replay_main([str(bundled), '--out', str(tmp_path / 'demo')]) == 0
    summary = (tmp_path / 'demo' / 'summary.txt').read_text()
    assert 'rejected 0\n' in summary, summary
    assert 'speed_out_of_range' not in summary


def test_message_counts_and_rates(short_bag):
    """Counts follow the rates over 330 s + a 30 s turn + 360 s; fixes skip the outage."""
    duration = 330 + 90 / 3 + 360
    with AnyReader([short_bag]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts['/imu'] == duration * 10 + 1
    assert counts['/heading'] == counts['/speed'] == duration * 2 + 1
    assert counts['/ins/fix'] == duration  # 10 ms after each second, the last beyond the end
    fixes = [m for _, m in _messages(short_bag, '/fix')]
    times = [m.header.stamp.sec - 1700000000 + 1e-9 * m.header.stamp.nanosec for m in fixes]
    expected = [30.0 * k + 0.01 for k in range(1, 24) if not 200 <= 30 * k <= 320]
    assert np.allclose(times, expected, atol=1e-6)
    assert all(m.position_covariance_type == 2 and m.position_covariance[0] == 0.25
               for m in fixes)


def test_imu_physics(short_bag):
    """Gravity on +z, heading from orientation matches the heading topic, turn rate on z."""
    imu = _messages(short_bag, '/imu')
    heading = dict(_messages(short_bag, '/heading'))
    f_z = np.array([m.linear_acceleration.z for _, m in imu])
    assert abs(np.mean(f_z) - G0) < 1e-3
    for t, msg in imu[::50]:
        if t in heading:
            q = msg.orientation
            hdg = math.degrees(heading_from_mat_lb(mat_from_quaternion(q.x, q.y, q.z, q.w)))
            assert abs((hdg - heading[t].data + 180) % 360 - 180) < 1e-4
    # during the 30 s right turn at 3 deg/s the body z rate is -3 deg/s
    in_turn = [m.angular_velocity.z for t, m in imu if 340e9 <= t - 1700000000e9 <= 350e9]
    assert abs(np.mean(in_turn) + math.radians(3.0)) < 1e-4
    # the centripetal force points right (-y) during the right turn at 80 kt
    lateral = [m.linear_acceleration.y for t, m in imu if 340e9 <= t - 1700000000e9 <= 350e9]
    assert np.mean(lateral) < -0.5


def test_deterministic_with_seed(short_bag, tmp_path):
    """The same scenario and seed give the same messages; another seed does not."""
    simulate(load_scenario(SHORT), tmp_path / 'again')
    simulate(load_scenario(SHORT, {'seed': 99}), tmp_path / 'other')
    a = [(t, m.latitude) for t, m in _messages(short_bag, '/ins/fix')]
    assert a == [(t, m.latitude) for t, m in _messages(tmp_path / 'again', '/ins/fix')]
    assert a != [(t, m.latitude) for t, m in _messages(tmp_path / 'other', '/ins/fix')]


def test_scenario_errors(tmp_path):
    """Unknown or bad scenario keys exit 2 naming the key; an existing output is refused."""
    bad = tmp_path / 'bad.yaml'
    bad.write_text('trajectory:\n  legs: [{heading_deg: 0, speed_kt: 80, duration_s: 10}]\n'
                   'rates: {imu_hz: -1}\n')
    proc = _run(bad, '--out', tmp_path / 'x')
    assert proc.returncode == 2 and 'rates.imu_hz' in proc.stderr
    bad.write_text('trajectory:\n  legs: [{heading_deg: 0, speed_kt: 80, duration_s: 10}]\n'
                   'wind: 3\n')
    proc = _run(bad, '--out', tmp_path / 'x')
    assert proc.returncode == 2 and 'wind: unknown scenario key' in proc.stderr
    (tmp_path / 'exists').mkdir()
    (tmp_path / 'exists' / 'notes.txt').write_text('mine')
    proc = _run(SHORT, '--out', tmp_path / 'exists')
    assert proc.returncode == 2 and 'not empty; give --overwrite' in proc.stderr


@pytest.mark.parametrize('mode', ['reset', 'filter'])
def test_containment_fair(tmp_path, mode):
    """The full model against strapdown navigators: 149 independent epochs, both fix modes.

    The navigators' INS comes from the nonlinear strapdown mechanisation with the IMU's
    white noise (ARW and VRW of the scenario's ``imu`` noise, configured in the budget as
    the same sources) and the fix mode of the scenario. The bands are 3 standard errors
    of the 149 epochs' own noise, as for the Monte Carlo tests: containment at 95 % in
    [0.90, 0.99] (binomial) and the mean NEES within ``2 +- 3 sqrt(4 / 149)`` (a 95 %
    chi-square interval fails one right model in 20: seed 21 in filter mode gives 1.680,
    just below its lower end 1.692, and 94.6 % containment).

    Seed study (docs/physics.md): over seeds 1-19 and 21 the mean NEES is 2.008 +- 0.025
    in reset mode; over seeds 1-40 it is 1.941 +- 0.027 in filter mode, with a spread per
    seed (0.11, 0.17) no larger than ``sqrt(4 / 149) = 0.16``. In filter mode the fix
    noise is a third of the predicted covariance and the filter's error is made of earlier
    fixes' noise, so a seed's NEES follows its own fix draws (correlation 0.79; seed 21's
    draws alone have a mean NEES of 1.668 against R). Corrected for the draws filter mode
    is 1.970 +- 0.017: the low values are the truth's own noise, so the band stays.
    """
    sc = load_scenario(SHORT, {
        'seed': 21, 'rates': {'imu_hz': 1.0, 'heading_hz': 1.0, 'speed_hz': 1.0},
        'imu': {'gyro_noise_rps': 2e-5, 'accel_noise_mps2': 2e-3},  # stated: no default noise
        'fixes': {'period_s': 10.0, 'outages': [], 'mode': mode},
        'trajectory': {'legs': [{'heading_deg': 30.0, 'speed_kt': 80.0, 'duration_s': 1500.0}]}})
    simulate(sc, tmp_path / 'many')
    arw = sc.imu.gyro_noise_rps / math.sqrt(sc.rates.imu_hz) * 180.0 / math.pi * 60.0
    vrw = sc.imu.accel_noise_mps2 / math.sqrt(sc.rates.imu_hz) * 60.0
    (tmp_path / 'p.yaml').write_text(
        'navprop:\n  ros__parameters:\n    model: full\n    publish_rate_hz: 0.1\n'
        f'    fix: {{mode: {mode}}}\n    position: {{latitude_deg: {sc.start.lat_deg}}}\n'
        f'    sources: {{angle_random_walk_deg_per_sqrt_h: [{arw}, {arw}, {arw}],\n'
        f'      velocity_random_walk_mps_per_sqrt_h: [{vrw}, {vrw}, {vrw}]}}\n')
    assert replay_main([str(tmp_path / 'many'), '--params', str(tmp_path / 'p.yaml'),
                        '--out', str(tmp_path / 'out')]) == 0
    text = (tmp_path / 'out' / 'summary.txt').read_text()
    m = re.search(r'consistency: (\d+) epochs; containment at 95%: ([\d.]+)%', text)
    assert int(m.group(1)) == 149
    assert 90.0 <= float(m.group(2)) <= 99.0, text
    mean = float(re.search(r'mean NEES ([\d.]+)', text).group(1))
    assert abs(mean - 2.0) <= 3.0 * math.sqrt(4.0 / 149), text


def _one_line_exit_2(proc, *needles):
    assert proc.returncode == 2, proc.stderr
    assert 'Traceback' not in proc.stderr and proc.stderr.strip().count('\n') == 0, proc.stderr
    for needle in needles:
        assert needle in proc.stderr, proc.stderr


def test_scenario_files_read_with_the_parameter_files_limits(tmp_path):
    """Not UTF-8, an alias, over 1 MiB: exit 2 in one line naming the file, no bag."""
    utf16 = tmp_path / 'utf16.yaml'
    utf16.write_bytes(SHORT.read_text().encode('utf-16'))
    alias = tmp_path / 'alias.yaml'
    alias.write_text('name: &n short\nseed: 1\ntopics: {imu: *n}\n')
    big = tmp_path / 'big.yaml'
    big.write_text(SHORT.read_text() + '#' * (1 << 20) + '\n')
    latin1 = tmp_path / 'latin1.yaml'
    latin1.write_bytes(SHORT.read_bytes() + '# caf\xe9\n'.encode('latin-1'))
    for path, needle in ((utf16, 'not UTF-8 text (byte 0)'), (latin1, 'not UTF-8 text'),
                         (alias, 'line 3, column 15: aliases are not supported'),
                         (big, 'larger than 1048576 bytes')):
        _one_line_exit_2(_run(path, '--out', tmp_path / 'x'), str(path), needle)
        assert not (tmp_path / 'x').exists()


def test_rates_and_message_count_bounded(tmp_path):
    """--imu-rate 1e9 (41 TiB) and a bag of 2.85e7 messages: exit 2 at once, nothing written."""
    report = ROOT / 'config' / 'scenarios' / 'report_run.yaml'
    _one_line_exit_2(_run(report, '--out', tmp_path / 'x', '--imu-rate', '1e9'),
                     '--imu-rate: 1000000000.0 Hz is more than 10000 Hz')
    _one_line_exit_2(_run(report, '--out', tmp_path / 'x', '--imu-rate', '5000'),
                     '2.85e+07 messages', 'more than 1e+07')
    static = ROOT / 'config' / 'scenarios' / 'static_mems.yaml'
    _one_line_exit_2(_run(static, '--out', tmp_path / 'x', '--imu-rate', '2000'),
                     '1.44e+07 messages (imu_hz 2000 over 7200 s)')
    rates = tmp_path / 'rates.yaml'
    rates.write_text(SHORT.read_text().replace('imu_hz: 10.0', 'imu_hz: 1.0e9'))
    _one_line_exit_2(_run(rates, '--out', tmp_path / 'x'), 'rates.imu_hz')
    assert not (tmp_path / 'x').exists()


def test_overwrite_replaces_only_a_bag(tmp_path):
    """--overwrite replaces an earlier bag; a directory that is not a bag is never removed."""
    out = tmp_path / 'bag'
    assert _run(SHORT, '--out', out).returncode == 0
    _one_line_exit_2(_run(SHORT, '--out', out), 'not empty; give --overwrite')
    first = sorted(p.name for p in out.iterdir())
    proc = _run(SHORT, '--out', out, '--overwrite')
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in out.iterdir()) == first
    mine = tmp_path / 'mine'
    mine.mkdir()
    (mine / 'thesis.tex').write_text('keep me')
    _one_line_exit_2(_run(SHORT, '--out', mine, '--overwrite'), 'not a rosbag2 directory')
    assert (mine / 'thesis.tex').read_text() == 'keep me'
    empty = tmp_path / 'empty'
    empty.mkdir()
    assert _run(SHORT, '--out', empty).returncode == 0  # an empty directory is no output yet
