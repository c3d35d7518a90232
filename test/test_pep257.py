# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""pep257 docstring style over the package, as the ROS 2 demos do."""

from ament_pep257.main import main
import pytest

pytestmark = [pytest.mark.colcon, pytest.mark.linter, pytest.mark.pep257]


def test_pep257():
    """Docstrings follow pep257 (numpydoc convention)."""
    rc = main(argv=['navprop_ros', 'test', 'bench', 'setup.py',
                    '--convention', 'numpy', '--add-ignore', 'D105', 'D107'])
    assert rc == 0, 'Found code style errors / warnings'
