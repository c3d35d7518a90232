# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""config/navprop.rviz: the ellipse marker with the covariance, as a real node publishes them.

Each display's topic and message type must be one the node advertises
(asked of a real node over the ROS graph), the marker namespace the one the
node draws, the fixed frame the default ``frame_id``; and setup.py installs
the file under ``share/navprop_ros/config``.
"""

import subprocess
import sys
from pathlib import Path

import yaml

from navprop_ros.messages.ellipse import ELLIPSE_NS
from navprop_ros.pipeline.params import validate

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / 'config' / 'navprop.rviz'
#: the RViz display classes and the message type each draws
DISPLAY_TYPES = {'rviz_default_plugins/Marker': 'visualization_msgs/msg/Marker',
                 'rviz_default_plugins/PoseWithCovariance':
                     'geometry_msgs/msg/PoseWithCovarianceStamped'}


def _displays():
    manager = yaml.safe_load(CONFIG.read_text())['Visualization Manager']
    return manager, {d['Name']: d for d in manager['Displays']}


def test_rviz_config_draws_what_the_node_advertises(make_harness):
    """The ellipse and the covariance displays subscribe to the node's topics and types."""
    h = make_harness({})

    def published():
        return dict(h.node.get_publisher_names_and_types_by_node('navprop', '/'))

    h.wait_for(lambda: '/navprop/covariance' in published(), what='the node in the graph')
    advertised = published()
    manager, displays = _displays()
    drawn = {}
    for display in displays.values():
        if display['Class'] in DISPLAY_TYPES:
            assert display['Enabled'] is True
            drawn[display['Topic']['Value']] = DISPLAY_TYPES[display['Class']]
            assert display['Topic']['Reliability Policy'] == 'Reliable'
    assert drawn == {'/navprop/error_ellipse': 'visualization_msgs/msg/Marker',
                     '/navprop/covariance': 'geometry_msgs/msg/PoseWithCovarianceStamped'}
    for topic, kind in drawn.items():
        assert advertised.get(topic) == [kind], (topic, advertised)
    assert displays['Error ellipse']['Namespaces'] == {ELLIPSE_NS: True}
    assert displays['Covariance']['Covariance']['Position']['Value'] is True
    assert manager['Global Options']['Fixed Frame'] == validate({})['frame_id']


def test_setup_installs_the_rviz_config(tmp_path):
    """``setup.py install_data`` puts navprop.rviz beside navprop.yaml, unchanged."""
    subprocess.run([sys.executable, 'setup.py', '-q', 'install_data', '-d', str(tmp_path)],
                   cwd=ROOT, check=True, capture_output=True, timeout=120)
    config = tmp_path / 'share' / 'navprop_ros' / 'config'
    assert (config / 'navprop.yaml').is_file()
    assert (config / 'navprop.rviz').read_bytes() == CONFIG.read_bytes()
