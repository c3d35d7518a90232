# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""pipeline.rcl_yaml against the real rcl parser, as rclpy hands a node its file.

The truth is rclpy itself: a Context initialised with ``--params-file`` and a
node that declares every override, so each value and type here is what the
live node receives. The cases are those of rcl's ``get_value`` (bools,
``strtol`` base 0, ``strtod``, the ``.inf``/``.nan`` spellings, quoting) and
C's own corners (octal, ``08``, int64 overflow, range errors), the section
matching (``/**``, ``/*``, namespaces, plain names), and what rcl refuses.
"""

import math

from hypothesis import given, HealthCheck, settings, strategies as st
import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node
import yaml

from navprop_ros.core.errors import ConfigError
from navprop_ros.pipeline.rcl_yaml import (MAX_BYTES, matches_node, node_parameters,
                                           parse_rcl_yaml, rcl_scalar, read_rcl_yaml)

# rclpy's own parameters, not the file's
_ROS_OWN = {'use_sim_time', 'start_type_description_service'}

SCALARS = [
    # bools: the exact spellings rcl lists, and near misses that stay strings
    'true', 'True', 'TRUE', 'yes', 'Yes', 'YES', 'y', 'Y', 'on', 'On', 'ON',
    'false', 'False', 'FALSE', 'no', 'No', 'NO', 'n', 'N', 'off', 'Off', 'OFF', 'tRUE', 'oN',
    # integers: strtol base 0
    '0', '50', '-7', '+7', '017', '0x1F', '-0x10', '9223372036854775807',
    '-9223372036854775808', '9223372036854775808', '08', '0x',
    # doubles: strtod, the noise densities as users write them
    '1e4', '1.0e6', '1e-2', '-2.5E-3', '.5', '5.', '1e', 'inf', '-Infinity', 'nan', 'INF',
    '0x1p3', '0x1.8p1', '1e400', '1e-400', '1e-310', '0e-999', '0.0', '-0.0',
    '.nan', '.NaN', '.NAN', '.inf', '+.Inf', '-.INF', '.Nan',
    # strings
    'null', '~', 'full', 'imu', '/imu/data', 'a b', '1_000', '1,5',
]


def _rclpy_values(text: str, tmp_path, *, name: str = 'navprop', namespace: str = '/'):
    """Return ``{parameter: (type name, value)}`` that rclpy gives the node for this file."""
    path = tmp_path / 'params.yaml'
    path.write_text(text)
    context = Context()
    rclpy.init(args=['navprop', '--ros-args', '--params-file', str(path)], context=context)
    try:
        node = Node(name, namespace=namespace, context=context,
                    automatically_declare_parameters_from_overrides=True)
        try:
            return {key: (p.type_.name, p.value)
                    for key, p in node.get_parameters_by_prefix('').items()
                    if key not in _ROS_OWN}
        finally:
            node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def _rcl_refuses(text: str, tmp_path) -> bool:
    """Whether rclpy refuses to start a node with this file."""
    try:
        _rclpy_values(text, tmp_path)
    except Exception:  # noqa: BLE001 - rclpy raises its binding's RCLError, a private name
        return True
    return False


_TYPE_NAMES = {bool: 'BOOL', int: 'INTEGER', float: 'DOUBLE', str: 'STRING'}


def _ours(value):
    """Return our value as rclpy names its type."""
    if isinstance(value, list):
        return _TYPE_NAMES[type(value[0])] + '_ARRAY', value
    return _TYPE_NAMES[type(value)], value


def _same(got, expected) -> bool:
    """Equal types and values, NaN equal to NaN."""
    (t1, v1), (t2, v2) = got, expected
    if t1 != t2:
        return False
    both = zip(v1, v2) if isinstance(v1, list) else [(v1, v2)]
    return all((isinstance(a, float) and math.isnan(a) and math.isnan(b)) or a == b
               for a, b in both)


def _file(entries: dict[str, str]) -> str:
    lines = ['/**:', '  ros__parameters:']
    lines += [f'    {key}: {text}' for key, text in entries.items()]
    return '\n'.join(lines) + '\n'


def test_scalars_typed_as_rcl_types_them(tmp_path):
    """Every case of rcl's get_value and C's number parsing: the same type and value."""
    entries = {f'p{i}': text for i, text in enumerate(SCALARS)}
    entries.update({f'q{i}': f"'{text}'" for i, text in enumerate(SCALARS[:8])})
    text = _file(entries)
    truth = _rclpy_values(text, tmp_path)
    (section,) = parse_rcl_yaml(text)
    mismatched = {key: (entries[key], _ours(section.parameters[key]), truth[key])
                  for key in entries if not _same(_ours(section.parameters[key]), truth[key])}
    assert not mismatched
    assert set(section.parameters) == set(truth)


# number-like plain scalars: digits, signs, points, exponents, hex and word letters
_NUMBERISH = st.text(alphabet='0123456789.eE+-xXpPaAfFinINtyYoOsS_', min_size=1, max_size=12)


def _plain_scalar(text: str) -> bool:
    """Whether YAML reads ``text`` back as this plain scalar (not a list, mapping, comment)."""
    try:
        events = list(yaml.parse(f'k: {text}\n', Loader=yaml.SafeLoader))
    except yaml.YAMLError:
        return False
    scalars = [e for e in events if isinstance(e, yaml.ScalarEvent)]
    return len(events) == 8 and len(scalars) == 2 and scalars[1].value == text


@settings(max_examples=8, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(_NUMBERISH.filter(_plain_scalar), min_size=1, max_size=80, unique=True))
def test_random_number_like_scalars_agree_with_rcl(tmp_path, texts):
    """Random strings of number characters: our typing is rcl's, value and type."""
    entries = {f'p{i}': text for i, text in enumerate(texts)}
    text = _file(entries)
    truth = _rclpy_values(text, tmp_path)
    (section,) = parse_rcl_yaml(text)
    for key, source in entries.items():
        assert _same(_ours(section.parameters[key]), truth[key]), (source, truth[key])


def test_arrays_of_one_type(tmp_path):
    """Sequences: doubles written with exponents, ints, bools and strings, as rcl types them."""
    entries = {'d': '[1e-2, 1e-2, 1e-2]', 'i': '[50, 50, 50]', 'b': '[true, no]',
               's': "['a', b]", 'm': '[1.0, 2.5e3, .5]'}
    text = _file(entries)
    truth = _rclpy_values(text, tmp_path)
    (section,) = parse_rcl_yaml(text)
    assert {k: _ours(v) for k, v in section.parameters.items()} == truth


SECTIONS = """\
/**:
  ros__parameters:
    everywhere: 1
navprop:
  ros__parameters:
    plain: 1
/navprop:
  ros__parameters:
    rooted: 1
/robot1/navprop:
  ros__parameters:
    robot1: 1
/*/navprop:
  ros__parameters:
    one_level: 1
/**/navprop:
  ros__parameters:
    any_level: 1
/robot1/*:
  ros__parameters:
    robot1_any_node: 1
robot2:
  navprop:
    ros__parameters:
      nested_robot2: 1
nav2:
  ros__parameters:
    renamed: 1
"""


@pytest.mark.parametrize('name,namespace', [
    ('navprop', '/'), ('navprop', '/robot1'), ('navprop', '/robot2'), ('navprop', '/a/b'),
    ('nav2', '/'), ('nav2', '/robot1'), ('other', '/'),
])
def test_sections_match_the_node_as_rclpy_matches_them(tmp_path, name, namespace):
    """Exact names, plain names, ``/*``, ``/**``, namespaces and nesting: rclpy's set."""
    truth = _rclpy_values(SECTIONS, tmp_path, name=name, namespace=namespace)
    fqn = namespace.rstrip('/') + '/' + name
    ours = node_parameters(parse_rcl_yaml(SECTIONS), fqn)
    assert {k: _ours(v) for k, v in ours.items()} == truth


@pytest.mark.parametrize('text', [
    _file({'m': '[1, 2.5]'}),            # a sequence of mixed types
    _file({'a': '&x 1', 'b': '*x'}),     # aliases
    '/**:\n  ros__parameters:\n    a:\n',  # no value
    'ros__parameters:\n  a: 1\n',        # no node name
    '/**:\n  a: 1\n',                     # a value before ros__parameters
])
def test_what_rcl_refuses_is_refused(tmp_path, text):
    """A file the live node cannot start with is a ConfigError here too, with the line."""
    assert _rcl_refuses(text, tmp_path)
    with pytest.raises(ConfigError, match=r'^<string>:\d+: '):
        parse_rcl_yaml(text)


@pytest.mark.parametrize('text,message', [
    ('/**:\n  ros__parameters:\n    a: 1\n    a: 2\n', "duplicate key 'a'"),
    ('/**:\n  ros__parameters:\n    a.b: 1\n    a:\n      b: 2\n', "'a.b' given twice"),
    (_file({'e': '[]'}), 'empty sequence'),
    (_file({'n': '[[1], [2]]'}), 'scalars only'),
    ('/**:\n  ros__parameters:\n    a: 1\n---\n/**:\n  ros__parameters:\n    b: 1\n',
     'more than one YAML document'),
])
def test_stricter_than_rcl_where_rcl_resolves_silently(tmp_path, text, message):
    """A parameter given twice (rcl keeps the last), empty or nested sequences: refused."""
    with pytest.raises(ConfigError, match=message):
        parse_rcl_yaml(text)


def test_alias_bomb_is_refused_at_once(tmp_path):
    """A billion-laughs file is refused at its first alias, before any expansion."""
    lines = ['a0: &a0 ["x", "x", "x", "x", "x", "x", "x", "x", "x"]']
    lines += [f'a{k}: &a{k} [' + ', '.join([f'*a{k - 1}'] * 9) + ']' for k in range(1, 10)]
    with pytest.raises(ConfigError, match='aliases are not supported'):
        parse_rcl_yaml('\n'.join(lines) + '\n')


def test_file_errors_name_the_file(tmp_path):
    """Missing, too large and non-UTF-8 files are ConfigErrors that start with the path."""
    missing = tmp_path / 'missing.yaml'
    with pytest.raises(ConfigError, match=f'^{missing}: cannot read'):
        read_rcl_yaml(missing)
    large = tmp_path / 'large.yaml'
    large.write_text('#' * (MAX_BYTES + 1))
    with pytest.raises(ConfigError, match=f'^{large}: larger than'):
        read_rcl_yaml(large)
    latin = tmp_path / 'latin.yaml'
    latin.write_bytes('/**:\n  ros__parameters:\n    frame: "caf\xe9"\n'.encode('latin-1'))
    with pytest.raises(ConfigError, match=f'^{latin}: not UTF-8'):
        read_rcl_yaml(latin)


def test_deep_nesting_is_an_error_not_a_crash():
    """A thousand nested mappings: a ConfigError, not a RecursionError."""
    text = ''.join(f'{"  " * k}k{k}:\n' for k in range(1000)) + '  ' * 1000 + 'v: 1\n'
    with pytest.raises(ConfigError, match='nested deeper'):
        parse_rcl_yaml(text)


def test_scalar_rules_in_isolation():
    """The rules by themselves: quoting keeps strings; the C number corners."""
    assert rcl_scalar('1e4', quoted=True) == '1e4'
    assert rcl_scalar('017', quoted=False) == 15
    assert rcl_scalar('08', quoted=False) == 8.0
    assert rcl_scalar('1e400', quoted=False) == '1e400'
    assert matches_node('/**', '/any/depth/navprop')
    assert not matches_node('/*/navprop', '/navprop')


@pytest.mark.parametrize('values', [
    {'a': '&x 1.5', 'b': '&y [1, 2]', 'c': '&z plain'},  # anchors without aliases: ignored
    {'long': '9' * 5000, 'zeros': '0' * 40 + '17', 'hex': '0x' + '0' * 30 + 'ff',
     'wide': '1' * 30, 'negative': '-' + '9' * 400},   # digits beyond int64, never int()
])
def test_anchors_and_long_numbers_read_as_rcl_reads_them(tmp_path, values):
    """An anchor alone is accepted and ignored as in rcl; long integers typed as rcl types them."""
    text = _file(values)
    truth = _rclpy_values(text, tmp_path)
    ours = node_parameters(parse_rcl_yaml(text), '/navprop')
    assert {k: _ours(v) for k, v in ours.items()} == truth
