# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Independent truth: the nonlinear strapdown mechanisation and its Monte Carlo."""

__all__ = ['monte_carlo', 'strapdown']
