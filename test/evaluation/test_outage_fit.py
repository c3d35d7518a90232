# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""navprop-tune --outages: the variance fit recovers known scales; the split is honest."""

import contextlib
import re
import io
from pathlib import Path

import numpy as np
import yaml

from navprop_ros.pipeline.params import load_params_file
from navprop_ros.evaluation.outage_fit import fit_scales, split_starts
from navprop_ros.cli.outages import main as outages_main
from navprop_ros.cli.tune import main as tune_main

ROOT = Path(__file__).resolve().parents[2]
ROVER = ROOT / 'test' / 'data' / 'rover_slice'
PARAMS = ROOT / 'config' / 'rover_datasheet.yaml'


def test_fit_scales_recovers_known_variances():
    """Errors drawn from 4 x a t^2 term plus 0.25 x a t^3 term: both scales within 15 %."""
    rng = np.random.default_rng(13)
    t = np.arange(1.0, 11.0)
    count = 600
    # one term quadratic in east, one cubic and anisotropic; a fixed reference term
    quad = np.einsum('s,ij->sij', (0.05 * t ** 2) ** 2, np.eye(2))
    cube = np.einsum('s,ij->sij', (0.01 * t ** 3) ** 2, np.array([[1.0, 0.3], [0.3, 0.5]]))
    terms = np.broadcast_to(np.stack([quad, cube], axis=1), (count, t.size, 2, 2, 2)).copy()
    cov_ref = np.broadcast_to(np.eye(2) * 0.05 ** 2, (count, t.size, 2, 2)).copy()
    truth = 4.0 * quad + 0.25 * cube + cov_ref[0]
    # each outage: one realisation of the drift (the same draw scaled along the outage)
    errors = np.stack([np.einsum('sij,sj->si', np.linalg.cholesky(truth),
                                 np.broadcast_to(rng.standard_normal(2), (t.size, 2)))
                       for _ in range(count)])
    scales = fit_scales(('accel_bias_x', 'gyro_bias_x'), terms, cov_ref, errors)
    assert abs(scales['accel_bias'] / 4.0 - 1.0) < 0.15, scales
    assert abs(scales['gyro_bias'] / 0.25 - 1.0) < 0.15, scales


def test_split_alternates_blocks_and_drops_straddlers():
    """Fitted and held-out outages never share a sample: straddling ones are dropped."""
    starts = np.arange(100.0, 200.0, 2.5)
    side = split_starts(starts, 10.0)
    ends = starts + 10.0
    fitted = [(a, b) for a, b, k in zip(starts, ends, side) if k == 1]
    held = [(a, b) for a, b, k in zip(starts, ends, side) if k == 0]
    assert fitted and held
    for a, b in fitted:
        assert all(b <= c or d <= a for c, d in held)
    # only block-aligned starts survive when outages overlap their neighbours
    assert np.allclose((starts[side >= 0] - 100.0) % 10.0, 0.0)
    assert np.array_equal(split_starts(np.arange(0.0, 60.0, 10.0), 10.0), [1, 0, 1, 0, 1, 0])


def test_cross_validated_fit_on_the_real_rover_is_refused_at_its_clamp(tmp_path):
    """On the real slice the fit hits a clamp: exit 2 with the figures, no file; --force writes.

    Fitted on 7 outages, judged on the other 7. A misalignment's variance
    goes to its 1e-4 bound (the levelled start leaves the fit no misalignment
    to see): the tuner refuses to write it.
    """
    out = tmp_path / 'tuned.yaml'
    argv = [str(ROVER), '--params', str(PARAMS), '--remap', 'imu:=/imu/data_raw',
            '--outages', '10', '--every', '10', '--out', str(out)]
    buf, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(err):
        status = tune_main(argv)
    assert status == 2, err.getvalue()
    assert re.search(r'misalignment_(level|azimuth): variance x 0\.0001, at its clamp',
                     err.getvalue()), err.getvalue()
    assert 'not written (--force writes it)' in err.getvalue()
    assert not out.exists()
    buf, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(err):
        status = tune_main(argv + ['--force'])
    assert status == 0, err.getvalue()
    assert 'written anyway (--force)' in err.getvalue()
    text = buf.getvalue()
    assert 'fitted half: 7 outages' in text and 'held-out half: 7 outages of 10 s' in text
    tuned = load_params_file(out)
    prior = load_params_file(PARAMS)
    assert tuned['model'] == 'full' and tuned['triad.matrix'] == prior['triad.matrix']
    assert tuned['sources.accel_bias_ug'] != prior['sources.accel_bias_ug']
    head = out.read_text().splitlines()[0]
    assert head.startswith('# navprop-tune --outages 10')
    assert yaml.safe_load(out.read_text())['navprop']['ros__parameters']['sources']


def test_nothing_tuned_writes_nothing_and_exits_1(tmp_path):
    """Every prior coefficient zero: no term to scale, 'nothing tuned', exit 1, no file."""
    tree = yaml.safe_load(PARAMS.read_text())
    sources = tree['navprop']['ros__parameters']['sources']
    for key in sources:
        sources[key] = [0.0, 0.0, 0.0]
    zero = tmp_path / 'zero.yaml'
    zero.write_text(yaml.safe_dump(tree))
    out = tmp_path / 'tuned.yaml'
    buf, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(err):
        status = tune_main([str(ROVER), '--params', str(zero), '--remap', 'imu:=/imu/data_raw',
                            '--outages', '10', '--every', '10', '--out', str(out)])
    assert status == 1, err.getvalue()
    assert f'nothing tuned: every fitted variance scale leaves the coefficients at the prior; ' \
           f'{out} not written' in buf.getvalue()
    assert not out.exists()


def test_check_runs_the_tuned_file_on_the_check_bag(tmp_path):
    """--check prints the tuned file's outages on the check bag, as navprop-outages does.

    The check bag is the fitted slice itself here (the only real recording in
    the tests): what is held to is that the check runs the tuned file, with
    the reference start and spacing of the fit, and reports the same table.
    """
    out = tmp_path / 'tuned.yaml'
    buf, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(err):
        status = tune_main([str(ROVER), '--params', str(PARAMS), '--remap', 'imu:=/imu/data_raw',
                            '--outages', '10', '--every', '10', '--check', str(ROVER),
                            '--force', '--out', str(out)])
    assert status == 0, err.getvalue()
    check = buf.getvalue().split(f'check on {ROVER} (not fitted), tuned parameters:\n')[1]
    rows = [line for line in check.splitlines() if line.startswith('reference ')]
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(io.StringIO()):
        assert outages_main([str(ROVER), '--params', str(out), '--remap', 'imu:=/imu/data_raw',
                             '--outage', '10', '--every', '10', '--start', 'reference',
                             '--out', str(tmp_path / 'o')]) == 0
    assert rows and rows == [line for line in buf.getvalue().splitlines()
                             if line.startswith('reference ')]
