# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The simplex triad's literal against the one derived from the report's Table 2."""

import numpy as np

from navprop_ros.core.models.calibration import calibration_rows, derive_triad
from navprop_ros.core.sensors.parameters import default_of
from navprop_ros.core.sensors.triad import SIMPLEX_TRIAD, simplex_triad, simplex_triad_rows


def test_literal_equals_the_derived_triad():
    """The literal is the matrix derived from the bundled rows, to rounding."""
    derived = derive_triad(calibration_rows())
    np.testing.assert_allclose(SIMPLEX_TRIAD, derived, rtol=0.0, atol=1e-15)


def test_literal_round_trips_through_repr():
    """Each entry written with repr reads back as the same float64."""
    for value in SIMPLEX_TRIAD.reshape(-1):
        assert float(repr(float(value))) == value


def test_simplex_triad_is_a_copy():
    """A caller may change its copy; the literal stays."""
    mat = simplex_triad()
    mat[0, 0] = 0.0
    assert SIMPLEX_TRIAD[0, 0] != 0.0
    assert not SIMPLEX_TRIAD.flags.writeable


def test_parameter_default_is_the_triad_column_major():
    """``triad.matrix`` defaults to the triad's columns, one after another."""
    assert default_of('triad.matrix') == simplex_triad_rows()
    np.testing.assert_array_equal(np.reshape(simplex_triad_rows(), (3, 3)).T, SIMPLEX_TRIAD)
