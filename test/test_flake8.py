# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""flake8 over the package, as the ROS 2 demos do."""

from ament_flake8.main import main_with_errors
import pytest

pytestmark = [pytest.mark.colcon, pytest.mark.flake8, pytest.mark.linter]


def test_flake8():
    """The code passes flake8 with the project's setup.cfg."""
    rc, errors = main_with_errors(argv=['--config', 'setup.cfg'])
    assert rc == 0, f'Found {len(errors)} code style errors / warnings:\n' + '\n'.join(errors)
