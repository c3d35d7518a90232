# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""mypy over the package, as the lint tests run flake8 and pep257.

The pure-numpy core is checked with ``--strict``; the rest (node, routing,
tools) with mypy's defaults, imports without type information ignored
(rclpy, rosbags and the message packages ship none).
"""

from pathlib import Path

from mypy import api
import pytest

# not marked colcon: make pytest runs it once; colcon test need not type-check it again
pytestmark = [pytest.mark.linter, pytest.mark.mypy]

ROOT = Path(__file__).resolve().parents[1]
_COMMON = ['--no-incremental', '--cache-dir', '/dev/null', '--config-file', '']


def test_mypy_strict_core():
    """navprop_ros/core/ type-checks under --strict with zero errors."""
    stdout, stderr, status = api.run(['--strict', *_COMMON, str(ROOT / 'navprop_ros' / 'core')])
    assert status == 0, f'mypy --strict navprop_ros/core:\n{stdout}{stderr}'


def test_mypy_default_package():
    """The whole of navprop_ros type-checks under mypy's defaults with zero errors."""
    stdout, stderr, status = api.run(['--ignore-missing-imports', *_COMMON,
                                      str(ROOT / 'navprop_ros')])
    assert status == 0, f'mypy navprop_ros:\n{stdout}{stderr}'
