# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""mypy --strict over the whole package, as the lint tests run flake8 and pep257.

One run over everything: the core, the messages and pipeline, the bags,
replay, simulation and evaluation libraries, the node and the programs. No
configuration file and no cache, so the result depends on the sources and
the pinned mypy alone.
"""

from pathlib import Path

from mypy import api
import pytest

# not marked colcon: make pytest runs it once; colcon test need not type-check it again
pytestmark = [pytest.mark.linter, pytest.mark.mypy]

ROOT = Path(__file__).resolve().parents[1]


def test_mypy_strict_package():
    """navprop_ros type-checks under --strict with zero errors."""
    stdout, stderr, status = api.run(['--strict', '--no-incremental', '--cache-dir', '/dev/null',
                                      '--config-file', '', str(ROOT / 'navprop_ros')])
    assert status == 0, f'mypy --strict navprop_ros:\n{stdout}{stderr}'
