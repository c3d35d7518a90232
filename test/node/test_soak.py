# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""A short soak through the live node: no drops, flat memory (bench/soak.py runs 30 min)."""

import importlib.util
from pathlib import Path

SOAK = Path(__file__).resolve().parents[2] / 'bench' / 'soak.py'


def test_short_soak_has_no_drops_and_flat_memory():
    """20 simulated seconds of 1 kHz IMU + 50 Hz heading/speed: nothing lost."""
    spec = importlib.util.spec_from_file_location('soak', SOAK)
    soak = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(soak)
    result = soak.run(20.0 / 60.0)
    assert result['accepted'] == result['messages']
    # speed is measured in the benchmark; here only that the figures exist and memory is flat
    assert result['ticks'] >= 15
    assert abs(result['rss_end_mb'] - result['rss_1min_mb']) < 10.0
