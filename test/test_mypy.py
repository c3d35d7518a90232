# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""mypy --strict over the pure-numpy core, as the lint tests run flake8 and pep257."""

from pathlib import Path

from mypy import api
import pytest

pytestmark = [pytest.mark.colcon, pytest.mark.linter, pytest.mark.mypy]

ROOT = Path(__file__).resolve().parents[1]


def test_mypy_strict_core():
    """navprop_ros/core/ type-checks under --strict with zero errors."""
    stdout, stderr, status = api.run(['--strict', '--no-incremental', '--cache-dir', '/dev/null',
                                      '--config-file', '', str(ROOT / 'navprop_ros' / 'core')])
    assert status == 0, f'mypy --strict navprop_ros/core:\n{stdout}{stderr}'
