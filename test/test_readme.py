# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""What the README tells a new user holds: the colcon path, the demo bag's fix, the files."""

import re
from pathlib import Path

from rosbags.highlevel import AnyReader

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / 'README.md').read_text()


def test_colcon_executable_path_is_where_ament_installs_it():
    """install/navprop_ros/lib/navprop_ros/navprop_node: setup.cfg's script dir, setup.py's name."""
    assert 'install/navprop_ros/lib/navprop_ros/navprop_node --ros-args' in README
    assert re.search(r'^install_scripts=\$base/lib/navprop_ros$',
                     (ROOT / 'setup.cfg').read_text(), re.M)
    entry = "'navprop_node = navprop_ros.node.main:main_exit'"
    assert entry in (ROOT / 'setup.py').read_text()
    assert 'ros2 run navprop_ros navprop_node' in README


def test_report_run_has_one_fix_at_94_min():
    """The README's 'one reference fix at 94 min' of bags/report_run, read from the bag."""
    assert 'one reference fix at 94 min' in README
    with AnyReader([ROOT / 'bags' / 'report_run']) as reader:
        conns = [c for c in reader.connections if c.topic == '/fix']
        times = [t for _, t, _ in reader.messages(connections=conns)]
        start = reader.start_time
    assert len(times) == 1
    assert abs((times[0] - start) * 1e-9 / 60.0 - 94.0) < 0.5


def test_named_files_exist():
    """Every config/ file and make target the README names is shipped."""
    for name in set(re.findall(r'config/[\w/]+\.(?:yaml|json)', README)):
        assert (ROOT / name).is_file(), name
    makefile = (ROOT / 'Makefile').read_text()
    for target in set(re.findall(r'`make ([\w-]+)', README)):
        assert re.search(rf'^{target}:', makefile, re.M), target
