# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Sensor error sources: units, parameters, coefficients, the triad, noise, Allan fits."""

__all__ = ['allan_fit', 'imu_noise', 'parameters', 'sources', 'triad', 'units']
