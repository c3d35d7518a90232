# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Small functions with one job: ruff's McCabe check (C901) at most 12 over the tree."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.linter
def test_no_function_is_more_complex_than_12():
    """Ruff finds no function with cyclomatic complexity above 12."""
    proc = subprocess.run(
        [sys.executable, '-m', 'ruff', 'check', '--isolated', '--no-cache', '--select', 'C901',
         '--config', 'lint.mccabe.max-complexity=12', '--output-format', 'concise',
         'navprop_ros', 'bench', 'test', 'launch', 'setup.py'],
        cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
