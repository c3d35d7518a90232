# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The IMU hold: batch rows read lazily and conversions kept give what a fresh hold gives."""

import copy
import math

import numpy as np

from navprop_ros.core.engine.imu_hold import ImuHold
from navprop_ros.core.frames.rotations import (heading_from_mat_lb, level_tilt, mat_from_quaternion,
                                               rot_x)

MOUNT = rot_x(0.3)  # an IMU mounted rolled 0.3 rad in the body


def _fresh(quaternion, omega, force):
    """Return (tilt, omega_b, force_b, heading) computed directly from one sample."""
    mat_lb = mat_from_quaternion(*quaternion) @ MOUNT.T
    return (level_tilt(mat_lb), MOUNT @ np.array(omega), MOUNT @ np.array(force),
            heading_from_mat_lb(mat_lb))


def _state(hold, heading):
    return hold.tilt.tobytes(), hold.omega_b.tobytes(), hold.force_b.tobytes(), heading


def _bits(tilt, omega_b, force_b, heading):
    return tilt.tobytes(), omega_b.tobytes(), force_b.tobytes(), heading


def test_rows_held_by_reference_read_as_stored():
    """Several batch rows held between reads: the last one counts, as with store()."""
    rng = np.random.default_rng(1)
    quat = rng.standard_normal((5, 4))
    omega, force = rng.standard_normal((5, 3)), rng.standard_normal((5, 3))
    hold = ImuHold(MOUNT, True)
    for row in (0, 3, 2):
        hold.store_row(row, quat, omega, force)
    assert hold.dirty
    got = _state(hold, hold.refresh())
    assert got == _bits(*_fresh(tuple(quat[2]), tuple(omega[2]), tuple(force[2])))
    assert not hold.dirty


def test_settled_row_ignores_later_changes_of_the_array():
    """After settle() the hold no longer reads the caller's arrays."""
    quat = np.array([[0.0, 0.0, math.sin(0.2), math.cos(0.2)]])
    omega, force = np.array([[1e-3, 2e-3, 3e-3]]), np.array([[0.1, 0.2, 9.8]])
    hold = ImuHold(MOUNT, True)
    hold.store_row(0, quat, omega, force)
    hold.settle()
    expected = _fresh(tuple(quat[0]), tuple(omega[0]), tuple(force[0]))
    quat[:], omega[:], force[:] = 1.0, 5.0, 7.0
    assert _state(hold, hold.refresh()) == _bits(*expected)
    assert hold.quaternion == (0.0, 0.0, math.sin(0.2), math.cos(0.2))


def test_absent_field_keeps_the_previous_rows_value():
    """A batch without omega keeps the omega of an earlier batch's row."""
    hold = ImuHold(MOUNT, False)
    first = np.array([[0.0, 0.0, 0.0, 1.0]]), np.array([[0.5, 0.0, 0.0]]), None
    hold.store_row(0, *first)
    second = np.array([[0.0, 0.0, 0.6, 0.8]]), None, np.array([[0.0, 0.0, 9.0]])
    hold.store_row(0, *second)
    assert hold.refresh() is None
    assert hold.omega == (0.5, 0.0, 0.0) and hold.force == (0.0, 0.0, 9.0)
    assert hold.omega_b.tobytes() == (MOUNT @ np.array([0.5, 0.0, 0.0])).tobytes()


def test_conversion_kept_only_for_the_same_bits():
    """The same sample again reuses the tilt; a zero of the other sign is converted anew."""
    hold = ImuHold(np.eye(3), True)
    quaternion = (0.0, 0.0, math.sin(0.4), math.cos(0.4))
    hold.store(quaternion, (0.0, 0.0, 0.0), (0.0, 0.0, 9.8))
    hold.refresh()
    tilt = hold.tilt
    hold.store(quaternion, (0.0, 0.0, 0.0), (0.0, 0.0, 9.8))
    hold.refresh()
    assert hold.tilt is tilt
    hold.store((-0.0, 0.0, math.sin(0.4), math.cos(0.4)), (-0.0, 0.0, 0.0), (0.0, 0.0, 9.8))
    heading = hold.refresh()
    assert hold.tilt is not tilt
    mat_lb = mat_from_quaternion(-0.0, 0.0, math.sin(0.4), math.cos(0.4))
    assert hold.tilt.tobytes() == level_tilt(mat_lb).tobytes()
    assert heading == heading_from_mat_lb(mat_lb)
    assert hold.omega_b.tobytes() == (np.eye(3) @ np.array([-0.0, 0.0, 0.0])).tobytes()


def test_a_shallow_copy_refreshes_without_changing_the_original():
    """The engine refreshes a copy of its hold for a look-ahead: the original stays valid."""
    hold = ImuHold(MOUNT, True)
    first = (0.0, 0.0, math.sin(0.1), math.cos(0.1)), (1e-3, 0.0, 0.0), (0.0, 0.0, 9.8)
    hold.store(*first)
    hold.refresh()
    second = (0.0, 0.0, math.sin(0.5), math.cos(0.5)), (0.0, 2e-3, 0.0), (0.1, 0.0, 9.8)
    other = copy.copy(hold)
    other.store(*second)
    assert _state(other, other.refresh()) == _bits(*_fresh(*second))
    assert hold.tilt.tobytes() == _fresh(*first)[0].tobytes()
    hold.store(*second)  # what the copy took: the original converts it itself
    assert _state(hold, hold.refresh()) == _bits(*_fresh(*second))
