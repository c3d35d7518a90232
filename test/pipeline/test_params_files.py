# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""pipeline.params reads a parameter file as rcl does: exponents, namespaces, duplicates."""

import pytest

from navprop_ros.core.errors import ConfigError
from navprop_ros.core.sensors.parameters import to_si
from navprop_ros.pipeline.params import defaults, load_params_file, node_fqn, read_params_file

EXPONENTS = """\
/**:
  ros__parameters:
    alert:
      threshold_m: 1e4
    sources:
      gyro_bias_dph: [1e-2, 1e-2, 1.0e-2]
"""

FLEET = """\
/**:
  ros__parameters:
    alert:
      threshold_m: 500.0
/robot1/navprop:
  ros__parameters:
    alert:
      threshold_m: 1000.0
/*/nav2:
  ros__parameters:
    alert:
      threshold_m: 2000.0
"""


def test_exponent_floats_are_numbers(tmp_path):
    """``1e4`` and ``1e-2`` are doubles, as in rcl; validation then takes them as given."""
    path = tmp_path / 'exponents.yaml'
    path.write_text(EXPONENTS)
    values = load_params_file(path)
    assert values['alert.threshold_m'] == 1e4
    assert values['sources.gyro_bias_dph'] == [0.01, 0.01, 0.01]
    assert to_si('sources.gyro_bias_dph', values['sources.gyro_bias_dph']) == pytest.approx(
        to_si('sources.gyro_bias_dph', [0.01] * 3))
    assert set(values) == set(defaults())


@pytest.mark.parametrize('name,namespace,threshold', [
    ('navprop', '/', 500.0), ('navprop', '/robot1', 1000.0), ('navprop', '/robot2', 500.0),
    ('nav2', '/robot2', 2000.0), ('nav2', '/', 500.0),
])
def test_sections_for_a_fleet(tmp_path, name, namespace, threshold):
    """One file for many robots: each node takes its own section after ``/**``."""
    path = tmp_path / 'fleet.yaml'
    path.write_text(FLEET)
    values = load_params_file(path, node_name=name, namespace=namespace)
    assert values['alert.threshold_m'] == threshold


def test_no_section_for_the_node_names_the_sections(tmp_path):
    """A file for other nodes only: the error names the node and the sections there are."""
    path = tmp_path / 'other.yaml'
    path.write_text('/robot1/navprop:\n  ros__parameters:\n    model: full\n')
    with pytest.raises(ConfigError, match=r"no 'navprop: ros__parameters:' section for node "
                                          r"/navprop \(sections: '/robot1/navprop'"):
        read_params_file(path)
    assert read_params_file(path, namespace='/robot1') == {'model': 'full'}


def test_duplicate_keys_are_refused_with_their_name(tmp_path):
    """A key given twice is an error naming it and its line, not the last one silently."""
    path = tmp_path / 'twice.yaml'
    path.write_text('/**:\n  ros__parameters:\n    alert:\n      threshold_m: 1.0\n'
                    '      threshold_m: 2.0\n')
    with pytest.raises(ConfigError, match=f"^{path}:5: duplicate key 'threshold_m'"):
        read_params_file(path)


def test_fully_qualified_names():
    """The root namespace gives ``/name``; others ``/ns/name``."""
    assert node_fqn() == '/navprop'
    assert node_fqn('nav2', '/robot1/') == '/robot1/nav2'
