# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The elapsed bound and the alert on bags/fixes: fixes every 30 s with a 20-min outage."""

import csv
import io
from pathlib import Path

import numpy as np
from rosbags.highlevel import AnyReader

from navprop_ros.cli.replay import main

ROOT = Path(__file__).resolve().parents[2]
FIXES = ROOT / 'bags' / 'fixes'
THRESHOLD_M = 2000.0
WARN_BEFORE_S = 60.0
TICK_S = 5.0  # publish every 5 s: six ticks between fixes, a fifth of the forecasts


def _fix_stamps():
    with AnyReader([FIXES]) as reader:
        conns = [c for c in reader.connections if c.topic == '/fix']
        msgs = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(conns)]
    return np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in msgs])


def test_alert_is_clear_while_fixes_arrive_and_raised_when_the_radius_crosses(tmp_path):
    """A threshold above every radius between fixes alerts in the outage only, on time.

    The alert is raised when the radius reaches the threshold in the outage, or earlier by
    at most the forecast lead (``warn_before_s``, plus a tick); it stays raised until the
    first fix after the outage and is clear while fixes arrive. Right after every fix the
    bound equals the radius, and between fixes it is the running maximum of the radius.
    """
    (tmp_path / 'p.yaml').write_text(
        'navprop:\n  ros__parameters:\n    publish_rate_hz: 0.2\n    alert:\n'
        f'      threshold_m: {THRESHOLD_M}\n      warn_before_s: {WARN_BEFORE_S}\n')
    assert main([str(FIXES), '--params', str(tmp_path / 'p.yaml'),
                 '--out', str(tmp_path / 'o')]) == 0
    rows = list(csv.DictReader(io.StringIO((tmp_path / 'o' / 'budget.csv').read_text())))
    t = np.array([float(r['time_s']) for r in rows])
    radius = np.array([float(r['radius_m']) for r in rows])
    bound = np.array([float(r['bound_m']) for r in rows])
    alert = np.array([r['update_needed'] == '1' for r in rows])
    fixes = _fix_stamps()
    gaps = np.diff(fixes)
    k = int(np.argmax(gaps))
    outage = (fixes[k], fixes[k + 1])
    assert 1200.0 <= gaps[k] < 1300.0 and np.all(np.delete(gaps, k) < 31.0)
    # the threshold is above the largest radius reached between fixes
    in_outage = (t > outage[0]) & (t <= outage[1])
    assert radius[~in_outage].max() < 0.5 * THRESHOLD_M < THRESHOLD_M < radius[in_outage].max()
    # the alert: clear while fixes arrive, raised from the crossing (or the forecast's lead)
    # until the first fix after the outage
    crossing = t[np.argmax(radius >= THRESHOLD_M)]
    raised = t[np.argmax(alert)]
    assert crossing - WARN_BEFORE_S - TICK_S <= raised <= crossing
    np.testing.assert_array_equal(alert, (t >= raised) & (t <= outage[1]))
    # the bound: the hull of the radius since the last fix; the radius itself right after one
    last_fix = np.array([fixes[fixes < s].max(initial=-np.inf) for s in t])
    for start in np.unique(last_fix):
        span = last_fix == start
        np.testing.assert_array_equal(bound[span], np.maximum.accumulate(radius[span]))
        assert bound[span][0] == radius[span][0]
    assert np.all(bound >= radius)
    # in the outage the radius comes back down before the next fix: the bound does not
    peak = int(np.argmax(np.where(in_outage, radius, 0.0)))
    assert bound[in_outage][-1] == radius[peak]
