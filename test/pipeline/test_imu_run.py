# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The IMU run the node and the replay share: order, positions, log times, emptied when taken."""

from types import SimpleNamespace

import numpy as np
import pytest

from navprop_ros.core.engine.interleave import HEADING, SPEED
from navprop_ros.pipeline.imu_run import ImuRun


class _Router:
    """The one router method a run calls: a heading or speed's (kind, value)."""

    def interleaved_value(self, role, msg):
        if role not in ('heading', 'speed'):
            raise KeyError(role)
        return (HEADING if role == 'heading' else SPEED), float(msg.data) * 2.0


def test_inputs_keep_their_place_and_the_run_empties():
    """A heading before the first IMU, a speed after two, one after the last."""
    run = ImuRun()
    router = _Router()
    heading, speed, late = (SimpleNamespace(data=v) for v in (1.0, 3.0, 5.0))
    run.interleave(router, 'heading', heading)
    run.add(b'a', 10)
    run.extend([b'b', b'c'], [20, 30])
    run.interleave(router, 'speed', speed)
    run.add(b'd')  # the node gives no log time
    run.interleave(router, 'speed', late)
    assert len(run) == 4
    taken = run.take()
    assert taken.raws == [b'a', b'b', b'c', b'd'] and taken.log_ns == [10, 20, 30, 0]
    np.testing.assert_array_equal(taken.interleaved.index, [0, 3, 4])
    np.testing.assert_array_equal(taken.interleaved.kind, [HEADING, SPEED, SPEED])
    np.testing.assert_array_equal(taken.interleaved.value, [2.0, 6.0, 10.0])
    assert list(taken.in_order()) == [('heading', heading), ('imu', b'a'), ('imu', b'b'),
                                      ('imu', b'c'), ('speed', speed), ('imu', b'd'),
                                      ('speed', late)]
    assert len(run) == 0 and not run.take().raws and len(run.take().interleaved) == 0


def test_a_refused_conversion_adds_nothing():
    """What converting an input raises is passed on; the run is as before."""
    run = ImuRun()
    run.add(b'a', 1)
    with pytest.raises(KeyError):
        run.interleave(_Router(), 'fix', SimpleNamespace(data=0.0))
    taken = run.take()
    assert taken.raws == [b'a'] and not taken.messages and len(taken.interleaved) == 0
