# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Issue 15: the node attacked over DDS as a hostile or broken publisher would.

The attacks live in ``attacks.py`` (bench/attack.py runs them all); each
fails on the node as it was before issue 15.
"""

import pytest

from attacks import ATTACKS


@pytest.mark.parametrize('name', sorted(ATTACKS))
def test_attack_survived(name, make_harness):
    """The node survives the attack: refuses, counts, keeps publishing, says why."""
    ATTACKS[name](make_harness)
