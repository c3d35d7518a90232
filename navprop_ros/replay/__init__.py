# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""A bag through the engine: the replayer, its outputs, a bag fed to the live node."""

__all__ = ['live', 'outputs', 'replayer']
