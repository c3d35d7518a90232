# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""config/foxglove_layout.json: the node's outputs, as they are named and typed, in one view.

Every plotted path must be a field the node really publishes (the topic
and type of the replay's OUTPUT_TOPICS, the field of that message
definition), the 3-D panel must draw ``/navprop/covariance`` with its
covariance, and every panel must be placed in the layout tree. The file
is installed with the package (setup.py's data files).
"""

import json
import re
from pathlib import Path

from navprop_ros.bags.bagio import TYPESTORE
from navprop_ros.replay.outputs import OUTPUT_TOPICS

ROOT = Path(__file__).resolve().parents[2]
LAYOUT = json.loads((ROOT / 'config' / 'foxglove_layout.json').read_text())


def _leaves(tree):
    if isinstance(tree, str):
        return [tree]
    return _leaves(tree['first']) + _leaves(tree['second'])


def test_every_plotted_path_is_a_published_field():
    """Radius, bound, time to update and the alert are plotted, each a real field."""
    paths = [p['value'] for key, config in LAYOUT['configById'].items()
             if key.startswith('Plot!') for p in config['paths']]
    topics = set()
    for path in paths:
        topic, field = path.rsplit('.', 1)
        assert topic in OUTPUT_TOPICS, path
        fields = [name for name, *_ in TYPESTORE.fielddefs[OUTPUT_TOPICS[topic]][1]]
        assert field in fields, (path, fields)
        topics.add(topic)
    assert topics == {'/navprop/horizontal_error', '/navprop/error_bound',
                      '/navprop/time_to_update', '/navprop/update_needed'}


def test_ellipse_and_layout_tree():
    """The 3-D panel draws the covariance; the tree holds exactly the configured panels."""
    three_d = [c for k, c in LAYOUT['configById'].items() if k.startswith('3D!')]
    assert len(three_d) == 1
    cov = three_d[0]['topics']['/navprop/covariance']
    assert cov['visible'] and cov['showCovariance']
    assert sorted(_leaves(LAYOUT['layout'])) == sorted(LAYOUT['configById'])
    diagnostics = [c for k, c in LAYOUT['configById'].items() if k.startswith('Diagnostic')]
    assert diagnostics and diagnostics[0]['topicToRender'] in OUTPUT_TOPICS


def test_installed_with_the_package():
    """setup.py installs config/*.json beside the parameter files."""
    assert re.search(r"glob\('config/\*\.json'\)", (ROOT / 'setup.py').read_text())
