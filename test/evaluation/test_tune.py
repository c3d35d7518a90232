# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""navprop-tune: recover known coefficients from a simulated bag."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from navprop_ros.core.sensors.triad import simplex_triad
from navprop_ros.core.sensors.sources import SourceCoefficients
from navprop_ros.pipeline.params import load_params_file
from navprop_ros.sim.simulate import load_scenario, simulate
from navprop_ros.cli.tune import main
from navprop_ros.evaluation.tune import collect, estimate, write_params
from navprop_ros.pipeline.params import defaults, validate

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = ROOT / 'test' / 'data' / 'tune_scenario.yaml'
PRIOR = """navprop:
  ros__parameters:
    model: report
    sources:
      misalignment_arcsec: [100.0, 100.0, 100.0]
      accel_bias_ug: [200.0, 200.0, 200.0]
      accel_scale_factor_ppm: [100.0, 100.0, 100.0]
      gyro_bias_dph: [0.1, 0.1, 0.1]
    speed:
      hold_s: 5.0
    publish_rate_hz: 0.1
"""


@pytest.fixture(scope='module')
def tune_bag(tmp_path_factory):
    """Simulate the known-coefficient bag and write the weak prior."""
    root = tmp_path_factory.mktemp('tune')
    sc = load_scenario(SCENARIO)
    simulate(sc, root / 'bag')
    (root / 'prior.yaml').write_text(PRIOR)
    truth = sc.coefficients.as_vector()
    return root, truth


def test_recovers_dominant_coefficients(tune_bag, capsys):
    """Gyro biases, misalignments and the accelerometer bias (level) within 10 %."""
    root, truth = tune_bag
    assert main([str(root / 'bag'), '--reference', 'fix', '--params', str(root / 'prior.yaml'),
                 '--out', str(root / 'tuned.yaml')]) == 0
    report = capsys.readouterr().out
    assert '16 fixes' in report
    params = load_params_file(root / 'tuned.yaml')  # the node accepts it
    got = SourceCoefficients.from_datasheet(
        misalignment_arcsec=params['sources.misalignment_arcsec'],
        accel_bias_ug=params['sources.accel_bias_ug'],
        accel_scale_factor_ppm=params['sources.accel_scale_factor_ppm'],
        gyro_bias_dph=params['sources.gyro_bias_dph'])
    for group in ('gyro_bias', 'misalignment'):
        est, ref = getattr(got, group), truth.reshape(4, 3)[
            ('misalignment', 'accel_bias', 'accel_scale_factor', 'gyro_bias').index(group)]
        # the file holds 1-sigma values: the magnitude of each (signed) estimate
        assert np.all(est >= 0)
        assert np.all(np.abs(est - np.abs(ref)) <= 0.1 * np.abs(ref)), (group, est, ref)
    # per-axis accelerometer biases are seen through their level projection only
    a_level = simplex_triad()[:2]
    params_prior = load_params_file(root / 'prior.yaml')
    a, y, r = collect(root / 'bag', params_prior, {}, 'fix')
    result = estimate(a, y, r, np.abs(SourceCoefficients.from_datasheet(
        misalignment_arcsec=[100.0] * 3, accel_bias_ug=[200.0] * 3,
        accel_scale_factor_ppm=[100.0] * 3, gyro_bias_dph=[0.1] * 3).as_vector()))
    level_est = a_level @ result.estimate[3:6]
    level_ref = a_level @ truth[3:6]
    assert np.linalg.norm(level_est - level_ref) <= 0.1 * np.linalg.norm(level_ref)
    assert result.rms_after < 0.05 * result.rms_before
    assert np.all(result.sigma[9:12] < 0.1 * np.abs(truth[9:12]))
    # the printed headline counts the terms applied, and its drift RMS "with the tuned
    # ones" is the residual of exactly those estimates (the others at zero)
    applied = np.where(result.observed, result.estimate, 0.0)
    resid = y.reshape(-1) - a.reshape(-1, 12) @ applied
    assert result.rms_applied == pytest.approx(np.sqrt(np.mean(resid ** 2)), rel=1e-12)
    assert 0 < result.observed.sum() < 12
    assert f'{result.observed.sum()} of 12 coefficients tuned' in report
    assert f'{result.rms_applied:.3f} m with the tuned ones' in report


def test_no_reference_exit_2(tmp_path):
    """A bag without fixes or INS output is refused with the topic named."""
    sc = load_scenario(SCENARIO, {'fixes': None, 'trajectory': {
        'legs': [{'heading_deg': 0.0, 'speed_kt': 80.0, 'duration_s': 60.0}]}})
    simulate(sc, tmp_path / 'nofix')
    proc = subprocess.run([sys.executable, '-m', 'navprop_ros.cli.tune', str(tmp_path / 'nofix'),
                           '--reference', 'fix'], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert 'no reference fixes: topic /fix' in proc.stderr


def test_nothing_tuned_says_so_and_writes_nothing(tmp_path, capsys):
    """Fixes too noisy for a 20-min leg's drift: no term is observed, so nothing is tuned.

    The report says so plainly, prints no estimate (none is applied), the
    file is not written and the status is 1; the drift without an estimate
    is still given.
    """
    sc = load_scenario(SCENARIO, {'trajectory': {'legs': [
        {'heading_deg': 0.0, 'speed_kt': 80.0, 'duration_s': 1200.0}]},
        'fixes': {'sigma_m': 500.0, 'sigma_up_m': 500.0, 'times_s': [300, 600, 900, 1150]}})
    simulate(sc, tmp_path / 'noisy')
    (tmp_path / 'prior.yaml').write_text(PRIOR)
    status = main([str(tmp_path / 'noisy'), '--params', str(tmp_path / 'prior.yaml'),
                   '--out', str(tmp_path / 'tuned.yaml')])
    captured = capsys.readouterr()
    assert status == 1, captured
    first = captured.out.splitlines()[0]
    assert 'nothing tuned: no coefficient is observed' in first
    assert 'with the' not in first  # no fit that is not applied
    rows = captured.out.splitlines()[2:]
    assert len(rows) == 12 and all(r.split()[1] == '-' for r in rows), captured.out
    assert 'not written' in captured.err
    assert not (tmp_path / 'tuned.yaml').exists()


def test_model_full_is_fitted_refused_when_clamped_and_checked(tune_bag, capsys):
    """A file with model: full is tuned with the full model's sensitivities, not refused.

    The simulated bag's INS is one independent navigator per segment between
    fixes, which the report model describes and the full model (one navigator
    carrying its velocity and tilt errors across fixes) does not: its fit runs
    into the clamps, so it is refused with the figures (exit 2, no file);
    ``--force`` writes it, with model: full. ``--check`` prints each bag's drift
    with exactly the applied estimates (the fitted bag here: the headline's figure).
    """
    root, _ = tune_bag
    full = root / 'full.yaml'
    full.write_text(PRIOR.replace('model: report', 'model: full'))
    argv = [str(root / 'bag'), '--params', str(full), '--check', str(root / 'bag'),
            '--out', str(root / 'tuned_full.yaml')]
    assert main(argv) == 2
    out = capsys.readouterr()
    assert 'at its clamp (20x the prior)' in out.err and 'not written' in out.err
    assert not (root / 'tuned_full.yaml').exists()
    assert main(argv + ['--force']) == 0
    out = capsys.readouterr()
    head = out.out.splitlines()[0]
    with_tuned = head.split('m without, ')[1].split(' m with')[0]
    assert f'check on {root / "bag"} (not fitted): 16 fixes' in out.out
    assert f'{with_tuned} m with the fitted coefficients' in out.out
    assert load_params_file(root / 'tuned_full.yaml')['model'] == 'full'


def test_implausible_fix_fit_is_refused(tune_bag, capsys):
    """A prior ten times too small makes the fitted gyro biases implausible: exit 2, no file."""
    root, _ = tune_bag
    small = root / 'small.yaml'
    small.write_text(PRIOR.replace('gyro_bias_dph: [0.1, 0.1, 0.1]',
                                   'gyro_bias_dph: [0.005, 0.005, 0.005]'))
    status = main([str(root / 'bag'), '--params', str(small), '--out', str(root / 'no.yaml')])
    err = capsys.readouterr().err
    assert status == 2
    assert 'gyro_bias_x:' in err and 'x the prior (more than 10x)' in err
    assert not (root / 'no.yaml').exists()


def test_a_fitted_source_is_written_as_a_point(tmp_path):
    """A fit above the file's upper end writes the fit and drops the interval, not a refusal."""
    params = validate({**defaults(), 'sources.accel_bias_ug_max': [80.0, 80.0, 80.0]})
    fitted = SourceCoefficients.from_datasheet(accel_bias_ug=(200.0, 200.0, 200.0)).as_vector()
    write_params(tmp_path / 'tuned.yaml', params, fitted)
    got = load_params_file(tmp_path / 'tuned.yaml')
    assert got['sources.accel_bias_ug'] == pytest.approx([200.0] * 3)
    assert got['sources.accel_bias_ug_max'] == [0.0] * 3
