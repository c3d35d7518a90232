# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""launch/navprop.launch.py: its arguments, and the node it describes run for real.

launch and launch_ros have no wheel here, so the file is run against
stand-ins that record what it builds (with launch's signatures: an
argument's default and description are keywords), every argument must be
declared with a default and a description and be used, and the node it
describes is started the way launch_ros starts it (``--ros-args -r
__node:= -r __ns:= --params-file -p ... -r from:=to``). The real node's
subscriptions, asked of the ROS graph, are then the topics the arguments
name, in the namespace.
"""

import importlib.util
import os
import subprocess
import sys
import time
import types
from pathlib import Path

import pytest
import rclpy

from navprop_ros.messages.roles import ROLES

ROOT = Path(__file__).resolve().parents[2]
LAUNCH = ROOT / 'launch' / 'navprop.launch.py'


class LaunchConfiguration:
    """Stand-in of ``launch.substitutions.LaunchConfiguration``."""

    def __init__(self, variable_name):
        self.name = variable_name


class DeclareLaunchArgument:
    """Stand-in of ``launch.actions.DeclareLaunchArgument``: default and description required."""

    def __init__(self, name, *, default_value, description, choices=None):
        assert isinstance(default_value, str) and description.strip(), name
        self.name, self.default, self.description = name, default_value, description


class LaunchDescription:
    """Stand-in of ``launch.LaunchDescription``."""

    def __init__(self, initial_entities=None):
        self.entities = list(initial_entities or [])


class Node:
    """Stand-in of ``launch_ros.actions.Node``: the keywords it was given."""

    def __init__(self, *, executable, package=None, name=None, namespace='', parameters=None,
                 remappings=None, output='log', arguments=None, ros_arguments=None):
        self.package, self.executable, self.name = package, executable, name
        self.namespace, self.parameters = namespace, parameters or []
        self.remappings, self.arguments = remappings or [], arguments or []


def _module(name, **attrs):
    module = types.ModuleType(name)
    module.__dict__.update(attrs)
    return module


@pytest.fixture
def description(monkeypatch):
    """Return the launch file's arguments (by name) and its node, built on the stand-ins."""
    stand_ins = {
        'launch': _module('launch', LaunchDescription=LaunchDescription),
        'launch.actions': _module('launch.actions', DeclareLaunchArgument=DeclareLaunchArgument),
        'launch.substitutions': _module('launch.substitutions',
                                        LaunchConfiguration=LaunchConfiguration),
        'launch_ros': _module('launch_ros'),
        'launch_ros.actions': _module('launch_ros.actions', Node=Node),
        'ament_index_python': _module('ament_index_python'),
        # the installed share directory holds config/ as the repository does (setup.py)
        'ament_index_python.packages': _module(
            'ament_index_python.packages',
            get_package_share_directory=lambda package: str(ROOT)),
    }
    for name, module in stand_ins.items():
        monkeypatch.setitem(sys.modules, name, module)
    spec = importlib.util.spec_from_file_location('navprop_launch', LAUNCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    entities = module.generate_launch_description().entities
    arguments = {e.name: e for e in entities if isinstance(e, DeclareLaunchArgument)}
    nodes = [e for e in entities if isinstance(e, Node)]
    assert len(arguments) + len(nodes) == len(entities) and len(nodes) == 1
    return arguments, nodes[0]


def _configurations(value):
    """Yield every LaunchConfiguration inside ``value`` (lists, tuples, dicts)."""
    if isinstance(value, LaunchConfiguration):
        yield value.name
    elif isinstance(value, dict):
        for item in value.values():
            yield from _configurations(item)
    elif isinstance(value, (list, tuple)):
        for item in value:
            yield from _configurations(item)


def test_every_argument_has_a_default_a_description_and_is_used(description):
    """Namespace, parameter file, sim time and one argument per input, each used by the node."""
    arguments, node = description
    used = set(_configurations([node.namespace, node.parameters, node.remappings]))
    assert used == set(arguments)
    assert {'namespace', 'params_file', 'use_sim_time'} <= set(arguments)
    # every input of the node is remapped, by an argument of its own
    remapped = {source: target.name for source, target in node.remappings}
    assert remapped == {role: f'{role}_topic' for role in ROLES}
    assert arguments['namespace'].default == '' and node.name == 'navprop'
    assert Path(arguments['params_file'].default) == ROOT / 'config' / 'navprop.yaml'


def _resolve(value, given, arguments):
    if isinstance(value, LaunchConfiguration):
        return given.get(value.name, arguments[value.name].default)
    return value


def _command(node, arguments, given):
    """Return the node's command line as launch_ros builds it for ``name:=value`` ``given``."""
    args = ['--ros-args', '-r', f'__node:={node.name}']
    namespace = _resolve(node.namespace, given, arguments)
    if namespace:
        args += ['-r', f'__ns:=/{namespace.strip("/")}']
    for entry in node.parameters:
        if isinstance(entry, dict):
            for key, value in entry.items():
                args += ['-p', f'{key}:={_resolve(value, given, arguments)}']
        else:
            args += ['--params-file', _resolve(entry, given, arguments)]
    for source, target in node.remappings:
        args += ['-r', f'{source}:={_resolve(target, given, arguments)}']
    return [sys.executable, '-m', 'navprop_ros.node', *args]


def _subscriptions(cmd, domain, namespace):
    """Run the node by ``cmd`` on ``domain``; return its subscribed topics (from the graph)."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, start_new_session=True)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    helper = rclpy.create_node('launch_probe', context=context)
    try:
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline and proc.poll() is None:
            try:
                subs = dict(helper.get_subscriber_names_and_types_by_node('navprop', namespace))
            except rclpy.node.NodeNameNonExistentError:
                subs = {}
            if subs:
                time.sleep(0.5)  # every subscription of the node announced
                return dict(helper.get_subscriber_names_and_types_by_node('navprop', namespace))
            time.sleep(0.1)
        proc.kill()
        raise AssertionError('node not seen: ' + proc.communicate()[0])
    finally:
        if proc.poll() is None:
            proc.terminate()
            proc.wait(timeout=20)
        helper.destroy_node()
        rclpy.try_shutdown(context=context)


def test_default_launch_subscribes_to_the_former_topics(description):
    """No arguments: /imu/data, /heading and /speed, as the hard-coded remappings were."""
    arguments, node = description
    subs = _subscriptions(_command(node, arguments, {}), 60 + os.getpid() % 60, '/')
    assert {'/imu/data', '/heading', '/speed'} <= set(subs) <= {
        '/imu/data', '/heading', '/speed', '/twist', '/odom', '/temperature', '/fix'}
    assert subs['/imu/data'] == ['sensor_msgs/msg/Imu']


def test_namespace_params_file_and_topics_from_the_arguments(description, tmp_path):
    """namespace:=robot1, a /** file, imu and heading topics given: the node takes them."""
    arguments, node = description
    params = tmp_path / 'robot1.yaml'
    params.write_text('/**:\n  ros__parameters:\n    alert.threshold_m: 1e4\n')
    given = {'namespace': 'robot1', 'params_file': str(params),
             'imu_topic': '/robot1/imu/raw', 'heading_topic': 'compass_hdg'}
    subs = _subscriptions(_command(node, arguments, given), 60 + (os.getpid() + 1) % 60,
                          '/robot1')
    assert {'/robot1/imu/raw', '/robot1/compass_hdg', '/robot1/speed'} <= set(subs)
    assert not any(topic.startswith(('/imu', '/heading', '/speed')) for topic in subs)
