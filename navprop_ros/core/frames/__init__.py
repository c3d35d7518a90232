# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Earth and frames: WGS-84 constants, gravity, radii, rotations, geodetic offsets."""

__all__ = ['earth', 'geodesy', 'rotations']
