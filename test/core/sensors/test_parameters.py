# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""One declaration per parameter: the README, the shipped files and the SI conversion agree."""

import math
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from navprop_ros.core.errors import ConfigError
from navprop_ros.core.models.full_model import FullModelConfig
from navprop_ros.core.sensors.parameters import DECLARATIONS, declaration, markdown_row
from navprop_ros.core.sensors.sources import SourceCoefficients
from navprop_ros.core.truth.strapdown import sample_imu_errors
from navprop_ros.pipeline.params import defaults, load_params_file, validate

ROOT = Path(__file__).resolve().parents[3]
_ROW = re.compile(r'^\| `([a-z0-9_.]+)` \|')


def _readme_rows() -> dict[str, list[str]]:
    rows: dict[str, list[str]] = {}
    text = (ROOT / 'README.md').read_text()
    section = text[text.index('### Parameters ('):]
    section = section[:section.index('\n## ')]
    for line in section.splitlines():
        match = _ROW.match(line)
        if match:
            assert match.group(1) not in rows, f'{match.group(1)} listed twice'
            rows[match.group(1)] = [c.strip() for c in line.strip('|').split('|')]
    return rows


def test_readme_table_lists_every_declared_parameter_with_its_default_unit_and_range():
    """Name, default, unit and range of each row are the declaration's; no row is missing.

    An upper end (``sources.<name>_max``) is named in its lower end's row.
    """
    rows = _readme_rows()
    declared = [d.name for d in DECLARATIONS if not d.upper_end_of]
    for upper in (d for d in DECLARATIONS if d.upper_end_of):
        assert f'`{upper.name}`' in rows[upper.upper_end_of][4], upper.name
    missing = [name for name in declared if name not in rows]
    assert not missing, f'README lacks {missing}: paste `python -m navprop_ros.pipeline.params`'
    assert sorted(rows) == sorted(declared), set(rows) - set(declared)
    for decl in (d for d in DECLARATIONS if not d.upper_end_of):
        want = [c.strip() for c in markdown_row(decl).strip('|').split('|')]
        assert rows[decl.name][:4] == want[:4], decl.name
    # spot checks against the numbers a user reads, written out here
    assert rows['alert.threshold_m'][1:4] == ['`5556`', 'm', '[0.001, 1e+08]']
    assert rows['publish_rate_hz'][1:4] == ['`1`', 'Hz', '[0.01, 100]']
    assert rows['sources.gyro_bias_dph'][1:4] == ['`[0.01, 0.01, 0.01]`', 'deg/h', '[0, 3600]']


def test_shipped_navprop_yaml_holds_every_parameter_at_its_default():
    """config/navprop.yaml: every declared key but the computed triad, each at the default."""
    tree = yaml.safe_load((ROOT / 'config' / 'navprop.yaml').read_text())

    def flat(node, prefix=''):
        for key, value in node.items():
            if isinstance(value, dict):
                yield from flat(value, f'{prefix}{key}.')
            else:
                yield f'{prefix}{key}'
    names = set(flat(tree['navprop']['ros__parameters']))
    assert names == {d.name for d in DECLARATIONS} - {'triad.matrix'}
    assert load_params_file(ROOT / 'config' / 'navprop.yaml') == validate(defaults())


def test_jackal_yaml_sets_heading_from_imu_and_speed_from_odom():
    """The file the README names for the Jackal bag."""
    values = load_params_file(ROOT / 'config' / 'jackal.yaml')
    assert values['heading.source'] == 'imu' and values['speed.source'] == 'odom'


# datasheet unit -> SI, written out independently of navprop_ros.core.sensors.units
_RAD_PER_DEG = math.pi / 180.0
_FACTORS = {
    'sources.misalignment_arcsec': _RAD_PER_DEG / 3600.0,
    'sources.accel_bias_ug': 9.80665e-6,
    'sources.accel_scale_factor_ppm': 1e-6,
    'sources.gyro_bias_dph': _RAD_PER_DEG / 3600.0,
    'sources.gyro_scale_factor_ppm': 1e-6,
    'sources.angle_random_walk_deg_per_sqrt_h': _RAD_PER_DEG / 60.0,
    'sources.velocity_random_walk_mps_per_sqrt_h': 1.0 / 60.0,
    'sources.gyro_bias_instability_dph': _RAD_PER_DEG / 3600.0,
    'sources.accel_bias_instability_ug': 9.80665e-6,
    'sources.rate_random_walk_dph_per_sqrt_h': _RAD_PER_DEG / 3600.0 / 60.0,
    'sources.accel_bias_random_walk_ug_per_sqrt_h': 9.80665e-6 / 60.0,
    'sources.accel_bias_temp_coeff_ug_per_degc': 9.80665e-6,
    'sources.gyro_bias_temp_coeff_dph_per_degc': _RAD_PER_DEG / 3600.0,
    'position.latitude_deg': _RAD_PER_DEG,
    'sources.initial_velocity_mps': 1.0,
}


@pytest.mark.parametrize('name', sorted(_FACTORS))
def test_declared_si_factor(name):
    """Each declared factor is the unit's definition."""
    assert declaration(name).si_factor == pytest.approx(_FACTORS[name], rel=1e-12)


def test_core_configs_and_the_simulator_convert_with_the_declared_factors():
    """SourceCoefficients, FullModelConfig and sample_imu_errors: one factor per source."""
    values = {'misalignment_arcsec': [1.0, 2.0, 3.0], 'accel_bias_ug': [4.0, 5.0, 6.0],
              'accel_scale_factor_ppm': [7.0, 8.0, 9.0], 'gyro_bias_dph': [0.1, 0.2, 0.3]}
    want = np.concatenate([np.array(v) * _FACTORS[f'sources.{k}'] for k, v in values.items()])
    np.testing.assert_allclose(SourceCoefficients.from_datasheet(**values).as_vector(), want,
                               rtol=1e-12)
    cfg = FullModelConfig(**values, gyro_scale_factor_ppm=(1.0, 1.0, 1.0),
                          rate_random_walk_dph_per_sqrt_h=(0.5, 0.5, 0.5),
                          accel_bias_random_walk_ug_per_sqrt_h=(2.0, 2.0, 2.0))
    np.testing.assert_allclose(cfg.constants_si()[:12], want, rtol=1e-12)
    errors = sample_imu_errors(cfg, 4, np.random.default_rng(5))
    z = np.random.default_rng(5).standard_normal((4, 3))  # the first draw: misalignment
    np.testing.assert_allclose(errors.misalignment,
                               z * np.array(values['misalignment_arcsec'])
                               * _FACTORS['sources.misalignment_arcsec'], rtol=1e-12)
    np.testing.assert_allclose(errors.gyro_rw, 0.5 * _FACTORS[
        'sources.rate_random_walk_dph_per_sqrt_h'], rtol=1e-12)
    np.testing.assert_allclose(errors.accel_rw, 2.0 * _FACTORS[
        'sources.accel_bias_random_walk_ug_per_sqrt_h'], rtol=1e-12)
    assert errors.initial_velocity is None  # not configured: nothing drawn for it
    with_iv = sample_imu_errors(FullModelConfig(**values, initial_velocity_mps=(0.1, 0.2, 0.3)),
                                4, np.random.default_rng(5))
    np.testing.assert_array_equal(with_iv.misalignment, errors.misalignment)
    z = np.random.default_rng(5).standard_normal((8, 4, 3))[7]  # the eighth draw: last
    np.testing.assert_allclose(with_iv.initial_velocity, z * [0.1, 0.2, 0.3], rtol=1e-12)


def test_integers_accepted_for_floats_then_range_checked():
    """threshold_m: 1000 and [50, 50, 50] are floats; -1 meets the range, not a type error."""
    values = validate({'alert.threshold_m': 1000, 'sources.accel_bias_ug': [50, 50, 50]})
    assert values['alert.threshold_m'] == 1000.0 and isinstance(values['alert.threshold_m'], float)
    assert all(isinstance(v, float) for v in values['sources.accel_bias_ug'])
    with pytest.raises(ConfigError, match=r'^alert.threshold_m: -1 is below the minimum 0.001$'):
        validate({'alert.threshold_m': -1})
    with pytest.raises(ConfigError, match=r'^propagation_substeps: expected an integer'):
        validate({'propagation_substeps': 2.5})


def test_negative_sigma_refused_with_the_key_and_the_reason():
    """A 1-sigma is a magnitude."""
    with pytest.raises(ConfigError, match=r'^sources.gyro_bias_dph\[0\]: -0.01 is negative; '
                                          r'a 1-sigma must be >= 0$'):
        validate({'sources.gyro_bias_dph': [-0.01, 0.01, 0.01]})
    # a correlation time is not a sigma: its own minimum speaks
    with pytest.raises(ConfigError, match=r'below the minimum 1$'):
        validate({'sources.gyro_bias_correlation_time_s': [0.5, 1.0, 1.0]})


def test_renamed_key_refused_with_its_replacement(tmp_path):
    """alert.use_envelope is alert.quantity now: a file with the old key is told the new one."""
    message = (r"^alert.use_envelope: renamed: use alert.quantity: 'bound' \(was use_envelope: "
               r"true\) or 'radius' \(was false\)$")
    with pytest.raises(ConfigError, match=message):
        validate({'alert.use_envelope': True})
    path = tmp_path / 'old.yaml'
    path.write_text('navprop:\n  ros__parameters:\n    alert:\n      use_envelope: false\n')
    with pytest.raises(ConfigError, match=message.replace('^', '^' + re.escape(f'{path}: '))):
        load_params_file(path)
    assert validate({'alert.quantity': 'radius'})['alert.quantity'] == 'radius'
    with pytest.raises(ConfigError, match=r"^alert.quantity: 'envelope' is not one of"):
        validate({'alert.quantity': 'envelope'})


def test_core_config_defaults_are_the_declared_defaults():
    """EngineConfig(), AlertConfig() and FullModelConfig()'s options: the parameters' defaults."""
    from navprop_ros.core.engine.config import AlertConfig, EngineConfig
    from navprop_ros.pipeline.params import engine_config, full_model_config

    values = validate({})
    assert values['model'] == 'full'
    assert all(values[f'full.{switch}'] for switch in ('earth_rate', 'coriolis', 'transport_rate'))
    built, default = engine_config(values), EngineConfig()
    # the default model is the full one; a bare EngineConfig() drives the report model
    assert built.model_factory is not None and default.model_factory is None
    assert default.alert == built.alert == AlertConfig()
    assert AlertConfig().threshold_m == 5556.0
    for name in ('publish_rate_hz', 'substeps', 'fix_default_sigma_m', 'max_dt_s',
                 'speed_hold_s', 'speed_max_mps', 'heading_from_imu'):
        assert getattr(default, name) == getattr(built, name), name
    np.testing.assert_array_equal(default.coefficients.as_vector(),
                                  built.coefficients.as_vector())
    np.testing.assert_array_equal(default.mat_bs, built.mat_bs)
    np.testing.assert_array_equal(default.mat_bi, built.mat_bi)
    full, bare = full_model_config(values), FullModelConfig()
    assert full.earth_model == 'wgs84'
    for name in ('latitude_deg', 'altitude_m', 'earth_rate', 'coriolis', 'transport_rate',
                 'vertical_mode', 'baro_sigma_m', 'alignment_mode', 'calibration_temperature_c',
                 'gyro_bias_correlation_time_s', 'accel_bias_correlation_time_s'):
        assert getattr(full, name) == getattr(bare, name), name


def test_core_configs_refuse_with_the_declared_ranges():
    """The core's limits are the parameters' (publish_rate_hz at most 100, as the node)."""
    from navprop_ros.core.engine.config import AlertConfig, EngineConfig

    with pytest.raises(ConfigError, match=r'^publish_rate_hz: 200 is above the maximum 100$'):
        EngineConfig(publish_rate_hz=200.0)
    with pytest.raises(ConfigError, match=r'^alert.hysteresis: 0.7 is above the maximum 0.5$'):
        AlertConfig(hysteresis=0.7)
    with pytest.raises(ConfigError, match=r'^alert.warn_before_s: 800 exceeds '
                                          r'alert.lookahead_s = 700$'):
        AlertConfig(lookahead_s=700.0, warn_before_s=800.0)


def test_fix_mode_filter_needs_the_full_model():
    """fix.mode: filter is refused with model: report, accepted with model: full (the default)."""
    with pytest.raises(ConfigError, match='fix.mode: filter needs model: full'):
        validate({'fix.mode': 'filter', 'model': 'report'})
    assert validate({'fix.mode': 'filter'})['fix.mode'] == 'filter'
    assert validate({'fix.mode': 'filter', 'model': 'full'})['fix.mode'] == 'filter'
    with pytest.raises(ConfigError, match='fix.mode'):
        validate({'fix.mode': 'snap'})
