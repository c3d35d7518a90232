# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Shared pytest configuration."""


def pytest_configure(config):
    """Register the project's markers."""
    config.addinivalue_line(
        'markers', 'colcon: fast, ROS-free tests that colcon test also runs')
    config.addinivalue_line(
        'markers', 'slow: long Monte Carlo tests (minutes); they run in make test too')
    for name in ('linter', 'flake8', 'pep257', 'mypy'):
        config.addinivalue_line('markers', f'{name}: lint checks')
