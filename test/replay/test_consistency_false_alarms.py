# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""False alarms of the consistency window (20 seeds), pessimistic and unknown verdicts.

Each seed is a 30-minute simulated run (fixes every 30 s, each segment from
an independent strapdown navigator) replayed with the parameters that
describe its IMU, through the replay's path (the node's engine, router and
monitor, without DDS). The window's verdict after each fix (the node's
``consistency.verdict``) must say ``optimistic`` for at most 5 % of the full
windows, and so must the disjoint windows (fixes 1-20, 21-40 of each run);
for a right budget each window is optimistic with probability 2.5 %.

The budget's prior at a fix is the engine's covariance at the fix's stamp,
whatever the publish rate, so the runs publish at 0.1 Hz (1-s steps).
"""

import numpy as np

from navprop_ros.bags.bagio import Bag
from navprop_ros.core.statistics.consistency_window import nees_interval
from navprop_ros.pipeline.build import load_params, tool_pipeline
from navprop_ros.replay.replayer import Replayer
from navprop_ros.sim.simulate import simulate

from consistency_support import held_out_scenario, parameter_file

SEEDS = range(1, 21)


def test_at_most_five_percent_of_windows_optimistic_with_the_right_parameters(tmp_path):
    """Over 20 seeds: optimistic in at most 5 % of windows, sliding and disjoint."""
    verdicts: dict[str, int] = {}
    disjoint = []
    window = None
    for seed in SEEDS:
        scenario = held_out_scenario(seed, imu_hz=1.0, aiding_hz=1.0)
        bag = tmp_path / f'seed{seed}'
        simulate(scenario, bag)
        params = load_params(parameter_file(
            tmp_path / f'seed{seed}.yaml', scenario, 1.0,
            '    publish_rate_hz: 0.1\n'))
        with Bag(bag) as opened:
            replayer = Replayer(opened, tool_pipeline(params), {}, [])
            assert replayer.run()
            result = replayer.result(bag, tmp_path / 'o', 0, interrupted=False)
        window = params['consistency.window']
        assert result.consistency is not None and result.consistency.epochs == 59
        for name, count in result.verdicts.items():
            verdicts[name] = verdicts.get(name, 0) + count
        nees = [i.nees for i in replayer.monitor.all_innovations]
        disjoint += [float(np.mean(nees[k:k + window]))
                     for k in range(0, len(nees) - window + 1, window)]
    judged = sum(v for k, v in verdicts.items() if k != 'unknown')
    assert judged == 20 * (59 - window + 1), verdicts
    assert verdicts.get('optimistic', 0) <= 0.05 * judged, verdicts
    assert verdicts['unknown'] == 20 * (window - 1)
    lo, hi = nees_interval(window)
    assert len(disjoint) == 40
    assert sum(m > hi for m in disjoint) <= 0.05 * len(disjoint), disjoint
    # and the windows are no pessimistic verdicts in disguise: most are consistent
    assert verdicts['consistent'] >= 0.85 * judged, verdicts


def _final_window(tmp_path, name: str, factor: float, extra: str = ''):
    scenario = held_out_scenario(imu_hz=1.0, aiding_hz=1.0)
    bag = tmp_path / 'held_out'
    if not bag.exists():
        simulate(scenario, bag)
    params = load_params(parameter_file(tmp_path / f'{name}.yaml', scenario, factor,
                                        '    publish_rate_hz: 0.1\n' + extra))
    with Bag(bag) as opened:
        replayer = Replayer(opened, tool_pipeline(params), {}, [])
        assert replayer.run()
        return replayer.result(bag, tmp_path / 'o', 0, interrupted=False)


def test_pessimistic_with_four_times_every_sigma_and_unknown_with_too_few_fixes(tmp_path):
    """The held-out run: every 1-sigma 4x is pessimistic; a 100-fix window stays unknown."""
    result = _final_window(tmp_path, 'four', 4.0)
    window = result.window
    assert window is not None and window.verdict == 'pessimistic', window
    assert window.mean_nees < nees_interval(20)[0]
    assert 0.15 < window.scale < 0.4, window  # the errors a quarter of the budget's size
    assert window.containment == 1.0
    assert 'budget pessimistic: the errors are 0.' in window.describe()
    assert result.verdicts.get('optimistic', 0) == 0
    result = _final_window(tmp_path, 'long', 1.0, '    consistency: {window: 100}\n')
    assert result.window.verdict == 'unknown' and result.window.epochs == 59
    assert result.verdicts == {'unknown': 59}
    assert 'consistency unknown: 59 of 100 fixes' in result.window.describe()
