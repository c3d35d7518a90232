# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Every Python source carries the package's SPDX licence header (package.xml: Apache-2.0)."""

import subprocess
from pathlib import Path
import xml.etree.ElementTree as ET

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _python_sources() -> list[Path]:
    out = subprocess.run(['git', 'ls-files', '-co', '--exclude-standard', '*.py'], cwd=ROOT,
                         capture_output=True, text=True, check=True).stdout.split()
    return [ROOT / name for name in out]


@pytest.mark.linter
def test_every_python_source_has_the_spdx_header():
    """The first lines (after a shebang) name the licence that package.xml declares."""
    licence = ET.parse(ROOT / 'package.xml').getroot().findtext('license')
    wanted = f'# SPDX-License-Identifier: {licence}'
    sources = _python_sources()
    assert len(sources) > 50  # the listing found the tree
    missing = [str(p.relative_to(ROOT)) for p in sources
               if wanted not in p.read_text(encoding='utf-8').splitlines()[:4]]
    assert not missing, f'no "{wanted}" header in: {", ".join(missing)}'
