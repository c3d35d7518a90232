# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The equality of two engines' outputs, for the tests of the batch paths against one by one."""

import numpy as np

__all__ = ['assert_same_outputs']


def assert_same_outputs(one, batched, snaps_one, snaps_batched):
    """Both engines counted alike and gave identical snapshots, field by field."""
    assert one.counters == batched.counters
    assert len(snaps_one) == len(snaps_batched)
    for a, b in zip(snaps_one, snaps_batched):
        assert (a.stamp_s, a.radius_m, a.bound_m, a.time_to_update_s, a.flags,
                a.heading_rad, a.speed_mps, a.update_needed) == \
            (b.stamp_s, b.radius_m, b.bound_m, b.time_to_update_s, b.flags,
             b.heading_rad, b.speed_mps, b.update_needed)
        np.testing.assert_array_equal(a.cov_pos, b.cov_pos)
        assert a.terms == b.terms
