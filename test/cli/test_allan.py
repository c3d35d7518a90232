# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""navprop-allan: known noise terms recovered from a simulated static bag.

Also its outputs, its parameter file accepted by the node and the replay,
and its refusals.
"""

import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from navprop_ros.core.sensors.allan_fit import NoiseTerms
from navprop_ros.cli.allan import main as allan_main
from navprop_ros.evaluation.allan import AllanResult, kalibr_fields, write_kalibr
from navprop_ros.bags.bagio import Bag
from navprop_ros.bags.imu_read import mcap_raws
from navprop_ros.cli.replay import main as replay_main
from navprop_ros.cli.simulate import main as simulate_main
from navprop_ros.sim.simulate import load_scenario

from cli_support import run_main as _run

ROOT = Path(__file__).resolve().parents[2]
STATIC = ROOT / 'config' / 'scenarios' / 'static_mems.yaml'
SHORT = ROOT / 'test' / 'data' / 'short_scenario.yaml'
ROVER = ROOT / 'test' / 'data' / 'rover_slice'
#: (table key, scenario sensor, scenario key, tolerance)
KNOWN = (
    ('angle_random_walk_deg_per_sqrt_h', 'gyro', 'angle_random_walk_deg_per_sqrt_h', 0.10),
    ('velocity_random_walk_mps_per_sqrt_h', 'accel', 'velocity_random_walk_mps_per_sqrt_h',
     0.10),
    ('gyro_bias_instability_dph', 'gyro', 'bias_instability_dph', 0.30),
    ('accel_bias_instability_ug', 'accel', 'bias_instability_ug', 0.30),
    ('rate_random_walk_dph_per_sqrt_h', 'gyro', 'rate_random_walk_dph_per_sqrt_h', 0.25),
)
_ROW = re.compile(r'^(\w+)\s+([xyz])\s+(\S+)\s+\[(\S+), (\S+)\]')


@pytest.fixture(scope='module')
def static_bag(tmp_path_factory):
    """Simulate the 2-h, 100-Hz static scenario once, with the command line."""
    bag = tmp_path_factory.mktemp('static') / 'static_mems'
    status, _, err = _run(simulate_main, [STATIC, '--out', bag])
    assert status == 0, err
    return bag


@pytest.fixture(scope='module')
def allan_run(static_bag, tmp_path_factory):
    """``navprop-allan`` on the static bag: (out dir, table rows by (key, axis))."""
    out = tmp_path_factory.mktemp('allan') / 'out'
    status, stdout, err = _run(allan_main, [static_bag, '--out', out])
    assert status == 0, err
    rows = {}
    for line in stdout.splitlines():
        match = _ROW.match(line)
        if match:
            key, axis = match.group(1), match.group(2)
            rows[key, 'xyz'.index(axis)] = tuple(float(match.group(k)) for k in (3, 4, 5))
    return out, rows


def test_static_bag_is_read_in_bulk_as_rosbags_reads_it(static_bag):
    """The bulk MCAP read gives rosbags' raw messages in their order; mixed chunks do not."""
    with Bag(static_bag) as bag:
        bulk = mcap_raws(bag, '/imu')
        ref = [raw for _, _, _, raw in bag.raw_messages({'/imu'})]
    assert bulk is not None and len(bulk) == len(ref) == 720001
    assert all(bytes(a) == b for a, b in zip(bulk, ref))
    with Bag(ROVER) as bag:  # IMU, fix and odom interleaved in each chunk: through rosbags
        assert mcap_raws(bag, '/imu/data_raw') is None


def test_recovers_the_simulated_noise_terms(allan_run):
    """ARW/VRW within 10 %, bias instability 30 %, RRW 25 %; each truth in its 95 % CI."""
    scenario = load_scenario(STATIC).static
    _, rows = allan_run
    for key, sensor, known_key, tolerance in KNOWN:
        for axis in range(3):
            value, low, high = rows[key, axis]
            known = float(getattr(getattr(scenario, sensor), known_key)[axis])
            assert abs(value / known - 1.0) < tolerance, (key, axis, value, known)
            assert low <= known <= high, (key, axis, low, known, high)


def test_accel_bias_random_walk_within_25_percent(allan_run):
    """The accelerometer twin of the rate random walk (no node parameter), within 25 %."""
    scenario = load_scenario(STATIC).static
    _, rows = allan_run
    for axis in range(3):
        value = rows['accel_bias_random_walk_ug_per_sqrt_h', axis][0]
        known = float(scenario.accel.bias_random_walk_ug_per_sqrt_h[axis])
        assert abs(value / known - 1.0) < 0.25, (axis, value, known)


def test_outputs_agree_with_the_table(allan_run):
    """allan.yaml holds the table's values; allan.csv has tau, clusters, six axes; png."""
    out, rows = allan_run
    tree = yaml.safe_load((out / 'allan.yaml').read_text())
    sources = tree['navprop']['ros__parameters']['sources']
    assert set(sources) == {
        'angle_random_walk_deg_per_sqrt_h', 'gyro_bias_instability_dph',
        'gyro_bias_correlation_time_s', 'rate_random_walk_dph_per_sqrt_h',
        'velocity_random_walk_mps_per_sqrt_h', 'accel_bias_instability_ug',
        'accel_bias_correlation_time_s', 'accel_bias_random_walk_ug_per_sqrt_h'}
    for axis in range(3):
        for key in ('angle_random_walk_deg_per_sqrt_h', 'accel_bias_random_walk_ug_per_sqrt_h'):
            assert sources[key][axis] == pytest.approx(rows[key, axis][0], rel=1e-3)
        # the minimum of the curve lies between the white noise and the random walk
        assert 2.0 < sources['gyro_bias_correlation_time_s'][axis] < 200.0
    csv = np.genfromtxt(out / 'allan.csv', delimiter=',', names=True)
    assert csv['tau_s'][0] == pytest.approx(0.01)
    assert np.all(np.diff(csv['tau_s']) > 0)
    assert csv['clusters'][-1] >= 3
    # white gyro noise at the shortest tau: N / sqrt(tau)
    scenario = load_scenario(STATIC).static
    arw = scenario.gyro.angle_random_walk_deg_per_sqrt_h[0] * math.pi / 180 / 60
    assert csv['gyro_x_rps'][0] == pytest.approx(arw / math.sqrt(0.01), rel=0.02)
    png = (out / 'allan.png').read_bytes()
    assert png[:8] == b'\x89PNG\r\n\x1a\n' and len(png) > 20000


def test_allan_yaml_writes_every_term_and_the_identity_triad(allan_run):
    """The accelerometer bias random walk is written; the triad is an ordinary IMU's.

    allan.yaml said the bias random walk had no node parameter (it has:
    sources.accel_bias_random_walk_ug_per_sqrt_h) and left triad.matrix unset, so
    the node took the report's tilted simplex triad for an ordinary orthogonal IMU.
    """
    out, _ = allan_run
    text = (out / 'allan.yaml').read_text()
    tree = yaml.safe_load(text)['navprop']['ros__parameters']
    assert tree['triad']['matrix'] == [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    assert 'triad.matrix is the identity: an ordinary orthogonal IMU' in text
    assert 'no node parameter' not in text
    assert len(tree['sources']['accel_bias_random_walk_ug_per_sqrt_h']) == 3


def test_allan_png_legend_in_words(static_bag, tmp_path, monkeypatch):
    """The markers are explained in a legend in words, not as matplotlib codes."""
    import navprop_ros.cli.allan as cli
    figures = []
    plot = cli.plot
    monkeypatch.setattr(cli, 'plot', lambda *a, **k: figures.append(plot(*a, **k)))
    status, _, err = _run(allan_main, [static_bag, '--out', tmp_path / 'o'])
    assert status == 0, err
    gyro, accel = figures[0].axes
    for ax, white, walk in ((gyro, 'angle random walk', 'rate random walk'),
                            (accel, 'velocity random walk', 'bias random walk')):
        assert '(o' not in ax.get_title() and '(^' not in ax.get_title()
        labels = [t.get_text() for t in ax.get_legend().get_texts()]
        assert labels == ['x axis', 'y axis', 'z axis',
                          f'{white}: slope -1/2, read at tau = 1 s',
                          'bias instability: floor 0.664 B, at the minimum',
                          f'{walk}: slope +1/2, read at tau = 3 s']
        markers = [h.get_marker() for h in ax.get_legend().legend_handles[3:]]
        assert markers == ['o', 's', '^']


def test_allan_yaml_is_accepted_by_replay(allan_run, tmp_path):
    """navprop-replay takes allan.yaml as it is (with the full model it uses the terms)."""
    out, _ = allan_run
    bag = tmp_path / 'short'
    # the short scenario cut to a twentieth (36 s): the full model replays it in seconds
    assert _run(simulate_main, [SHORT, '--out', bag, '--duration-scale', 0.05])[0] == 0
    status, stdout, err = _run(replay_main, [bag, '--params', out / 'allan.yaml',
                                             '--out', tmp_path / 'replay'])
    assert status == 0, err
    full = tmp_path / 'full.yaml'
    tree = yaml.safe_load((out / 'allan.yaml').read_text())
    tree['navprop']['ros__parameters']['model'] = 'full'
    full.write_text(yaml.safe_dump(tree))
    status, _, err = _run(replay_main, [bag, '--params', full, '--out', tmp_path / 'full'])
    assert status == 0, err
    header = (tmp_path / 'full' / 'budget.csv').read_text().splitlines()[0]
    assert 'angle_random_walk' in header


def test_allan_yaml_is_accepted_by_the_node(allan_run):
    """The node starts on allan.yaml (--params-file) and exits 0 on SIGINT."""
    out, _ = allan_run
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(170 + os.getpid() % 50)
    proc = subprocess.Popen([sys.executable, '-m', 'navprop_ros.node', '--ros-args',
                             '--params-file', str(out / 'allan.yaml'), '-p', 'model:=full'],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=env, start_new_session=True)
    try:
        os.set_blocking(proc.stdout.fileno(), False)
        seen = []
        deadline = time.monotonic() + 30.0
        while not any('model full' in line for line in seen) \
                and time.monotonic() < deadline and proc.poll() is None:
            line = proc.stdout.readline()
            if line:
                seen.append(line)
            else:
                time.sleep(0.05)
        assert any('model full' in line for line in seen), ''.join(seen)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=20) == 0
    finally:
        if proc.poll() is None:
            proc.kill()


def _result(gyro: NoiseTerms, accel: NoiseTerms) -> AllanResult:
    return AllanResult(tau=np.ones(1), clusters=np.ones(1, dtype=np.int64), adev={},
                       terms={'gyro': [gyro] * 3, 'accel': [accel] * 3}, rate_hz=200.0,
                       duration_s=7200.0, samples=1440000, topic='/imu/data_raw')


def _terms(white, instability, walk):
    return NoiseTerms(white=white, white_ci=(white, white), instability=instability,
                      instability_ci=(instability, instability), random_walk=walk,
                      random_walk_ci=(walk, walk), tau_min_s=100.0, dev_min=1.0,
                      clusters_at_min=72)


def test_kalibr_units_by_hand(tmp_path):
    """Kalibr fields against values computed by hand.

    0.1 deg/sqrt(h) ARW = 2.9089e-5 rad/s/sqrt(Hz); 10 deg/h/sqrt(h) RRW =
    8.0802e-7 rad/s^2/sqrt(Hz); 0.03 m/s/sqrt(h) VRW = 5e-4 m/s^2/sqrt(Hz);
    100 ug/sqrt(h) = 1.6344e-5 m/s^3/sqrt(Hz).
    """
    gyro = _terms(0.1 * math.pi / 180 / 60, 1.0, 10.0 * math.pi / 180 / 3600 / 60)
    accel = _terms(0.03 / 60, 1.0, 100e-6 * 9.80665 / 60)
    fields = kalibr_fields(_result(gyro, accel))
    assert fields['gyroscope_noise_density'] == pytest.approx(2.908882e-5, rel=1e-6)
    assert fields['gyroscope_random_walk'] == pytest.approx(8.080228e-7, rel=1e-6)
    assert fields['accelerometer_noise_density'] == pytest.approx(5.0e-4, rel=1e-12)
    assert fields['accelerometer_random_walk'] == pytest.approx(1.634442e-5, rel=1e-6)
    path = tmp_path / 'imu_kalibr.yaml'
    write_kalibr(path, _result(gyro, accel))
    text = path.read_text()
    parsed = yaml.safe_load(text)
    assert parsed['update_rate'] == 200
    assert parsed['gyroscope_noise_density'] == pytest.approx(2.908882e-5, rel=1e-6)
    for key, unit in (('gyroscope_noise_density', 'rad/s/sqrt(Hz)'),
                      ('gyroscope_random_walk', 'rad/s^2/sqrt(Hz)'),
                      ('accelerometer_noise_density', 'm/s^2/sqrt(Hz)'),
                      ('accelerometer_random_walk', 'm/s^3/sqrt(Hz)'), ('update_rate', 'Hz')):
        line = next(x for x in text.splitlines() if x.startswith(key))
        assert f'# {unit}' in line


def test_fits_what_a_two_hour_recording_supports(tmp_path, monkeypatch):
    """A 2-h recording whose gyro curve has no minimum in reach: the rest is fitted, exit 0.

    A gyro without rate random walk flattens out past tau = 1000 s: its bias
    instability needs some 9 h. ``--fit all`` refused the whole recording ("needs
    9.10 h for bias instability"); it now fits the random walks and the
    accelerometer's instability, and says in the table and in allan.yaml which terms
    it left out and why. ``--fit instability`` still refuses (exit 2).
    """
    import navprop_ros.cli.allan as cli
    scenario = yaml.safe_load(STATIC.read_text())
    scenario['static']['imu_hz'] = 20.0  # a 2-h record at 20 Hz: the same curve, faster
    scenario['static']['gyro']['rate_random_walk_dph_per_sqrt_h'] = [0.0, 0.0, 0.0]
    (tmp_path / 'flat_gyro.yaml').write_text(yaml.safe_dump(scenario))
    bag = tmp_path / 'flat_gyro'
    assert _run(simulate_main, [tmp_path / 'flat_gyro.yaml', '--out', bag])[0] == 0
    figures = []
    plot = cli.plot
    monkeypatch.setattr(cli, 'plot', lambda *a, **k: figures.append(plot(*a, **k)))
    status, stdout, err = _run(allan_main, [bag, '--out', tmp_path / 'o'])
    assert status == 0, err
    note = re.search(r'^not fitted: gyro_bias_instability_dph and gyro_bias_correlation_time_s: '
                     r'the recording is 7200 s long: .* record at least (\d+) s', stdout,
                     re.MULTILINE)
    assert note and float(note.group(1)) > 7200, stdout
    assert 'accel_bias_instability_ug' not in stdout.split('not fitted:', 1)[1]
    text = (tmp_path / 'o' / 'allan.yaml').read_text()
    assert '# not fitted: sources.gyro_bias_instability_dph and' in text
    sources = yaml.safe_load(text)['navprop']['ros__parameters']['sources']
    assert 'gyro_bias_instability_dph' not in sources
    assert 'gyro_bias_correlation_time_s' not in sources
    for key in ('angle_random_walk_deg_per_sqrt_h', 'accel_bias_instability_ug',
                'accel_bias_correlation_time_s', 'velocity_random_walk_mps_per_sqrt_h'):
        assert len(sources[key]) == 3, key
    gyro_legend = [t.get_text() for t in figures[0].axes[0].get_legend().get_texts()]
    assert 'bias instability: floor 0.664 B, at the minimum (not fitted)' in gyro_legend
    status, _, err = _run(allan_main, [bag, '--fit', 'instability', '--out', tmp_path / 'i'])
    assert status == 2
    assert 'too short for --fit instability (gyro)' in err and 'record at least' in err
    assert not (tmp_path / 'i').exists()


def test_refuses_a_recording_too_short_for_any_term(tmp_path):
    """A minute of data fits nothing (the random walks need 100 s): exit 2."""
    bag = tmp_path / 'one_minute'
    assert _run(simulate_main, [STATIC, '--out', bag, '--duration-scale', 60 / 7200])[0] == 0
    status, _, err = _run(allan_main, [bag, '--out', tmp_path / 'o'])
    assert status == 2
    assert 'the random walks need at least 100 s' in err
    assert not (tmp_path / 'o').exists()


def test_refuses_a_moving_recording(tmp_path):
    """The real rover drives: exit 2 naming the norm, the time and the excess."""
    status, _, err = _run(allan_main, [ROVER, '--remap', 'imu:=/imu/data_raw',
                                       '--out', tmp_path / 'o'])
    assert status == 2
    assert 'not a static recording' in err and 'norm moves by' in err
    assert not (tmp_path / 'o').exists()


def test_refuses_a_bag_without_imu(tmp_path):
    """A wrong IMU topic is named, exit 2."""
    status, _, err = _run(allan_main, [ROVER, '--remap', 'imu:=/nothing',
                                       '--out', tmp_path / 'o'])
    assert status == 2 and '/nothing' in err


def test_refuses_the_moving_report_run(tmp_path):
    """bags/report_run drives straight at 80 kt: the norms hold, the x axis does not; exit 2."""
    status, _, err = _run(allan_main, [ROOT / 'bags' / 'report_run', '--out', tmp_path / 'o'])
    assert status == 2, err
    assert 'Traceback' not in err and err.strip().count('\n') == 0
    assert 'not a static recording: the accelerometer x axis moves by 0.5 m/s^2' in err
    assert not (tmp_path / 'o').exists()


def test_refuses_an_axis_without_noise(tmp_path):
    """report_run's steady 80-kt part has noise-free axes: exit 2 naming one, no traceback."""
    status, _, err = _run(allan_main, [ROOT / 'bags' / 'report_run', '--start', '100',
                                       '--out', tmp_path / 'o'])
    assert status == 2, err
    assert 'Traceback' not in err and err.strip().count('\n') == 0
    assert 'axis has no noise (its Allan deviation is 0 at every tau)' in err
    assert not (tmp_path / 'o').exists()
